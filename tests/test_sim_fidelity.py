"""Where ground stations look: answers only to the link that asked, MAVFTP refused at once, SYS_STATUS and
NAV_CONTROLLER_OUTPUT as ArduSub fills them, the renamed parameters and their old names, the EKF failsafe on DVL
loss, the fence on guided targets, and what `murk sim` says about a speed-up (lockstep unless stated)."""

import signal
import struct
import subprocess
import sys

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from simclient import Client, SimProcess

R = mavlink
QUIET = {"FS_PILOT_INPUT": 0}  # these clients stream no MANUAL_CONTROL


def acks(c: Client, since: int = 0) -> list:
    return [s.msg for s in c.of_type("COMMAND_ACK", since) if s.msg.command != R.MAV_CMD_USER_1]


def test_a_command_ack_goes_only_to_the_link_that_sent_the_command():
    with SimProcess(seed=1, params=QUIET) as sim:
        a, b = Client(sim.port), Client(sim.port, sysid=254, compid=190)
        a.run(1.0)
        b.drain()
        start_a, start_b = len(a.log), len(b.log)
        b.send(R.MAVLink_command_long_message(1, 1, R.MAV_CMD_REQUEST_MESSAGE, 0,
                                              R.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0))
        got = b.wait_for(lambda m: m.get_type() == "COMMAND_ACK" and m.command == R.MAV_CMD_REQUEST_MESSAGE)
        assert got is not None and got.result == R.MAV_RESULT_ACCEPTED and got.target_system == 254
        assert b.of_type("AUTOPILOT_VERSION", start_b)  # the requested message: to the asker
        a.run(1.0)  # a's own lockstep steps are acknowledged to a alone, too
        assert not acks(a, start_a) and not a.of_type("AUTOPILOT_VERSION", start_a)
        assert not [m for m in b.drain() if m.get_type() == "COMMAND_ACK" and m.command == R.MAV_CMD_USER_1]
        # a parameter that was set is told to every link
        start_b = len(b.log)
        assert a.set_param("SIM_USBL_AA", 1.5).param_value == pytest.approx(1.5)
        b.drain(quiet=0.2)
        assert any(s.msg.param_id == "SIM_USBL_AA" for s in b.of_type("PARAM_VALUE", start_b))
        a.close()
        b.close()


def test_mavftp_is_refused_at_once(client):
    client.run(1.0)
    header = struct.pack("<HBBBBBBI", 7, 0, 4, 16, 0, 0, 0, 0)  # seq 7, OpenFileRO, "@PARAM/param.pck"
    payload = (header + b"@PARAM/param.pck").ljust(251, b"\0")
    client.send(R.MAVLink_file_transfer_protocol_message(0, 1, 1, list(payload)))
    nak = client.wait_for(lambda m: m.get_type() == "FILE_TRANSFER_PROTOCOL", timeout=2)
    assert nak is not None and nak.target_system == 255
    seq, _session, opcode, size, req_opcode = struct.unpack_from("<HBBBB", bytes(nak.payload))
    assert (seq, opcode, size, req_opcode, nak.payload[12]) == (8, 129, 1, 4, 10)  # NAK, FileNotFound


def test_sys_status_bits_geofence_and_prearm(client):
    client.run(3.0)
    s = client.latest("SYS_STATUS")
    fence, prearm = R.MAV_SYS_STATUS_GEOFENCE, R.MAV_SYS_STATUS_PREARM_CHECK
    assert s.onboard_control_sensors_present & fence and s.onboard_control_sensors_health & fence
    assert not s.onboard_control_sensors_enabled & fence  # FENCE_ENABLE 0
    assert s.onboard_control_sensors_present & prearm and s.onboard_control_sensors_enabled & prearm
    assert s.onboard_control_sensors_health & prearm  # ready to arm
    vision = R.MAV_SYS_STATUS_SENSOR_VISION_POSITION
    assert s.onboard_control_sensors_health & vision  # the DVL has bottom lock
    client.set_param("SIM_LEAK", 1)
    client.run(1.0)
    assert not client.latest("SYS_STATUS").onboard_control_sensors_health & prearm  # PreArm: Leak Detected
    client.set_param("SIM_LEAK", 0)
    client.set_param("ARMING_CHECK", 0)
    client.run(1.0)
    assert not client.latest("SYS_STATUS").onboard_control_sensors_enabled & prearm  # "Arming checks disabled"


def test_nav_controller_output_reports_the_guided_destination(client):
    start = len(client.log)
    client.run(10.0)
    assert 16 <= len(client.of_type("NAV_CONTROLLER_OUTPUT", start)) <= 24  # SR0_EXT_STAT, 2 Hz
    assert client.arm().result == R.MAV_RESULT_ACCEPTED
    assert client.set_mode("GUIDED").result == R.MAV_RESULT_ACCEPTED
    client.set_interval(R.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT, 10)
    lp = client.latest("LOCAL_POSITION_NED")
    client.send(R.MAVLink_set_position_target_local_ned_message(0, 1, 1, R.MAV_FRAME_LOCAL_NED, 0b110111111000,
                                                                lp.x, lp.y + 20.0, 2.0, 0, 0, 0, 0, 0, 0, 0, 0))
    client.run(0.3)
    nav = client.latest("NAV_CONTROLLER_OUTPUT")
    assert nav.wp_dist == pytest.approx(20, abs=2) and nav.target_bearing == pytest.approx(90, abs=5)
    assert nav.alt_error == pytest.approx(-2.0, abs=0.5)  # the target is 2 m below: ArduSub's pos_error_U


def test_renamed_parameters_answer_to_their_old_names(client):
    assert client.get_param("MAV_SYSID") == 1 and client.get_param("SYSID_THISMAV") == 1
    assert client.set_param("FS_BATT_ENABLE", 3).param_value == 3
    assert client.get_param("BATT_FS_LOW_ACT") == 3
    assert client.set_param("WPNAV_SPEED", 80).param_value == pytest.approx(80)  # cm/s
    assert client.get_param("WP_SPD") == pytest.approx(0.8)  # m/s
    assert client.get_param("FS_PILOT_INPUT") == 0 and client.get_param("FS_EKF_ACTION") == 0


@pytest.mark.parametrize("action, armed_after", [(1, True), (2, False)])
def test_ekf_failsafe_on_dvl_loss(action, armed_after):
    with SimProcess(seed=1, params={**QUIET, "FS_EKF_ACTION": action}) as sim:
        c = Client(sim.port)
        c.run(3.0)
        assert c.arm().result == R.MAV_RESULT_ACCEPTED
        start = len(c.log)
        c.set_param("SIM_DVL_LOSS_S", 20)
        c.run(2.0)
        assert c.latest("HEARTBEAT").system_status == R.MAV_STATE_ACTIVE  # variance still under FS_EKF_THRESH
        c.run(4.0)  # 0.8 x 3 s to cross the threshold, then 2 s of "bad"
        hb = c.latest("HEARTBEAT")
        assert hb.system_status == R.MAV_STATE_CRITICAL
        assert bool(hb.base_mode & R.MAV_MODE_FLAG_SAFETY_ARMED) == armed_after
        assert "EKF bad" in [s.msg.text for s in c.of_type("STATUSTEXT", start)]
        c.close()


def test_the_fence_refuses_guided_targets_outside_it(client):
    client.set_param("FENCE_ENABLE", 1)
    client.set_param("FENCE_RADIUS", 30)
    client.run(3.0)
    assert client.arm().result == R.MAV_RESULT_ACCEPTED
    assert client.set_mode("GUIDED").result == R.MAV_RESULT_ACCEPTED
    client.send(R.MAVLink_set_position_target_local_ned_message(0, 1, 1, R.MAV_FRAME_LOCAL_NED, 0b110111111000,
                                                                100.0, 0, 2.0, 0, 0, 0, 0, 0, 0, 0, 0))
    client.run(2.0)
    assert client.latest("NAV_CONTROLLER_OUTPUT").wp_dist < 2  # still holding where GUIDED began
    o = client.latest("GLOBAL_POSITION_INT")
    far = R.MAVLink_command_int_message(1, 1, R.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, R.MAV_CMD_DO_REPOSITION, 0, 0, 0,
                                        0, 0, 0, o.lat + 9000, o.lon, -2.0)  # ~100 m north
    client.send(far)
    ack = client.wait_for(lambda m: m.get_type() == "COMMAND_ACK" and m.command == R.MAV_CMD_DO_REPOSITION)
    assert ack.result == R.MAV_RESULT_FAILED
    near = R.MAVLink_command_int_message(1, 1, R.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, R.MAV_CMD_DO_REPOSITION, 0, 0, 0,
                                         0, 0, 0, o.lat + 900, o.lon, -2.0)  # ~10 m north
    client.send(near)
    ack = client.wait_for(lambda m: m.get_type() == "COMMAND_ACK" and m.command == R.MAV_CMD_DO_REPOSITION)
    assert ack.result == R.MAV_RESULT_ACCEPTED


def test_murk_sim_warns_about_wall_time_ground_stations_and_reports_pilot_gaps():
    proc = subprocess.Popen([sys.executable, "-m", "vehicle_sim", "--speedup", "10", "--tcp", "127.0.0.1:0", "--out",
                             "none"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines = []
    while not lines or "Ctrl-C" not in lines[-1]:
        lines.append(proc.stdout.readline())
        assert lines[-1], "".join(lines) + proc.stderr.read()  # it exited before saying how to stop it
    proc.send_signal(signal.SIGINT)  # at once: a Ctrl-C before it serves stops it the same way
    out, _ = proc.communicate(timeout=30)
    banner = "".join(lines)
    assert "warning: vehicle time runs at 10x wall time" in banner and "GCS failsafe" in banner
    assert "largest gap while armed" in out
