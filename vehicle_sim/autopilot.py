"""The autopilot: flight modes, pilot input, arming, failsafes and mission progress, as ArduSub 4.x does them.

It knows nothing of sockets: `gcs_mavlink.py` calls its methods for what arrives on the wire, and it leaves
`Event`s (status texts, waypoint reached) for the telemetry to send. Every 50 Hz physics step `update` turns the
mode, the pilot input and the targets into normalised axis demands for the motor mixer (thrusters.mix).

GUIDED follows ArduSub's mode_guided.cpp: a position target (Guided_WP, flown at WP_SPD), a velocity target
(Guided_Velocity, zeroed 3 s after the last update) or a position + velocity (+ acceleration) target
(Guided_PosVelAccel: the position target moves with the velocity, the velocity with the acceleration; the
velocity is zeroed 3 s after the last update), each with ArduSub's yaw state (hold, a heading with an optional
slew rate, or a rate). `nav` keeps what NAV_CONTROLLER_OUTPUT reports (ArduSub's wp_nav and position controller).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from .ap_estimate import ApEstimate, wrap
from .controllers import DepthController, HeadingController, HorizontalController, clamp
from .failsafes import SEV_CRITICAL, SEV_INFO, SEV_WARNING, Actions, Failsafes, Inputs
from .geodesy import Origin
from .params import Params

# ArduSub's custom_mode numbers, from the dialect's SUB_MODE enum: pymavlink's mode_mapping_sub and the two modes it
# lacks, without importing mavutil (its "all" dialects are ~0.1 s of the simulator's start); MOTORDETECT is named as
# ArduSub/mode.h names it. tests/test_architecture.py holds this to autonomy/wire.py's table (built from mavutil's).
MODE_NAMES = {n: e.name.removeprefix("SUB_MODE_") for n, e in mavlink.enums["SUB_MODE"].items()
              if not e.name.endswith("ENUM_END")}
MODE_NAMES[20] = "MOTOR_DETECT"
MODES = {name: number for number, name in MODE_NAMES.items()}
NEEDS_POSITION = {"AUTO", "GUIDED", "POSHOLD", "CIRCLE"}
REQUIRES_GPS = {"AUTO", "GUIDED", "CIRCLE"}  # Mode::requires_GPS(): "Mode change failed: X requires position"
# POSHOLD's init() refuses without a position ("Flight mode change failed POSHOLD"), AUTO's without one or a mission
SURFACE_HYSTERESIS = 0.05  # m: once at the surface it stays so down to SURFACE_DEPTH + 5 cm (surface detector)
SUPPORTED = {"STABILIZE", "ACRO", "ALT_HOLD", "AUTO", "GUIDED", "CIRCLE", "SURFACE", "POSHOLD", "MANUAL", "SURFTRAK"}
DEPTH_MODES = {"ALT_HOLD", "AUTO", "GUIDED", "CIRCLE", "SURFACE", "POSHOLD", "SURFTRAK"}  # Z/XY control in SYS_STATUS
GUIDED_VEL_TIMEOUT = 3.0  # s, ArduSub's GUIDED_VEL_TIMEOUT_MS
STICK_DEADZONE = 0.05  # normalised
STOP_ACCEL = 1.0  # m/s^2, AC_WPNav's default acceleration (WPNAV_ACCEL 100 cm/s/s): the POSHOLD stopping point
FORCE_ARM_MAGIC = 2989
NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TURNS, NAV_LOITER_TIME = 16, 17, 18, 19
NAV_RETURN_TO_LAUNCH, NAV_LAND, DO_CHANGE_SPEED = 20, 21, 178
NAV_COMMANDS = {NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TURNS, NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH, NAV_LAND}
AUTO_VERTICAL_TOL = 0.5  # m: a waypoint is reached within WP_RADIUS_M horizontally and this vertically


@dataclass
class Event:
    kind: str  # "statustext" | "item_reached" | "mode" | "armed"
    text: str = ""
    severity: int = SEV_INFO
    seq: int = 0


@dataclass
class MissionItem:
    """One stored mission item (MISSION_ITEM_INT fields; x/y are lat/lon degrees * 1e7, z altitude m)."""

    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    mission_type: int = 0


@dataclass
class PilotInput:
    """Channel PWMs as ArduSub's joystick code leaves them: 3 throttle, 4 yaw, 5 forward, 6 lateral (us)."""

    throttle: float = 1500.0
    yaw: float = 1500.0
    forward: float = 1500.0
    lateral: float = 1500.0

    def normalised(self) -> tuple[float, float, float, float]:
        return tuple((c - 1500.0) / 400.0 for c in (self.forward, self.lateral, self.throttle, self.yaw))


@dataclass
class YawTarget:
    """ArduSub's auto-yaw state: "hold" (the pilot's yaw, else the heading held), "heading" (towards `heading`,
    turning at most `slew` rad/s when set) or "rate" (turn at `rate` rad/s)."""

    mode: str = "hold"
    heading: float = 0.0
    slew: float | None = None
    rate: float = 0.0
    commanded: bool = False  # set by the ground station (a target's yaw, CONDITION_YAW): AUTO keeps it to the next item


@dataclass
class GuidedTarget:
    kind: str = "wp"  # "wp" | "velocity" | "posvelaccel"
    pos: tuple[float, float, float] | None = None  # NED m
    vel: tuple[float, float, float] = (0.0, 0.0, 0.0)  # NED m/s
    acc: tuple[float, float, float] = (0.0, 0.0, 0.0)  # NED m/s^2
    updated: float = 0.0  # vehicle s of the last target


@dataclass
class NavState:
    """What NAV_CONTROLLER_OUTPUT reports: the destination of the waypoint / position controller (NED m, None when
    there is none) and the depth the vertical controller holds."""

    target: tuple[float, float, float] | None = None
    depth_target: float | None = None


@dataclass
class CircleState:
    center: tuple[float, float] = (0.0, 0.0)
    angle: float = 0.0  # rad, of the target point about the centre


@dataclass
class PilotGaps:
    """Gaps between pilot inputs (vehicle s) while armed: what the pilot-input failsafe sees."""

    count: int = 0
    largest: float = 0.0
    at: float = 0.0
    _last: float | None = field(default=None, repr=False)

    def input(self, now: float, armed: bool) -> None:
        if armed and self._last is not None and now - self._last > self.largest:
            self.largest, self.at = now - self._last, now
        self._last = now
        self.count += 1


class Autopilot:
    def __init__(self, params: Params, estimate: ApEstimate, origin: Origin):
        self.p = params
        self.est = estimate
        self.origin = origin
        self.mode = "MANUAL"
        self.armed = False
        self.fs = Failsafes(params, Actions(say=self.say, disarm=self._disarm, set_mode=self._failsafe_mode,
                                            neutral_sticks=self._neutral_sticks))
        self.pilot = PilotInput()
        self.events: list[Event] = []
        self.last_gcs_heartbeat = -math.inf
        self.last_pilot_input = 0.0  # ArduSub starts the pilot-input clock at boot
        self.pilot_gaps = PilotGaps()
        self.depth_ctl = DepthController()
        self.heading_ctl = HeadingController()
        self.horiz_ctl = HorizontalController()
        self.hold_depth: float | None = None
        self.hold_heading: float | None = None
        self.hold_pos: tuple[float, float] | None = None
        self._sticks_active = False
        self._climbing = False  # the pilot's throttle moves the depth
        self.guided = GuidedTarget()
        self.yaw = YawTarget()
        self._yaw_cmd: float | None = None  # the slewed heading the heading controller follows
        self.nav = NavState()
        self.circle = CircleState()
        self.surftrak_target: float | None = None  # m above the floor
        self._surftrak_pending = False  # the throttle moved: take a new target once it is released
        self.mission: list[MissionItem] = []
        self.mission_seq = 0
        self.loiter_until: float | None = None
        self._final: tuple[float, float, float] | None = None
        self._loiter_turned = 0.0
        self._loiter_active = False
        self.wp_speed: float | None = None  # DO_CHANGE_SPEED, m/s
        self.leak = False
        self.battery_volts = 16.0
        self.battery_used_mah = 0.0
        self.at_surface = False  # ArduSub's ap.at_surface (surface_bottom_detector.cpp)
        self.now = 0.0

    # ------------------------------------------------------------------ helpers
    def say(self, text: str, severity: int = SEV_INFO) -> None:
        self.events.append(Event("statustext", text=text, severity=severity))

    def speed(self) -> float:
        return self.wp_speed if self.wp_speed else self.p["WP_SPD"]

    def base_mode(self) -> int:
        bm = (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
              | mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED)
        if self.armed:
            bm |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        if self.mode in ("AUTO", "GUIDED", "CIRCLE", "POSHOLD"):
            bm |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
        return bm

    def system_status(self) -> int:
        if self.fs.critical():
            return mavlink.MAV_STATE_CRITICAL
        return mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY

    # ------------------------------------------------------------------ arming
    def arm(self, arm: bool, force: bool) -> tuple[bool, str | None]:
        """Returns (accepted, pre-arm failure text)."""
        if not arm:
            if self.armed:
                self._disarm("commanded")
            return True, None
        if self.armed:
            return True, None
        if not force and self.p["ARMING_CHECK"]:
            reason = self.prearm_failure()
            if reason:
                self.say(f"PreArm: {reason}", SEV_CRITICAL)
                return False, reason
        self.armed = True
        self._capture_holds()
        self.horiz_ctl.reset()
        self.events.append(Event("armed"))
        self.say("Arming motors")
        return True, None

    def prearm_failure(self) -> str | None:
        if self.leak:
            return "Leak Detected"
        low = self.p["BATT_LOW_VOLT"]
        if low > 0 and self.battery_volts < low:
            return "Battery 1 below low voltage failsafe"
        if self.mode in NEEDS_POSITION and not self.est.has_position(self.now):
            return "Need Position Estimate"
        return None

    def _disarm(self, why: str) -> None:
        """Disarm (`why` is for the log; ArduSub says "Disarming motors" whatever the reason)."""
        if not self.armed:
            return
        self.armed = False
        self.events.append(Event("armed"))
        self.say("Disarming motors")

    # ------------------------------------------------------------------ modes
    def set_mode(self, number: int) -> tuple[bool, str | None]:
        """ArduSub's Sub::set_mode: the mode it is in is accepted as it is; a mode that requires GPS needs a
        position ("Mode change failed: X requires position"); a mode whose init() refuses says "Flight mode change
        failed X" (POSHOLD without a position, AUTO without a mission: home and at least one item)."""
        name = MODE_NAMES.get(number)
        if name is not None and name == self.mode:
            return True, None
        if name is None or name not in SUPPORTED:
            text = f"Mode change failed: {name or number} not supported"
            self.say(text, SEV_WARNING)
            return False, text
        has_position = self.est.has_position(self.now)
        if name in REQUIRES_GPS and not has_position:
            text = f"Mode change failed: {name} requires position"
            self.say(text, SEV_WARNING)
            return False, text
        if (name == "POSHOLD" and not has_position) or (name == "AUTO" and len(self.mission) < 2):
            text = f"Flight mode change failed {name}"
            self.say(text, SEV_WARNING)
            return False, text
        self._enter(name)
        return True, None

    def _failsafe_mode(self, name: str) -> bool:
        ok, _ = self.set_mode(MODES[name])
        return ok

    def _enter(self, name: str) -> None:
        if name == self.mode:
            return
        self.mode = name
        self._capture_holds()
        self.horiz_ctl.reset()
        self.nav = NavState()
        self.yaw = YawTarget(heading=self.est.psi)
        self._yaw_cmd = None
        if name == "GUIDED":
            self.guided = GuidedTarget(pos=(self.est.n, self.est.e, self.est.d), updated=self.now)
        if name == "CIRCLE":
            self._circle_start()
        if name == "SURFTRAK":
            self.surftrak_target = None
            self._surftrak_capture(announce_wait=True)
        if name == "AUTO":
            if self.mission_seq < 1 or self.mission_seq >= len(self.mission):
                self.mission_seq = 1
            self.loiter_until = None
            self._final = None
            self.events.append(Event("statustext", text=f"Mission: {self.mission_seq} WP", severity=SEV_INFO))
        self.events.append(Event("mode"))

    def _capture_holds(self) -> None:
        self.hold_depth = self.est.d
        self.hold_heading = self.est.psi
        self.hold_pos = (self.est.n, self.est.e)

    # ------------------------------------------------------------------ inputs from the wire
    def gcs_heartbeat(self, now: float) -> None:
        self.last_gcs_heartbeat = now

    def pilot_gain(self) -> float:
        """The joystick gain as ArduSub's init_joystick sets it from JS_GAIN_DEFAULT / _MIN / _MAX / _STEPS (no
        gain buttons here, so it stays so): what MANUAL_CONTROL is scaled by and NAMED_VALUE_FLOAT PilotGain says."""
        p = self.p
        lo, hi, steps, default = p["JS_GAIN_MIN"], p["JS_GAIN_MAX"], int(p["JS_GAIN_STEPS"]), p["JS_GAIN_DEFAULT"]
        if steps == 1 or lo - 0.01 < default < hi + 0.01:
            gain = min(max(default, lo), hi)
        else:  # the setting nearest the middle of MIN..MAX (integer division, as ArduSub's int16 arithmetic)
            gain = lo + (steps // 2 - 1) * (hi - lo) / (steps - 1)
        return min(max(gain, 0.1), 1.0)

    def manual_control(self, now: float, x: int, y: int, z: int, r: int) -> None:
        """ArduSub's transform_manual_control_to_rc_override (JS_THR_GAIN 1): forward, lateral and yaw
        1500 + 0.4 gain x, throttle 1500 + 0.8 gain (z - 500) (us; within 1100..1900 for any gain up to 1)."""
        gain = self.pilot_gain()
        self.pilot = PilotInput(throttle=1500.0 + 0.8 * gain * (z - 500), yaw=1500.0 + 0.4 * gain * r,
                                forward=1500.0 + 0.4 * gain * x, lateral=1500.0 + 0.4 * gain * y)
        self._pilot_input(now)

    def rc_override(self, now: float, chans: list[int]) -> None:
        """RC_CHANNELS_OVERRIDE channels 1..8 (0 / 65535: not overridden)."""
        def pick(idx: int, old: float) -> float:
            v = chans[idx]
            return float(v) if 800 <= v <= 2200 else old

        self.pilot = PilotInput(throttle=pick(2, self.pilot.throttle), yaw=pick(3, self.pilot.yaw),
                                forward=pick(4, self.pilot.forward), lateral=pick(5, self.pilot.lateral))
        self._pilot_input(now)

    def _pilot_input(self, now: float) -> None:
        self.last_pilot_input = now
        self.pilot_gaps.input(now, self.armed)
        self.gcs_heartbeat(now)  # pilot input from the GCS counts as a GCS heartbeat, as in ArduPilot

    def _neutral_sticks(self) -> None:
        self.pilot = PilotInput()

    # ------------------------------------------------------------------ GUIDED targets (mode_guided.cpp)
    def guided_position(self, now: float, pos, yaw: YawTarget | None = None) -> bool:
        """Guided_WP: fly to `pos` (NED m) at WP_SPD. False (refused) outside GUIDED or outside the fence."""
        if self.mode != "GUIDED" or not self.within_fence(pos):
            return False
        self.guided = GuidedTarget("wp", pos=pos, updated=now)
        self._set_yaw(yaw)
        return True

    def guided_velocity(self, now: float, vel, yaw: YawTarget | None = None) -> bool:
        if self.mode != "GUIDED":
            return False
        pos = self.guided.pos if self.guided.kind == "velocity" else None
        self.guided = GuidedTarget("velocity", pos=pos, vel=vel, updated=now)
        self._set_yaw(yaw)
        return True

    def guided_posvelaccel(self, now: float, pos, vel, acc=(0.0, 0.0, 0.0), yaw: YawTarget | None = None) -> bool:
        if self.mode != "GUIDED" or not self.within_fence(pos):
            return False
        self.guided = GuidedTarget("posvelaccel", pos=pos, vel=vel, acc=acc, updated=now)
        self._set_yaw(yaw)
        return True

    def _set_yaw(self, yaw: YawTarget | None) -> None:
        if yaw is None:
            yaw = YawTarget("hold")
        if yaw.mode == "hold":
            yaw.heading = self.hold_heading if self.hold_heading is not None else self.est.psi
        if yaw.mode != self.yaw.mode or yaw.heading != self.yaw.heading:
            self._yaw_cmd = None
        self.yaw = yaw

    def depth_target(self, depth: float) -> bool:
        """SET_POSITION_TARGET_GLOBAL_INT in ALT_HOLD: a new depth to hold."""
        if self.mode != "ALT_HOLD":
            return False
        self.hold_depth = max(depth, 0.0)
        return True

    def condition_yaw(self, angle_deg: float, rate_dps: float, direction: int, relative: bool) -> None:
        """MAV_CMD_CONDITION_YAW: look at a heading (absolute, or relative to the heading held) at up to rate_dps."""
        if relative:
            base = self.yaw.heading if self.yaw.mode == "heading" else self.est.psi
            target = base + math.radians(angle_deg) * (-1.0 if direction < 0 else 1.0)
        else:
            target = math.radians(angle_deg)
        slew = math.radians(rate_dps) if rate_dps > 0 else None
        self.yaw = YawTarget("heading", heading=wrap(target), slew=slew, commanded=True)
        self._yaw_cmd = None
        self.hold_heading = wrap(target)

    def within_fence(self, pos) -> bool:
        """AC_Fence::check_location_within_fence for a NED target (home = the origin at the surface)."""
        if not self.p["FENCE_ENABLE"]:
            return True
        kinds = int(self.p["FENCE_TYPE"])
        n, e, d = pos
        if kinds & 2 and math.hypot(n, e) > self.p["FENCE_RADIUS"]:
            return False
        if kinds & 1 and -d > self.p["FENCE_ALT_MAX"]:
            return False
        if kinds & 8 and -d < self.p["FENCE_ALT_MIN"]:
            return False
        return True

    def fence_breached(self) -> bool:
        return bool(self.p["FENCE_ENABLE"]) and not self.within_fence((self.est.n, self.est.e, self.est.d))

    # ------------------------------------------------------------------ failsafes
    def check_failsafes(self, now: float, leak: bool, volts: float, used_mah: float = 0.0) -> None:
        self.leak, self.battery_volts, self.battery_used_mah = leak, volts, used_mah
        self.fs.check(Inputs(now=now, armed=self.armed, gcs_sysid=int(self.p["MAV_GCS_SYSID"]),
                             last_gcs=self.last_gcs_heartbeat, last_pilot=self.last_pilot_input, leak=leak,
                             volts=volts, used_mah=used_mah, velocity_variance=self.est.velocity_variance(now)))

    # ------------------------------------------------------------------ the surface (surface_bottom_detector.cpp)
    def surface_check(self) -> None:
        """ArduSub's surface detector, armed only, on the pressure sensor: at the surface once the altitude it reads
        is above SURFACE_DEPTH (cm, negative below), and till it drops SURFACE_HYSTERESIS below that. SURFACE then
        hands over to ALT_HOLD by itself (mode_surface.cpp, ModeReason SURFACE_COMPLETE), as ArduSub since 2016."""
        if not self.armed:
            self.at_surface = False
            return
        altitude = -self.est.baro_depth
        threshold = self.p["SURFACE_DEPTH"] / 100.0
        self.at_surface = altitude > (threshold - SURFACE_HYSTERESIS if self.at_surface else threshold)
        if self.mode == "SURFACE" and self.at_surface:
            self._enter("ALT_HOLD")

    # ------------------------------------------------------------------ the control step
    def update(self, now: float, dt: float) -> tuple[float, float, float, float]:
        """-> (forward, lateral, throttle_up, yaw_cw) normalised demands for the mixer."""
        self.now = now
        if not self.armed:
            return 0.0, 0.0, 0.0, 0.0
        est = self.est
        fwd, lat, thr, yaw = self.pilot.normalised()
        if self.mode in NEEDS_POSITION and not est.has_position(now):
            # lost the position estimate: hold depth and heading, pilot translation only
            return fwd, lat, self._depth_hold(dt), self._heading_hold(yaw, dt)
        if self.mode == "MANUAL":
            return fwd, lat, thr, yaw
        if self.mode == "ACRO":
            return fwd, lat, thr, self.heading_ctl.yaw(None, est.psi, est.r, dt, rate_ff=yaw * 2.0)
        if self.mode == "STABILIZE":
            return fwd, lat, thr, self._heading_hold(yaw, dt)
        if self.mode == "ALT_HOLD":
            return fwd, lat, self._depth_hold(dt, thr), self._heading_hold(yaw, dt)
        if self.mode == "SURFTRAK":
            return fwd, lat, self._surftrak(dt, thr), self._heading_hold(yaw, dt)
        if self.mode == "SURFACE":
            up = self.p["WP_SPD_UP"]
            t = self.depth_ctl.throttle(0.0, est.d, est.vd, up, 0.0, dt, vd_ff=-up if est.d > 0.05 else 0.0)
            return fwd, lat, t, self._heading_hold(yaw, dt)
        if self.mode == "POSHOLD":
            return self._poshold(fwd, lat, thr, yaw, dt)
        if self.mode == "GUIDED":
            return self._guided(now, dt)
        if self.mode == "CIRCLE":
            return self._circle(dt)
        if self.mode == "AUTO":
            return self._auto(now, dt)
        return 0.0, 0.0, 0.0, 0.0

    def pilot_climb_rate(self, stick: float) -> float:
        """ArduSub's get_pilot_desired_climb_rate: the throttle stick (normalised, up positive) beyond THR_DZ of
        mid stick, scaled to PILOT_SPEED_UP / PILOT_SPEED_DN (m/s, up positive)."""
        control = min(max(500.0 + 500.0 * stick / 1.0, 0.0), 1000.0)  # 0..1000 over 1100..1900 us
        dz = self.p["THR_DZ"]
        up = self.p["PILOT_SPEED_UP"] / 100.0
        down = (self.p["PILOT_SPEED_DN"] or self.p["PILOT_SPEED_UP"]) / 100.0
        if control < 500.0 - dz:
            return down * (control - (500.0 - dz)) / (500.0 - dz)
        if control > 500.0 + dz:
            return up * (control - (500.0 + dz)) / (500.0 - dz)
        return 0.0

    def _depth_hold(self, dt: float, stick: float = 0.0) -> float:
        est = self.est
        climb = self.pilot_climb_rate(stick)
        if climb != 0.0:
            self._climbing = True
            self.hold_depth = est.d
            up, down = self.p["PILOT_SPEED_UP"] / 100.0, (self.p["PILOT_SPEED_DN"] or self.p["PILOT_SPEED_UP"]) / 100.0
            return self.depth_ctl.throttle(est.d, est.d, est.vd, up, down, dt, vd_ff=-climb)
        if self._climbing:  # the throttle was released: hold where the vehicle can stop (the stopping point)
            self._climbing = False
            self.hold_depth = max(est.d + est.vd * abs(est.vd) / (2.0 * self.p["PILOT_ACCEL_Z"] / 100.0), 0.0)
        up, down = self.p["WP_SPD_UP"], self.p["WP_SPD_DN"]
        if self.hold_depth is None:
            self.hold_depth = est.d
        self.nav.depth_target = self.hold_depth
        return self.depth_ctl.throttle(self.hold_depth, est.d, est.vd, up, down, dt)

    def _heading_hold(self, stick: float, dt: float) -> float:
        est = self.est
        if abs(stick) > STICK_DEADZONE:
            self.hold_heading = est.psi
            return self.heading_ctl.yaw(None, est.psi, est.r, dt, rate_ff=stick / 0.5 * 0.5)
        if self.hold_heading is None:
            self.hold_heading = est.psi
        return self.heading_ctl.yaw(self.hold_heading, est.psi, est.r, dt)

    def _auto_yaw(self, dt: float) -> float:
        """Yaw demand from the auto-yaw state (GUIDED, AUTO, CIRCLE); the pilot's yaw stick takes over."""
        est, y = self.est, self.yaw
        stick = self.pilot.normalised()[3]
        if abs(stick) > STICK_DEADZONE or y.mode == "hold":
            out = self._heading_hold(stick, dt)
            y.heading = self.hold_heading
            return out
        if y.mode == "rate":
            self.hold_heading = est.psi
            return self.heading_ctl.yaw(None, est.psi, est.r, dt, rate_ff=y.rate)
        if self._yaw_cmd is None:
            self._yaw_cmd = est.psi if y.slew else y.heading
        if y.slew:
            self._yaw_cmd = wrap(self._yaw_cmd + clamp(wrap(y.heading - self._yaw_cmd), -y.slew * dt, y.slew * dt))
        else:
            self._yaw_cmd = y.heading
        self.hold_heading = y.heading
        return self.heading_ctl.yaw(self._yaw_cmd, est.psi, est.r, dt)

    def heading_target(self) -> float:
        """The heading (rad) the attitude controller is asked for: NAV_CONTROLLER_OUTPUT's nav_bearing."""
        if self._yaw_cmd is not None and self.mode in ("GUIDED", "AUTO", "CIRCLE"):
            return self._yaw_cmd
        return self.hold_heading if self.hold_heading is not None else self.est.psi

    def _goto(self, n: float, e: float, d: float, dt: float, speed: float | None = None,
              ff: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> tuple[float, float, float]:
        """Horizontal and vertical demands towards (n, e, d), the correction limited to `speed` (WP_SPD) and the
        vertical speeds, plus a velocity feed-forward `ff` (NED m/s). Returns (forward, lateral, throttle)."""
        est = self.est
        self.nav.target = (n, e, d)
        self.nav.depth_target = d
        vn, ve = self.horiz_ctl.velocity_for(n, e, est.n, est.e, self.speed() if speed is None else speed, ff[:2])
        fwd, lat = self.horiz_ctl.demands(vn, ve, est.vn, est.ve, est.psi, dt)
        up, down = self.p["WP_SPD_UP"], self.p["WP_SPD_DN"]
        vd = clamp(ff[2] + self.depth_ctl.KP_POS * (d - est.d), -up, down)
        thr = self.depth_ctl.throttle(d, est.d, est.vd, up, down, dt, vd_ff=vd)
        return fwd, lat, thr

    def _poshold(self, fwd, lat, thr, yaw, dt):
        est = self.est
        sticks = abs(fwd) > STICK_DEADZONE or abs(lat) > STICK_DEADZONE
        if sticks or self.hold_pos is None:
            self._sticks_active = True
            self.horiz_ctl.reset()
            return fwd, lat, self._depth_hold(dt, thr), self._heading_hold(yaw, dt)
        if self._sticks_active:  # sticks released: hold where the vehicle can stop, not where it was
            self._sticks_active = False
            self.hold_pos = (est.n + est.vn * abs(est.vn) / (2 * STOP_ACCEL),
                             est.e + est.ve * abs(est.ve) / (2 * STOP_ACCEL))
        if self.pilot_climb_rate(thr) != 0.0:
            self.hold_depth = est.d
        out = self._goto(self.hold_pos[0], self.hold_pos[1], self.hold_depth, dt)
        return out[0], out[1], self._depth_hold(dt, thr), self._heading_hold(yaw, dt)

    def _guided(self, now, dt):
        t, est = self.guided, self.est
        if t.kind in ("velocity", "posvelaccel") and now - t.updated > GUIDED_VEL_TIMEOUT:
            t.vel, t.acc = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)  # no update for 3 s: the velocity is zeroed
        if t.kind == "velocity":
            if t.vel == (0.0, 0.0, 0.0):  # stopped: hold where the vehicle stops
                if t.pos is None:
                    t.pos = (est.n, est.e, est.d)
                fwd, lat, thr = self._goto(*t.pos, dt)
            else:
                t.pos = None
                self.nav.target = None
                fwd, lat = self.horiz_ctl.demands(t.vel[0], t.vel[1], est.vn, est.ve, est.psi, dt)
                up, down = self.p["WP_SPD_UP"], self.p["WP_SPD_DN"]
                self.hold_depth = est.d
                thr = self.depth_ctl.throttle(est.d, est.d, est.vd, up, down, dt, vd_ff=clamp(t.vel[2], -up, down))
            return fwd, lat, thr, self._auto_yaw(dt)
        if t.kind == "posvelaccel":
            t.vel = tuple(v + a * dt for v, a in zip(t.vel, t.acc, strict=True))
            t.pos = tuple(p + v * dt for p, v in zip(t.pos, t.vel, strict=True))
            fwd, lat, thr = self._goto(*t.pos, dt, ff=t.vel)
            return fwd, lat, thr, self._auto_yaw(dt)
        fwd, lat, thr = self._goto(*t.pos, dt)
        return fwd, lat, thr, self._auto_yaw(dt)

    # ------------------------------------------------------------------ CIRCLE (AC_Circle)
    def _circle_start(self) -> None:
        est, r = self.est, self.p["CIRCLE_RADIUS"] / 100.0
        self.circle = CircleState(center=(est.n + r * math.cos(est.psi), est.e + r * math.sin(est.psi)),
                                  angle=wrap(est.psi + math.pi))

    def _circle(self, dt):
        est, c, r = self.est, self.circle, self.p["CIRCLE_RADIUS"] / 100.0
        rate = math.radians(self.p["CIRCLE_RATE"])
        if r > 0:
            rate = math.copysign(min(abs(rate), self.speed() / r), rate)
        c.angle = wrap(c.angle + rate * dt)
        n, e = c.center[0] + r * math.cos(c.angle), c.center[1] + r * math.sin(c.angle)
        fwd, lat, thr = self._goto(n, e, self.hold_depth, dt, ff=(-r * rate * math.sin(c.angle),
                                                                   r * rate * math.cos(c.angle), 0.0))
        face = math.atan2(c.center[1] - est.e, c.center[0] - est.n) if r > 0.5 else wrap(c.angle - math.pi)
        self.yaw = YawTarget("heading", heading=face)
        return fwd, lat, thr, self._auto_yaw(dt)

    # ------------------------------------------------------------------ SURFTRAK (mode_surftrak.cpp)
    def _surftrak_capture(self, announce_wait: bool = False) -> None:
        rng = self.est.rangefinder(self.now)
        if rng is None or rng > self.p["SIM_DVL_MAXALT"]:
            if announce_wait:
                self.say("waiting for a rangefinder reading")
            return
        self.surftrak_target = rng
        self.say(f"rangefinder target is {rng:.2f} m")

    def _surftrak(self, dt: float, stick: float) -> float:
        """ALT_HOLD that keeps the altitude above the floor the DVL's range gave when the throttle was released."""
        est = self.est
        if self.pilot_climb_rate(stick) != 0.0:
            self.surftrak_target = None
            self._surftrak_pending = True
            return self._depth_hold(dt, stick)
        if self._surftrak_pending or self.surftrak_target is None:
            self._surftrak_pending = False
            was = self.surftrak_target
            self._surftrak_capture()
            if was is None and self.surftrak_target is None:
                return self._depth_hold(dt)
        rng = est.rangefinder(self.now)
        if self.surftrak_target is not None and rng is not None:
            self.hold_depth = max(est.d + rng - self.surftrak_target, 0.0)
        return self._depth_hold(dt)

    # ------------------------------------------------------------------ AUTO
    def item_target(self, item: MissionItem, origin) -> tuple[float, float, float]:
        n, e = origin.to_ne(item.x / 1e7, item.y / 1e7)
        if item.frame in (mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_INT):
            depth = origin.alt - item.z
        elif item.frame in (mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT, mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT):
            rng = self.est.rangefinder(self.now)
            depth = self.est.d + rng - item.z if rng is not None else self.est.d
        else:
            depth = -item.z
        return n, e, max(depth, 0.0)

    def _auto(self, now, dt):
        est = self.est
        while self.mission_seq < len(self.mission) and self.mission[self.mission_seq].command == DO_CHANGE_SPEED:
            item = self.mission[self.mission_seq]
            if item.param2 > 0:
                self.wp_speed = item.param2
            self._advance()
        if self.mission_seq >= len(self.mission):
            fwd, lat, thr = self._goto(*self._last_hold(), dt)
            return fwd, lat, thr, self._heading_hold(0.0, dt)
        item = self.mission[self.mission_seq]
        if item.command not in NAV_COMMANDS:
            if item.command == mavlink.MAV_CMD_DO_CHANGE_SPEED and math.isfinite(item.param2) and item.param2 > 0:
                self.wp_speed = item.param2  # as ArduSub: the horizontal speed of the legs after it
            self._advance()
            fwd, lat, thr = self._goto(est.n, est.e, est.d, dt)
            return fwd, lat, thr, self._heading_hold(0.0, dt)
        if item.command == NAV_RETURN_TO_LAUNCH:
            n, e, d = 0.0, 0.0, est.d
        else:
            n, e, d = self.item_target(item, self.origin)
        if item.x == 0 and item.y == 0:
            n, e = est.n, est.e
        dist = math.hypot(n - est.n, e - est.e)
        if item.command == NAV_LAND and dist <= self.p["WP_RADIUS_M"]:
            d = 0.0  # at the location: surface (ArduSub's do_surface)
        reached = dist <= self.p["WP_RADIUS_M"] and abs(d - est.d) <= AUTO_VERTICAL_TOL
        if item.command == NAV_LAND:
            reached = reached and est.d <= AUTO_VERTICAL_TOL
        if item.command in (NAV_LOITER_TIME, NAV_WAYPOINT) and reached:
            hold = item.param1
            if hold > 0:
                if self.loiter_until is None:
                    self.loiter_until = now + hold
                reached = now >= self.loiter_until
        elif item.command == NAV_LOITER_UNLIM:
            reached = False
        elif item.command == NAV_LOITER_TURNS and (reached or self._loiter_active):
            return self._loiter_turns(item, n, e, d, dt)
        if reached:
            self.events.append(Event("item_reached", seq=self.mission_seq))
            self._advance()
        if not self.yaw.commanded:  # WP_YAW_BEHAVIOR 1: face the next waypoint
            if dist > 2.0:
                self.yaw = YawTarget("heading", heading=math.atan2(e - est.e, n - est.n))
            elif self.yaw.mode != "hold":
                self.yaw = YawTarget("hold")
        fwd, lat, thr = self._goto(n, e, d, dt)
        return fwd, lat, thr, self._auto_yaw(dt)

    def _loiter_turns(self, item: MissionItem, n: float, e: float, d: float, dt: float):
        """NAV_LOITER_TURNS: circle the item's location param1 times at radius param3 (m), then go on."""
        r = max(abs(item.param3), 1.0)
        rate = min(math.radians(self.p["CIRCLE_RATE"]) or 0.35, self.speed() / r) * (-1 if item.param3 < 0 else 1)
        if not self._loiter_active:
            self._loiter_active = True
            self.circle = CircleState(center=(n, e), angle=math.atan2(self.est.e - e, self.est.n - n))
        self._loiter_turned += abs(rate) * dt
        if self._loiter_turned >= 2 * math.pi * max(item.param1, 0.0):
            self._loiter_turned, self._loiter_active = 0.0, False
            self.events.append(Event("item_reached", seq=self.mission_seq))
            self._advance()
        c = self.circle
        c.angle = wrap(c.angle + rate * dt)
        tn, te = c.center[0] + r * math.cos(c.angle), c.center[1] + r * math.sin(c.angle)
        fwd, lat, thr = self._goto(tn, te, d, dt, ff=(-r * rate * math.sin(c.angle), r * rate * math.cos(c.angle),
                                                      0.0))
        self.yaw = YawTarget("heading", heading=math.atan2(c.center[1] - self.est.e, c.center[0] - self.est.n))
        return fwd, lat, thr, self._auto_yaw(dt)

    def _advance(self) -> None:
        self.loiter_until = None
        self.mission_seq += 1
        if self.yaw.commanded:
            self.yaw = YawTarget("hold")  # a CONDITION_YAW lasts until the next waypoint
        if self.mission_seq >= len(self.mission):
            self._final = (self.est.n, self.est.e, self.est.d)
            self.say("Mission complete, holding position")

    def _last_hold(self):
        if self._final is None:
            self._final = (self.est.n, self.est.e, self.est.d)
        return self._final
