"""What runs on a worker, on every backend: one trial with its BLAS, OpenMP and torch threads pinned, its result
made plain data, and any exception it raises kept (with its traceback) instead of sinking the sweep."""

from __future__ import annotations

import os
import socket
import sys
import time
import traceback
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np

from .codehash import code_hash_once

# Read by OpenBLAS, MKL, OpenMP (and torch's intra-op pool) when they start: set for a worker process before its
# trials import anything, and around each trial for libraries a trial loads itself.
THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "BLIS_NUM_THREADS",
              "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS")


@dataclass(frozen=True)
class Task:
    index: int  # the trial's place in the sweep
    fn: Callable  # a module-level function (workers import it by name)
    config: Any
    cpus: int


@dataclass(frozen=True)
class Outcome:
    ok: bool
    result: Any  # plain data (see to_plain) when ok, else None
    error: str  # the traceback when not ok, else ""
    seconds: float
    code_hash: str  # the hash of the code this worker ran ("" when it never started the trial)
    host: str


def to_plain(value: Any, where: str = "result") -> Any:
    """`value` as JSON's types (dict with str keys, list, str, int, float, bool, None); numpy scalars and arrays
    become Python numbers and lists, tuples become lists. Anything else is a TypeError naming where it sits."""
    if value is None or isinstance(value, bool | str):
        return value
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):  # np.float32 widens exactly; JSON's repr round-trips any float
        return float(value)
    if isinstance(value, np.ndarray):
        return to_plain(value.tolist(), where)
    if isinstance(value, list | tuple):
        return [to_plain(v, f"{where}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, dict):
        out = {}
        for k, v in value.items():
            if not isinstance(k, str):
                raise TypeError(f"{where} has a key {k!r} of type {type(k).__name__}: trial results need str keys")
            out[k] = to_plain(v, f"{where}[{k!r}]")
        return out
    raise TypeError(f"{where} is a {type(value).__name__}: a trial returns plain data (numbers, strings, lists, "
                    f"dicts, numpy arrays)")


@contextmanager
def _thread_env(n: int):
    before = {k: os.environ.get(k) for k in THREAD_ENV}
    os.environ.update({k: str(n) for k in THREAD_ENV})
    try:
        yield
    finally:
        for k, v in before.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


@contextmanager
def pinned_threads(n: int):
    """At most n threads in BLAS / OpenMP (threadpoolctl) and in torch while the block runs; restored after."""
    from threadpoolctl import threadpool_limits

    torch = sys.modules.get("torch")
    torch_before = torch.get_num_threads() if torch is not None else None
    with _thread_env(n), threadpool_limits(limits=n):
        if torch is not None:
            torch.set_num_threads(n)
        try:
            yield
        finally:
            if torch is not None:
                torch.set_num_threads(torch_before)


def init_process() -> None:
    """A worker process's start (the local process pool): one thread per library unless a trial asks for more."""
    os.environ.update({k: "1" for k in THREAD_ENV})


def run_one(fn: Callable, config: Any, cpus: int) -> Outcome:
    """Run fn(config) as one trial with `cpus` threads. Its exception is the trial's failure, kept with the
    traceback; the code hash says which code this worker ran (the driver checks it against its own)."""
    host = socket.gethostname()
    try:
        ran = code_hash_once(fn.__module__).digest
    except (OSError, SyntaxError, ImportError) as exc:
        return Outcome(False, None, f"cannot hash the code of {fn.__module__} on {host}: {exc}", 0.0, "", host)
    t0 = time.perf_counter()
    try:
        with pinned_threads(cpus):
            result = to_plain(fn(config))
    except Exception:  # the trial's own failure, whatever it is: reported with its traceback, the sweep goes on
        return Outcome(False, None, traceback.format_exc(), time.perf_counter() - t0, ran, host)
    return Outcome(True, result, "", time.perf_counter() - t0, ran, host)
