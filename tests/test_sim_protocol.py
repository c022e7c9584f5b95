"""The simulator's wire contract (docs/simulator.md), checked with a pymavlink client over loopback TCP (lockstep)."""

from collections import Counter

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from simclient import Client, SimProcess

DEFAULT_RATES = {"SYS_STATUS": 2, "GPS_RAW_INT": 2, "RC_CHANNELS": 2, "SERVO_OUTPUT_RAW": 2, "SCALED_PRESSURE2": 2,
                 "GLOBAL_POSITION_INT": 3, "LOCAL_POSITION_NED": 3, "ATTITUDE": 10, "VFR_HUD": 10, "SYSTEM_TIME": 3,
                 "BATTERY_STATUS": 3, "SIMSTATE": 10, "SIM_STATE": 10, "HEARTBEAT": 1}




def test_heartbeat_identity_and_stream_rates(client):
    hb = client.wait_for(lambda m: m.get_type() == "HEARTBEAT")
    assert (hb.type, hb.autopilot, hb.base_mode, hb.custom_mode) == (12, 3, 81, 19)
    assert mavutil.mode_string_v10(hb) == "MANUAL"
    start = len(client.log)
    client.run(20.0, step_ms=100)
    counts = Counter(s.msg.get_type() for s in client.log[start:])
    for name, hz in DEFAULT_RATES.items():
        assert abs(counts[name] / 20.0 - hz) <= 0.2 * hz, (name, counts[name])
    assert client.arm().result == mavlink.MAV_RESULT_ACCEPTED
    client.step(100)
    assert client.latest("HEARTBEAT").base_mode == 209


def test_arming_prearm_failure_force_and_disarm(client):
    client.run(1.0)
    assert client.set_param("SIM_LEAK", 1).param_value == 1
    ack = client.arm()
    assert ack.result == mavlink.MAV_RESULT_FAILED
    texts = [m.text for m in client.drain() if m.get_type() == "STATUSTEXT"] + \
        [s.msg.text for s in client.of_type("STATUSTEXT")]
    assert any(t.startswith("PreArm: Leak") for t in texts)
    assert client.arm(force=True).result == mavlink.MAV_RESULT_ACCEPTED
    client.step(100)
    assert client.latest("HEARTBEAT").base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert client.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == mavlink.MAV_RESULT_ACCEPTED
    client.step(100)
    assert client.latest("HEARTBEAT").base_mode == 81


def test_modes_and_guided_needs_position(client):
    ack = client.set_mode("ALT_HOLD")
    assert ack.command == mavlink.MAV_CMD_DO_SET_MODE and ack.result == mavlink.MAV_RESULT_ACCEPTED
    client.step(20)
    assert client.latest("HEARTBEAT").custom_mode == 2
    refused = client.set_mode("GUIDED")  # at boot the DVL has not yet given the EKF a position
    assert refused.result == mavlink.MAV_RESULT_FAILED
    text = client.wait_for(lambda m: m.get_type() == "STATUSTEXT" and "GUIDED" in m.text, timeout=2) or \
        next(s.msg for s in client.of_type("STATUSTEXT") if "GUIDED" in s.msg.text)
    assert text.text == "Mode change failed: GUIDED requires position"
    client.run(3.0)
    assert client.set_mode("GUIDED").result == mavlink.MAV_RESULT_ACCEPTED
    client.step(20)
    hb = client.latest("HEARTBEAT")
    assert hb.custom_mode == 4 and hb.base_mode == 81 + 8


def test_commands_to_another_system_get_no_answer_and_unknown_is_unsupported(client):
    client.send(mavlink.MAVLink_command_long_message(7, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0,
                                                     0))
    assert client.wait_for(lambda m: m.get_type() == "COMMAND_ACK", timeout=0.5) is None
    assert client.command(mavlink.MAV_CMD_DO_SET_SERVO, 1, 1500).result == mavlink.MAV_RESULT_UNSUPPORTED


def test_params_list_set_and_bad_sets(client):
    start = len(client.log)
    client.send(mavlink.MAVLink_param_request_list_message(1, 1))
    client.drain(quiet=0.3)
    seen = {s.msg.param_index: s.msg for s in client.of_type("PARAM_VALUE", start)}
    count = next(iter(seen.values())).param_count
    assert sorted(seen) == list(range(count)) and count > 60
    names = {m.param_id for m in seen.values()}
    assert {"FS_GCS_ENABLE", "FS_PILOT_INPUT", "SR0_EXTRA1", "JS_GAIN_DEFAULT", "SIM_BUOYANCY", "SIM_BARO_RND",
            "SIM_SPEEDUP", "SIM_USBL_AA", "MAV_GCS_SYSID"} <= names
    assert client.set_param("SIM_USBL_AX", 2e-4).param_value == pytest.approx(2e-4)
    # unknown name, NaN value, non-UTF-8 name: ignored as ArduSub does (no PARAM_VALUE, nothing changes)
    client.send(mavlink.MAVLink_param_set_message(1, 1, b"NO_SUCH_PARAM", 1.0, 9))
    client.send(mavlink.MAVLink_param_set_message(1, 1, b"SIM_USBL_AA", float("nan"), 9))
    client.send(mavlink.MAVLink_param_set_message(1, 1, b"\xff\xfeSIM\xc3", 1.0, 9))
    assert client.wait_for(lambda m: m.get_type() == "PARAM_VALUE", timeout=0.5) is None
    assert client.get_param("SIM_USBL_AA") == 1.0
    assert client.get_param("SYSID_MYGCS") == 255  # the ArduSub 4.x alias of MAV_GCS_SYSID


def test_message_interval(client):
    assert client.set_interval(mavlink.MAVLINK_MSG_ID_ATTITUDE, 4).result == mavlink.MAV_RESULT_ACCEPTED
    start = len(client.log)
    client.run(10.0)
    assert abs(len(client.of_type("ATTITUDE", start)) - 40) <= 8
    client.set_interval(mavlink.MAVLINK_MSG_ID_ATTITUDE, -1)
    start = len(client.log)
    client.run(5.0)
    assert len(client.of_type("ATTITUDE", start)) == 0


def _upload(client, items):
    client.send(mavlink.MAVLink_mission_count_message(1, 1, len(items), 0))
    kinds = []
    while True:
        m = client.wait_for(lambda m: m.get_type() in ("MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"))
        assert m is not None
        kinds.append(m.get_type())
        if m.get_type() == "MISSION_ACK":
            return m, kinds
        client.send(items[m.seq])


def test_mission_upload_download_and_auto(client):
    from vehicle_sim.geodesy import Origin

    o = Origin()
    wps = [(0, 0), (6, 0), (6, 6), (0, 6)]
    items = []
    for seq, (n, e) in enumerate(wps):
        lat, lon = o.to_latlon(n, e)
        items.append(mavlink.MAVLink_mission_item_int_message(1, 1, seq, 6, 16, 0, 1, 0, 0, 0, 0, int(lat * 1e7),
                                                              int(lon * 1e7), -2.0, 0))
    ack, kinds = _upload(client, items)
    assert ack.type == mavlink.MAV_MISSION_ACCEPTED
    assert set(kinds[:-1]) == {"MISSION_REQUEST"} and len(kinds) == 5
    client.send(mavlink.MAVLink_mission_request_list_message(1, 1, 0))
    count = client.wait_for(lambda m: m.get_type() == "MISSION_COUNT")
    assert count.count == 4
    for seq in range(1, 4):
        client.send(mavlink.MAVLink_mission_request_int_message(1, 1, seq, 0))
        it = client.wait_for(lambda m, s=seq: m.get_type() == "MISSION_ITEM_INT" and m.seq == s)
        assert (it.x, it.y, it.z, it.command) == (items[seq].x, items[seq].y, -2.0, 16)
    # a stray item beyond the count during an upload is refused
    client.send(mavlink.MAVLink_mission_count_message(1, 1, 2, 0))
    client.wait_for(lambda m: m.get_type() == "MISSION_REQUEST")
    client.send(mavlink.MAVLink_mission_item_int_message(1, 1, 9, 6, 16, 0, 1, 0, 0, 0, 0, 0, 0, -2.0, 0))
    nack = client.wait_for(lambda m: m.get_type() == "MISSION_ACK")
    assert nack.type == mavlink.MAV_MISSION_INVALID_SEQUENCE
    client.run(9.0)  # the half-done upload times out; the stored mission is the first one
    client.run(1.0)
    assert client.arm().result == mavlink.MAV_RESULT_ACCEPTED
    assert client.command(mavlink.MAV_CMD_MISSION_START).result == mavlink.MAV_RESULT_ACCEPTED
    start = len(client.log)
    client.run(90.0, step_ms=200, manual=(0, 0, 500, 0))
    reached = [s.msg.seq for s in client.of_type("MISSION_ITEM_REACHED", start)]
    assert reached == [1, 2, 3]


def test_lockstep_repeated_sequence_number_does_not_step_twice(client):
    client.run(1.0)
    t_before = client.latest("SYSTEM_TIME").time_boot_ms
    seq = 999
    for _ in range(2):
        client.send(mavlink.MAVLink_command_long_message(1, 1, 31010, 0, 500, seq, 0, 0, 0, 0, 0))
        ack = client.wait_for(lambda m: m.get_type() == "COMMAND_ACK" and m.command == 31010)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED and ack.result_param2 == seq
    client.step(500)
    t_after = client.latest("SYSTEM_TIME").time_boot_ms
    assert 900 <= t_after - t_before <= 1100  # 500 ms stepped once + 500 ms, not 1500


def _fly(seed):
    with SimProcess(seed=seed, params={"SIM_CURR_VAR": 0.05}) as sim:
        c = Client(sim.port)
        c.run(3.0)
        c.arm()
        c.set_mode("ALT_HOLD")
        c.run(10.0, manual=(400, 100, 350, 200))
        track = [(s.msg.lat_int, s.msg.lon_int, round(s.msg.alt, 4), s.t) for s in c.of_type("SIM_STATE")]
        c.close()
    return track


def test_lockstep_is_deterministic_per_seed():
    a, b, other = _fly(3), _fly(3), _fly(4)
    assert a == b and len(a) > 100
    assert a != other


def test_link_pause_then_vehicle_answers(client):
    client.run(2.0)
    client.set_param("SIM_PAUSE_S", 10)
    start = len(client.log)
    client.run(9.5)
    during = Counter(s.msg.get_type() for s in client.log[start:])
    assert set(during) == {"COMMAND_ACK"}  # only the lockstep acknowledgements pass
    client.run(1.0)
    assert client.get_param("SIM_PAUSE_S") == 10
    start = len(client.log)
    client.run(2.0)
    assert len(client.of_type("HEARTBEAT", start)) >= 2
