"""Carrying finished trials over an edit that leaves their results alone (a comment, a docstring, a constant no trial
reads, a faster path that computes the same numbers): `murk trials rekey SWEEP` (docs/sweeps.md).

An edit to a trial's code moves its sweep to a new cache folder (cache.py), so every trial would be computed again.
Where the edit cannot change a result, that is hours of compute for nothing, and carrying the files over by hand is
how a result of the old code ends up filed under the new one. This does it with evidence: for every stale folder
(one whose code hash is not the trial function's current one; each is another version of the code, so each is
checked on its own trials), it runs again, under the current code, the cheapest `verify` cached trials of every
*stratum* (the distinct combinations of the config's string-valued fields, such as
learner, method or world: a code path each, usually) and compares each result with the cached one, exactly (the
canonical JSON text). Only when every check is identical are the records written into the current folder's compact
file (the code hash updated, `migrated_from` naming the old one; a trial the current folder already holds keeps its
own record) and removed from the stale one, in whichever form it held them (store.py). One different result and
nothing moves: the report names the trial.
`only` restricts the carried records to those whose config has the given values (say learner=tabular, when an edit
changed the linear learner alone; a list config's fields by place, 0=qr): the checks are then drawn from those, and
the rest stay in the stale folder.
"""

from __future__ import annotations

import importlib
import json
import logging
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from .cache import CODE_FILE, canonical, manifest, write_whole
from .codehash import FORMAT, CodeHash, code_hash
from .errors import SweepError
from .store import CompactError, TrialStore, line_of, record_of
from .worker import run_one

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Record:
    path: str  # the file it was read from: the folder's compact file (or journal), or its own <key>.json
    key: str  # the trial key
    data: dict  # the whole record: identity, result, seconds, host

    @property
    def function(self) -> str:
        return self.data["function"]

    @property
    def config(self) -> Any:
        return self.data["config"]

    def stratum(self) -> tuple:
        """The config's string-valued fields (a dict's by name; a list's by place): which code path it takes."""
        cfg = self.config
        items = cfg.items() if isinstance(cfg, dict) else enumerate(cfg) if isinstance(cfg, list) else ()
        return (self.function, *sorted((str(k), v) for k, v in items if isinstance(v, str)))


@dataclass(frozen=True)
class Folder:
    sweep: str
    digest: str
    records: tuple[Record, ...]
    current: dict[str, str]  # trial function -> its current code hash
    compact: int = 0  # of the records, how many its compact file holds
    journal: int = 0  # how many its journal adds (a stopped sweep's, not yet compacted)
    json_files: int = 0  # how many are <key>.json files of the layout before the compact file

    @property
    def stale(self) -> bool:
        return any(self.current[r.function] != self.digest for r in self.records)


@dataclass
class Check:
    key: str
    config: Any
    identical: bool
    seconds: float
    detail: str = ""  # why not identical
    folder: str = ""  # the stale folder (code hash) the trial was cached in


@dataclass
class RekeyReport:
    sweep: str
    checks: list[Check] = field(default_factory=list)
    carried: int = 0  # records written into a current folder
    kept: int = 0  # records the current folder already held (its file kept)
    left: int = 0  # records outside `only`, left in their stale folder
    folders: list[str] = field(default_factory=list)  # stale folders read

    @property
    def ok(self) -> bool:
        return all(c.identical for c in self.checks)

    def lines(self) -> list[str]:
        out = [f"{self.sweep}: {'checked' if self.ok else 'REFUSED'}: {sum(c.identical for c in self.checks)} of "
               f"{len(self.checks)} re-run trials identical to their cached results "
               f"({sum(c.seconds for c in self.checks):.1f} s)"]
        out += [f"  different: folder {c.folder}, trial {c.key} config {canonical(c.config)}: {c.detail}"
                for c in self.checks if not c.identical]
        if not self.ok:
            bad = sorted({c.folder for c in self.checks if not c.identical})
            out.append(f"{self.sweep}: nothing moved; a folder that holds another code's results ({', '.join(bad)}) "
                       "can be left out with --from (the folders to carry) or deleted")
        if self.ok:
            out.append(f"{self.sweep}: {self.carried} trials re-keyed from {', '.join(self.folders) or 'nothing'}, "
                       f"{self.kept} already current, {self.left} left (outside --only)")
        return out


def _function(name: str) -> Callable:
    module, _, attr = name.rpartition(".")
    try:
        return getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as exc:
        raise SweepError(f"cannot import the trial function {name}: {exc}") from None


def folders(cache: str, sweep: str) -> list[Folder]:
    """Every code-hash folder of one sweep in the cache, with its records and each function's current hash."""
    root = os.path.join(cache, sweep)
    if not os.path.isdir(cache):
        raise SweepError(f"no trial cache at {cache}")
    if not os.path.isdir(root):
        held = ", ".join(sorted(os.listdir(cache))) or "nothing"
        raise SweepError(f"no sweep {sweep!r} in {cache} (it holds: {held})")
    hashes: dict[str, str] = {}
    out = []
    for digest in sorted(os.listdir(root)):
        folder = os.path.join(root, digest)
        if not os.path.isdir(folder):
            continue
        store = TrialStore(folder)
        held = store.load()
        if held.problems:
            raise SweepError(held.problems[0])
        records = [Record(store.compact_path, key, record_of(line)) for key, line in sorted(held.lines.items())]
        legacy = {k: p for k, p in held.legacy.items() if k not in held.lines}
        for key, path in legacy.items():
            try:
                with open(path) as fh:
                    records.append(Record(path, key, json.load(fh)))
            except (OSError, ValueError) as exc:
                raise SweepError(f"{path}: unreadable ({exc})") from None
        for r in records:
            if (not isinstance(r.data, dict) or r.data.get("format") != FORMAT or r.data.get("code_hash") != digest
                    or "result" not in r.data):
                raise SweepError(f"{r.path}: trial {r.key} is not a trial of this folder (format or code hash)")
        records.sort(key=lambda r: r.key)
        for r in records:
            if r.function not in hashes:
                hashes[r.function] = code_hash(_function(r.function).__module__).digest
        out.append(Folder(sweep, digest, tuple(records), {r.function: hashes[r.function] for r in records},
                          held.compact, len(held.lines) - held.compact, len(legacy)))
    return out


def _field(cfg: Any, name: str) -> Any:
    """A config's field: a dict's by name, a list's by place (FIELD an integer)."""
    if isinstance(cfg, dict):
        return cfg.get(name)
    if isinstance(cfg, list) and name.lstrip("-").isdigit() and -len(cfg) <= int(name) < len(cfg):
        return cfg[int(name)]
    return None


def _matches(record: Record, only: dict[str, str]) -> bool:
    return all(str(_field(record.config, k)) == v for k, v in only.items())


def _checks_for(records: list[Record], verify: int) -> list[Record]:
    """The `verify` cheapest records (by their recorded seconds) of every stratum."""
    by: dict[tuple, list[Record]] = {}
    for r in records:
        by.setdefault(r.stratum(), []).append(r)
    return [r for group in by.values() for r in sorted(group, key=lambda r: r.data.get("seconds", 0.0))[:verify]]


def _difference(new: Any, old: Any, where: str = "result") -> str:
    if isinstance(new, dict) and isinstance(old, dict):
        for k in sorted(set(new) | set(old)):
            if canonical(new.get(k)) != canonical(old.get(k)):
                return _difference(new.get(k), old.get(k), f"{where}[{k!r}]")
    if isinstance(new, list) and isinstance(old, list) and len(new) == len(old):
        for i, (a, b) in enumerate(zip(new, old, strict=True)):
            if canonical(a) != canonical(b):
                return _difference(a, b, f"{where}[{i}]")
    return f"{where} is {str(canonical(new))[:80]} now, {str(canonical(old))[:80]} cached"


def _code_file(folder: str, sweep: str, code: CodeHash) -> None:
    path = os.path.join(folder, CODE_FILE)
    if not os.path.exists(path):
        write_whole(path, manifest(sweep, code))


def rekey(cache: str, sweep: str, verify: int = 1, only: dict[str, str] | None = None,
          dry_run: bool = False, sources: list[str] | None = None) -> RekeyReport:
    """Check, then carry the stale folders' records of `sweep` into the current folders (module docstring). Each
    stale folder is another version of the code, so each is checked on its own trials; `sources` limits the
    carrying to those folders (by code hash), for when one stale folder holds an older code's results."""
    if verify < 1:
        raise SweepError("--verify must be at least 1: a re-key without a re-run is a guess")
    only = dict(only or {})
    report = RekeyReport(sweep)
    stale = [f for f in folders(cache, sweep) if f.stale]
    if sources:
        unknown = sorted(set(sources) - {f.digest for f in stale})
        if unknown:
            raise SweepError(f"{sweep}: {', '.join(unknown)} is not a stale folder of this sweep (stale: "
                             f"{', '.join(f.digest for f in stale) or 'none'})")
        stale = [f for f in stale if f.digest in sources]
    for k in only:
        if any(isinstance(r.config, list) and not k.lstrip("-").isdigit() for f in stale for r in f.records):
            raise SweepError(f"{sweep}: its configs are lists: --only selects by place (0=qr), not by name {k!r}")
    carry = [(f, r) for f in stale for r in f.records if f.current[r.function] != f.digest and _matches(r, only)]
    report.left = sum(len(f.records) for f in stale) - len(carry)
    report.folders = [f.digest for f in stale if any(g is f for g, _ in carry)]
    for f in stale:
        for r in _checks_for([r for g, r in carry if g is f], verify):
            out = run_one(_function(r.function), r.config, int(r.data.get("cpus", 1)))
            if not out.ok:
                check = Check(r.key, r.config, False, out.seconds, "the trial failed: "
                              + out.error.strip().splitlines()[-1], f.digest)
            else:
                same = canonical(out.result) == canonical(r.data["result"])
                check = Check(r.key, r.config, same, out.seconds,
                              "" if same else _difference(out.result, r.data["result"]), f.digest)
            report.checks.append(check)
            log.info("%s: folder %s, trial %s re-run: %s", sweep, f.digest, r.key,
                     "identical" if check.identical else "DIFFERENT")
    if not report.ok or dry_run:
        return report
    codes: dict[str, CodeHash] = {}
    adds: dict[str, dict[str, str]] = {}  # current code hash -> key -> line
    drops: dict[str, set[str]] = {}  # stale code hash -> keys carried out of it
    held: dict[str, set[str]] = {}  # current code hash -> the keys its folder holds
    for folder, r in carry:
        digest = folder.current[r.function]
        if digest not in codes:
            codes[digest] = code_hash(_function(r.function).__module__)
            contents = TrialStore(os.path.join(cache, sweep, digest)).load()
            held[digest] = set(contents.lines) | set(contents.legacy)
        if r.key in held[digest] or r.key in adds.get(digest, {}):  # the current code's own (or carried already)
            report.kept += 1
        else:
            adds.setdefault(digest, {})[r.key] = line_of(r.key, {**r.data, "code_hash": digest,
                                                                 "migrated_from": folder.digest})
            report.carried += 1
        drops.setdefault(folder.digest, set()).add(r.key)
    try:
        for digest, lines in adds.items():
            dst = os.path.join(cache, sweep, digest)
            os.makedirs(dst, exist_ok=True)
            _code_file(dst, sweep, codes[digest])
            TrialStore(dst).compact(add=lines)
        for digest, keys in drops.items():
            folder = os.path.join(cache, sweep, digest)
            store = TrialStore(folder)
            store.compact(drop=keys)
            held_now = store.load()
            if not held_now.lines and not held_now.legacy:
                for n in os.listdir(folder):
                    os.remove(os.path.join(folder, n))
                os.rmdir(folder)
    except CompactError as exc:
        raise SweepError(str(exc)) from None
    return report
