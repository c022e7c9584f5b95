"""ArduPilot's ArduSub autotest (`Tools/autotest/ardusub.py`), replayed over MAVLink against any endpoint.

Each test is one of the autotest's functions, written from that file's steps and tolerances (cited in each
docstring), through an autotest-style ground station (tests/ardusub_gcs.py). The autotest's start location
(SITL_START_LOCATION 33.810313, -118.393867, heading 185) and water ("Depth of water is 50m, the ground is flat") are
the murk simulator's origin, start and SIM_WATER_DEPTH; the autotest's parameter defaults (default_parameter_list:
FS_GCS_ENABLE 0; default_params/sub.parm: PILOT_SPEED_UP 200, PILOT_ACCEL_Z 200, SIM_BARO_RND 0.02) are set for
every test; SITL's water is still, so murk's slow current variation is off (SIM_CURR_VAR 0).

    pytest tests/test_ardusub_conformance.py                       # against a murk simulator it starts (lockstep)
    pytest tests/test_ardusub_conformance.py --connect tcp:127.0.0.1:5760   # against ArduSub SITL or a vehicle

Against another endpoint the suite changes parameters (restored after each test), arms and drives the vehicle:
use SITL or a vehicle on a bench in water. The pilot-input failsafe check is skipped against ArduSub SITL, which
compiles it out (ArduSub/failsafe.cpp); autotests that need hardware or sensors murk does not have are listed in
SKIPPED with the reason, and each is a skipped test here.
"""

from __future__ import annotations

import math

import pytest
from ardusub_gcs import GroundStation, NotAchievedException, get_bearing, get_distance, offset_location_ne
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from simclient import SimProcess

SITL_START = (33.810313, -118.393867, 0.0, 185.0)  # ardusub.py SITL_START_LOCATION (lat, lon, alt, heading)
MURK_SITL = {"SIM_WATER_DEPTH": 50, "SIM_CURR_VAR": 0.0}  # the autotest's water: 50 m deep, still
AUTOTEST_PARAMS = {"FS_GCS_ENABLE": 0, "PILOT_SPEED_UP": 200, "PILOT_ACCEL_Z": 200, "SIM_BARO_RND": 0.02}
THROTTLE, YAW, FORWARD, LATERAL = 3, 4, 5, 6  # ardusub.py class Joystick
R = mavlink


@pytest.fixture
def gcs(request):
    endpoint = request.config.getoption("--connect")
    if endpoint is None:
        lat, lon, alt, heading = SITL_START
        with SimProcess(seed=1, params=MURK_SITL, extra=["--origin", f"{lat},{lon},{alt}",
                                                         "--start", f"0,0,0,{heading}"]) as sim:
            g = GroundStation(f"tcp:127.0.0.1:{sim.port}", lockstep=True)
            g.is_murk, g.is_sitl = True, False
            g.set_parameters(AUTOTEST_PARAMS)
            yield g
            g.close()
        return
    g = GroundStation(endpoint, lockstep=False)
    g.is_murk = g.has_parameter("SIM_CURR_N")
    g.is_sitl = not g.is_murk and g.has_parameter("SIM_SPEEDUP")
    g.set_parameters({k: v for k, v in AUTOTEST_PARAMS.items() if g.has_parameter(k)})
    try:
        yield g
    finally:
        try:
            g.set_rc_default()
            if g.armed():
                g.disarm_vehicle(force=True)
            g.change_mode("MANUAL")
        finally:
            g.restore_parameters()
            g.close()


# ---------------------------------------------------------------------- what differs between endpoints
def set_wp_speed(g: GroundStation, speed: float) -> None:
    """ardusub.py sets WP_SPD (m/s, ArduPilot 4.7); ArduSub 4.5 calls it WPNAV_SPEED (cm/s)."""
    if g.has_parameter("WP_SPD"):
        g.set_parameter("WP_SPD", speed)
    else:
        g.set_parameter("WPNAV_SPEED", speed * 100)


def gcs_sysid_param(g: GroundStation) -> str:
    return "MAV_GCS_SYSID" if g.has_parameter("MAV_GCS_SYSID") else "SYSID_MYGCS"


def set_current(g: GroundStation, speed: float) -> None:
    """ardusub.py: SIM_WIND_SPD / SIM_WIND_T 1 (SITL's water current, from the south by default); murk's current is
    SIM_CURR_N / SIM_CURR_E."""
    if g.has_parameter("SIM_CURR_N"):
        g.set_parameter("SIM_CURR_N", speed)
    else:
        g.set_parameters({"SIM_WIND_SPD": speed, "SIM_WIND_T": 1})


def dive(g: GroundStation, alt: float, mode: str = "MANUAL", timeout: float = 120.0) -> None:
    """ardusub.py dive(): throttle 1300 (or 1700) until the altitude is within [alt - 1, alt], then 1 s to settle."""
    g.change_mode(mode)
    if not g.armed():
        g.wait_ready_to_arm()
        g.arm_vehicle()
    g.set_rc(THROTTLE, 1300 if g.get_altitude(relative=True) > alt else 1700)
    g.wait_altitude(alt - 1, alt, relative=False, timeout=timeout)
    g.set_rc(THROTTLE, 1500)
    g.delay_sim_time(1, reason="altitude to stabilise")


# ---------------------------------------------------------------------- manual flight
@pytest.mark.slow
def test_dive_manual(gcs):
    """ardusub.py DiveManual: MANUAL at the surface, throttle 1600, forward 1600, lateral 1550: 50 m (accuracy 7) within
    200 s; yaw 1550 to heading 0 (wait_heading: accuracy 5, 30 s); 50 m again (100 s); lateral 1100: 75 m (100 s).
    The TSYS01 temperature check (SCALED_PRESSURE3) is left out: murk has no temperature sensor."""
    g = gcs
    g.wait_ready_to_arm()
    g.arm_vehicle()
    g.set_rc(THROTTLE, 1600)
    g.set_rc(FORWARD, 1600)
    g.set_rc(LATERAL, 1550)
    g.wait_distance(50, accuracy=7, timeout=200)
    g.set_rc(YAW, 1550)
    g.wait_heading(0)
    g.set_rc(YAW, 1500)
    g.wait_distance(50, accuracy=7, timeout=100)
    g.set_rc(YAW, 1550)
    g.wait_heading(0)
    g.set_rc(YAW, 1500)
    g.set_rc(FORWARD, 1500)
    g.set_rc(LATERAL, 1100)
    g.wait_distance(75, accuracy=7, timeout=100)
    g.set_rc_default()
    g.disarm_vehicle()


def altitude_hold(g: GroundStation) -> None:
    g.set_rc_default()
    dive(g, -5, mode="ALT_HOLD")
    g.watch_altitude_maintained()
    for pwm, lo, hi in ((1000, -20, -19), (1900, -14, -13), (1900, -5, -4)):
        g.set_rc(THROTTLE, pwm)
        g.wait_altitude(altitude_min=lo, altitude_max=hi)
        g.set_rc(THROTTLE, 1500)
        g.delay_sim_time(1, reason="vehicle to settle")
        g.watch_altitude_maintained()
    g.set_parameter("SIM_BUOYANCY", 10)
    g.watch_altitude_maintained()
    g.set_parameter("SIM_BUOYANCY", -10)
    g.watch_altitude_maintained()
    g.set_parameter("SIM_BUOYANCY", 10)
    g.set_rc(THROTTLE, 1350)  # a small input down dives against 10 N of buoyancy
    g.wait_altitude(altitude_min=-6, altitude_max=-5.5)
    g.set_rc(THROTTLE, 1500)
    g.watch_altitude_maintained()
    g.disarm_vehicle()


@pytest.mark.slow
def test_altitude_hold(gcs):
    """ardusub.py AltitudeHold: dive to -5 m in ALT_HOLD; the altitude held within 0.3 m for 5 s
    (watch_altitude_maintained) after each of: throttle 1000 to [-20, -19], 1900 to [-14, -13], 1900 to [-5, -4]
    (wait_altitude 30 s each); with SIM_BUOYANCY +10 N and -10 N; throttle 1350 dives to [-6, -5.5] against +10 N."""
    altitude_hold(gcs)


@pytest.mark.slow
def test_motor_thrust_hover_parameter_ignored(gcs):
    """ardusub.py MotorThrustHoverParameterIgnore: MOT_THST_HOVER defaults to 0.5, and AltitudeHold passes with it at
    0.25 and at 0.75 (ArduSub ignores it)."""
    g = gcs
    assert g.get_parameter("MOT_THST_HOVER") == pytest.approx(0.5)
    for value in (0.25, 0.75):
        g.set_parameter("MOT_THST_HOVER", value)
        altitude_hold(g)
        g.set_parameter("SIM_BUOYANCY", 1.5 if g.is_murk else 0)


def test_mode_changes(gcs):
    """ardusub.py ModeChanges: with SIM_BUOYANCY 0 and SIM_BARO_RND 0, dive (STABILIZE, throttle 1350, 10 s; settle
    3 s), then ALT_HOLD, POSHOLD, STABILIZE, SURFTRAK (21), ALT_HOLD, STABILIZE, ALT_HOLD, SURFTRAK, MANUAL, 2 s each:
    the depth (VFR_HUD.alt) changes by at most 0.2 m."""
    g = gcs
    g.wait_ready_to_arm()
    g.arm_vehicle()
    g.set_parameter("SIM_BUOYANCY", 0)
    g.set_parameter("SIM_BARO_RND", 0)
    g.change_mode("STABILIZE")
    g.set_rc(THROTTLE, 1350)
    g.delay_sim_time(10, reason="vehicle to dive")
    g.set_rc(THROTTLE, 1500)
    g.delay_sim_time(3, reason="vehicle to settle after dive")
    previous = g.message("VFR_HUD").alt
    for mode in ("ALT_HOLD", "POSHOLD", "STABILIZE", 21, "ALT_HOLD", "STABILIZE", "ALT_HOLD", 21):
        g.change_mode(mode)
        g.delay_sim_time(2, reason="mode to take effect")
    g.change_mode("MANUAL")
    g.disarm_vehicle()
    final = g.message("VFR_HUD").alt
    assert abs(previous - final) <= 0.2, f"changing modes moved the depth from {previous} to {final}"


def test_position_hold(gcs):
    """ardusub.py PositionHold: heading north, POSHOLD, dive (throttle 1300 3 s, settle 2 s); drift <= 1 m over 10 s in
    still water and over 10 s in a 1 m/s current; forward 1600 for 10 s in the current moves >= 2 m within 30 degrees
    of north."""
    g = gcs
    g.wait_ready_to_arm()
    g.arm_vehicle()
    g.reach_heading_manual(0)
    g.change_mode("POSHOLD")
    g.set_rc(THROTTLE, 1300)
    g.delay_sim_time(3, reason="vehicle to dive")
    g.set_rc(THROTTLE, 1500)
    g.delay_sim_time(2, reason="vehicle to settle")
    start = g.location()
    g.delay_sim_time(10, reason="position hold measurement period")
    drift = get_distance(start, g.location())
    assert drift <= 1, f"drifted {drift:.2f} m in calm water"
    set_current(g, 1.0)
    g.delay_sim_time(10, reason="drift measurement in 1m/s current")
    drift = get_distance(start, g.location())
    assert drift <= 1, f"drifted {drift:.2f} m in a 1 m/s current"
    start = g.location()
    g.set_rc(FORWARD, 1600)
    g.delay_sim_time(10, reason="forward movement")
    moved, bearing = get_distance(start, g.location()), get_bearing(start, g.location())
    assert moved >= 2 and (bearing <= 30 or bearing >= 330), f"moved {moved:.2f} m at {bearing:.0f} degrees"
    g.set_rc_default()
    g.disarm_vehicle()


# ---------------------------------------------------------------------- failsafes
def test_gcs_failsafe(gcs):
    """ardusub.py GCSFailsafe: MAV_GCS_SYSID = ours, FS_GCS_ENABLE 4; heartbeats stop: SURFACE (wait_mode); they
    resume: "GCS Failsafe Cleared" within 60 s. ArduSub counts RC overrides as GCS heartbeats, so they stop too; the
    pilot-input failsafe, which SITL compiles out, is turned off so that the GCS failsafe is what acts."""
    g = gcs
    g.set_parameter("FS_PILOT_INPUT", 0)
    g.wait_ready_to_arm()
    g.arm_vehicle()
    g.set_parameter(gcs_sysid_param(g), g.sysid)
    g.set_parameter("FS_GCS_ENABLE", 4)
    g.set_heartbeat_rate(0)
    g.wait_mode("SURFACE")
    g.set_heartbeat_rate(1)
    g.wait_statustext("GCS Failsafe Cleared", timeout=60)
    g.disarm_vehicle()


def test_pilot_input_failsafe(gcs):
    """ArduSub/failsafe.cpp failsafe_pilot_input_check (no autotest: SITL compiles the check out): with FS_PILOT_INPUT
    2, FS_PILOT_TIMEOUT (3 s) without MANUAL_CONTROL or RC override says "Lost manual control" and disarms."""
    g = gcs
    if g.is_sitl:
        pytest.skip("ArduSub SITL compiles the pilot-input failsafe out (CONFIG_HAL_BOARD == HAL_BOARD_SITL)")
    g.set_parameter("FS_PILOT_INPUT", 2)
    g.wait_ready_to_arm()
    g.arm_vehicle()
    g.set_heartbeat_rate(0)  # no heartbeats and no RC overrides (FS_GCS_ENABLE is 0)
    g.wait_statustext("Lost manual control", timeout=10)
    g.wait(lambda: not g.armed(), 5, "disarmed by the pilot-input failsafe")
    g.set_heartbeat_rate(1)
    g.set_rc_default()


# ---------------------------------------------------------------------- missions
# sub_mission.txt: QGC WPL items 1..5 (frame 3, altitudes relative to home), as the autotest's DiveMission loads them
DIVE_MISSION = [
    (R.MAV_CMD_NAV_WAYPOINT, 0, 0, 0, 0, 33.809780, -118.393982, -50.0),
    (R.MAV_CMD_NAV_WAYPOINT, 0, 0, 0, 0, 33.809780, -118.394432, -50.0),
    (R.MAV_CMD_NAV_WAYPOINT, 0, 0, 0, 0, 33.810310, -118.394432, -50.0),
    (R.MAV_CMD_NAV_LOITER_TURNS, 1, 0, 50, 1, 33.810310, -118.395020, -25.0),
    (R.MAV_CMD_NAV_LAND, 25, 0, 0, 0, 33.811207, -118.393036, -25.0),
]


@pytest.mark.slow
def test_dive_mission(gcs):
    """ardusub.py DiveMission: sub_mission.txt (three waypoints at -50 m, a loiter turn at -25 m, a landing), armed,
    AUTO: wait_waypoint(1, 5, max_dist_to_final_wp_m=5) (400 s per waypoint, staying in AUTO)."""
    g = gcs
    home = g.home()
    rows = [(R.MAV_FRAME_GLOBAL, R.MAV_CMD_NAV_WAYPOINT, 0, 0, 0, 0, round(home.lat * 1e7), round(home.lng * 1e7),
             home.alt)]
    rows += [(R.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, cmd, p1, p2, p3, p4, round(lat * 1e7), round(lon * 1e7), alt)
             for cmd, p1, p2, p3, p4, lat, lon, alt in DIVE_MISSION]
    g.upload_mission(rows)
    g.set_rc_default()
    g.wait_ready_to_arm()
    g.arm_vehicle()
    g.change_mode("AUTO")
    g.wait_waypoint(1, 5, max_dist=5)
    g.disarm_vehicle()


def test_mission_start(gcs):
    """ardusub.py MAV_CMD_MISSION_START: a mission (waypoint 2000 m north, RTL); armed; from CIRCLE, MISSION_START by
    COMMAND_LONG and by COMMAND_INT each gives AUTO."""
    g = gcs
    g.upload_simple_relhome_mission([(R.MAV_CMD_NAV_WAYPOINT, 2000, 0, 0), (R.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 0, 0)])
    g.wait_ready_to_arm()
    g.arm_vehicle()
    for cmd in (g.run_cmd, g.run_cmd_int):
        g.change_mode("CIRCLE")
        cmd(R.MAV_CMD_MISSION_START)
        g.assert_mode("AUTO")
    g.disarm_vehicle()


def test_do_change_speed(gcs):
    """ardusub.py MAV_CMD_DO_CHANGE_SPEED: mission (dive to 3 m at home, 2000 m north at 1 m, RTL), MISSION_START;
    once on waypoint 2, DO_CHANGE_SPEED to 1, 1.5 and 0.5 m/s by COMMAND_LONG and by COMMAND_INT: ground speed within
    +-0.2 m/s of each for 2 s, within 60 s."""
    g = gcs
    g.upload_simple_relhome_mission([(R.MAV_CMD_NAV_WAYPOINT, 0, 0, -3), (R.MAV_CMD_NAV_WAYPOINT, 2000, 0, -1),
                                     (R.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 0, 0)])
    g.wait_ready_to_arm()
    g.arm_vehicle()
    g.run_cmd(R.MAV_CMD_MISSION_START)
    g.wait_mode("AUTO")
    g.wait_current_waypoint(2)
    for cmd in (g.run_cmd, g.run_cmd_int):
        for speed in (1, 1.5, 0.5):
            cmd(R.MAV_CMD_DO_CHANGE_SPEED, p2=speed)
            g.wait_groundspeed(speed - 0.2, speed + 0.2, minimum_duration=2, timeout=60)
    g.disarm_vehicle()


# ---------------------------------------------------------------------- commands
@pytest.mark.parametrize("command, mode", [(R.MAV_CMD_NAV_LOITER_UNLIM, "POSHOLD"), (R.MAV_CMD_NAV_LAND, "SURFACE")])
def test_nav_command_changes_mode(gcs, command, mode):
    """ardusub.py MAV_CMD_NAV_LOITER_UNLIM and MAV_CMD_NAV_LAND: from CIRCLE, the command by COMMAND_LONG and by
    COMMAND_INT gives POSHOLD (LOITER_UNLIM) or SURFACE (LAND) (assert_mode)."""
    g = gcs
    g.wait_ready_to_arm()
    for cmd in (g.run_cmd, g.run_cmd_int):
        g.change_mode("CIRCLE")
        cmd(command)
        g.assert_mode(mode)


def test_double_circle(gcs):
    """ardusub.py DoubleCircle: CIRCLE, arm, STABILIZE, CIRCLE again, disarm."""
    g = gcs
    g.wait_ready_to_arm()
    g.change_mode("CIRCLE")
    g.arm_vehicle()
    g.change_mode("STABILIZE")
    g.change_mode("CIRCLE")
    g.disarm_vehicle()


@pytest.mark.parametrize("how", ["long", "int"])
def test_condition_yaw(gcs, how):
    """ardusub.py MAV_CMD_CONDITION_YAW (by COMMAND_LONG and by COMMAND_INT): armed in GUIDED, absolute headings 5, 30,
    60, 10 at 10 deg/s, each held (wait_heading: accuracy 5, minimum_duration 2, 30 s); then absolute 0 and relative
    +20: heading 20."""
    g = gcs
    run = g.run_cmd if how == "long" else g.run_cmd_int
    g.wait_ready_to_arm()
    g.arm_vehicle()
    g.change_mode("GUIDED")
    for angle in (5, 30, 60, 10):
        run(R.MAV_CMD_CONDITION_YAW, p1=angle, p2=10, p3=1, p4=0)
        g.wait_heading(angle, minimum_duration=2)
    run(R.MAV_CMD_CONDITION_YAW, p1=0, p2=10, p3=1, p4=0)
    g.wait_heading(0, minimum_duration=2)
    run(R.MAV_CMD_CONDITION_YAW, p1=20, p2=10, p3=1, p4=1)
    g.wait_heading(20, minimum_duration=2)
    g.disarm_vehicle()


@pytest.mark.slow
def test_do_reposition(gcs):
    """ardusub.py MAV_CMD_DO_REPOSITION: dive to -25 m, GUIDED; reposition 10 m north and east at -25 m (frame
    GLOBAL_RELATIVE_ALT): wait_location (5 m) within 120 s; then another 10 m each way at 25 m above the sea floor
    (GLOBAL_TERRAIN_ALT: murk's rangefinder is the DVL's range): within 5 m and 5 m of height of -25 m AMSL, 120 s."""
    g = gcs
    start_altitude = -25
    dive(g, start_altitude)
    g.change_mode("GUIDED")
    loc = offset_location_ne(g.location(), 10, 10)
    loc.alt = start_altitude
    g.send_do_reposition(loc, frame=R.MAV_FRAME_GLOBAL_RELATIVE_ALT)
    g.wait_location(loc, timeout=120)
    seafloor_depth, alt_above_seafloor = 50, 25
    target_terrain = offset_location_ne(loc, 10, 10)
    target_terrain.alt = alt_above_seafloor
    target_global = offset_location_ne(loc, 10, 10)
    target_global.alt = alt_above_seafloor - seafloor_depth
    g.send_do_reposition(target_terrain, frame=R.MAV_FRAME_GLOBAL_TERRAIN_ALT)
    g.wait_location(target_global, timeout=120, height_accuracy=5)
    g.disarm_vehicle()


# ---------------------------------------------------------------------- GUIDED targets
def test_set_position_target_global_int(gcs):
    """ardusub.py SET_POSITION_TARGET_GLOBAL_INT: GUIDED, armed; a position target lat = lon = 5 (degE7), alt -10
    (GLOBAL_RELATIVE_ALT_INT, mask 0b1111111111111000): the vehicle moves more than 10 m within 200 s."""
    g = gcs
    g.wait_ready_to_arm()
    g.change_mode("GUIDED")
    g.arm_vehicle()
    start = g.message("GLOBAL_POSITION_INT")
    g.send(R.MAVLink_set_position_target_global_int_message(0, 1, 1, R.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                                            0b1111111111111000, 5, 5, -10, 0, 0, 0, 0, 0, 0, 0, 0))

    def moved() -> float:
        pos = g.message("GLOBAL_POSITION_INT")
        return get_distance(g.location_of(start), g.location_of(pos))

    g.wait(lambda: moved() > 10, 200, "moving more than 10 m")
    g.change_mode("MANUAL")
    g.disarm_vehicle()


@pytest.mark.slow
def test_guided_pos_vel_accel(gcs):
    """ardusub.py GuidedPosVelAccel: WP_SPD 0.5 m/s, dive to -15 m, GUIDED; SET_POSITION_TARGET_LOCAL_NED with position,
    velocity and acceleration (yaw and yaw rate ignored) 30 m south, then 30 m north, at 15 m depth: within 0.5 m of
    each (wait_distance_to_local_position) within 30 / 0.5 + 20 = 80 s."""
    g = gcs
    speed, distance = 0.5, 30
    set_wp_speed(g, speed)
    dive(g, -15)
    g.change_mode("GUIDED")
    mask = R.POSITION_TARGET_TYPEMASK_YAW_IGNORE | R.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
    for bearing in (180, 0):
        start = g.message("LOCAL_POSITION_NED")
        dest = (start.x + distance * math.cos(math.radians(bearing)),
                start.y + distance * math.sin(math.radians(bearing)), 15.0)
        g.send(R.MAVLink_set_position_target_local_ned_message(0, 1, 1, R.MAV_FRAME_LOCAL_NED, mask, *dest,
                                                               0, 0, 0, 0, 0, 0, 0, 0))
        g.wait_distance_to_local_position(dest, 0, 0.5, timeout=distance / speed + 20)
    g.disarm_vehicle()


@pytest.mark.slow
def test_guided_wp_relative_alt(gcs):
    """ardusub.py GuidedWP, its first run (the second flies a terrain frame over the Lua synthetic sea floor, which
    murk lacks): WP_SPD 0.5, NAV_CONTROLLER_OUTPUT at 10 Hz, dive to -15 m in ALT_HOLD, GUIDED; a position target 30 m
    south at -15 m (GLOBAL_RELATIVE_ALT) re-sent until NAV_CONTROLLER_OUTPUT's wp_dist is within 5 m of 30 (30 s);
    then the destination within 0.5 m in 80 s, the relative altitude within 1.0 m of -15 on the way."""
    g = gcs
    speed, distance, target_alt = 0.5, 30, -15
    set_wp_speed(g, speed)
    g.set_message_rate_hz("NAV_CONTROLLER_OUTPUT", 10)
    dive(g, target_alt, mode="ALT_HOLD")
    g.set_message_rate_hz("GLOBAL_POSITION_INT", 10)
    g.change_mode("GUIDED")
    start = g.location()
    dest = offset_location_ne(start, -distance, 0)
    pos_mode = 0b110111111000
    end = g.sim_time() + 30
    while abs(g.message("NAV_CONTROLLER_OUTPUT").wp_dist - distance) >= 5:
        if g.sim_time() > end:
            raise NotAchievedException("target not accepted")
        g.send(R.MAVLink_set_position_target_global_int_message(0, 1, 1, R.MAV_FRAME_GLOBAL_RELATIVE_ALT, pos_mode,
                                                                round(dest.lat * 1e7), round(dest.lng * 1e7),
                                                                target_alt, 0, 0, 0, 0, 0, 0, 0, 0))
        g.delay_sim_time(1)
    t0, max_error = g.sim_time(), 0.0
    while get_distance(dest, g.location()) >= 0.5:
        if g.sim_time() - t0 > distance / speed + 20:
            raise NotAchievedException("took too long to reach the destination")
        alt_error = abs(g.get_altitude(relative=True) - target_alt)
        assert alt_error <= 1.0, f"relative altitude {g.get_altitude(relative=True):.2f}, wanted {target_alt}"
        max_error = max(max_error, alt_error)
        g.pump()
    g.disarm_vehicle()


# ---------------------------------------------------------------------- what the suite does not replay
SKIPPED = {
    "WaterDepth": "an NMEA rangefinder on SERIAL7 and the WATER_DEPTH message: murk has no such rangefinder",
    "ThrottleFailsafe": "an RC receiver (RC_PROTOCOLS, SIM_RC_FAIL): murk has no RC input, only MAVLink",
    "Surftrak": "a rangefinder with RNGFND1_* parameters and the RANGEFINDER message: murk's range is the DVL's "
                "DISTANCE_SENSOR (SURFTRAK holds on it, see test_mode_changes)",
    "SimTerrainSurftrak": "Lua scripting and the synthetic sea floor rangefinder (sub_test_synthetic_seafloor.lua)",
    "SimTerrainMission": "Lua scripting and the synthetic sea floor rangefinder",
    "RngfndQuality": "Lua scripting (rangefinder_quality_test.lua) and a scripted rangefinder",
    "MAV_mgs": "the onboard dataflash log (MAV records) and a second telemetry port",
    "GripperMission": "a gripper",
    "TestLogDownloadMAVProxy": "onboard dataflash logs",
    "TestLogDownloadMAVProxyNetwork": "onboard dataflash logs",
    "TestLogDownloadLogRestart": "onboard dataflash logs",
    "SetGlobalOrigin": "a GPS to disable (GPS1_TYPE), a reboot and the dataflash ORGN record",
    "BackupOrigin": "AHRS_ORIGIN_* parameters, a reboot and the dataflash ORGN record",
    "FuseMag": "EKF3 magnetometer fusion (EK3_MAG_CAL) read from dataflash XKFS records",
    "INA3221": "an INA3221 I2C battery monitor",
    "SHT3X": "an SHT3X temperature sensor",
    "SurfaceSensorless": "a depth sensor that can be failed (SIM_BARO_DISABLE)",
    "GPSForYaw": "an NMEA GPS giving heading",
    "VisoForYaw": "a Vicon visual-odometry system",
    "UpsideDown": "the vectored_6dof frame (roll and pitch): murk simulates 4 degrees of freedom",
    "AutoTerrainRecover": "a rangefinder whose range can be cut (RNGFND1_MAX) for the terrain failsafe",
    "IgnoreGPSDrift": "a GPS and a Vicon visual-odometry system",
    "SIMCompare": "EKF2 and EKF3 estimates read from dataflash logs",
    "TerrainMission": "a rangefinder (RNGFND1_MAX 30) and terrain-frame mission items",
    "GuidedAboveTerrain": "Lua scripting and the synthetic sea floor rangefinder",
    "PosHoldBounceBack": "PILOT_SPEED (ArduPilot 4.7's velocity-controlled POSHOLD sticks): murk's POSHOLD sticks are "
                         "ArduSub 4.5's direct thrust (not hardware: a difference listed in docs/simulator.md)",
    "UTMGlobalPosition": "the UTM_GLOBAL_POSITION message, not simulated (not hardware: listed in docs/simulator.md)",
    "UTMGlobalPositionWaypoint": "the UTM_GLOBAL_POSITION message, not simulated (listed in docs/simulator.md)",
}


@pytest.mark.parametrize("name", sorted(SKIPPED))
def test_autotest_not_replayed(name):
    """Every other autotest of ardusub.py, named with the reason it is not replayed."""
    pytest.skip(f"ardusub.py {name}: needs {SKIPPED[name]}")
