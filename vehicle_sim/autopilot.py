"""The autopilot: flight modes, pilot input, arming, failsafes and mission progress, as ArduSub 4.x does them.

It knows nothing of sockets: `gcs_mavlink.py` calls its methods for what arrives on the wire, and it leaves
`Event`s (status texts, waypoint reached) for the telemetry to send. Every 50 Hz physics step `update` turns the
mode, the pilot input and the targets into normalised axis demands for the motor mixer (thrusters.mix).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from .ap_estimate import ApEstimate, wrap
from .controllers import DepthController, HeadingController, HorizontalController, clamp
from .geodesy import Origin
from .params import Params

MODE_NAMES = dict(mavutil.mode_mapping_sub)  # ArduSub's custom_mode numbers, as pymavlink knows them
MODES = {name: number for number, name in MODE_NAMES.items()}
NEEDS_POSITION = {"AUTO", "GUIDED", "POSHOLD", "CIRCLE"}
SUPPORTED = {"STABILIZE", "ACRO", "ALT_HOLD", "AUTO", "GUIDED", "SURFACE", "POSHOLD", "MANUAL"}
GUIDED_VEL_TIMEOUT = 3.0  # s, ArduSub's guided velocity-target timeout
STICK_DEADZONE = 0.05  # normalised
FORCE_ARM_MAGIC = 2989
SEV_CRITICAL, SEV_WARNING, SEV_INFO = 2, 4, 6
NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TIME, NAV_LAND = 16, 17, 19, 21
NAV_COMMANDS = {NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TIME, NAV_LAND}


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
class Failsafes:
    gcs: bool = False
    pilot: bool = False
    leak: bool = False
    battery: bool = False

    def any(self) -> bool:
        return self.gcs or self.pilot or self.leak or self.battery


@dataclass
class GuidedTarget:
    pos: tuple[float, float, float] | None = None  # NED m
    vel: tuple[float, float, float] | None = None  # NED m/s
    yaw: float | None = None  # rad
    yaw_rate: float | None = None  # rad/s
    vel_time: float = -math.inf  # when the last velocity target came


class Autopilot:
    def __init__(self, params: Params, estimate: ApEstimate, origin: Origin):
        self.p = params
        self.est = estimate
        self.origin = origin
        self._final: tuple[float, float, float] | None = None
        self.mode = "MANUAL"
        self.armed = False
        self.fs = Failsafes()
        self.pilot = PilotInput()
        self.events: list[Event] = []
        self.last_gcs_heartbeat = -math.inf
        self.gcs_seen = False
        self.last_pilot_input = 0.0  # ArduSub starts the pilot-input clock at boot
        self.depth_ctl = DepthController()
        self.heading_ctl = HeadingController()
        self.horiz_ctl = HorizontalController()
        self.hold_depth: float | None = None
        self.hold_heading: float | None = None
        self.hold_pos: tuple[float, float] | None = None
        self.guided = GuidedTarget()
        self.mission: list[MissionItem] = []
        self.mission_seq = 0
        self.loiter_until: float | None = None
        self.wp_speed: float | None = None  # DO_CHANGE_SPEED, m/s
        self.leak = False
        self.battery_volts = 16.0
        self.now = 0.0

    # ------------------------------------------------------------------ helpers
    def say(self, text: str, severity: int = SEV_INFO) -> None:
        self.events.append(Event("statustext", text=text, severity=severity))

    def speed(self) -> float:
        return self.wp_speed if self.wp_speed else self.p["WPNAV_SPEED"] / 100.0

    def base_mode(self) -> int:
        bm = (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
              | mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED)
        if self.armed:
            bm |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        if self.mode in ("AUTO", "GUIDED", "CIRCLE", "POSHOLD"):
            bm |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
        return bm

    def system_status(self) -> int:
        if self.fs.any():
            return mavlink.MAV_STATE_CRITICAL
        return mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY

    # ------------------------------------------------------------------ arming
    def arm(self, arm: bool, force: bool) -> tuple[bool, str | None]:
        """Returns (accepted, pre-arm failure text)."""
        if not arm:
            if self.armed:
                self._disarm("Disarming motors")
            return True, None
        if self.armed:
            return True, None
        if not force and self.p["ARMING_CHECK"]:
            reason = self._prearm_failure()
            if reason:
                self.say(f"PreArm: {reason}", SEV_CRITICAL)
                return False, reason
        self.armed = True
        self._capture_holds()
        self.horiz_ctl.reset()
        self.events.append(Event("armed"))
        self.say("Arming motors")
        return True, None

    def _prearm_failure(self) -> str | None:
        if self.leak:
            return "Leak Detected"
        if self.battery_volts < self.p["BATT_LOW_VOLT"]:
            return f"Battery below minimum arming voltage ({self.battery_volts:.1f} V)"
        if self.mode in NEEDS_POSITION and not self.est.has_position(self.now):
            return "Need Position Estimate"
        return None

    def _disarm(self, why: str) -> None:
        self.armed = False
        self.events.append(Event("armed"))
        self.say(why, SEV_WARNING if why != "Disarming motors" else SEV_INFO)

    # ------------------------------------------------------------------ modes
    def set_mode(self, number: int) -> tuple[bool, str | None]:
        name = MODE_NAMES.get(number)
        if name is None or name not in SUPPORTED:
            text = f"Mode change failed: {name or number} not supported"
            self.say(text, SEV_WARNING)
            return False, text
        if name in NEEDS_POSITION and not self.est.has_position(self.now):
            text = f"Mode change failed: {name} requires position"
            self.say(text, SEV_WARNING)
            return False, text
        if name == "AUTO" and not any(it.command in NAV_COMMANDS for it in self.mission[1:]):
            text = "Mode change failed: AUTO requires a mission"
            self.say(text, SEV_WARNING)
            return False, text
        self._enter(name)
        return True, None

    def _enter(self, name: str) -> None:
        if name == self.mode:
            return
        self.mode = name
        self._capture_holds()
        self.horiz_ctl.reset()
        if name == "GUIDED":
            self.guided = GuidedTarget(pos=(self.est.n, self.est.e, self.est.d), yaw=self.est.psi)
        if name == "AUTO":
            if self.mission_seq < 1 or self.mission_seq >= len(self.mission):
                self.mission_seq = 1
            self.loiter_until = None
            self.events.append(Event("statustext", text=f"Mission: {self.mission_seq} WP", severity=SEV_INFO))
        self.events.append(Event("mode"))

    def _capture_holds(self) -> None:
        self.hold_depth = self.est.d
        self.hold_heading = self.est.psi
        self.hold_pos = (self.est.n, self.est.e)

    # ------------------------------------------------------------------ inputs from the wire
    def gcs_heartbeat(self, now: float) -> None:
        self.last_gcs_heartbeat = now
        self.gcs_seen = True

    def manual_control(self, now: float, x: int, y: int, z: int, r: int) -> None:
        gain = self.p["JS_GAIN_DEFAULT"]
        self.pilot = PilotInput(throttle=1500.0 + 0.8 * gain * (z - 500), yaw=1500.0 + 0.4 * gain * r,
                                forward=1500.0 + 0.4 * gain * x, lateral=1500.0 + 0.4 * gain * y)
        self.last_pilot_input = now
        self.gcs_heartbeat(now)  # MANUAL_CONTROL from the GCS counts as a GCS heartbeat, as in ArduPilot

    def rc_override(self, now: float, chans: list[int]) -> None:
        """RC_CHANNELS_OVERRIDE channels 1..8 (0 / 65535: not overridden)."""
        def pick(idx: int, old: float) -> float:
            v = chans[idx]
            return float(v) if 800 <= v <= 2200 else old

        self.pilot = PilotInput(throttle=pick(2, self.pilot.throttle), yaw=pick(3, self.pilot.yaw),
                                forward=pick(4, self.pilot.forward), lateral=pick(5, self.pilot.lateral))
        self.last_pilot_input = now
        self.gcs_heartbeat(now)

    def guided_target(self, now: float, pos, vel, yaw, yaw_rate) -> bool:
        if self.mode != "GUIDED":
            return False
        t = self.guided
        if pos is not None:
            t.pos = pos
        if vel is not None:
            t.vel = vel
            t.vel_time = now
        elif pos is not None:
            t.vel = None
        if yaw is not None:
            t.yaw, t.yaw_rate = yaw, None
        elif yaw_rate is not None:
            t.yaw_rate = yaw_rate
        return True

    def depth_target(self, depth: float) -> bool:
        if self.mode == "ALT_HOLD":
            self.hold_depth = depth
            return True
        if self.mode == "GUIDED":
            pos = self.guided.pos or (self.est.n, self.est.e, depth)
            self.guided.pos = (pos[0], pos[1], depth)
            return True
        return False

    def condition_yaw(self, angle_deg: float, relative: bool, direction: float) -> None:
        if relative:
            target = self.est.psi + math.radians(angle_deg) * (-1.0 if direction < 0 else 1.0)
        else:
            target = math.radians(angle_deg)
        target = wrap(target)
        if self.mode == "GUIDED":
            self.guided.yaw, self.guided.yaw_rate = target, None
        self.hold_heading = target

    # ------------------------------------------------------------------ failsafes
    def check_failsafes(self, now: float, leak: bool, volts: float) -> None:
        p = self.p
        self.leak, self.battery_volts = leak, volts
        # GCS heartbeat: armed only, only once a GCS was seen
        gcs_lost = (p["FS_GCS_ENABLE"] > 0 and self.armed and self.gcs_seen
                    and now - self.last_gcs_heartbeat > p["FS_GCS_TIMEOUT"])
        if gcs_lost and not self.fs.gcs:
            self.fs.gcs = True
            self.say("GCS Failsafe", SEV_CRITICAL)
            action = int(p["FS_GCS_ENABLE"])
            if action == 2:
                self._disarm("GCS Failsafe: disarming")
            elif action == 3:
                self._enter("ALT_HOLD")
            elif action == 4:
                self._enter("SURFACE")
        elif not gcs_lost and self.fs.gcs and now - self.last_gcs_heartbeat <= p["FS_GCS_TIMEOUT"]:
            self.fs.gcs = False
            self.say("GCS Failsafe Cleared")
        elif not self.armed and self.fs.gcs and now - self.last_gcs_heartbeat <= p["FS_GCS_TIMEOUT"]:
            self.fs.gcs = False
        # pilot input: every mode, armed or not (ArduSub latches it even while disarmed)
        pilot_lost = p["FS_PILOT_INPUT"] > 0 and now - self.last_pilot_input > p["FS_PILOT_TIMEOUT"]
        if pilot_lost and not self.fs.pilot:
            self.fs.pilot = True
            self.pilot = PilotInput()  # neutral
            self.say("Lost manual control", SEV_CRITICAL)
            if int(p["FS_PILOT_INPUT"]) == 2 and self.armed:
                self._disarm("Pilot input failsafe: disarming")
        elif not pilot_lost and self.fs.pilot:
            self.fs.pilot = False
        # leak
        if leak and p["FS_LEAK_ENABLE"] > 0 and not self.fs.leak:
            self.fs.leak = True
            self.say("Leak Detected", SEV_CRITICAL)
            if int(p["FS_LEAK_ENABLE"]) == 2 and self.armed:
                self._enter("SURFACE")
        elif not leak and self.fs.leak:
            self.fs.leak = False
        # battery
        low = p["FS_BATT_ENABLE"] > 0 and volts < p["BATT_LOW_VOLT"]
        if low and not self.fs.battery:
            self.fs.battery = True
            self.say(f"Battery failsafe: {volts:.1f} V", SEV_CRITICAL)
            action = int(p["FS_BATT_ENABLE"])
            if action == 2 and self.armed:
                self._disarm("Battery failsafe: disarming")
            elif action == 3 and self.armed:
                self._enter("SURFACE")
        elif not low and self.fs.battery:
            self.fs.battery = False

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
        if self.mode == "SURFACE":
            up = self.p["WPNAV_SPEED_UP"] / 100.0
            t = self.depth_ctl.throttle(0.0, est.d, est.vd, up, 0.0, dt, vd_ff=-up if est.d > 0.05 else 0.0)
            return fwd, lat, t, self._heading_hold(yaw, dt)
        if self.mode == "POSHOLD":
            return self._poshold(fwd, lat, thr, yaw, dt)
        if self.mode == "GUIDED":
            return self._guided(now, dt)
        if self.mode == "AUTO":
            return self._auto(now, dt)
        return 0.0, 0.0, 0.0, 0.0

    def _depth_hold(self, dt: float, stick: float = 0.0) -> float:
        est = self.est
        up, down = self.p["WPNAV_SPEED_UP"] / 100.0, self.p["WPNAV_SPEED_DN"] / 100.0
        if abs(stick) > STICK_DEADZONE:
            self.hold_depth = est.d
            vd = -stick / 0.5 * (up if stick > 0 else down)
            return self.depth_ctl.throttle(est.d, est.d, est.vd, up, down, dt, vd_ff=clamp(vd, -up, down))
        if self.hold_depth is None:
            self.hold_depth = est.d
        return self.depth_ctl.throttle(self.hold_depth, est.d, est.vd, up, down, dt)

    def _heading_hold(self, stick: float, dt: float) -> float:
        est = self.est
        if abs(stick) > STICK_DEADZONE:
            self.hold_heading = est.psi
            return self.heading_ctl.yaw(None, est.psi, est.r, dt, rate_ff=stick / 0.5 * 0.5)
        if self.hold_heading is None:
            self.hold_heading = est.psi
        return self.heading_ctl.yaw(self.hold_heading, est.psi, est.r, dt)

    def _goto(self, n: float, e: float, d: float, dt: float, ff=(0.0, 0.0), yaw_target=None,
              yaw_rate=None) -> tuple[float, float, float, float]:
        est = self.est
        vn, ve = self.horiz_ctl.velocity_for(n, e, est.n, est.e, self.speed(), ff)
        fwd, lat = self.horiz_ctl.demands(vn, ve, est.vn, est.ve, est.psi, dt)
        up, down = self.p["WPNAV_SPEED_UP"] / 100.0, self.p["WPNAV_SPEED_DN"] / 100.0
        thr = self.depth_ctl.throttle(d, est.d, est.vd, up, down, dt)
        if yaw_rate is not None:
            yaw = self.heading_ctl.yaw(None, est.psi, est.r, dt, rate_ff=yaw_rate)
        else:
            if yaw_target is not None:
                self.hold_heading = yaw_target
            yaw = self.heading_ctl.yaw(self.hold_heading, est.psi, est.r, dt)
        return fwd, lat, thr, yaw

    def _poshold(self, fwd, lat, thr, yaw, dt):
        est = self.est
        if abs(fwd) > STICK_DEADZONE or abs(lat) > STICK_DEADZONE or self.hold_pos is None:
            self.hold_pos = (est.n, est.e)
            self.horiz_ctl.reset()
            return fwd, lat, self._depth_hold(dt, thr), self._heading_hold(yaw, dt)
        if abs(thr) > STICK_DEADZONE:
            self.hold_depth = est.d
        out = self._goto(self.hold_pos[0], self.hold_pos[1], self.hold_depth, dt)
        return out[0], out[1], self._depth_hold(dt, thr), self._heading_hold(yaw, dt)

    def _guided(self, now, dt):
        t, est = self.guided, self.est
        if t.vel is not None and now - t.vel_time > GUIDED_VEL_TIMEOUT:
            # velocity target timed out: stop where we are
            t.vel = None
            t.pos = (est.n, est.e, t.pos[2] if t.pos else est.d)
        depth = t.pos[2] if t.pos else est.d
        if t.vel is not None and t.pos is None:
            vn, ve = t.vel[0], t.vel[1]
            fwd, lat = self.horiz_ctl.demands(vn, ve, est.vn, est.ve, est.psi, dt)
            up, down = self.p["WPNAV_SPEED_UP"] / 100.0, self.p["WPNAV_SPEED_DN"] / 100.0
            thr = self.depth_ctl.throttle(est.d, est.d, est.vd, up, down, dt, vd_ff=clamp(t.vel[2], -up, down))
            yaw = self._guided_yaw(dt)
            return fwd, lat, thr, yaw
        pos = t.pos or (est.n, est.e, depth)
        ff = (t.vel[0], t.vel[1]) if t.vel is not None else (0.0, 0.0)
        if t.vel is not None:
            # pos + vel target: the position moves with the velocity
            pos = (pos[0] + t.vel[0] * dt, pos[1] + t.vel[1] * dt, pos[2])
            t.pos = pos
        return self._goto(pos[0], pos[1], pos[2], dt, ff=ff, yaw_target=t.yaw, yaw_rate=t.yaw_rate)

    def _guided_yaw(self, dt):
        t, est = self.guided, self.est
        if t.yaw_rate is not None:
            return self.heading_ctl.yaw(None, est.psi, est.r, dt, rate_ff=t.yaw_rate)
        if t.yaw is not None:
            self.hold_heading = t.yaw
        return self.heading_ctl.yaw(self.hold_heading, est.psi, est.r, dt)

    # ------------------------------------------------------------------ AUTO
    def item_target(self, item: MissionItem, origin) -> tuple[float, float, float]:
        n, e = origin.to_ne(item.x / 1e7, item.y / 1e7)
        if item.frame in (mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_INT):
            depth = origin.alt - item.z
        else:
            depth = -item.z
        return n, e, max(depth, 0.0)

    def _auto(self, now, dt):
        est = self.est
        if self.mission_seq >= len(self.mission):
            return self._goto(*self._last_hold(), dt)
        item = self.mission[self.mission_seq]
        if item.command not in NAV_COMMANDS:
            if item.command == mavlink.MAV_CMD_DO_CHANGE_SPEED and math.isfinite(item.param2) and item.param2 > 0:
                self.wp_speed = item.param2  # as ArduSub: the horizontal speed of the legs after it
            self._advance()
            return self._goto(est.n, est.e, est.d, dt)
        n, e, d = self.item_target(item, self.origin)
        if item.x == 0 and item.y == 0:
            n, e = est.n, est.e
        if item.command == NAV_LAND:
            d = 0.0
        dist = math.hypot(n - est.n, e - est.e)
        reached = dist <= self.p["WPNAV_RADIUS"] / 100.0 and abs(d - est.d) <= 0.5
        if item.command == NAV_LOITER_TIME and reached:
            if self.loiter_until is None:
                self.loiter_until = now + item.param1
            reached = now >= self.loiter_until
        elif item.command == NAV_LOITER_UNLIM:
            reached = False
        if reached:
            self.events.append(Event("item_reached", seq=self.mission_seq))
            self._advance()
        yaw_target = math.atan2(e - est.e, n - est.n) if dist > 2.0 else None
        return self._goto(n, e, d, dt, yaw_target=yaw_target)

    def _advance(self) -> None:
        self.loiter_until = None
        self.mission_seq += 1
        if self.mission_seq >= len(self.mission):
            self._final = (self.est.n, self.est.e, self.est.d)
            self.say("Mission complete, holding position")

    def _last_hold(self):
        if self._final is None:
            self._final = (self.est.n, self.est.e, self.est.d)
        return self._final
