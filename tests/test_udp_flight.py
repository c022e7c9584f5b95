"""A flight over UDP as BlueOS routes it: the vehicle sends to murk's port (`murk sim --out udpout:...`, BlueOS's
"UDP Client" endpoint) and murk listens (`--connect udpin:...`). The keepalive process writes on the same UDP
socket, so it must learn where the vehicle is from the parent: before that was copied, its peer table was
compared with itself and never pushed, no heartbeat or MANUAL_CONTROL of murk's reached the vehicle, and the run
never got past preflight. Free-running (lockstep cannot start over UDP: the vehicle says nothing until stepped).
An observer on the simulator's TCP port (it sends nothing) sees the vehicle's arming."""

from __future__ import annotations

import socket

import pytest
from harness import murk
from simclient import SimProcess
from test_kill_external import Observer

pytestmark = pytest.mark.serial

SPEEDUP = 5.0
MISSION = """
name: udp
tasks:
  - {kind: hold, depth: 1, duration: 10}
"""


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_mission_flies_over_udp_with_the_keepalive_process(tmp_path):
    (tmp_path / "m.yaml").write_text(MISSION)
    port = free_udp_port()
    with SimProcess(lockstep=False, speedup=SPEEDUP, extra=["--out", f"udpout:127.0.0.1:{port}"]) as sim:
        watcher = Observer(sim.port)
        proc = murk("run", str(tmp_path / "m.yaml"), "--connect", f"udpin:127.0.0.1:{port}", "--yes",
                    "--log-dir", str(tmp_path / "logs"), "--quiet", timeout=180)
        watcher.poll(1.0)
    assert proc.returncode == 0 and "udp: completed" in proc.stdout, (proc.stdout, proc.stderr)
    assert watcher.armed is False  # disarmed at the end


def test_a_signed_mission_flies_over_udp(tmp_path):
    """Issue 22: the same flight with a key on both sides. The simulator's UDP links then take only frames signed
    with it (tests/test_signing.py), so arming, the mode changes and the keepalive process's sticks (its own
    link_id) all had to be signed and fresh for the mission to complete."""
    import os

    from logread import read_all

    key = tmp_path / "vehicle.key"
    key.write_text(bytes(range(7, 39)).hex() + "\n")
    os.chmod(key, 0o600)
    (tmp_path / "m.yaml").write_text(MISSION)
    port = free_udp_port()
    with SimProcess(lockstep=False, speedup=SPEEDUP,
                    extra=["--out", f"udpout:127.0.0.1:{port}", "--signing-key", str(key)]) as sim:
        watcher = Observer(sim.port)
        proc = murk("run", str(tmp_path / "m.yaml"), "--connect", f"udpin:127.0.0.1:{port}", "--yes",
                    "--signing-key", str(key), "--log-dir", str(tmp_path / "logs"), "--quiet", timeout=180)
        watcher.poll(1.0)
    assert proc.returncode == 0 and "udp: completed" in proc.stdout, (proc.stdout, proc.stderr)
    assert watcher.armed is False
    (log,) = (tmp_path / "logs").glob("*.mcap")
    texts = [d["text"] for _, d in read_all(str(log)).get("/mavlink/1/1/STATUSTEXT", [])]
    assert not [t for t in texts if t.startswith("Signing refused")], texts  # nothing of murk's was refused
