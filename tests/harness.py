"""What the tests share for running murk as a person does: the `murk` command, flying a mission file through
`murk run` and reading its log back, the truth track and the time zero of a log. The fixtures in conftest.py wrap
these; test files import them from here (never from conftest)."""

from __future__ import annotations

import glob
import os
import subprocess
import sys

from logread import read_all

MURK = os.path.join(os.path.dirname(sys.executable), "murk")  # the console script of the venv running the tests
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MISSIONS = os.path.join(ROOT, "missions")


def murk(*args: str, timeout: float = 300, **kw) -> subprocess.CompletedProcess:
    """`murk ARGS...` in a subprocess, output captured as text."""
    return subprocess.run([MURK, *args], capture_output=True, text=True, timeout=timeout, **kw)


def murk_run(mission, log_dir, *args: str, timeout: float = 900) -> tuple[subprocess.CompletedProcess, str | None]:
    """`murk run MISSION --log-dir DIR --quiet ARGS...`: the run and the path of its log (None if none)."""
    proc = murk("run", str(mission), "--log-dir", str(log_dir), "--quiet", *args, timeout=timeout)
    logs = sorted(glob.glob(os.path.join(str(log_dir), "*.mcap")))
    return proc, logs[-1] if logs else None


def fly_mission(tmp_path, name: str, text: str, *args: str, timeout: float = 900) -> dict:
    """Write `text` as <name>.yaml, fly it with `murk run` (extra args, e.g. --lockstep), assert it completed and
    return its log read back (logread.read_all)."""
    m = tmp_path / f"{name}.yaml"
    m.write_text(text)
    proc, log = murk_run(m, tmp_path / name, *args, timeout=timeout)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return read_all(log)


def truth_track(topics) -> list[tuple[float, float, float, float]]:
    """(t, n, e, d) of the simulator's ground truth in a log (/nav/truth is ENU)."""
    return [(t, d["pose"]["position"]["y"], d["pose"]["position"]["x"], -d["pose"]["position"]["z"])
            for t, d in topics["/nav/truth"]]


def time_zero(topics) -> float:
    """The log time (s) of the first message on any topic."""
    return min(msgs[0][0] for msgs in topics.values() if msgs)
