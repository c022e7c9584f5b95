"""kill -9 of `murk run` against an external simulator with ArduSub's default failsafes: nothing of murk keeps
sending (the keepalive process dies with it), so the pilot-input failsafe disarms within FS_PILOT_TIMEOUT + 1 s
of murk's last MANUAL_CONTROL and the vehicle rises on its positive buoyancy to the surface. A passive observer (it
sends nothing) watches the vehicle's own time, arming and depth."""

from __future__ import annotations

import signal
import subprocess
import time

import pytest
from harness import MURK
from observer import Observer
from simclient import SimProcess

pytestmark = pytest.mark.serial

SPEEDUP = 5.0
FS_PILOT_TIMEOUT = 3.0  # ArduSub's default, s of vehicle time
SURFACED = 0.3  # m
MISSION = """
name: dive
safety: {max_duration: 600}
tasks:
  - {kind: hold, depth: 2, duration: 300}
"""


def test_kill_9_against_an_external_sim_disarms_and_the_vehicle_surfaces(tmp_path):
    (tmp_path / "m.yaml").write_text(MISSION)
    with SimProcess(seed=4, lockstep=False, speedup=SPEEDUP) as sim:
        obs = Observer(sim.port)
        proc = subprocess.Popen([MURK, "run", str(tmp_path / "m.yaml"), "--connect", f"tcp:127.0.0.1:{sim.port}",
                                 "--log-dir", str(tmp_path / "logs"), "--quiet"], stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE)
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not (obs.armed and obs.depth is not None and obs.depth > 1.2):
            obs.poll(0.1)
        assert obs.armed and obs.depth > 1.2, (obs.armed, obs.depth)
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
        obs.poll(0.05)
        killed_at = obs.t
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and (obs.disarmed_at is None or obs.depth >= SURFACED):
            obs.poll(0.2)
        obs.close()
    assert obs.disarmed_at is not None, "never disarmed"
    assert obs.disarmed_at - killed_at <= FS_PILOT_TIMEOUT + 1.0, (killed_at, obs.disarmed_at)
    assert obs.depth < SURFACED, obs.depth
