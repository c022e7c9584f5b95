"""Strangers' changes are events: a ground station murk does not know (sysid 42) changes a parameter the
mission set, or uploads a mission, while murk flies; murk names what changed and applies safety.strangers.action.
murk flies an external lockstep simulator; the stranger is a second TCP client of it."""

from __future__ import annotations

from harness import murk_run
from logread import events, read_all
from observer import act_when_armed
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from simclient import Client, SimProcess

MISSION = """
name: strangers
safety: {{geofence: {{radius: 80}}, max_depth: 10, max_duration: 300, strangers: {{action: {action}}}}}
params: {{WPNAV_SPEED: 50}}
tasks:
  - {{kind: hold, depth: 2, duration: 200}}
"""


def _set_speed(c: Client) -> None:
    c.send(mavlink.MAVLink_param_set_message(1, 1, b"WPNAV_SPEED", 500, mavlink.MAV_PARAM_TYPE_REAL32))


def _upload(c: Client) -> None:
    c.send(mavlink.MAVLink_mission_count_message(1, 1, 3, 0))
    for _ in range(3):
        req = c.wait_for(lambda m: m.get_type() in ("MISSION_REQUEST_INT", "MISSION_REQUEST"), timeout=30)
        if req is None:
            return
        c.send(mavlink.MAVLink_mission_item_int_message(
            1, 1, req.seq, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0,
            int(-35.3632 * 1e7), int(149.1652 * 1e7), -2.0, 0))
    c.wait_for(lambda m: m.get_type() == "MISSION_ACK", timeout=30)


def _fly(tmp_path, action: str, act):
    (tmp_path / "m.yaml").write_text(MISSION.format(action=action))
    with SimProcess(seed=2) as sim:
        stranger = act_when_armed(sim.port, act)
        proc, log = murk_run(tmp_path / "m.yaml", tmp_path / "logs", "--connect", f"tcp:127.0.0.1:{sim.port}",
                             "--lockstep", "--yes", timeout=300)
        stranger.join(10)
    topics = read_all(log)
    changes = [d["detail"] for _, d in topics["/mission/events"] if d["event"] == "stranger_change"]
    return proc, topics, changes


def test_a_strangers_parameter_change_aborts_the_mission_with_its_name(tmp_path):
    proc, topics, changes = _fly(tmp_path, "abort", _set_speed)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "WPNAV_SPEED changed to 500 by someone else (the mission set 50)" in proc.stderr
    assert [c["param"] for c in changes] == ["WPNAV_SPEED"] and changes[0]["action"] == "abort"
    assert events(topics)[-3:] == ["finish", "disarmed", "finished"]


def test_a_strangers_mission_upload_is_an_event_and_warn_lets_the_mission_go_on(tmp_path):
    proc, topics, changes = _fly(tmp_path, "warn", _upload)
    assert proc.returncode == 0, proc.stdout + proc.stderr  # a hold in ALT_HOLD: the stranger's plan is not flown
    assert changes and {c["change"] for c in changes} <= {"mission", "mission_current"}
    assert all(c["action"] == "warn" for c in changes)
    assert any("uploading a mission" in c["text"] or "uploaded a mission" in c["text"] for c in changes)
    assert events(topics)[-3:] == ["finish", "disarmed", "finished"]
