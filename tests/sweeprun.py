"""Running `murk reproduce` the way a person does, for the sweep tests: the CLI in a subprocess, and the sweep
engine's report line read back ("fig5_2: 6 trials: 4 computed, 2 cached, 0 failed (1.2 s, local)")."""

from __future__ import annotations

import os
import re
import subprocess
from dataclasses import dataclass

from harness import MURK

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
