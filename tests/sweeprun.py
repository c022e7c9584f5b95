"""Running `murk reproduce` the way a person does, for the sweep tests: the CLI in a subprocess, the sweep
engine's report line read back ("fig5_2: 6 trials: 4 computed, 2 cached, 0 failed (1.2 s, local)"), and the
trials a cache holds, in whichever form (learning/experiments/sweep/store.py)."""

from __future__ import annotations

import json
import os
import re
import subprocess
from dataclasses import dataclass

from harness import MURK

from learning.experiments.sweep.store import TrialStore, record_of

REPORT = re.compile(r"^(\S+): (\d+) trials: (\d+) computed, (\d+) cached, (\d+) failed \(", re.M)


@dataclass(frozen=True)
class Counts:
    total: int
    computed: int
    cached: int
    failed: int


def reproduce(*argv: str, env: dict | None = None, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([MURK, "reproduce", *argv], capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, **(env or {})})


def counts(stdout: str, sweep: str) -> Counts:
    found = [m for m in REPORT.finditer(stdout) if m.group(1) == sweep]
    assert len(found) == 1, f"no single report line for {sweep} in:\n{stdout}"
    return Counts(*(int(g) for g in found[0].groups()[1:]))


def folder_records(folder) -> dict[str, dict]:
    """key -> record of every trial one code-hash folder holds (compact file, journal, <key>.json files; a damaged
    part left out, as the engine leaves it)."""
    held = TrialStore(str(folder)).load()
    out = {}
    for key, path in held.legacy.items():
        with open(path) as fh:
            out[key] = json.load(fh)
    out.update({key: record_of(line) for key, line in held.lines.items()})
    return out


def cached_records(cache) -> dict[str, dict]:
    """(sweep/code hash/key) -> record of every trial in a cache folder (nothing for one not there yet)."""
    out = {}
    cache = str(cache)
    if not os.path.isdir(cache):
        return out
    for sweep in sorted(os.listdir(cache)):
        for digest in sorted(os.listdir(os.path.join(cache, sweep))):
            folder = os.path.join(cache, sweep, digest)
            if os.path.isdir(folder):
                out.update({f"{sweep}/{digest}/{k}": r for k, r in folder_records(folder).items()})
    return out
