"""What the vehicle says: ArduSub's default telemetry streams, sensor messages and ground truth, as MAVLink.

Streams run on vehicle time at the SR0_* rates (ArduSub defaults) unless MAV_CMD_SET_MESSAGE_INTERVAL overrides
one message. Sensor messages go out as the sensors produce them: VISION_POSITION_DELTA and DISTANCE_SENSOR per DVL
report (component 197, as the BlueOS DVL extension), GPS_INPUT per USBL fix (component 220, as BlueOS UGPS).
Ground truth goes out as ArduPilot SITL sends it: SIMSTATE (164) and SIM_STATE (108) at SIM_TRUTH_RATE.
LOCAL_POSITION_NED, GPS_GLOBAL_ORIGIN and HOME_POSITION wait for the EKF's origin (Vehicle.origin_known), as
ArduPilot's; HOME_POSITION's q is NaN, "unknown" by MAVLink's convention, as ArduPilot sends it (SIM_NAN_UNKNOWN).
ArduSub's NAMED_VALUE_FLOATs (GCS_MAVLINK_Sub::send_info: PilotGain, InputHold, RollPitch) go out in the
extended-status stream (SR0_EXT_STAT), as MSG_NAMED_FLOAT does in ArduSub.

NAV_CONTROLLER_OUTPUT carries what ArduSub's send_nav_controller_output() does: nav_roll / nav_pitch the attitude
target (level here), nav_bearing the heading target, target_bearing and wp_dist the bearing (deg) and distance (m)
to the waypoint / position controller's destination, alt_error the vertical position error (m, target above the
vehicle positive); aspd_error and xtrack_error are 0. SYS_STATUS sets the present / enabled / healthy bits as
ArduPilot's GCS::update_sensor_status_flags and GCS_Sub do for this vehicle's sensors (the DVL is the visual
odometry and the rangefinder, the USBL the GPS), with the geofence and pre-arm bits.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from .autopilot import DEPTH_MODES, MODES
from .vehicle import DT, Vehicle

COMP_AUTOPILOT = 1
COMP_DVL = 197  # MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY
COMP_USBL = 220  # MAV_COMP_ID_GPS

STREAM_RATE_PARAM = {
    "SYS_STATUS": "SR0_EXT_STAT", "GPS_RAW_INT": "SR0_EXT_STAT", "MISSION_CURRENT": "SR0_EXT_STAT",
    "NAV_CONTROLLER_OUTPUT": "SR0_EXT_STAT",
    "RC_CHANNELS": "SR0_RC_CHAN", "SERVO_OUTPUT_RAW": "SR0_RC_CHAN",
    "SCALED_PRESSURE2": "SR0_RAW_SENS",
    "GLOBAL_POSITION_INT": "SR0_POSITION", "LOCAL_POSITION_NED": "SR0_POSITION",
    "ATTITUDE": "SR0_EXTRA1", "VFR_HUD": "SR0_EXTRA2",
    "SYSTEM_TIME": "SR0_EXTRA3", "BATTERY_STATUS": "SR0_EXTRA3", "EKF_STATUS_REPORT": "SR0_EXTRA3",
    "SIMSTATE": "SIM_TRUTH_RATE", "SIM_STATE": "SIM_TRUTH_RATE",
}
HEARTBEAT_HZ = 1.0
INFO_RATE_PARAM = "SR0_EXT_STAT"  # ArduSub streams MSG_NAMED_FLOAT (its send_info) with STREAM_EXTENDED_STATUS
UNKNOWN = float("nan")  # a float field whose value is unknown (MAVLink's convention; ArduPilot's NaN)
GPS_FRESH_S = 5.0  # a USBL fix older than this: GPS_RAW_INT reports no fix and the GPS is unhealthy
I16, U16, I32 = (-32768, 32767), (0, 65535), (-2 ** 31, 2 ** 31 - 1)
MSG_IDS = {name: getattr(mavlink, f"MAVLINK_MSG_ID_{name}") for name in (*STREAM_RATE_PARAM, "HEARTBEAT")}
MSG_NAMES = {v: k for k, v in MSG_IDS.items()}


def sat(value: float, bounds: tuple[int, int]) -> int:
    """A value for an integer wire field (truncated, as int() does), saturated at the field's range (as
    ArduPilot's constrain_int32 and friends do) and 0 where it is not finite, so no state of the vehicle can make a
    message unpackable."""
    if not math.isfinite(value):
        return 0
    return int(min(max(value, bounds[0]), bounds[1]))


def latlon_e7(lat: float, lon: float) -> tuple[int, int]:
    """Degrees -> degE7 (rounded) as ArduPilot's Location keeps them: latitude limited to +-90, longitude wrapped
    to +-180."""
    lat = min(max(lat, -90.0), 90.0) if math.isfinite(lat) else 0.0
    if not math.isfinite(lon):
        lon = 0.0
    elif not -180.0 <= lon <= 180.0:
        lon = ((lon + 180.0) % 360.0) - 180.0
    return sat(round(lat * 1e7), I32), sat(round(lon * 1e7), I32)


class Encoder:
    """One MAVLink encoder per source component (each keeps its own sequence number)."""

    def __init__(self, sysid: int):
        self.mav = {c: mavlink.MAVLink(None, srcSystem=sysid, srcComponent=c) for c in
                    (COMP_AUTOPILOT, COMP_DVL, COMP_USBL)}

    def pack(self, msg: mavlink.MAVLink_message, comp: int = COMP_AUTOPILOT) -> bytes:
        m = self.mav[comp]
        buf = msg.pack(m)
        m.seq = (m.seq + 1) % 256
        return buf


class Telemetry:
    def __init__(self, vehicle: Vehicle, boot_unix: float | None = None):
        self.v = vehicle
        self.boot_unix = time.time() if boot_unix is None else boot_unix
        self.interval_override: dict[int, float | None] = {}  # msg id -> s, or None for stopped
        self.next_due: dict[str, float] = {name: 0.0 for name in MSG_IDS}
        self.next_info_due = 0.0  # ArduSub's NAMED_VALUE_FLOATs: not a message one can set an interval for
        self.builders: dict[str, Callable[[], mavlink.MAVLink_message]] = {
            "HEARTBEAT": self.heartbeat, "SYS_STATUS": self.sys_status, "GPS_RAW_INT": self.gps_raw_int,
            "MISSION_CURRENT": self.mission_current, "RC_CHANNELS": self.rc_channels,
            "SERVO_OUTPUT_RAW": self.servo_output_raw, "SCALED_PRESSURE2": self.scaled_pressure2,
            "GLOBAL_POSITION_INT": self.global_position_int, "LOCAL_POSITION_NED": self.local_position_ned,
            "ATTITUDE": self.attitude, "VFR_HUD": self.vfr_hud, "SYSTEM_TIME": self.system_time,
            "BATTERY_STATUS": self.battery_status, "SIMSTATE": self.simstate, "SIM_STATE": self.sim_state,
            "NAV_CONTROLLER_OUTPUT": self.nav_controller_output, "EKF_STATUS_REPORT": self.ekf_status_report,
        }

    # ------------------------------------------------------------------ scheduling
    def interval(self, name: str) -> float | None:
        mid = MSG_IDS[name]
        if mid in self.interval_override:
            return self.interval_override[mid]
        hz = HEARTBEAT_HZ if name == "HEARTBEAT" else self.v.p[STREAM_RATE_PARAM[name]]
        return 1.0 / hz if hz > 0 else None

    def set_interval(self, msg_id: int, interval_us: float) -> bool:
        """MAV_CMD_SET_MESSAGE_INTERVAL: -1 stops, 0 restores the default, > 0 sets the interval in us."""
        if msg_id not in MSG_NAMES:
            return False
        if interval_us < 0:
            self.interval_override[msg_id] = None
        elif interval_us == 0:
            self.interval_override.pop(msg_id, None)
        else:
            self.interval_override[msg_id] = interval_us / 1e6
        self.next_due[MSG_NAMES[msg_id]] = self.v.time
        return True

    def due(self, now: float) -> list[mavlink.MAVLink_message]:
        out = []
        for name, t_due in self.next_due.items():
            if now + 1e-9 < t_due:
                continue
            iv = self.interval(name)
            if iv is None:
                self.next_due[name] = now + 1.0
                continue
            msg = self.builders[name]()
            if msg is not None:  # None: nothing to say yet (LOCAL_POSITION_NED before the EKF has an origin)
                out.append(msg)
            nxt = t_due + iv
            self.next_due[name] = nxt if nxt > now - DT else now + iv
        if now + 1e-9 >= self.next_info_due:
            hz = self.v.p[INFO_RATE_PARAM]
            if hz > 0:
                out += self.named_floats()
                nxt = self.next_info_due + 1.0 / hz
                self.next_info_due = nxt if nxt > now - DT else now + 1.0 / hz
            else:
                self.next_info_due = now + 1.0
        return out

    # ------------------------------------------------------------------ helpers
    @property
    def boot_ms(self) -> int:
        return int(round(self.v.time * 1000.0))

    @property
    def t_usec(self) -> int:
        return int(round(self.v.time * 1e6))

    def latlon_int(self, n: float, e: float) -> tuple[int, int]:
        return latlon_e7(*self.v.origin.to_latlon(n, e))

    def alt_mm(self, depth: float) -> int:
        return sat((self.v.origin.alt - depth) * 1000, I32)

    # ------------------------------------------------------------------ messages
    def heartbeat(self):
        ap = self.v.autopilot
        return mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_SUBMARINE, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                                 ap.base_mode(), MODES[ap.mode], ap.system_status(), 3)

    def sensor_flags(self) -> tuple[int, int, int]:
        """SYS_STATUS (present, enabled, health) as ArduPilot's GCS and GCS_Sub set them."""
        R, v, ap, est, now = mavlink, self.v, self.v.autopilot, self.v.estimate, self.v.time
        always = (R.MAV_SYS_STATUS_SENSOR_3D_GYRO | R.MAV_SYS_STATUS_SENSOR_3D_ACCEL | R.MAV_SYS_STATUS_SENSOR_3D_MAG
                  | R.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | R.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
                  | R.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION | R.MAV_SYS_STATUS_SENSOR_YAW_POSITION
                  | R.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | R.MAV_SYS_STATUS_AHRS | R.MAV_SYS_STATUS_SENSOR_BATTERY
                  | R.MAV_SYS_STATUS_SENSOR_VISION_POSITION | R.MAV_SYS_STATUS_SENSOR_LASER_POSITION)
        present = always | R.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL | R.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL \
            | R.MAV_SYS_STATUS_PREARM_CHECK
        enabled, health = always, always
        if v.last_usbl is not None:  # a GPS (the USBL's GPS_INPUT) has reported
            present |= R.MAV_SYS_STATUS_SENSOR_GPS
            enabled |= R.MAV_SYS_STATUS_SENSOR_GPS
            if now - v.last_usbl.arrives_at <= GPS_FRESH_S:
                health |= R.MAV_SYS_STATUS_SENSOR_GPS
        if ap.mode in DEPTH_MODES:
            both = R.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL | R.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
            enabled |= both
            health |= both
        if est.rangefinder(now) is None:  # the DVL (visual odometry and rangefinder) has no bottom lock
            health &= ~(R.MAV_SYS_STATUS_SENSOR_VISION_POSITION | R.MAV_SYS_STATUS_SENSOR_LASER_POSITION)
        if ap.fs.battery:
            health &= ~R.MAV_SYS_STATUS_SENSOR_BATTERY
        if ap.fs.ekf:
            health &= ~R.MAV_SYS_STATUS_AHRS
        if int(v.p["FENCE_TYPE"]):
            present |= R.MAV_SYS_STATUS_GEOFENCE
        if v.p["FENCE_ENABLE"]:
            enabled |= R.MAV_SYS_STATUS_GEOFENCE
        if not ap.fence_breached():
            health |= R.MAV_SYS_STATUS_GEOFENCE
        if v.p["ARMING_CHECK"]:
            enabled |= R.MAV_SYS_STATUS_PREARM_CHECK
            if ap.armed or ap.prearm_failure() is None:
                health |= R.MAV_SYS_STATUS_PREARM_CHECK
        return present, enabled, health

    def sys_status(self):
        b = self.v.battery
        present, enabled, health = self.sensor_flags()
        return mavlink.MAVLink_sys_status_message(present, enabled, health, 250, sat(b.volts * 1000, (0, 65534)),
                                                  sat(b.amps * 100, (-1, 32767)), sat(b.remaining * 100, (-1, 100)),
                                                  0, 0, 0, 0, 0, 0)

    def nav_controller_output(self):
        ap, est = self.v.autopilot, self.v.estimate
        nav_bearing = math.degrees(ap.heading_target())
        target, bearing, dist = ap.nav.target, 0.0, 0.0
        if target is not None:
            dn, de = target[0] - est.n, target[1] - est.e
            dist = math.hypot(dn, de)
            bearing = math.degrees(math.atan2(de, dn)) % 360.0 if dist > 0 else 0.0
        depth_target = ap.nav.depth_target if ap.mode in DEPTH_MODES and ap.armed else None
        alt_error = est.d - depth_target if depth_target is not None else 0.0
        return mavlink.MAVLink_nav_controller_output_message(0.0, 0.0, sat(round(nav_bearing), I16),
                                                             sat(round(bearing), I16), sat(dist, U16),
                                                             alt_error if math.isfinite(alt_error) else 0.0, 0.0, 0.0)

    def ekf_status_report(self):
        R, est, now = mavlink, self.v.estimate, self.v.time
        flags = R.EKF_ATTITUDE | R.EKF_VELOCITY_VERT | R.EKF_POS_VERT_ABS
        if est.has_position(now):
            flags |= (R.EKF_VELOCITY_HORIZ | R.EKF_POS_HORIZ_REL | R.EKF_POS_HORIZ_ABS | R.EKF_PRED_POS_HORIZ_REL
                      | R.EKF_PRED_POS_HORIZ_ABS)
        else:
            flags |= R.EKF_CONST_POS_MODE
        if est.rangefinder(now) is not None:
            flags |= R.EKF_POS_VERT_AGL
        vel_var = est.velocity_variance(now)
        return mavlink.MAVLink_ekf_status_report_message(flags, vel_var, min(math.sqrt(est.var) / 10.0, 10.0), 0.1,
                                                         0.1, 0.0, 0.0)

    def gps_raw_int(self):
        fix = self.v.last_usbl
        if fix is None or self.v.time - fix.arrives_at > GPS_FRESH_S:
            return mavlink.MAVLink_gps_raw_int_message(self.t_usec, 0, 0, 0, 0, 65535, 65535, 65535, 65535, 0)
        lat, lon = self.latlon_int(fix.n, fix.e)
        return mavlink.MAVLink_gps_raw_int_message(self.t_usec, 3, lat, lon, self.alt_mm(fix.d), 100, 100, 65535,
                                                   65535, 10)

    def mission_current(self):
        ap = self.v.autopilot
        return mavlink.MAVLink_mission_current_message(ap.mission_seq)

    def rc_channels(self):
        pi = self.v.autopilot.pilot
        ch = [1500, 1500, *(sat(x, U16) for x in (pi.throttle, pi.yaw, pi.forward, pi.lateral)), 1500, 1500]
        return mavlink.MAVLink_rc_channels_message(self.boot_ms, 18, *ch, *([65535] * 10), 255)

    def servo_output_raw(self):
        pwm = [sat(round(x), U16) if math.isfinite(x) else 1500 for x in self.v.pwm] + [1500, 1500]
        return mavlink.MAVLink_servo_output_raw_message(self.t_usec & 0xFFFFFFFF, 0, *pwm)

    def scaled_pressure2(self):
        return mavlink.MAVLink_scaled_pressure2_message(self.boot_ms, self.v.pressure_hpa, 0.0, 1500, 0)

    def global_position_int(self):
        est = self.v.estimate
        lat, lon = self.latlon_int(est.n, est.e)
        hdg = sat(math.degrees(est.psi) % 360.0 * 100, (0, 35999)) if math.isfinite(est.psi) else 65535
        return mavlink.MAVLink_global_position_int_message(self.boot_ms, lat, lon, self.alt_mm(est.d),
                                                           sat(-est.d * 1000, I32), sat(est.vn * 100, I16),
                                                           sat(est.ve * 100, I16), sat(est.vd * 100, I16), hdg)

    def local_position_ned(self):
        if not self.v.origin_known:  # ArduPilot's send_local_position: no origin, no relative position
            return None
        est = self.v.estimate
        return mavlink.MAVLink_local_position_ned_message(self.boot_ms, est.n, est.e, est.d, est.vn, est.ve, est.vd)

    def attitude(self):
        est = self.v.estimate
        return mavlink.MAVLink_attitude_message(self.boot_ms, 0.0, 0.0, est.psi, 0.0, 0.0, est.r)

    def vfr_hud(self):
        est = self.v.estimate
        # ArduSub's vfr_hud_throttle: the motors' throttle (0..1, 0.5 neutral) in percent
        thr = sat(50.0 + 50.0 * self.v.demands[2], U16) if self.v.autopilot.armed else 0
        hdg = sat(math.degrees(est.psi) % 360, I16) if math.isfinite(est.psi) else 0
        return mavlink.MAVLink_vfr_hud_message(0.0, math.hypot(est.vn, est.ve), hdg, thr, self.v.origin.alt - est.d,
                                               -est.vd)

    def system_time(self):
        return mavlink.MAVLink_system_time_message(int((self.boot_unix + self.v.time) * 1e6), self.boot_ms)

    def battery_status(self):
        b = self.v.battery
        cells = [sat(b.volts * 1000, (0, 65534))] + [65535] * 9
        return mavlink.MAVLink_battery_status_message(0, 0, 1, 32767, cells, sat(b.amps * 100, (-1, 32767)),
                                                      sat(b.used_ah * 1000, I32), -1,
                                                      sat(b.remaining * 100, (-1, 100)))

    def simstate(self):
        s = self.v.body.state
        lat, lon = self.latlon_int(s.n, s.e)
        return mavlink.MAVLink_simstate_message(0.0, 0.0, s.psi, s.ax, s.ay, s.az - 9.80665, 0.0, 0.0, s.r, lat, lon)

    def sim_state(self):
        s = self.v.body.state
        lat, lon = self.v.origin.to_latlon(s.n, s.e)
        vn, ve, vd = s.ned_velocity()
        half = 0.5 * s.psi
        return mavlink.MAVLink_sim_state_message(
            math.cos(half), 0.0, 0.0, math.sin(half), 0.0, 0.0, s.psi, s.ax, s.ay, s.az - 9.80665, 0.0, 0.0, s.r,
            lat, lon, self.v.origin.alt - s.d, 0.0, 0.0, vn, ve, vd, *latlon_e7(lat, lon))

    # ------------------------------------------------------------------ sensors
    def dvl_messages(self, rep) -> list[mavlink.MAVLink_message]:
        t_us = int(round(rep.time * 1e6))
        conf = 100.0 if rep.locked else 0.0
        vpd = mavlink.MAVLink_vision_position_delta_message(t_us, int(round(rep.dt * 1e6)), [0.0, 0.0, rep.dyaw],
                                                           list(rep.delta), conf)
        max_cm = sat(self.v.p["SIM_DVL_MAXALT"] * 100, U16)
        alt_cm = sat(rep.altitude * 100, U16) if rep.locked else min(max_cm + 1, U16[1])
        ds = mavlink.MAVLink_distance_sensor_message(self.boot_ms, 5, max_cm, alt_cm,
                                                     mavlink.MAV_DISTANCE_SENSOR_ULTRASOUND, 1,
                                                     mavlink.MAV_SENSOR_ROTATION_PITCH_270, 0)
        return [vpd, ds]

    def usbl_message(self, fix) -> mavlink.MAVLink_message:
        p = self.v.p
        lat, lon = self.latlon_int(fix.n, fix.e)
        mode = int(p["SIM_USBL_ACC"])
        acc = fix.sigma if mode == 0 else p["SIM_USBL_ACC_C"] if mode == 1 else 0.0
        t_us = 0 if p["SIM_USBL_TZERO"] else int(round(fix.measured_at * 1e6))
        ignore = (mavlink.GPS_INPUT_IGNORE_FLAG_VEL_HORIZ | mavlink.GPS_INPUT_IGNORE_FLAG_VEL_VERT
                  | mavlink.GPS_INPUT_IGNORE_FLAG_SPEED_ACCURACY)
        if mode == 2:
            ignore |= (mavlink.GPS_INPUT_IGNORE_FLAG_HORIZONTAL_ACCURACY
                       | mavlink.GPS_INPUT_IGNORE_FLAG_VERTICAL_ACCURACY)
        return mavlink.MAVLink_gps_input_message(t_us, 0, ignore, 0, 0, 3, lat, lon, self.v.origin.alt - fix.d, 1.0,
                                                 1.0, 0.0, 0.0, 0.0, 0.0, acc, acc, 10, 0)

    def statustext(self, severity: int, text: str):
        return mavlink.MAVLink_statustext_message(severity, text.encode()[:50], 0, 0)

    def item_reached(self, seq: int):
        return mavlink.MAVLink_mission_item_reached_message(seq)

    def named_floats(self) -> list[mavlink.MAVLink_message]:
        """ArduSub's send_info, as far as this vehicle has the state: the pilot gain the sticks are scaled by, no
        input hold, sticks drive forward / lateral (not roll / pitch)."""
        values = {"PilotGain": self.v.autopilot.pilot_gain(), "InputHold": 0.0, "RollPitch": 0.0}
        return [mavlink.MAVLink_named_value_float_message(self.boot_ms, name.encode(), value)
                for name, value in values.items()]

    def origin_messages(self) -> list[mavlink.MAVLink_message]:
        """GPS_GLOBAL_ORIGIN and HOME_POSITION (home is the origin at the surface: its vector from the origin 0);
        the caller sends them only once the EKF has an origin."""
        o = self.v.origin
        (lat, lon), alt = latlon_e7(o.lat, o.lon), sat(round(o.alt * 1000), I32)
        q = [UNKNOWN] * 4 if self.v.p["SIM_NAN_UNKNOWN"] else [1.0, 0.0, 0.0, 0.0]
        return [mavlink.MAVLink_gps_global_origin_message(lat, lon, alt, self.t_usec),
                mavlink.MAVLink_home_position_message(lat, lon, alt, 0.0, 0.0, 0.0, q, 0.0, 0.0, 0.0, self.t_usec)]

    def autopilot_version(self):
        caps = (mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2)
        return mavlink.MAVLink_autopilot_version_message(caps, 0x04050000, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0,
                                                         self.v.seed & 0xFFFFFFFFFFFFFFFF, [0] * 18)
