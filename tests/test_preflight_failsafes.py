"""After the executor dies the vehicle's own failsafes act: preflight reads and logs them (never writes them) and
refuses, in one line, a vehicle that would stay armed with no ground station."""

from __future__ import annotations

from harness import murk_run
from logread import read_all

MISSION = """
name: fs
tasks:
  - {kind: hold, duration: 2}
"""


def test_failsafes_that_would_leave_the_vehicle_armed_are_refused_and_logged(tmp_path):
    (tmp_path / "m.yaml").write_text(MISSION)
    proc, log = murk_run(tmp_path / "m.yaml", tmp_path / "logs", "--lockstep", "--sim-param", "FS_GCS_ENABLE=0",
                         "--sim-param", "FS_PILOT_INPUT=1", timeout=300)
    assert proc.returncode == 1
    (line,) = [ln for ln in proc.stderr.splitlines() if ln.startswith("murk run:")]
    assert "the vehicle would stay armed with no ground station should murk die (FS_GCS_ENABLE 0, " \
           "FS_PILOT_INPUT 1): set FS_PILOT_INPUT 2 (disarm)" in line
    topics = read_all(log)
    (fs,) = [d["detail"] for _, d in topics["/mission/events"] if d["event"] == "vehicle_failsafes"]
    assert fs == {"FS_GCS_ENABLE": 0.0, "FS_GCS_TIMEOUT": 5.0, "FS_PILOT_INPUT": 1.0, "FS_PILOT_TIMEOUT": 3.0}
    assert "armed" not in [d["event"] for _, d in topics["/mission/events"]]
    assert "/mavlink/255/191/PARAM_SET" not in topics  # read, never rewritten


def test_ardusubs_defaults_are_logged_and_flown(tmp_path):
    (tmp_path / "m.yaml").write_text(MISSION)
    proc, log = murk_run(tmp_path / "m.yaml", tmp_path / "logs", "--lockstep", timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    topics = read_all(log)
    (fs,) = [d["detail"] for _, d in topics["/mission/events"] if d["event"] == "vehicle_failsafes"]
    assert fs["FS_GCS_ENABLE"] == 2 and fs["FS_PILOT_INPUT"] == 2
