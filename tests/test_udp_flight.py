"""A flight over UDP as BlueOS routes it: the vehicle sends to murk's port (`murk sim --out udpout:...`, BlueOS's
"UDP Client" endpoint) and murk listens (`--connect udpin:...`). The keepalive process writes on the same UDP
socket, so it must learn where the vehicle is from the parent: before that was copied, its peer table was
compared with itself and never pushed, no heartbeat or MANUAL_CONTROL of murk's reached the vehicle, and the run
never got past preflight. Free-running (lockstep cannot start over UDP: the vehicle says nothing until stepped).
An observer on the simulator's TCP port (it sends nothing) sees the vehicle's arming."""

from __future__ import annotations

import socket

from harness import murk
from simclient import SimProcess
from test_kill_external import Observer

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
