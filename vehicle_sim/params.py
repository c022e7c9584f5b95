"""The vehicle's parameter table: one place for every tunable of the simulated ArduSub.

Names follow ArduSub / ArduPilot SITL where one exists (MAV_*, FS_*, BATT_*, FENCE_*, WP_*, SR0_*, JS_*,
SIM_BUOYANCY, SIM_BARO_RND, SIM_SPEEDUP, SIM_BATT_VOLTAGE), as current ArduPilot (4.7) spells them; the names
ArduSub 4.5 used are aliases (`ALIASES`: SYSID_THISMAV, SYSID_MYGCS, FS_BATT_ENABLE, WPNAV_* in cm). The rest are
`SIM_*` names of our own, all at most 16 characters so they fit MAVLink's param_id. Every parameter is reachable
over the PARAM protocol and as a `murk sim` option (`--param NAME=VALUE`, or the generated `--sim-usbl-aa`-style
flag), so a noise model is never hidden in code.

Units are in the descriptions: metres, seconds of vehicle time, m/s, degrees only where ArduPilot uses them.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

REAL32 = mavlink.MAV_PARAM_TYPE_REAL32
INT32 = mavlink.MAV_PARAM_TYPE_INT32


@dataclass(frozen=True)
class ParamSpec:
    name: str
    default: float
    doc: str
    lo: float = -math.inf
    hi: float = math.inf
    integer: bool = False


_SPECS: list[ParamSpec] = [
    # --- identity and ground station (ArduPilot 4.7 names; the 4.5 names are aliases) ---------------------------
    ParamSpec("MAV_SYSID", 1, "vehicle MAVLink system id (alias SYSID_THISMAV)", 1, 255, True),
    ParamSpec("MAV_GCS_SYSID", 255, "ground-station sysid: MANUAL_CONTROL and the GCS failsafe follow it "
              "(alias SYSID_MYGCS)", 1, 255, True),
    ParamSpec("MAV_GCS_SYSID_HI", 0, "upper end of the ground-station sysids (MAV_GCS_SYSID..this; below "
              "MAV_GCS_SYSID: that one alone)", 0, 255, True),
    ParamSpec("MAV_OPTIONS", 0, "bit 0: accept MAVLink only from MAV_GCS_SYSID..MAV_GCS_SYSID_HI (own system's "
              "components and RADIO/RADIO_STATUS always pass; alias SYSID_ENFORCE); no other bit is modelled", 0, 1,
              True),
    ParamSpec("ARMING_CHECK", 1, "1: run pre-arm checks, 0: skip them", 0, 1, True),
    ParamSpec("SIM_SET_MODE_ACK", 0, "1: answer a SET_MODE message with COMMAND_ACK (command 11), as older ArduPilot "
              "did; 0: no answer, as ArduPilot since \"GCS_MAVLink: Remove wrong usage of COMMAND_ACK message\" "
              "(MAV_CMD_DO_SET_MODE is acknowledged either way)", 0, 1, True),
    ParamSpec("SIM_NAN_UNKNOWN", 1, "1: fields ArduPilot sends as NaN (unknown, by MAVLink's convention) are NaN, "
              "as HOME_POSITION.q; 0: the old (1, 0, 0, 0)", 0, 1, True),
    ParamSpec("SIM_SPEEDUP", 1, "vehicle time / wall time (read-only; set with --speedup)", 0, 1e6),
    # --- failsafes (ArduSub names and defaults) --------------------------------------------------------------
    ParamSpec("FS_GCS_ENABLE", 2, "GCS heartbeat loss: 0 off, 1 warn, 2 disarm, 3 depth hold, 4 surface", 0, 4, True),
    ParamSpec("FS_GCS_TIMEOUT", 5, "seconds without a GCS heartbeat before the GCS failsafe", 0.1, 120),
    ParamSpec("FS_PILOT_INPUT", 2, "pilot-input loss: 0 off, 1 warn, 2 disarm", 0, 2, True),
    ParamSpec("FS_PILOT_TIMEOUT", 3, "seconds without MANUAL_CONTROL / RC override before the pilot failsafe",
              0.1, 120),
    ParamSpec("FS_LEAK_ENABLE", 1, "leak: 0 off, 1 warn, 2 surface", 0, 2, True),
    ParamSpec("FS_EKF_ACTION", 0, "EKF failsafe (velocity variance over FS_EKF_THRESH for 2 s, e.g. DVL lock lost): "
              "0 off, 1 warn, 2 disarm", 0, 2, True),
    ParamSpec("FS_EKF_THRESH", 0.8, "EKF failsafe variance threshold", 0.1, 10),
    ParamSpec("BATT_FS_LOW_ACT", 0, "low battery: 0 none, 1 warn (murk), 2 disarm, 3 surface (alias FS_BATT_ENABLE)",
              0, 3, True),
    ParamSpec("BATT_LOW_VOLT", 0.0, "battery failsafe voltage, V (0: no low-voltage failsafe)", 0, 60),
    ParamSpec("BATT_LOW_TIMER", 10, "seconds below BATT_LOW_VOLT before the battery failsafe", 0, 120),
    ParamSpec("BATT_CAPACITY", 18000, "battery capacity, mAh", 1, 1e6),
    # --- fence (AC_Fence names and defaults; no polygon) ----------------------------------------------------
    ParamSpec("FENCE_ENABLE", 0, "1: guided targets outside the fence are refused and a breach is reported", 0, 1,
              True),
    ParamSpec("FENCE_TYPE", 7, "fence types, bitmask: 1 max altitude, 2 circle about home, 4 polygon (not "
              "simulated), 8 min altitude", 0, 15, True),
    ParamSpec("FENCE_RADIUS", 300, "circular fence radius about home, m", 30, 10000),
    ParamSpec("FENCE_ALT_MAX", 100, "fence maximum altitude above home, m", -1000, 1000),
    ParamSpec("FENCE_ALT_MIN", -10, "fence minimum altitude above home, m (a depth limit)", -1000, 1000),
    ParamSpec("FENCE_MARGIN", 2, "fence margin, m", 0, 100),
    # --- telemetry stream rates, Hz (ArduSub defaults) -------------------------------------------------------
    ParamSpec("SR0_EXT_STAT", 2, "SYS_STATUS, GPS_RAW_INT, MISSION_CURRENT rate, Hz", 0, 50),
    ParamSpec("SR0_POSITION", 3, "GLOBAL_POSITION_INT, LOCAL_POSITION_NED rate, Hz", 0, 50),
    ParamSpec("SR0_RC_CHAN", 2, "RC_CHANNELS, SERVO_OUTPUT_RAW rate, Hz", 0, 50),
    ParamSpec("SR0_RAW_SENS", 2, "SCALED_PRESSURE2 rate, Hz", 0, 50),
    ParamSpec("SR0_EXTRA1", 10, "ATTITUDE rate, Hz", 0, 50),
    ParamSpec("SR0_EXTRA2", 10, "VFR_HUD rate, Hz", 0, 50),
    ParamSpec("SR0_EXTRA3", 3, "SYSTEM_TIME, BATTERY_STATUS rate, Hz", 0, 50),
    ParamSpec("SIM_TRUTH_RATE", 10, "SIMSTATE and SIM_STATE (ground truth) rate, Hz", 0, 50),
    ParamSpec("SIM_MIS_MAX", 700, "mission items the vehicle stores, home included (ArduPilot: its storage / 15-byte "
              "commands, ~700 on a Pixhawk); a longer upload is refused with MAV_MISSION_NO_SPACE", 1, 65535, True),
    # --- pilot input and navigation (ArduSub names) ----------------------------------------------------------
    ParamSpec("JS_GAIN_DEFAULT", 0.5, "joystick gain at boot", 0.1, 1.0),
    ParamSpec("BARO_SPEC_GRAV", 1.0, "specific gravity of the water the autopilot converts pressure to depth in "
              "(1.0 fresh, 1.024 sea); the simulated water is fresh", 0.98, 1.05),
    ParamSpec("BARO2_GND_PRESS", 101325.0, "ground pressure of the depth sensor (SCALED_PRESSURE2) the autopilot "
              "calibrated at boot, Pa; the simulated surface is at 101325", 50000.0, 120000.0),
    ParamSpec("JS_GAIN_MIN", 0.25, "lowest joystick gain", 0.1, 1.0),
    ParamSpec("JS_GAIN_MAX", 1.0, "highest joystick gain", 0.1, 1.0),
    ParamSpec("JS_GAIN_STEPS", 4, "joystick gain steps", 1, 10, True),
    ParamSpec("WP_SPD", 5.0, "horizontal waypoint / guided speed, m/s (alias WPNAV_SPEED in cm/s)", 0.05, 20),
    ParamSpec("WP_SPD_UP", 2.5, "waypoint / guided / SURFACE ascent speed, m/s (alias WPNAV_SPEED_UP in cm/s)",
              0.05, 10),
    ParamSpec("WP_SPD_DN", 1.5, "waypoint / guided descent speed, m/s (alias WPNAV_SPEED_DN in cm/s)", 0.05, 10),
    ParamSpec("WP_RADIUS_M", 2.0, "waypoint acceptance radius, m (alias WPNAV_RADIUS in cm)", 0.1, 10),
    ParamSpec("PILOT_SPEED_UP", 500, "pilot's fastest ascent in ALT_HOLD / POSHOLD / SURFTRAK, cm/s", 10, 1000),
    ParamSpec("PILOT_SPEED_DN", 0, "pilot's fastest descent, cm/s (0: PILOT_SPEED_UP)", 0, 1000),
    ParamSpec("PILOT_ACCEL_Z", 250, "vertical acceleration under pilot control, cm/s/s: where the depth is held once "
              "the throttle is released (the stopping point)", 10, 1000),
    ParamSpec("THR_DZ", 100, "throttle dead zone about mid stick in depth-holding modes (ArduSub's control units "
              "of 1000 per stick travel)", 0, 300),
    ParamSpec("CIRCLE_RADIUS", 1000, "CIRCLE mode radius, cm", 0, 20000),
    ParamSpec("CIRCLE_RATE", 20, "CIRCLE mode turn rate, deg/s (limited by WP_SPD along the circle)", -90, 90),
    ParamSpec("MOT_THST_HOVER", 0.5, "accepted and ignored, as ArduSub ignores it", 0.0, 1.0),
    ParamSpec("SIM_POS_DELAY", 0, "vehicle s after boot before the EKF has a position and an origin (ArduSub SITL "
              "takes ~41 s for \"EKF3 IMU0 is using GPS\"): till then GUIDED / AUTO / CIRCLE / POSHOLD are refused, "
              "no LOCAL_POSITION_NED nor GPS_GLOBAL_ORIGIN is sent (SET_GPS_GLOBAL_ORIGIN sets an origin, not a "
              "position); 0: a position once the DVL has bottom lock", 0, 1e9),
    ParamSpec("SURFACE_DEPTH", -10, "depth the pressure sensor reads at the surface, cm (negative: below): above it "
              "the vehicle is at the surface and SURFACE hands over to ALT_HOLD (ArduSub)", -100, 0),
    ParamSpec("SIM_AP_USBL", 0, "autopilot estimate: 0 DVL dead reckoning (EK3 ExtNav), 1 also fuse USBL fixes",
              0, 1, True),
    # --- environment and vehicle -----------------------------------------------------------------------------
    ParamSpec("SIM_BUOYANCY", 1.5, "net buoyancy (buoyancy - weight), N; positive floats up", -50, 50),
    ParamSpec("SIM_WATER_DEPTH", 40, "depth of the flat sea floor, m", 1, 10000),
    ParamSpec("SIM_CURR_N", 0.0, "steady current, north, m/s", -3, 3),
    ParamSpec("SIM_CURR_E", 0.0, "steady current, east, m/s", -3, 3),
    ParamSpec("SIM_CURR_VAR", 0.02, "std of the slow current variation (Gauss-Markov) per horizontal axis, m/s",
              0, 2),
    ParamSpec("SIM_CURR_TAU", 120, "correlation time of the current variation, s", 1, 1e5),
    ParamSpec("SIM_THR_TAU", 0.1, "first-order thrust lag time constant, s", 0.0, 5),
    ParamSpec("SIM_BEACON_N", 0.0, "USBL beacon position, north of the origin, m", -1e4, 1e4),
    ParamSpec("SIM_BEACON_E", 0.0, "USBL beacon position, east of the origin, m", -1e4, 1e4),
    ParamSpec("SIM_BEACON_D", 0.0, "USBL beacon position, down from the origin, m", -1e4, 1e4),
    ParamSpec("SIM_BATT_VOLTAGE", 16.0, "battery voltage when full, V", 0, 60),
    ParamSpec("SIM_BATT_CAP_AH", 18.0, "simulated battery capacity, Ah", 0.01, 1000),
    # --- sensors: depth and heading --------------------------------------------------------------------------
    ParamSpec("SIM_BARO_RND", 0.02, "depth sensor white noise std, m", 0, 10),
    ParamSpec("SIM_HDG_RND", 0.5, "compass heading white noise std, degrees", 0, 30),
    # --- sensors: DVL ----------------------------------------------------------------------------------------
    ParamSpec("SIM_DVL_RATE", 5, "DVL report rate, Hz", 0.5, 50),
    ParamSpec("SIM_DVL_NOISE", 0.01, "DVL velocity white noise std per axis, m/s", 0, 5),
    ParamSpec("SIM_DVL_BIAS", 0.009, "DVL velocity bias stationary std per axis (Gauss-Markov), m/s", 0, 5),
    ParamSpec("SIM_DVL_BIAS_TAU", 600, "DVL bias correlation time, s", 1, 1e6),
    ParamSpec("SIM_DVL_SCALE", 0.004, "std of the DVL scale-factor error (drawn once per run)", 0, 0.5),
    ParamSpec("SIM_DVL_MAXALT", 50, "DVL bottom lock lost above this altitude, m (DISTANCE_SENSOR carries up to "
              "655 m in cm)", 0.1, 650),
    # --- sensors: USBL ---------------------------------------------------------------------------------------
    ParamSpec("SIM_USBL_MODEL", 0, "USBL noise: 0 eq. 6.11 exponential, 1 linear in slant range over a floor",
              0, 1, True),
    ParamSpec("SIM_USBL_AA", 1.0, "eq. 6.11 alpha_a, m", 0, 100),
    ParamSpec("SIM_USBL_AX", 1e-4, "eq. 6.11 alpha_x, m^-2", 0, 1),
    ParamSpec("SIM_USBL_FLOOR", 0.1, "linear model: noise floor, m", 0, 100),
    ParamSpec("SIM_USBL_K", 0.01, "linear model: std per metre of slant range", 0, 1),
    ParamSpec("SIM_USBL_MAXR", 200, "no fix beyond this slant range, m", 1, 1e5),
    ParamSpec("SIM_USBL_RATE", 1, "USBL fix rate, Hz", 0.05, 10),
    ParamSpec("SIM_USBL_DELAY", 0.1, "USBL processing delay added to range / 1500 m/s, s", 0, 10),
    ParamSpec("SIM_USBL_OUTL", 0.0, "probability that a fix is an outlier", 0, 1),
    ParamSpec("SIM_USBL_OUTM", 20.0, "outlier error std per axis, m", 0, 1e4),
    ParamSpec("SIM_USBL_DROP", 0.0, "probability that a fix is dropped", 0, 1),
    ParamSpec("SIM_USBL_ACC", 0, "reported horiz_accuracy: 0 honest, 1 constant (SIM_USBL_ACC_C), 2 none", 0, 2,
              True),
    ParamSpec("SIM_USBL_ACC_C", 1.0, "constant reported accuracy, m", 0, 1e4),
    ParamSpec("SIM_USBL_TZERO", 0, "1: GPS_INPUT time_usec = 0 as BlueOS sends it; 0: the acoustic ping time",
              0, 1, True),
    # --- fault injection, scheduled in vehicle time (a window starts at _T, or now if _T is past) ------------
    ParamSpec("SIM_PAUSE_T", 0, "link pause (both ways) start, vehicle s", 0, 1e9),
    ParamSpec("SIM_PAUSE_S", 0, "link pause duration, s (0 = none)", 0, 1e6),
    ParamSpec("SIM_LOSS_UP", 0, "packet loss towards the vehicle, percent", 0, 100),
    ParamSpec("SIM_LOSS_DN", 0, "packet loss from the vehicle, percent", 0, 100),
    ParamSpec("SIM_LATENCY_MS", 0, "added latency from the vehicle, ms of vehicle time", 0, 1e5),
    ParamSpec("SIM_DVL_LOSS_T", 0, "DVL bottom-lock loss window start, vehicle s", 0, 1e9),
    ParamSpec("SIM_DVL_LOSS_S", 0, "DVL bottom-lock loss window duration, s", 0, 1e6),
    ParamSpec("SIM_USBL_LOSS_T", 0, "USBL dropout window start, vehicle s", 0, 1e9),
    ParamSpec("SIM_USBL_LOSS_S", 0, "USBL dropout window duration, s", 0, 1e6),
    ParamSpec("SIM_LEAK", 0, "1: the leak detector is wet", 0, 1, True),
    ParamSpec("SIM_BATT_DRAIN", 1.0, "multiplier on battery consumption (raise to force a low battery)", 0, 1e4),
]

# old name -> (current name, old units per current unit): ArduPilot 4.5 names that 4.7 converts at boot
ALIASES: dict[str, tuple[str, float]] = {
    "SYSID_THISMAV": ("MAV_SYSID", 1.0), "SYSID_MYGCS": ("MAV_GCS_SYSID", 1.0),
    "SYSID_ENFORCE": ("MAV_OPTIONS", 1.0),  # MAV_OPTIONS holds only bit 0 here, so the old 0/1 maps one to one
    "FS_BATT_ENABLE": ("BATT_FS_LOW_ACT", 1.0),
    "WPNAV_SPEED": ("WP_SPD", 100.0), "WPNAV_SPEED_UP": ("WP_SPD_UP", 100.0), "WPNAV_SPEED_DN": ("WP_SPD_DN", 100.0),
    "WPNAV_RADIUS": ("WP_RADIUS_M", 100.0),
}
SPECS: dict[str, ParamSpec] = {s.name: s for s in _SPECS}
assert all(len(n) <= 16 for n in [*SPECS, *ALIASES]), "MAVLink param_id holds 16 characters"


def _f32(x: float) -> float:
    """x as the float32 a PARAM_SET carries (a bound of 0.01 arrives as 0.0099999998)."""
    return struct.unpack("<f", struct.pack("<f", x))[0] if math.isfinite(x) else x


class ParamError(ValueError):
    """A parameter name or value a person got wrong: the message says which and what is allowed."""


class Params:
    """Current values, in table order (PARAM_VALUE's param_index is the table index)."""

    def __init__(self, overrides: dict[str, float] | None = None):
        self._values = {s.name: float(s.default) for s in _SPECS}
        self._order = [s.name for s in _SPECS]
        for name, value in (overrides or {}).items():
            self.set(name, value)

    @staticmethod
    def canonical(name: str) -> str | None:
        name = name.upper()
        name = ALIASES[name][0] if name in ALIASES else name
        return name if name in SPECS else None

    @staticmethod
    def scale(name: str) -> float:
        """Units of `name` per unit of its canonical parameter (1 but for a renamed parameter in old units)."""
        return ALIASES[name.upper()][1] if name.upper() in ALIASES else 1.0

    def __getitem__(self, name: str) -> float:
        """The value of a current (canonical) name; an old alias is a KeyError here, so no caller can read a value
        in the wrong units (use value_as)."""
        return self._values[name]

    def value_as(self, name: str) -> float:
        """The value as `name` (a current name or an old alias) carries it."""
        return self[self.canonical(name)] * self.scale(name)

    def __len__(self) -> int:
        return len(self._order)

    def names(self) -> Iterable[str]:
        return iter(self._order)

    def index(self, name: str) -> int:
        return self._order.index(name)

    def name_at(self, index: int) -> str | None:
        return self._order[index] if 0 <= index < len(self._order) else None

    def set(self, name: str, value: float) -> str:
        """Set a parameter. Raises ParamError (the value unchanged) for an unknown name, a non-finite value or one
        outside the parameter's range, as ArduPilot refuses what a parameter cannot hold."""
        canon = self.canonical(name)
        if canon is None:
            raise ParamError(f"unknown parameter {name!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ParamError(f"{canon}: value must be finite, got {value}")
        value /= self.scale(name)
        spec = SPECS[canon]
        if spec.integer:
            value = float(round(value))
        if not (min(spec.lo, _f32(spec.lo)) <= value <= max(spec.hi, _f32(spec.hi))):  # PARAM_SET carries float32
            raise ParamError(f"{canon}: {value:g} is outside {spec.lo:g}..{spec.hi:g}")
        self._values[canon] = value
        return canon

    def mav_type(self, name: str) -> int:
        return INT32 if SPECS[name].integer else REAL32


def parse_assignment(text: str) -> tuple[str, float]:
    """'NAME=VALUE' from the command line -> (NAME, value), or ParamError with the reason."""
    if "=" not in text:
        raise ParamError(f"--param expects NAME=VALUE, got {text!r}")
    name, _, raw = text.partition("=")
    canon = Params.canonical(name.strip())
    if canon is None:
        raise ParamError(f"unknown parameter {name.strip()!r} (see `murk sim --help` for the list)")
    try:
        value = float(raw)
    except ValueError:
        raise ParamError(f"{canon}: {raw!r} is not a number") from None
    return canon, value / Params.scale(name.strip())
