"""Run-time fault injection and the datum messages, over the wire in lockstep."""

import math

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from simclient import Client, SimProcess, truth_ne

SUB_MODES = {name: number for number, name in mavutil.mode_mapping_sub.items()}  # ArduSub's, by name


def test_one_way_loss_and_latency(client):
    client.run(2.0)
    client.set_param("SIM_LOSS_DN", 50)
    start = len(client.log)
    client.run(20.0)
    att = len(client.of_type("ATTITUDE", start))
    assert 60 <= att <= 140  # half of 200 (binomial, std 7)
    client.set_param("SIM_LOSS_DN", 0)
    client.set_param("SIM_LATENCY_MS", 400)
    client.run(1.0, step_ms=20)
    start = len(client.log)
    client.run(3.0, step_ms=20)
    lags = [s.t - s.msg.time_boot_ms / 1000.0 for s in client.of_type("ATTITUDE", start)]
    assert lags and all(0.38 <= lag <= 0.42 for lag in lags)


def test_sensor_dropout_windows(client):
    client.run(2.0)
    client.set_param("SIM_USBL_LOSS_S", 5)
    client.set_param("SIM_DVL_LOSS_S", 5)
    start = len(client.log)
    client.run(4.5)
    # a fix pinged before the window may still arrive; none is measured inside it
    assert not [s for s in client.of_type("GPS_INPUT", start) if s.msg.time_usec > 2.0e6]
    assert all(s.msg.confidence == 0 for s in client.of_type("VISION_POSITION_DELTA", start))
    client.run(1.0)
    start = len(client.log)
    client.run(3.0)
    assert len(client.of_type("GPS_INPUT", start)) >= 2
    assert all(s.msg.confidence == 100 for s in client.of_type("VISION_POSITION_DELTA", start))


def test_battery_failsafe_surfaces():
    # FS_BATT_ENABLE (ArduSub 4.5's name) is an alias of BATT_FS_LOW_ACT; ArduSub's BATT_LOW_VOLT default is 0 (off)
    with SimProcess(seed=4, params={"FS_BATT_ENABLE": 3, "BATT_LOW_VOLT": 14.0, "SIM_BATT_DRAIN": 3000,
                                    "FS_PILOT_INPUT": 0},
                    extra=["--start", "0,0,4"]) as sim:
        c = Client(sim.port)
        c.run(3.0)
        assert c.arm().result == mavlink.MAV_RESULT_ACCEPTED
        c.set_mode("ALT_HOLD")
        c.run(40.0, manual=(0, 0, 500, 0))
        hb = c.latest("HEARTBEAT")
        modes = [s.msg.custom_mode for s in c.of_type("HEARTBEAT") if s.msg.get_srcComponent() == 1]
        assert SUB_MODES["SURFACE"] in modes  # then ALT_HOLD at the surface, SURFACE_COMPLETE
        assert hb.custom_mode in (SUB_MODES["SURFACE"], SUB_MODES["ALT_HOLD"])
        assert hb.system_status == mavlink.MAV_STATE_CRITICAL
        assert any(s.msg.text.startswith("Battery 1 is low") for s in c.of_type("STATUSTEXT"))
        assert c.get_param("BATT_FS_LOW_ACT") == 3


def test_datum_messages_and_moving_the_origin(client):
    client.drain()
    origin = client.latest("GPS_GLOBAL_ORIGIN")  # sent to every newcomer: ArduPilot SITL's CMAC by default
    assert (origin.latitude, origin.longitude, origin.altitude) == (-353632610, 1491652300, 584000)
    start = len(client.log)
    assert client.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_HOME_POSITION).result == 0
    assert client.of_type("HOME_POSITION", start)[0].msg.latitude == -353632610
    assert client.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION).result == 0
    assert client.of_type("AUTOPILOT_VERSION", start)
    client.run(2.0)
    lat0 = client.latest("SIM_STATE").lat_int
    start = len(client.log)
    client.send(mavlink.MAVLink_set_gps_global_origin_message(1, -353631610, 1491652300, 584000, 0))  # ~11 m north
    client.drain(quiet=0.3)
    assert client.of_type("GPS_GLOBAL_ORIGIN", start)[0].msg.latitude == -353631610
    client.run(1.0)
    ss, lp = client.latest("SIM_STATE"), client.latest("LOCAL_POSITION_NED")
    assert abs(ss.lat_int - lat0) <= 2  # the vehicle stays where it is in the world
    assert lp.x == pytest.approx(-11.12, abs=0.3)  # but sits ~11 m south of the new origin
    assert math.isfinite(truth_ne(ss)[0])
