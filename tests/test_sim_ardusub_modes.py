"""vehicle_sim against what murk met on a real ArduSub SITL (docs/ardusub.md): no answer to SET_MODE (SIM_SET_MODE_ACK 1
brings the old one back), MAV_CMD_DO_SET_MODE acknowledged and refused without the custom-mode flag, the modes that
need a position refused until the EKF has one (SIM_POS_DELAY), SURFACE handing over to ALT_HOLD at the surface,
NaN for unknown fields, the PilotGain NAMED_VALUE_FLOAT, SIMSTATE's fields. Lockstep simulator processes over
loopback TCP (tests/simclient.py)."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from simclient import Client, SimProcess, truth_depth, truth_ne

from vehicle_sim.autopilot import MODES

CUSTOM = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
QUIET = {"FS_PILOT_INPUT": 0}  # no MANUAL_CONTROL stream from these clients
DVL_WARM_S = 3.0  # vehicle s: the DVL has given the EKF bottom lock (ArduSub's ExtNav) well before this
POS_DELAY_S = 10.0  # SIM_POS_DELAY of the no-position tests
POSITION_BITS = mavlink.EKF_POS_HORIZ_REL | mavlink.EKF_POS_HORIZ_ABS
GRAVITY = 9.80665  # m/s^2
FULL_STICK = 1000  # MANUAL_CONTROL x at full deflection
RPY_SCALE = 0.4  # ArduSub's joystick: forward / lateral / yaw PWM = 1500 + 0.4 gain x
NEUTRAL_PWM = 1500


def set_mode_acks(c: Client, since: int) -> list:
    return [s.msg for s in c.of_type("COMMAND_ACK", since) if s.msg.command == mavlink.MAVLINK_MSG_ID_SET_MODE]


def do_set_mode(c: Client, name: str, base_mode: float = CUSTOM):
    return c.command(mavlink.MAV_CMD_DO_SET_MODE, base_mode, MODES[name])


def texts(c: Client, since: int) -> list[tuple[int, str]]:
    return [(s.msg.severity, s.msg.text) for s in c.of_type("STATUSTEXT", since)]


def heartbeat_modes(c: Client, since: int) -> list[tuple[float, int]]:
    return [(s.t, s.msg.custom_mode) for s in c.of_type("HEARTBEAT", since)]


# ---------------------------------------------------------------------- SET_MODE and MAV_CMD_DO_SET_MODE
def test_set_mode_changes_the_mode_and_gets_no_ack_by_default():
    with SimProcess(seed=1, params=QUIET) as sim:
        c = Client(sim.port)
        c.run(1.0)
        start = len(c.log)
        c.set_mode_message("ALT_HOLD")
        c.run(1.0)
        assert c.latest("HEARTBEAT").custom_mode == MODES["ALT_HOLD"]
        assert set_mode_acks(c, start) == []
        c.close()


def test_sim_set_mode_ack_1_answers_set_mode_as_older_firmware():
    with SimProcess(seed=1, params={**QUIET, "SIM_SET_MODE_ACK": 1}) as sim:
        c = Client(sim.port)
        start = len(c.log)
        c.set_mode_message("GUIDED")  # at boot: no position yet
        c.step(100)
        c.set_mode_message("ALT_HOLD")
        c.step(100)
        c.set_mode_message("STABILIZE", base_mode=0)  # no custom mode flag
        c.step(100)
        assert [a.result for a in set_mode_acks(c, start)] == [mavlink.MAV_RESULT_FAILED, mavlink.MAV_RESULT_ACCEPTED,
                                                               mavlink.MAV_RESULT_DENIED]
        assert c.latest("HEARTBEAT").custom_mode == MODES["ALT_HOLD"]
        c.close()


def test_do_set_mode_is_acknowledged_and_needs_the_custom_mode_flag():
    with SimProcess(seed=1, params=QUIET) as sim:
        c = Client(sim.port)
        c.run(1.0)
        assert do_set_mode(c, "ALT_HOLD").result == mavlink.MAV_RESULT_ACCEPTED
        c.step(100)
        assert c.latest("HEARTBEAT").custom_mode == MODES["ALT_HOLD"]
        # ArduPilot's _set_mode_common: without MAV_MODE_FLAG_CUSTOM_MODE_ENABLED in param1 the command is DENIED
        assert do_set_mode(c, "STABILIZE", base_mode=0).result == mavlink.MAV_RESULT_DENIED
        c.step(100)
        assert c.latest("HEARTBEAT").custom_mode == MODES["ALT_HOLD"]
        # param1 is a base mode: the armed, stabilised one a ground station copies from the heartbeat carries the flag
        base = CUSTOM | mavlink.MAV_MODE_FLAG_SAFETY_ARMED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
        assert do_set_mode(c, "STABILIZE", base_mode=base).result == mavlink.MAV_RESULT_ACCEPTED
        c.step(100)
        assert c.latest("HEARTBEAT").custom_mode == MODES["STABILIZE"]
        c.close()


# ---------------------------------------------------------------------- a vehicle without a position
def test_without_a_position_the_position_modes_are_refused_until_the_ekf_has_one():
    with SimProcess(seed=1, params={**QUIET, "SIM_POS_DELAY": POS_DELAY_S}) as sim:
        c = Client(sim.port)
        c.run(DVL_WARM_S)  # the DVL has bottom lock, the EKF has no position yet
        for kind in ("GPS_GLOBAL_ORIGIN", "HOME_POSITION", "LOCAL_POSITION_NED"):
            assert c.of_type(kind) == [], kind
        flags = c.latest("EKF_STATUS_REPORT").flags
        assert not flags & POSITION_BITS and flags & mavlink.EKF_CONST_POS_MODE
        start = len(c.log)
        for name in ("GUIDED", "AUTO", "POSHOLD", "CIRCLE"):
            assert do_set_mode(c, name).result == mavlink.MAV_RESULT_FAILED, name
        c.step(100)
        warn = mavlink.MAV_SEVERITY_WARNING
        assert texts(c, start) == [(warn, "Mode change failed: GUIDED requires position"),
                                   (warn, "Mode change failed: AUTO requires position"),
                                   (warn, "Flight mode change failed POSHOLD"),
                                   (warn, "Mode change failed: CIRCLE requires position")]
        start = len(c.log)
        c.set_mode_message("GUIDED")
        c.step(100)
        assert texts(c, start) == [(warn, "Mode change failed: GUIDED requires position")]
        assert set_mode_acks(c, start) == []
        assert c.latest("HEARTBEAT").custom_mode == MODES["MANUAL"]
        c.run(POS_DELAY_S - c.t + 1.0)  # past the delay
        assert len(c.of_type("GPS_GLOBAL_ORIGIN")) == 1 and c.of_type("LOCAL_POSITION_NED")
        assert c.of_type("LOCAL_POSITION_NED")[0].msg.time_boot_ms >= POS_DELAY_S * 1000
        assert c.latest("EKF_STATUS_REPORT").flags & POSITION_BITS == POSITION_BITS
        assert do_set_mode(c, "GUIDED").result == mavlink.MAV_RESULT_ACCEPTED
        c.step(100)
        assert c.latest("HEARTBEAT").custom_mode == MODES["GUIDED"]
        c.close()


def test_a_vehicle_that_never_gets_a_position_tells_a_newcomer_no_origin():
    with SimProcess(seed=1, params={**QUIET, "SIM_POS_DELAY": 1e9}) as sim:
        c = Client(sim.port)
        c.run(DVL_WARM_S)
        late = Client(sim.port)  # connects after boot: hears the heartbeat, no datum
        assert late.wait_for(lambda m: m.get_type() == "HEARTBEAT") is not None
        late.drain()
        assert late.of_type("GPS_GLOBAL_ORIGIN") == [] and late.of_type("HOME_POSITION") == []
        assert c.command(mavlink.MAV_CMD_GET_HOME_POSITION).result == mavlink.MAV_RESULT_FAILED
        start = len(c.log)
        ack = c.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN)
        c.step(100)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED and c.of_type("GPS_GLOBAL_ORIGIN", start) == []
        late.close()
        c.close()


# ---------------------------------------------------------------------- SURFACE
@pytest.mark.parametrize("surface_depth_cm, lo, hi", [(-10, 0.0, 0.4), (-100, 0.7, 1.3)])
def test_surface_hands_over_to_alt_hold_at_the_surface(surface_depth_cm, lo, hi):
    """mode_surface.cpp: once the surface detector says the vehicle is at the surface (the pressure sensor above
    SURFACE_DEPTH), SURFACE sets ALT_HOLD itself. The truth depth of the hand-over is that threshold, within the
    ~0.25 m the vehicle climbs in one 100 ms step."""
    params = {**QUIET, "SURFACE_DEPTH": surface_depth_cm, "SIM_BARO_RND": 0.0}
    with SimProcess(seed=1, params=params, extra=["--start", "0,0,4"]) as sim:
        c = Client(sim.port)
        c.run(1.0)
        assert c.arm().result == mavlink.MAV_RESULT_ACCEPTED
        assert do_set_mode(c, "ALT_HOLD").result == mavlink.MAV_RESULT_ACCEPTED
        c.run(2.0)
        assert truth_depth(c.latest("SIM_STATE")) > 3.0
        start = len(c.log)
        assert do_set_mode(c, "SURFACE").result == mavlink.MAV_RESULT_ACCEPTED
        c.run(20.0)
        modes = heartbeat_modes(c, start)
        assert modes[0][1] == MODES["SURFACE"]
        handover = next(t for t, mode in modes if mode == MODES["ALT_HOLD"])
        depth = next(truth_depth(s.msg) for s in c.of_type("SIM_STATE", start) if s.t >= handover)
        assert lo <= depth <= hi, depth
        assert c.latest("HEARTBEAT").custom_mode == MODES["ALT_HOLD"]
        c.close()


def test_a_failsafe_surface_at_the_surface_is_seen_before_the_hand_over():
    """The GCS failsafe's SURFACE (FS_GCS_ENABLE 4) on a vehicle already at the surface: a HEARTBEAT says SURFACE,
    the next ALT_HOLD (ArduSub runs the mode before its failsafe tasks, so the failsafe's mode goes out first)."""
    with SimProcess(seed=1, params={**QUIET, "FS_GCS_ENABLE": 4}) as sim:
        c = Client(sim.port)
        c.run(1.0)
        assert c.arm().result == mavlink.MAV_RESULT_ACCEPTED
        start = len(c.log)
        c.run(8.0, heartbeat=False)
        modes = [mode for _, mode in heartbeat_modes(c, start)]
        assert MODES["SURFACE"] in modes
        assert modes.index(MODES["ALT_HOLD"]) > modes.index(MODES["SURFACE"])
        c.close()


def test_a_disarmed_vehicle_stays_in_surface():
    """ArduSub's surface detector runs only while armed: SURFACE disarmed at the surface is not handed over."""
    with SimProcess(seed=1, params=QUIET) as sim:
        c = Client(sim.port)
        c.run(1.0)
        assert do_set_mode(c, "SURFACE").result == mavlink.MAV_RESULT_ACCEPTED
        c.run(3.0)
        assert c.latest("HEARTBEAT").custom_mode == MODES["SURFACE"]
        c.close()


# ---------------------------------------------------------------------- unknown values, pilot gain, truth
@pytest.mark.parametrize("nan_unknown", [1, 0])
def test_home_position_q_is_nan_as_unknown(nan_unknown):
    with SimProcess(seed=1, params={**QUIET, "SIM_NAN_UNKNOWN": nan_unknown}) as sim:
        c = Client(sim.port)
        c.run(1.0)
        home = c.latest("HOME_POSITION")
        origin = c.latest("GPS_GLOBAL_ORIGIN")
        assert (home.latitude, home.longitude, home.altitude) == (origin.latitude, origin.longitude, origin.altitude)
        if nan_unknown:
            assert all(math.isnan(x) for x in home.q)
        else:
            assert list(home.q) == [1.0, 0.0, 0.0, 0.0]
        c.close()


@pytest.mark.parametrize("params, gain", [({}, 0.5), ({"JS_GAIN_DEFAULT": 0.8}, 0.8),
                                          ({"JS_GAIN_DEFAULT": 0.2}, 0.5)])  # below JS_GAIN_MIN: the middle step
def test_pilot_gain_is_reported_and_scales_the_sticks(params, gain):
    with SimProcess(seed=1, params={**QUIET, **params}) as sim:
        c = Client(sim.port)
        start = len(c.log)
        seconds = 5.0
        c.run(seconds, manual=(FULL_STICK, 0, 500, 0))
        reported = [s.msg.value for s in c.of_type("NAMED_VALUE_FLOAT", start) if s.msg.name == "PilotGain"]
        assert abs(len(reported) / seconds - 2.0) <= 0.4  # ArduSub's MSG_NAMED_FLOAT rides SR0_EXT_STAT (2 Hz)
        assert reported == pytest.approx([gain] * len(reported), rel=1e-6)
        assert c.latest("RC_CHANNELS").chan5_raw == round(NEUTRAL_PWM + RPY_SCALE * gain * FULL_STICK)  # forward
        c.close()


def test_simstate_carries_the_truth_as_sitl_sends_it():
    """ArduPilot's SIMSTATE (164): attitude (rad), body accelerations as the IMU feels them (so -g on z at rest),
    rates, lat/lng in degE7; no altitude. Compared with SIM_STATE of the same instant."""
    with SimProcess(seed=1, params=QUIET) as sim:
        c = Client(sim.port)
        c.run(2.0)
        simstate = c.of_type("SIMSTATE")[-1]
        truth = next(s for s in reversed(c.of_type("SIM_STATE")) if s.t == simstate.t).msg
        s = simstate.msg
        assert (s.lat, s.lng) == (truth.lat_int, truth.lon_int)
        assert truth_ne(truth) == pytest.approx((0.0, 0.0), abs=0.5)
        assert (s.roll, s.pitch) == (0.0, 0.0) and s.yaw == pytest.approx(truth.yaw)
        assert s.zacc == pytest.approx(truth.zacc) and s.zacc == pytest.approx(-GRAVITY, abs=0.5)
        assert s.zgyro == pytest.approx(truth.zgyro)
        assert "alt" not in s.get_fieldnames()
        c.close()
