"""The vehicle's own waypoint speed, restored after a plan's DO_CHANGE_SPEED, by either of its names: WPNAV_SPEED
(cm/s, ArduSub 4.5 and before) or WP_SPD (m/s, ArduPilot 4.7, which has no WPNAV_SPEED and answers nothing for
it). A proxy on loopback plays 4.7: it keeps every request for WPNAV_SPEED from the simulator (which knows both
names). Lockstep."""

from __future__ import annotations

import glob
import json
import subprocess

from harness import MURK
from logread import read_all
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from simclient import SimProcess
from wireproxy import WireProxy

from vehicle_sim.params import SPECS

HOME = [-35.363261, 149.165230, 584.0]  # the simulator's default origin
MISSION = """
name: speeds
safety: {max_duration: 300, geofence: {radius: 40}}
tasks:
  - {kind: survey, plan: p.plan, via: guided, tolerance: 1.0}
"""


def plan() -> dict:
    def item(seq, command, frame, params):
        return {"autoContinue": True, "command": command, "doJumpId": seq, "frame": frame, "params": params,
                "type": "SimpleItem"}

    return {"fileType": "Plan", "groundStation": "QGroundControl", "version": 1, "geoFence": {}, "rallyPoints": {},
            "mission": {"version": 2, "firmwareType": 3, "vehicleType": 12, "plannedHomePosition": HOME,
                        "items": [item(1, mavlink.MAV_CMD_DO_CHANGE_SPEED, 2, [1, 0.4, -1, 0, 0, 0, 0]),
                                  item(2, mavlink.MAV_CMD_NAV_WAYPOINT, 3, [0, 0, 0, None, HOME[0] + 3e-5, HOME[1],
                                                                            -2.0])]}}


def fly(tmp_path, hide_wpnav_speed: bool):
    (tmp_path / "p.plan").write_text(json.dumps(plan()))
    (tmp_path / "m.yaml").write_text(MISSION)
    asked: list[str] = []

    def to_vehicle(frame, msg):
        if msg.get_type() == "PARAM_REQUEST_READ":
            asked.append(msg.param_id)
            if hide_wpnav_speed and msg.param_id == "WPNAV_SPEED":
                return []
        return [frame]

    with SimProcess(seed=4) as sim:
        proxy = WireProxy(sim.port, to_vehicle=to_vehicle)
        try:
            proc = subprocess.run([MURK, "run", str(tmp_path / "m.yaml"), "--connect", f"tcp:127.0.0.1:{proxy.port}",
                                   "--lockstep", "--log-dir", str(tmp_path / "logs"), "--quiet"], capture_output=True,
                                  text=True, timeout=300)
        finally:
            proxy.close()
    assert proc.returncode == 0, proc.stdout + proc.stderr
    (log,) = glob.glob(str(tmp_path / "logs" / "*.mcap"))
    speeds = [d["detail"] for _, d in read_all(log)["/mission/events"] if d["event"] == "speed"]
    return speeds, asked


def test_on_4_7_firmware_the_speed_is_wp_spd(tmp_path):
    speeds, asked = fly(tmp_path, hide_wpnav_speed=True)
    assert "WPNAV_SPEED" in asked and "WP_SPD" in asked
    assert [s["speed"] for s in speeds] == [0.4, SPECS["WP_SPD"].default] and speeds[-1]["restored"]


def test_on_4_5_firmware_wpnav_speed_is_read_and_wp_spd_never_asked(tmp_path):
    speeds, asked = fly(tmp_path, hide_wpnav_speed=False)
    assert "WPNAV_SPEED" in asked and "WP_SPD" not in asked
    assert [s["speed"] for s in speeds] == [0.4, SPECS["WP_SPD"].default] and speeds[-1]["restored"]
