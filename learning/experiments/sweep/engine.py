"""One sweep engine for every figure: trials (a pure function of figure, config and seed, returning plain data),
looked up in the trial cache, the rest run on the local backend (this process or a process pool) or on Ray, each
finished one cached at once, progress shown, failures reported and counted."""

from __future__ import annotations

import json
import os
import socket
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any

from .cache import MISSING, Identity, TrialCache, canonical
from .codehash import code_hash_once
from .errors import SweepError, TrialsFailed
from .progress import Progress
from .worker import Outcome, Task, to_plain


@dataclass(frozen=True)
class Trial:
    config: Any  # what the trial function is called with: plain data (numbers, strings, tuples, lists, dicts)
    seed: int  # the trial's seed (the figure puts it in config too, where the function reads it)
    cpus: int = 1  # CPUs it needs: Ray reserves them, the local pool counts them, threads are pinned to them


@dataclass(frozen=True)
class SweepOptions:
    workers: int | None = None  # trials at once; None: 1 locally, every CPU of a `--ray local` cluster
    ray: str | None = None  # None: the local backend; "local", "auto" or HOST:PORT
    cache: str | None = None  # the trial cache's folder; None: no cache
    fresh: bool = False  # recompute every trial (and overwrite its cached record)
    quiet: bool = False  # no progress bar

    @property
    def backend(self) -> str:
        return "local" if self.ray is None else f"ray {self.ray}"


@dataclass(frozen=True)
class TrialFailure:
    seed: int
    config: Any
    error: str  # the traceback, or why the trial could not run


@dataclass
class SweepReport:
    figure: str
    total: int
    computed: int = 0
    cached: int = 0
    failures: list[TrialFailure] = field(default_factory=list)
    seconds: float = 0.0
    backend: str = "local"

    def line(self) -> str:
        return (f"{self.figure}: {self.total} trials: {self.computed} computed, {self.cached} cached, "
                f"{len(self.failures)} failed ({self.seconds:.1f} s, {self.backend})")

    def failed_line(self) -> str:
        seeds = ", ".join(str(f.seed) for f in self.failures[:10]) + (", ..." if len(self.failures) > 10 else "")
        return f"{self.figure}: {len(self.failures)} of {self.total} trials failed (seeds {seeds})"


def _check_function(fn: Callable) -> str:
    name = f"{fn.__module__}.{fn.__qualname__}"
    module = sys.modules.get(fn.__module__)
    if getattr(module, fn.__qualname__, None) is not fn:
        raise SweepError(f"the trial function {name} must be a module-level function (workers import it by name)")
    return name


def _backend(tasks: list[Task], opts: SweepOptions) -> Iterator[tuple[int, Outcome]]:
    if opts.ray is None:
        from .local import run_local

        return run_local(tasks, opts.workers or 1, socket.gethostname())
    from .ray_backend import run_ray

    return run_ray(tasks, opts.ray, opts.workers, opts.quiet)


def run_trials(figure: str, fn: Callable, trials: Iterable[Trial], opts: SweepOptions) -> tuple[list, SweepReport]:
    """The results of fn(trial.config) for every trial, in trial order, failed ones left out, and the report.
    Results are plain data, identical whether computed now (on any backend) or read from the cache."""
    trials = list(trials)
    if opts.workers is not None and opts.workers < 1:
        raise SweepError(f"{figure}: --workers must be at least 1 (got {opts.workers})")
    if any(t.cpus < 1 for t in trials):
        raise SweepError(f"{figure}: a trial must declare at least one CPU")
    name = _check_function(fn)
    idents = [Identity(name, to_plain(t.config, "config"), int(t.seed), t.cpus) for t in trials]
    if len({canonical(i.as_dict()) for i in idents}) != len(idents):
        raise SweepError(f"{figure}: two trials have the same config and seed")
    code = code_hash_once(fn.__module__)
    cache = TrialCache(opts.cache, figure, code) if opts.cache else None
    t0 = time.perf_counter()
    results: list = [MISSING] * len(trials)
    if cache and not opts.fresh:
        results = [cache.read(i) for i in idents]
    todo = [Task(k, fn, trials[k].config, trials[k].cpus) for k, r in enumerate(results) if r is MISSING]
    report = SweepReport(figure, len(trials), cached=len(trials) - len(todo), backend=opts.backend)
    progress = Progress(figure, len(trials), report.cached, opts.backend, opts.quiet)
    try:
        for k, out in _backend(todo, opts) if todo else ():
            if out.ok and out.code_hash != code.digest:
                out = Outcome(False, None, f"{out.host} ran other code (hash {out.code_hash}, this machine's "
                                           f"{code.digest}): every node needs the same murk", out.seconds, "", out.host)
            if not out.ok:
                failure = TrialFailure(idents[k].seed, idents[k].config, out.error)
                report.failures.append(failure)
                progress.fail(f"seed={failure.seed} config={canonical(failure.config)}", out.error)
                continue
            text = json.dumps(out.result, allow_nan=True)
            if cache:
                cache.write(idents[k], text, out.seconds, out.host)
            results[k] = json.loads(text)  # the same text the cache holds: a cached re-run gives the same CSV
            report.computed += 1
            progress.done()
    finally:
        progress.close()
    if cache:
        cache.finish()  # the journal folded into the compact file (a stopped sweep's: by the next run)
    report.seconds = time.perf_counter() - t0
    print(report.line(), flush=True)
    if report.failures and len(report.failures) == report.total:
        raise TrialsFailed(f"{report.failed_line()}: nothing to draw")
    return [r for r in results if r is not MISSING], report


def default_cache(out: str) -> str:
    """Where a figure's finished trials go unless --cache says: beside its PNG and CSV."""
    return os.path.join(out, "trials")
