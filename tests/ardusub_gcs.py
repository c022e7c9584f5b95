"""An autotest-style ground station for tests/test_ardusub_conformance.py: the primitives of ArduPilot's
`Tools/autotest/vehicle_test_suite.py` that `ardusub.py` uses (set_rc, change_mode, arm_vehicle, wait_altitude,
wait_heading, wait_distance, wait_location, wait_waypoint, ...), over MAVLink, on vehicle time.

Two clocks. Against the murk simulator the suite starts (`--lockstep`), time moves only when the station steps it,
100 ms at a time, with a heartbeat every vehicle second and the RC override on every step: deterministic and as
fast as the CPU allows. Against any other endpoint (`--connect`: ArduSub SITL, a bench vehicle) a thread sends the
heartbeat at 1 Hz and the RC override at 10 Hz of wall time and the station reads vehicle time from the
vehicle's time_boot_ms, as the autotest's get_sim_time does.

Pilot input is RC_CHANNELS_OVERRIDE from the ground station's sysid (ArduSub: channels 3 throttle, 4 yaw,
5 forward, 6 lateral); the autotest drives SITL's RC input instead. ArduSub counts an RC override as a GCS
heartbeat, so `set_heartbeat_rate(0)` stops the overrides too.
"""

from __future__ import annotations

import math
import os
import threading
import time
from dataclasses import dataclass

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

LOCKSTEP = mavlink.MAV_CMD_USER_1
STEP_MS = 100.0
MODES = {"STABILIZE": 0, "ACRO": 1, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "CIRCLE": 7, "SURFACE": 9,
         "POSHOLD": 16, "MANUAL": 19, "MOTOR_DETECT": 20, "SURFTRAK": 21}
MODE_NAMES = {v: k for k, v in MODES.items()}
EKF_HAPPY = (mavlink.EKF_ATTITUDE | mavlink.EKF_VELOCITY_HORIZ | mavlink.EKF_VELOCITY_VERT
             | mavlink.EKF_POS_HORIZ_REL | mavlink.EKF_PRED_POS_HORIZ_REL)
EARTH_RADIUS = 6378137.0


class NotAchievedException(AssertionError):
    """What the autotest raises when a wait times out or a check fails."""


@dataclass
class Location:
    lat: float  # degrees
    lng: float
    alt: float  # m (AMSL from GLOBAL_POSITION_INT)


def get_distance(a: Location, b: Location) -> float:
    """Horizontal distance, m (the autotest's get_distance: flat earth)."""
    dlat = math.radians(b.lat - a.lat)
    dlng = math.radians(b.lng - a.lng) * math.cos(math.radians(a.lat))
    return EARTH_RADIUS * math.hypot(dlat, dlng)


def get_bearing(a: Location, b: Location) -> float:
    """Bearing a -> b, degrees 0..360."""
    dlat = math.radians(b.lat - a.lat)
    dlng = math.radians(b.lng - a.lng) * math.cos(math.radians(a.lat))
    return math.degrees(math.atan2(dlng, dlat)) % 360.0


def offset_location_ne(loc: Location, n: float, e: float) -> Location:
    lat = loc.lat + math.degrees(n / EARTH_RADIUS)
    lng = loc.lng + math.degrees(e / (EARTH_RADIUS * math.cos(math.radians(loc.lat))))
    return Location(lat, lng, loc.alt)


def heading_error(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


class GroundStation:
    def __init__(self, connection: str, lockstep: bool, sysid: int = 255, compid: int = 190):
        self.lockstep = lockstep
        self.conn = mavutil.mavlink_connection(connection, source_system=sysid, source_component=compid,
                                               dialect="ardupilotmega", autoreconnect=True)
        self.sysid = sysid
        self.target = 1
        self.latest: dict[str, mavlink.MAVLink_message] = {}
        self.texts: list[tuple[float, str]] = []
        self.rc = [65535] * 8  # channels 1..8; 65535: not overridden
        self.heartbeat_hz = 1.0
        self._send_lock = threading.Lock()
        self._t = 0.0  # vehicle s: the lockstep time we stepped to, or the vehicle's last time_boot_ms
        self._step_seq = 0
        self._last_hb = -math.inf
        self._running = True
        self.changed_params: dict[str, float] = {}  # first value of each parameter set, to restore
        hb = self.conn.wait_heartbeat(timeout=30)
        if hb is None:
            raise NotAchievedException(f"no heartbeat from {connection}")
        self.target = hb.get_srcSystem()
        if not lockstep:
            threading.Thread(target=self._wall_keepalive, daemon=True).start()
        self.set_rc_default()
        self.delay_sim_time(1.0)

    # ------------------------------------------------------------------ plumbing
    def close(self) -> None:
        self._running = False
        self.conn.close()

    def send(self, msg) -> None:
        with self._send_lock:
            self.conn.mav.send(msg)

    def _keepalive_frames(self) -> None:
        if self.heartbeat_hz > 0:
            self.send(mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                                        0, 3))

    def _rc_frame(self) -> None:
        if self.heartbeat_hz > 0:
            self.send(mavlink.MAVLink_rc_channels_override_message(self.target, 1, *self.rc))

    def _wall_keepalive(self) -> None:
        n = 0
        while self._running:
            if n % 10 == 0:
                self._keepalive_frames()
            self._rc_frame()
            n += 1
            time.sleep(0.1)

    def _take(self, msg) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA" or msg.get_srcSystem() != self.target:
            return
        if kind == "COMMAND_ACK" and msg.command == LOCKSTEP:
            return
        self.latest[kind] = msg
        boot_ms = getattr(msg, "time_boot_ms", None)
        if not self.lockstep and boot_ms and msg.get_srcComponent() == 1:
            self._t = max(self._t, boot_ms / 1000.0)
        if kind == "STATUSTEXT":
            self.texts.append((self._t, msg.text))

    def pump(self) -> None:
        """Let one slice of vehicle time pass (a lockstep step, or up to 50 ms of wall time) and take in what came."""
        if not self.lockstep:
            deadline = time.monotonic() + 0.05
            while time.monotonic() < deadline:
                m = self.conn.recv_match(blocking=True, timeout=0.01)
                if m is not None:
                    self._take(m)
            return
        if self._t - self._last_hb >= 1.0 / max(self.heartbeat_hz, 1e-9) - 1e-9 and self.heartbeat_hz > 0:
            self._keepalive_frames()
            self._last_hb = self._t
        self._rc_frame()
        self._step_seq += 1
        seq = self._step_seq
        self.send(mavlink.MAVLink_command_long_message(self.target, 1, LOCKSTEP, 0, STEP_MS, seq, 0, 0, 0, 0, 0))
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline:
            m = self.conn.recv_match(blocking=True, timeout=1.0)
            if m is None:
                continue
            if m.get_type() == "COMMAND_ACK" and m.command == LOCKSTEP and m.result_param2 == seq:
                self._t += STEP_MS / 1000.0
                return
            self._take(m)
        raise NotAchievedException("the simulator did not acknowledge a lockstep step")

    def sim_time(self) -> float:
        return self._t

    def delay_sim_time(self, seconds: float, reason: str = "") -> None:
        end = self._t + seconds
        while self._t < end - 1e-9:
            self.pump()

    def wait(self, check, timeout: float, what: str) -> None:
        """Pump until check() is true; NotAchievedException after `timeout` vehicle seconds."""
        end = self._t + timeout
        while True:
            if check():
                return
            if self._t > end:
                raise NotAchievedException(f"{what} not achieved within {timeout:g} s")
            self.pump()

    def wait_and_maintain(self, ok, minimum_duration: float, timeout: float, what: str) -> None:
        """The autotest's wait_and_maintain: ok() must hold for minimum_duration s, within timeout s."""
        end = self._t + timeout
        since = None
        while True:
            if ok():
                since = self._t if since is None else since
                if self._t - since >= minimum_duration:
                    return
            else:
                since = None
            if self._t > end:
                raise NotAchievedException(f"{what} not achieved (and held {minimum_duration:g} s) within "
                                           f"{timeout:g} s")
            self.pump()

    def message(self, kind: str, timeout: float = 10.0):
        """The latest message of a kind, waiting for a first one (assert_receive_message)."""
        self.wait(lambda: kind in self.latest, timeout, f"a {kind}")
        return self.latest[kind]

    # ------------------------------------------------------------------ pilot input and heartbeats
    def set_rc(self, channel: int, pwm: int) -> None:
        self.rc[channel - 1] = pwm

    def set_rc_default(self) -> None:
        self.rc = [65535, 65535, 1500, 1500, 1500, 1500, 65535, 65535]

    def set_heartbeat_rate(self, hz: float) -> None:
        self.heartbeat_hz = hz

    # ------------------------------------------------------------------ parameters and messages
    def get_parameter(self, name: str, timeout: float = 5.0) -> float | None:
        for _ in range(5):
            self.latest.pop("PARAM_VALUE", None)
            self.send(mavlink.MAVLink_param_request_read_message(self.target, 1, name.encode(), -1))
            try:
                self.wait(lambda: "PARAM_VALUE" in self.latest and self.latest["PARAM_VALUE"].param_id == name,
                          timeout / 5, f"PARAM_VALUE {name}")
                return float(self.latest["PARAM_VALUE"].param_value)
            except NotAchievedException:
                continue
        return None

    def has_parameter(self, name: str) -> bool:
        return self.get_parameter(name) is not None

    def set_parameter(self, name: str, value: float, epsilon: float = 1e-4) -> None:
        if name not in self.changed_params:
            old = self.get_parameter(name)
            if old is None:
                raise NotAchievedException(f"the vehicle has no parameter {name}")
            self.changed_params[name] = old
        for _ in range(5):
            self.send(mavlink.MAVLink_param_set_message(self.target, 1, name.encode(), value,
                                                        mavlink.MAV_PARAM_TYPE_REAL32))
            got = self.get_parameter(name)
            if got is not None and abs(got - value) <= epsilon * max(1.0, abs(value)):
                return
        raise NotAchievedException(f"{name} not set to {value}")

    def set_parameters(self, values: dict[str, float]) -> None:
        for k, v in values.items():
            self.set_parameter(k, v)

    def restore_parameters(self) -> None:
        for name, value in self.changed_params.items():
            try:
                self.set_parameter(name, value)
            except NotAchievedException:
                pass

    def set_message_rate_hz(self, kind: str, hz: float) -> None:
        self.run_cmd(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, getattr(mavlink, f"MAVLINK_MSG_ID_{kind}"), 1e6 / hz)

    # ------------------------------------------------------------------ commands, modes, arming
    def run_cmd(self, cmd: int, p1=0.0, p2=0.0, p3=0.0, p4=0.0, p5=0.0, p6=0.0, p7=0.0,
                want_result=mavlink.MAV_RESULT_ACCEPTED, timeout: float = 10.0) -> int:
        return self._command(mavlink.MAVLink_command_long_message(self.target, 1, cmd, 0, p1, p2, p3, p4, p5, p6,
                                                                  p7), cmd, want_result, timeout)

    def run_cmd_int(self, cmd: int, p1=0.0, p2=0.0, p3=0.0, p4=0.0, x=0, y=0, z=0.0,
                    frame=mavlink.MAV_FRAME_GLOBAL_INT, want_result=mavlink.MAV_RESULT_ACCEPTED,
                    timeout: float = 10.0) -> int:
        return self._command(mavlink.MAVLink_command_int_message(self.target, 1, frame, cmd, 0, 0, p1, p2, p3, p4,
                                                                 int(x), int(y), z), cmd, want_result, timeout)

    def _command(self, msg, cmd: int, want_result, timeout: float) -> int:
        self.latest.pop("COMMAND_ACK", None)
        self.send(msg)
        self.wait(lambda: "COMMAND_ACK" in self.latest and self.latest["COMMAND_ACK"].command == cmd, timeout,
                  f"COMMAND_ACK of {cmd}")
        result = self.latest["COMMAND_ACK"].result
        if want_result is not None and result != want_result:
            raise NotAchievedException(f"command {cmd}: result {result}, wanted {want_result}")
        return result

    @property
    def mode(self) -> str:
        hb = self.message("HEARTBEAT")
        return MODE_NAMES.get(hb.custom_mode, str(hb.custom_mode))

    def armed(self) -> bool:
        return bool(self.message("HEARTBEAT").base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    def change_mode(self, mode, timeout: float = 60.0) -> None:
        number = mode if isinstance(mode, int) else MODES[mode]
        end = self._t + timeout
        while self.message("HEARTBEAT").custom_mode != number:
            if self._t > end:
                raise NotAchievedException(f"mode {mode} not entered within {timeout:g} s")
            self.send(mavlink.MAVLink_set_mode_message(self.target, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                                       number))
            self.delay_sim_time(1.0)

    def wait_mode(self, mode: str, timeout: float = 60.0) -> None:
        self.wait(lambda: self.message("HEARTBEAT").custom_mode == MODES[mode], timeout, f"mode {mode}")

    def assert_mode(self, mode: str) -> None:
        self.delay_sim_time(0.5)
        if self.mode != mode:
            raise NotAchievedException(f"mode is {self.mode}, wanted {mode}")

    def wait_ready_to_arm(self, timeout: float = 120.0) -> None:
        """EKF flags happy (wait_ekf_happy) and the pre-arm checks passing (SYS_STATUS), as the autotest waits."""
        def ready() -> bool:
            ekf, status = self.latest.get("EKF_STATUS_REPORT"), self.latest.get("SYS_STATUS")
            if ekf is None or status is None or (ekf.flags & EKF_HAPPY) != EKF_HAPPY:
                return False
            bit = mavlink.MAV_SYS_STATUS_PREARM_CHECK
            return not status.onboard_control_sensors_enabled & bit or bool(status.onboard_control_sensors_health
                                                                               & bit)
        self.wait(ready, timeout, "ready to arm")

    def arm_vehicle(self, timeout: float = 20.0) -> None:
        self.run_cmd(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        self.wait(self.armed, timeout, "armed")

    def disarm_vehicle(self, force: bool = False, timeout: float = 20.0) -> None:
        self.run_cmd(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196 if force else 0)
        self.wait(lambda: not self.armed(), timeout, "disarmed")

    # ------------------------------------------------------------------ where the vehicle is
    def location(self) -> Location:
        return self.location_of(self.message("GLOBAL_POSITION_INT"))

    @staticmethod
    def location_of(m) -> Location:
        """A GLOBAL_POSITION_INT as a Location."""
        return Location(m.lat / 1e7, m.lon / 1e7, m.alt / 1000.0)

    def get_altitude(self, relative: bool = False) -> float:
        m = self.message("GLOBAL_POSITION_INT")
        return (m.relative_alt if relative else m.alt) / 1000.0

    def get_heading(self) -> float:
        return float(self.message("VFR_HUD").heading)

    def wait_altitude(self, altitude_min: float, altitude_max: float, relative: bool = False,
                      timeout: float = 30.0, minimum_duration: float = 0.0) -> None:
        self.wait_and_maintain(lambda: altitude_min <= self.get_altitude(relative) <= altitude_max,
                               minimum_duration, timeout, f"altitude in [{altitude_min:g}, {altitude_max:g}]")

    def watch_altitude_maintained(self, delta: float = 0.3, timeout: float = 5.0) -> None:
        """ardusub.py: VFR_HUD.alt stays within delta of where it was for timeout s."""
        previous = self.message("VFR_HUD").alt
        end = self._t + timeout
        while self._t <= end:
            alt = self.message("VFR_HUD").alt
            if abs(alt - previous) > delta:
                raise NotAchievedException(f"Altitude not maintained: want {previous:.2f} (+/- {delta:.2f}) "
                                           f"got={alt:.2f}")
            self.pump()

    def wait_heading(self, heading: float, accuracy: float = 5.0, timeout: float = 30.0,
                     minimum_duration: float = 0.0) -> None:
        self.wait_and_maintain(lambda: heading_error(self.get_heading(), heading) <= accuracy, minimum_duration,
                               timeout, f"heading {heading:g} (+/- {accuracy:g})")

    def reach_heading_manual(self, heading: float, turn_right: bool = True) -> None:
        """vehicle_test_suite.reach_heading_manual: yaw on the stick until the heading is reached."""
        self.set_rc(4, 1580 if turn_right else 1420)
        self.wait_heading(heading, accuracy=5, timeout=60)
        self.set_rc(4, 1500)

    def wait_distance(self, distance: float, accuracy: float = 2.0, timeout: float = 30.0) -> None:
        start = self.location()
        self.wait_and_maintain(lambda: abs(get_distance(start, self.location()) - distance) <= accuracy, 0.0,
                               timeout, f"distance {distance:g} m (+/- {accuracy:g})")

    def wait_groundspeed(self, speed_min: float, speed_max: float, minimum_duration: float = 0.0,
                         timeout: float = 30.0) -> None:
        self.wait_and_maintain(lambda: speed_min <= self.message("VFR_HUD").groundspeed <= speed_max,
                               minimum_duration, timeout, f"groundspeed in [{speed_min:g}, {speed_max:g}]")

    def wait_location(self, loc: Location, accuracy: float = 5.0, timeout: float = 30.0,
                      height_accuracy: float = -1.0, minimum_duration: float = 0.0) -> None:
        def there() -> bool:
            here = self.location()
            ok = get_distance(loc, here) <= accuracy
            return ok and (height_accuracy < 0 or abs(here.alt - loc.alt) <= height_accuracy)
        self.wait_and_maintain(there, minimum_duration, timeout, f"location within {accuracy:g} m")

    def wait_distance_to_local_position(self, pos, distance_min: float, distance_max: float,
                                        timeout: float = 30.0) -> None:
        def dist() -> float:
            m = self.message("LOCAL_POSITION_NED")
            return math.dist((m.x, m.y, m.z), pos)
        self.wait(lambda: distance_min <= dist() <= distance_max, timeout,
                  f"distance to {tuple(round(p, 1) for p in pos)} in [{distance_min:g}, {distance_max:g}] m")

    def wait_statustext(self, text: str, timeout: float = 20.0) -> None:
        since = len(self.texts)
        self.wait(lambda: any(text in t for _, t in self.texts[since:]), timeout, f"STATUSTEXT {text!r}")

    # ------------------------------------------------------------------ missions
    def home(self) -> Location:
        self.send(mavlink.MAVLink_command_long_message(self.target, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                                                       mavlink.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0))
        m = self.message("HOME_POSITION")
        return Location(m.latitude / 1e7, m.longitude / 1e7, m.altitude / 1000.0)

    def upload_mission(self, items: list) -> None:
        """items: MISSION_ITEM_INT fields (seq, frame, command, p1..p4, x, y, z) from item 0 (home)."""
        msgs = [mavlink.MAVLink_mission_item_int_message(self.target, 1, seq, frame, cmd, 0, 1, p1, p2, p3, p4,
                                                         int(x), int(y), z, 0)
                for seq, (frame, cmd, p1, p2, p3, p4, x, y, z) in enumerate(items)]
        self.latest.pop("MISSION_ACK", None)
        self.send(mavlink.MAVLink_mission_count_message(self.target, 1, len(msgs), 0))
        sent_for = set()
        end = self._t + 60.0
        while True:
            ack = self.latest.get("MISSION_ACK")
            if ack is not None:
                if ack.type != mavlink.MAV_MISSION_ACCEPTED:
                    raise NotAchievedException(f"mission refused: MAV_MISSION_RESULT {ack.type}")
                return
            for kind in ("MISSION_REQUEST", "MISSION_REQUEST_INT"):
                req = self.latest.pop(kind, None)
                if req is not None and 0 <= req.seq < len(msgs):
                    self.send(msgs[req.seq])
                    sent_for.add(req.seq)
            if self._t > end:
                raise NotAchievedException("mission upload timed out")
            self.pump()

    def upload_simple_relhome_mission(self, items: list[tuple]) -> None:
        """vehicle_test_suite: (command, north m, east m, alt m) relative to home, frame GLOBAL_RELATIVE_ALT."""
        home = self.home()
        rows = [(mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_CMD_NAV_WAYPOINT, 0, 0, 0, 0, round(home.lat * 1e7),
                 round(home.lng * 1e7), home.alt)]
        for cmd, n, e, alt in items:
            loc = offset_location_ne(home, n, e)
            rows.append((mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, cmd, 0, 0, 0, 0, round(loc.lat * 1e7),
                         round(loc.lng * 1e7), alt))
        self.upload_mission(rows)

    def waypoint_current(self) -> int:
        return self.message("MISSION_CURRENT").seq

    def wait_current_waypoint(self, wpnum: int, timeout: float = 60.0) -> None:
        self.wait(lambda: self.waypoint_current() == wpnum, timeout, f"current waypoint {wpnum}")

    def wait_waypoint(self, wpnum_start: int, wpnum_end: int, max_dist: float = 2.0, timeout: float = 400.0) -> None:
        """vehicle_test_suite.wait_waypoint: the mission reaches wpnum_end, and NAV_CONTROLLER_OUTPUT's wp_dist drops
        under max_dist there, staying in AUTO; timeout per waypoint."""
        current = self.waypoint_current()
        tstart = self._t
        while True:
            seq = self.waypoint_current()
            wp_dist = self.message("NAV_CONTROLLER_OUTPUT").wp_dist
            if self.mode != "AUTO":
                raise NotAchievedException(f"exited AUTO mode (now {self.mode})")
            if seq > current:
                current, tstart = seq, self._t
            if current == wpnum_end and wp_dist < max_dist:
                return
            if self._t - tstart > timeout:
                raise NotAchievedException(f"timed out waiting for waypoint {wpnum_end} (at {current}, wp_dist "
                                           f"{wp_dist})")
            self.pump()

    def send_do_reposition(self, loc: Location, frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT) -> None:
        self.run_cmd_int(mavlink.MAV_CMD_DO_REPOSITION, -1, 0, 0, 0, round(loc.lat * 1e7), round(loc.lng * 1e7),
                         loc.alt, frame=frame)
