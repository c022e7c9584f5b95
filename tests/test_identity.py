"""Who murk flies: the vehicle's heartbeat is checked against the mission's vehicle (target_system, type,
autopilot); a stranger is refused in one line, nothing armed, and the mission's target_system is never rebound."""

from __future__ import annotations

import pytest
from fakevehicle import FakeVehicle
from harness import murk
from logread import events, read_all
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autonomy.identity import IdentityRefused, check_identity
from autonomy.mission import load_mission
from autonomy.yaml_check import MissionError

MISSION = """
name: who
tasks:
  - {kind: hold, duration: 5}
"""


@pytest.mark.parametrize("sysid", [7, 1])
def test_a_quadrotor_is_refused_in_one_line_and_nothing_is_armed(tmp_path, sysid):
    (tmp_path / "m.yaml").write_text(MISSION)
    fake = FakeVehicle(sysid, mavlink.MAV_TYPE_QUADROTOR)
    try:
        proc = murk("run", str(tmp_path / "m.yaml"), "--connect", f"tcp:127.0.0.1:{fake.port}", "--connect-timeout",
                    "20", "--log-dir", str(tmp_path / "logs"), "--quiet", timeout=120)
    finally:
        fake.close()
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr and "Warning" not in proc.stderr
    (line,) = [ln for ln in proc.stderr.splitlines() if ln.startswith("murk run:")]
    assert line.startswith(f"murk run: refused: the vehicle is sysid {sysid} (quadrotor, ardupilotmega), not the "
                           "mission's vehicle (")
    assert ("target_system 1, " in line) == (sysid != 1) and "type submarine" in line
    cmds = [m for m in fake.received if m.get_type() in ("COMMAND_LONG", "COMMAND_INT", "SET_MODE", "PARAM_SET")]
    assert cmds == [] and {m.get_type() for m in fake.received} <= {"HEARTBEAT", "MANUAL_CONTROL",
                                                                       "PARAM_REQUEST_READ"}
    assert all(m.target == 1 for m in fake.received if m.get_type() == "MANUAL_CONTROL")  # never rebound
    (log,) = (tmp_path / "logs").glob("*.mcap")
    assert events(read_all(str(log)))[-2:] == ["identity_refused", "finished"]


def hb(sysid: int, mav_type: int, autopilot: int = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA):
    m = mavlink.MAVLink_heartbeat_message(mav_type, autopilot, 0, 0, 0, 3)
    m._header = mavlink.MAVLink_header(0, srcSystem=sysid, srcComponent=1)
    return m


def test_the_missions_type_and_autopilot_are_what_is_checked(tmp_path):
    check_identity(hb(1, mavlink.MAV_TYPE_SUBMARINE), 1, "submarine", "ardupilotmega")
    check_identity(hb(7, mavlink.MAV_TYPE_QUADROTOR), 7, "quadrotor", "ardupilotmega")
    with pytest.raises(IdentityRefused, match=r"\(autopilot ardupilotmega\)"):
        check_identity(hb(1, mavlink.MAV_TYPE_SUBMARINE, mavlink.MAV_AUTOPILOT_PX4), 1, "submarine", "ardupilotmega")
    m = tmp_path / "m.yaml"
    m.write_text("name: q\nvehicle: {target_system: 7, type: quadrotor}\ntasks: [{kind: hold, duration: 1}]\n")
    v = load_mission(str(m)).vehicle
    assert (v.target_system, v.type, v.autopilot) == (7, "quadrotor", "ardupilotmega")
    m.write_text("name: q\nvehicle: {type: submarin}\ntasks: [{kind: hold, duration: 1}]\n")
    with pytest.raises(MissionError, match=r"vehicle.type: unknown type submarin \(did you mean 'submarine'\?\)"):
        load_mission(str(m))
