"""The mission executor: CONNECT -> PREFLIGHT -> ARM -> TASKS -> FINISH, a control tick at 1 Hz of vehicle time.

Every tick: drain what the link received (into the navigation filter and the log), build an Observation, call the
current task, turn its Command into MAVLink, record the step and the tick's latency. A task that overruns its tick
(wall time 1 s / speed-up) is a deadline miss: counted, logged, the vehicle gets neutral sticks. GUIDED targets are
sent shifted by the current (autopilot - filter) offset and re-sent every tick, so the vehicle arrives where our
estimate says although the autopilot closes its loop on drifting DVL dead reckoning.

Faults: the vehicle silent > LINK_SILENT_S -> task commands stop (heartbeats and neutral MANUAL_CONTROL go on), wait
for the link for safety.link_loss.timeout, then continue or abort; the vehicle reports a failsafe, changes mode
underneath us or disarms -> the task stops and the mission ends; geofence or max-depth breach -> surface; a task
raises -> neutral, traceback to the log, clean abort; Ctrl-C / SIGTERM -> the same safe stop. The log is always
finished. A mode murk did not set is the vehicle's own, an operator's or a stranger's (autonomy/mode_change.py):
an operator's is a hand-over (safety.pilot_override.action, yield by default): murk stops its task and sends
nothing more, the vehicle stays armed in the operator's mode.
"""

from __future__ import annotations

import contextlib
import math
import sys
import threading
import time
import traceback
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from .estimator import HISTORY_S, Estimator, EstimatorConfig
from .identity import IdentityRefused, check_identity, describe
from .lease import Lease, freeze_plan
from .link import Link, LinkError, Received, VehicleChange, result_name
from .logs import plan
from .logs.write import Recorder, stamp
from .mission import Mission, MissionError, auto_capacity_problem, check_targets
from .mode_change import (
    OPERATOR,
    SURFACE_COMPLETE_MODE,
    SURFACED,
    VEHICLE,
    Evidence,
    ModeChange,
    Verdict,
    handover_text,
    handover_warning,
    whose,
)
from .nav_feed import NavFeed
from .strangers import Change, StrangerWatch
from .streams import NEEDED as NEEDED_STREAMS
from .streams import StreamAnswer, StreamWatch, message_id
from .tasks import build_task
from .tasks.api import (
    Command,
    Leg,
    Observation,
    Task,
    TaskContext,
    TaskFailed,
    UsblReading,
    auto_layout,
)
from .tasks.jobs import JobRunner
from .tick_watchdog import TickInterrupted, TickOverrun, TickWatchdog
from .usbl_noise import LearnedUsblNoise
from .wire import NEUTRAL_STICKS, mode_name

TICK_S = 1.0
WP_SPEED_PARAMS = (("WPNAV_SPEED", 0.01), ("WP_SPD", 1.0))  # the vehicle's waypoint speed by name, to m/s (4.5, 4.7)
AXIS_RANGES = ((-1000, 1000), (-1000, 1000), (0, 1000), (-1000, 1000))
SURFACED_DEPTH = 0.3  # m
GROUND_PRESSURE_PARAM = "BARO2_GND_PRESS"  # Pa: the ground pressure of baro instance 2, SCALED_PRESSURE2's (Bar30)
PA_PER_HPA = 100.0
MAX_DEPTH_OFFSET_M = 5.0  # the autopilot's depth and murk's (both from the pressure sensor) may differ by this much
KILLED = "killed"  # stop_requested after a second signal: the finish skips its waits
LINK_SILENT_S = 3.0
VEHICLE_CHECK_TICKS = 2  # ticks a reopened connection may take to show whose vehicle answers (SYSTEM_TIME, 3 Hz)
RESTORE_GRACE_S = 4.0  # after the link comes back, the vehicle's pilot/GCS failsafes take a moment to clear
PREFLIGHT_TIMEOUT_S = 120.0
PREFLIGHT_SAY_S = 10.0  # vehicle s between the lines that say what preflight still waits for
EKF_HAS_POSITION = mavlink.EKF_POS_HORIZ_ABS | mavlink.EKF_POS_HORIZ_REL  # EKF_STATUS_REPORT: a horizontal position
FAILSAFE_PARAMS = ("FS_GCS_ENABLE", "FS_GCS_TIMEOUT", "FS_PILOT_INPUT", "FS_PILOT_TIMEOUT")  # read and logged
GCS_FS_NO_ACTION = (0, 1)  # ArduSub's FS_GCS_ENABLE: 0 off, 1 warn only (2 disarm, 3 depth hold, 4 surface)
PILOT_FS_NO_ACTION = (0, 1)  # FS_PILOT_INPUT: 0 off, 1 warn only (2 disarm)
FINISH_SURFACE_S = 90.0
TASK_CLOSE_WALL_S = 30.0  # wall s a task's close (a learner's save) or the jobs' stop may take in the finish
LATE_TICK_S = TICK_S  # vehicle s a tick may start after it was due before it counts as a deadline miss
PILOT_GAIN_NAME = "PilotGain"  # ArduSub's NAMED_VALUE_FLOAT of its live joystick gain (GCS_MAVLINK_Sub::send_info)
POSE_EVERY_S = 0.05  # vehicle s between the poses (`/nav/pose`, `/tf`) taken from the filter after its measurements
TRUTH_PREFERRED_S = 2.0  # vehicle s since the last SIM_STATE (truth with depth) during which SIMSTATE is not used
DIVERGED_GATED_FIXES = 10  # USBL fixes gated in a row at the end of a mission: the estimate has left them
UNREAD_WARN_BYTES = 32768  # unread at a tick before the log warns: ~10 vehicle s of ArduSub's default streams
VEHICLE_TEXTS_KEPT = 32  # the vehicle's last STATUSTEXTs kept for deciding whose a mode change is
_M = mavlink
SPEED_TYPE_GROUND = _M.SPEED_TYPE_GROUNDSPEED  # DO_CHANGE_SPEED param1 (ArduSub sets its horizontal WPNAV speed)
_IGNORE_VEL = _M.POSITION_TARGET_TYPEMASK_VX_IGNORE | _M.POSITION_TARGET_TYPEMASK_VY_IGNORE | \
    _M.POSITION_TARGET_TYPEMASK_VZ_IGNORE
_IGNORE_POS = _M.POSITION_TARGET_TYPEMASK_X_IGNORE | _M.POSITION_TARGET_TYPEMASK_Y_IGNORE | \
    _M.POSITION_TARGET_TYPEMASK_Z_IGNORE
_IGNORE_ACC = _M.POSITION_TARGET_TYPEMASK_AX_IGNORE | _M.POSITION_TARGET_TYPEMASK_AY_IGNORE | \
    _M.POSITION_TARGET_TYPEMASK_AZ_IGNORE
_IGNORE_YAW, _IGNORE_YAW_RATE = _M.POSITION_TARGET_TYPEMASK_YAW_IGNORE, _M.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
GUIDED_POS_MASK = _IGNORE_VEL | _IGNORE_ACC | _IGNORE_YAW | _IGNORE_YAW_RATE  # position only
GUIDED_POS_YAW_MASK = _IGNORE_VEL | _IGNORE_ACC | _IGNORE_YAW_RATE  # position and yaw
GUIDED_VEL_MASK = _IGNORE_POS | _IGNORE_ACC | _IGNORE_YAW | _IGNORE_YAW_RATE  # velocity only


class PreflightError(RuntimeError):
    """A problem that needs the vehicle (outside the geofence, no position): one line, exit 1."""


class Abort(RuntimeError):
    pass


class Yielded(RuntimeError):
    """The mission ends and the vehicle is left to the pilot who has its sticks: no SURFACE, no disarm."""


YIELDED = "yielded"  # how the outcome of a run that left the vehicle to a pilot begins
REFUSED = "refused"  # how the outcome of a run refused at connect (the wrong vehicle) begins
NEVER_CONNECTED = "never connected"  # how the outcome of a run that never heard the vehicle begins


class NeverConnected(RuntimeError):
    """No vehicle heartbeat within the connect timeout: nothing was sent but our heartbeats."""


@dataclass
class TickStats:
    latencies_ms: list[float] = field(default_factory=list)
    deadline_misses: int = 0
    ticks: int = 0
    unread_max: int | None = None  # the most bytes the vehicle had sent and murk not yet read, at a tick

    def percentile(self, q: float) -> float:
        return float(np.percentile(self.latencies_ms, q)) if self.latencies_ms else 0.0


class Executor:
    def __init__(self, mission: Mission, link: Link, recorder: Recorder, progress=None,
                 say: Callable[[str], None] | None = None, relay_commands: bool = False, station=None):
        """station: the relayed ground station (autonomy/gcs_udp.py's GcsUdp, --gcs-udp): `tell(text)` reaches it
        (murk's progress, a hand-over); with --gcs-udp-commands its `mode_requests` make a mode change an
        operator's."""
        self.m = mission
        self.link = link
        self.rec = recorder
        self.progress = progress  # callable(status dict) or None
        self.say = say or (lambda text: None)  # a line for the person running murk (murk run prints it)
        self.relay_commands = relay_commands  # a ground station's commands reach the vehicle (--gcs-udp-commands)
        self.station = station
        self.failsafes: dict[str, float | None] = {}  # the vehicle's FAILSAFE_PARAMS as read at preflight
        self.handover: Verdict | None = None  # whose the vehicle became at an operator's mode change (a hand-over)
        self._hb_mode: str | None = None  # the mode the vehicle's heartbeats show, and since when (vehicle s)
        self._hb_mode_at = -math.inf
        self._mode_seen: tuple[str, float, float] | None = None  # the last change: (mode, first seen, before)
        self._vehicle_texts: deque[tuple[float, int, str]] = deque(maxlen=VEHICLE_TEXTS_KEPT)
        self._closed = False  # the finish is done: what arrives now is for the log only (a relay held open)
        self.lease: Lease | None = None  # taken once connected: the keepalive speaks only while we make progress
        self.strangers: StrangerWatch | None = None  # watching once preflight has set the mission's parameters
        self.streams = StreamWatch()  # the vehicle's streams murk asked for (autonomy/streams.py)
        self._stranger_abort: str | None = None
        self.watchdog: TickWatchdog | None = None
        self.estimator = Estimator(EstimatorConfig(**mission.estimator))
        self.feed = NavFeed(self.estimator, boot_offset=lambda: link.clock.offset,
                            plausible_time=lambda t: link.clock.plausible_time(t, HISTORY_S))
        self.stats = TickStats()
        self.jobs = JobRunner(link.clock, lambda level, text: self.rec.log(link.clock.now(), level, text, "jobs"))
        self.usbl_noise = LearnedUsblNoise(self.estimator, self.jobs, record=self._record_usbl_noise) \
            if self.estimator.cfg.usbl_model == "learned" else None
        self.stop_requested: str | None = None
        self._inbox: deque[Received] = deque()
        self._inbox_lock = threading.Lock()
        self._usbl: UsblReading | None = None
        self._usbl_new = False
        self._depth: float | None = None
        self._volts: float | None = None
        self._ap_pos: tuple[float, float, float] | None = None
        self._vehicle_events: list[tuple[str, dict]] = []
        self._expected_mode: str | None = None
        self._task: Task | None = None
        self._tasks: list[Task] = []
        self._t0 = 0.0
        self._grace_until = -math.inf
        self._paused = False
        self._override_since = 0.0
        self.outcome = "not started"
        self.connected = False  # the vehicle's heartbeat was heard
        self._said_logged = 0.0  # wall time of the last pymavlink notice logged
        self.time_fields_refused = 0  # measurements stamped at receipt because their own time was implausible
        self._finishing = False
        self._arm_attempted = False
        self._speed: float | None = None  # the horizontal speed a task set (None: the vehicle's own)
        self._default_speed: float | None = None  # the vehicle's waypoint speed, m/s, read before the first change
        self._after_measurement = {"usbl": self._took_usbl, "dvl": self._took_dvl, "depth": self._took_depth}
        self._pose_at = -math.inf  # filter time of the last `/nav/pose`
        self._on_vehicle_message = {"LOCAL_POSITION_NED": self._local_position, "SYS_STATUS": self._sys_status,
                                    "MISSION_ITEM_REACHED": self._item_reached, "STATUSTEXT": self._statustext,
                                    "SIM_STATE": self._sim_state, "SIMSTATE": self._simstate,
                                    "NAMED_VALUE_FLOAT": self._named_value, "HEARTBEAT": self._heartbeat}
        self._gain_reference: float | None = None  # ArduSub's pilot gain when murk first heard it
        self._gain: float | None = None  # ... and now (a pilot's gain button changes it)
        self._sim_state_at = -math.inf  # vehicle s of the last SIM_STATE (truth with depth)
        link.listeners.append(self._on_link)

    @property
    def tasks(self) -> list[Task]:
        """The mission's tasks as built (empty until the tasks phase)."""
        return list(self._tasks)

    # ------------------------------------------------------------------ plumbing
    def _on_link(self, rec: Received, direction: str) -> None:
        self.rec.mavlink(rec.msg, direction, rec.vehicle_time, rec.wall_time)
        if direction == "in" and not self._closed:
            with self._inbox_lock:
                self._inbox.append(rec)

    def event(self, what: str, **data) -> None:
        t = self.link.clock.now()
        self.rec.record("/mission/events", "murk.MissionEvent", t, {"t": t, "event": what,
                                                                     "detail": _jsonable(data)})
        self.rec.log(t, "warning" if what in ("abort", "failsafe", "link_lost", "deadline_miss", "handed_over",
                                              "vehicle_mode_change", "operator_mode_change") else "info",
                     f"{what} {data}" if data else what)

    def _msg_time(self, rec: Received) -> float:
        """When a message's measurement was made: its own time field where that is plausible (the clock took the
        stamp, and it lies within the filter's history and not in the future), else its receipt."""
        msg = rec.msg
        boot_ms = getattr(msg, "time_boot_ms", 0)
        usec = getattr(msg, "time_usec", 0) if msg.get_type() == "VISION_POSITION_DELTA" else 0
        if not (boot_ms or usec):
            return rec.vehicle_time
        t = (boot_ms / 1000.0 if boot_ms else usec / 1e6) + self.link.clock.offset
        if rec.time_ok and self.link.clock.plausible_time(t, HISTORY_S):
            return t
        self.time_fields_refused += 1
        return rec.vehicle_time

    def _log_link_news(self) -> None:
        """The link's clock events (reboots, corrections) and the errors it survived, into the log."""
        link = self.link
        while link.events:
            ev = link.events.popleft()
            self.event("vehicle_reboot" if ev.kind == "reboot" else "clock_correction", jump_s=ev.jump_s,
                       text=ev.text)
        while link.troubles:
            tr = link.troubles.popleft()
            self.rec.log(tr.vehicle_time, "error", f"link survived an error while {tr.what}: {tr.error}\n"
                         f"{tr.traceback}", "link")
        for wall, text in list(link.said):  # pymavlink's notices (connection retries, reconnects)
            if wall > self._said_logged:
                self._said_logged = wall
                self.rec.log(link.clock.now(), "info", text, "pymavlink")

    def drain(self) -> None:
        """Feed everything received since the last call to the filter, in arrival order."""
        self._log_link_news()
        with self._inbox_lock:
            batch = list(self._inbox)
            self._inbox.clear()
        for rec in batch:
            msg, kind = rec.msg, rec.msg.get_type()
            if kind.startswith("UNKNOWN"):
                continue
            if self.strangers is not None:
                change = self.strangers.see(msg, rec.vehicle_time)
                if change is not None:
                    self._stranger(change)
            if msg.get_srcSystem() != self.link.target_system:
                continue
            self.streams.seen(kind)
            t = self._msg_time(rec)
            try:
                produced = self.feed.feed(msg, t)
            except ValueError:
                produced = None  # a non-finite measurement the link did not catch: dropped
            if produced is not None:
                self._record_pose()
            after_feed = self._after_measurement.get(produced)
            if after_feed is not None:
                after_feed(rec, t)
            hook = self._on_vehicle_message.get(kind)
            if hook is not None:
                hook(rec, t)

    # what the executor takes from a message besides the filter's measurement: one hook per kind (MAVProxy-style)
    def _took_usbl(self, rec: Received, t: float) -> None:
        msg, origin = rec.msg, self.feed.origin
        if origin is None:
            return
        n, e = origin.to_ne(msg.lat / 1e7, msg.lon / 1e7)
        self._usbl = UsblReading(rec.vehicle_time, (n, e, origin.alt - msg.alt), float(msg.horiz_accuracy), False)
        self._usbl_new = True
        self.rec.location_fix(rec.vehicle_time, msg.lat / 1e7, msg.lon / 1e7, msg.alt, float(msg.horiz_accuracy) or 1.0)
        if self.usbl_noise is not None and self.estimator.last_usbl is not None:
            self.usbl_noise.fix(*self.estimator.last_usbl)

    def _took_dvl(self, rec: Received, t: float) -> None:
        msg = rec.msg
        self.rec.record("/sensors/dvl", "murk.Dvl", t, {"t": t, "position_delta": list(msg.position_delta),
                                                        "dt": msg.time_delta_usec / 1e6, "confidence": msg.confidence})
        if self.usbl_noise is not None:
            self.usbl_noise.dvl(t, tuple(msg.position_delta))

    def _took_depth(self, rec: Received, t: float) -> None:
        self._depth = self.estimator.ekf.x[2, 0]

    def _record_usbl_noise(self, data: dict) -> None:
        self.rec.record("/estimator/usbl_noise", "murk.UsblNoise", data["t"], data)
        self.rec.log(data["t"], "info", f"learned USBL noise fit {data['fit']} on {data['pairs']} fix pairs: "
                     f"sigma {data['sigma_m'][0]:.2f} m at 0 m .. {data['sigma_m'][-1]:.2f} m at "
                     f"{data['ranges_m'][-1]:g} m", "estimator")

    def _local_position(self, rec: Received, t: float) -> None:
        self._ap_pos = (rec.msg.x, rec.msg.y, rec.msg.z)

    def _sys_status(self, rec: Received, t: float) -> None:
        self._volts = rec.msg.voltage_battery / 1000.0

    def _item_reached(self, rec: Received, t: float) -> None:
        self._vehicle_events.append(("item_reached", {"seq": rec.msg.seq}))

    def _statustext(self, rec: Received, t: float) -> None:
        msg = rec.msg
        level = "warning" if msg.severity <= mavlink.MAV_SEVERITY_WARNING else "info"
        self.rec.log(rec.vehicle_time, level, msg.text, "vehicle")
        self._vehicle_texts.append((rec.vehicle_time, msg.severity, msg.text))

    def _heartbeat(self, rec: Received, t: float) -> None:
        """When the autopilot's heartbeats changed mode: between its last one in the old mode and its first in the
        new (autonomy/mode_change.py dates a change by these)."""
        msg = rec.msg
        if msg.get_srcComponent() != self.link.target_component:
            return
        mode = mode_name(msg.custom_mode)
        if mode != self._hb_mode:
            self._mode_seen = (mode, rec.vehicle_time, self._hb_mode_at)
        self._hb_mode, self._hb_mode_at = mode, rec.vehicle_time

    def _sim_state(self, rec: Received, t: float) -> None:
        msg, origin = rec.msg, self.feed.origin
        self._sim_state_at = t
        if origin is not None:
            n, e = origin.to_ne(msg.lat_int / 1e7, msg.lon_int / 1e7)
            self.rec.pose("/nav/truth", t, n, e, origin.alt - msg.alt, msg.yaw, {"depth_known": True})
            self.rec.location_fix(t, msg.lat_int / 1e7, msg.lon_int / 1e7, msg.alt, 0.0, "/nav/truth_fix", "truth")

    def _named_value(self, rec: Received, t: float) -> None:
        """ArduSub's live pilot gain (NAMED_VALUE_FLOAT "PilotGain", JS_GAIN_DEFAULT at boot), which scales the
        sticks murk sends: a change (a pilot's gain button) is logged, and murk's sticks are compensated so that a
        task's (a learner's) action keeps its size (`gain_compensated`)."""
        msg = rec.msg
        if msg.name != PILOT_GAIN_NAME or not 0.0 < msg.value <= 1.0:
            return
        if self._gain_reference is None:
            self._gain_reference = msg.value
            self.event("pilot_gain", gain=msg.value, reference=msg.value)
        elif msg.value != self._gain:
            self.event("pilot_gain", gain=msg.value, reference=self._gain_reference,
                       compensation=self._gain_reference / msg.value)
        self._gain = msg.value

    def gain_compensated(self, axes) -> tuple:
        """A task's sticks (x, y, z, r) scaled by (the gain at the start / the gain now): ArduSub multiplies the
        sticks by its pilot gain, so a task's action means the same thrust whatever the gain buttons did."""
        if self._gain is None or self._gain_reference is None or self._gain == self._gain_reference:
            return tuple(axes)
        k = self._gain_reference / self._gain
        return tuple(neutral + (v - neutral) * k if isinstance(v, int | float) else v
                     for v, neutral in zip(axes, NEUTRAL_STICKS, strict=True))

    def _simstate(self, rec: Received, t: float) -> None:
        """ArduPilot SITL's own truth (SIMSTATE, 164): position and attitude, no altitude. Used where the vehicle
        sends no SIM_STATE (ArduSub SITL); the pose's depth is not known (`depth_known: false`, z 0), never made up."""
        msg, origin = rec.msg, self.feed.origin
        if origin is None or t - self._sim_state_at < TRUTH_PREFERRED_S:
            return
        n, e = origin.to_ne(msg.lat / 1e7, msg.lng / 1e7)
        self.rec.pose("/nav/truth", t, n, e, 0.0, msg.yaw, {"depth_known": False, "source": "SIMSTATE"})
        self.rec.location_fix(t, msg.lat / 1e7, msg.lng / 1e7, origin.alt, 0.0, "/nav/truth_fix", "truth")

    def observe(self) -> Observation:
        t = self.link.clock.now()
        est = self.estimator.estimate(t)
        usbl = self._usbl
        if usbl is not None and not self._usbl_new:
            usbl = UsblReading(usbl.t, usbl.ned, usbl.sigma, True)
        self._usbl_new = False
        heard = self.link.stats.last_heard.get((self.link.target_system, self.link.target_component), -math.inf)
        return Observation(t=t, position=est.position.copy(), position_cov=est.position_cov.copy(), yaw=float(est.x[3]),
                           velocity_body=est.x[4:7].copy(), converged=est.converged, ap_position=self._ap_pos,
                           usbl=usbl, depth=self._depth, mode=self.link.mode, armed=self.link.armed,
                           link_silent_s=t - heard, loss_percent=self.link.stats.loss_percent,
                           pilot_override=self.link.pilot_override, battery_volts=self._volts)

    def _record_pose(self) -> None:
        """The filter's state after a measurement, as `/nav/pose` and `/tf` (at most every POSE_EVERY_S of its
        time): the live view's 3D panel moves at the measurement rate (the heading's 10 Hz, the DVL's 5 Hz), while
        `/nav/estimate` stays the tick's (1 Hz) estimate with its covariance. Reads the filter, changes nothing."""
        est = self.estimator
        t = est.t
        if t is None or t - self._pose_at < POSE_EVERY_S:
            return
        self._pose_at = t
        x = est.ekf.x[:, 0]
        n, e, d, yaw = float(x[0]), float(x[1]), float(x[2]), float(x[3])
        self.rec.pose("/nav/pose", t, n, e, d, yaw)
        self.rec.transform(t, n, e, d, yaw)

    def record_estimate(self, obs: Observation) -> None:
        est = self.estimator.estimate(obs.t)
        n, e, d = (float(v) for v in est.position)
        extra = {"murk": {"t": obs.t, "state_ned": [float(v) for v in est.x],
                          "covariance": [float(v) for v in est.P.ravel()], "converged": est.converged,
                          "position_std": self.estimator.position_std()}}
        self.rec.pose("/nav/estimate", obs.t, n, e, d, float(est.x[3]), extra)  # `/tf`: _record_pose
        self.rec.record("/nav/depth", "murk.Depth", obs.t, {"t": obs.t, "estimate_m": d, "pressure_m": obs.depth})
        origin = self.feed.origin
        if origin is not None:
            lat, lon = origin.to_latlon(n, e)
            self.rec.location_fix(obs.t, lat, lon, origin.alt - d, self.estimator.position_std(), "/nav/estimate_fix",
                                  "estimate")

    # ------------------------------------------------------------------ time
    def wait_tick(self, due: float) -> None:
        """Wait for vehicle time `due` (the clock steps or sleeps). A stop request cuts the wait short while flying
        (the safe stop starts at once); the finish itself waits at the tick rate."""
        self._renew()
        self.link.clock.advance_to(self.link, due, lambda: self._finishing or self.stop_requested is None)

    def next_tick(self, due: float) -> Observation:
        """Wait for the tick due at vehicle time `due`, take in what arrived, observe and record the estimate. A
        keepalive that went silent while we were stuck ends the mission here (the finish resumes it)."""
        self.wait_tick(due)
        self._renew()
        if not self._finishing:
            self._check_silence()
        self.drain()
        if self.usbl_noise is not None and not self._finishing:
            self.usbl_noise.tick(self.link.clock.now())
        obs = self.observe()
        self.record_estimate(obs)
        return obs

    # ------------------------------------------------------------------ liveness (autonomy/lease.py)
    def _renew(self, blocking_wall_s: float = 0.0) -> None:
        if self.lease is not None:
            self.lease.renew(blocking_wall_s)

    def _check_silence(self) -> None:
        """Our lease ran out while this thread was stuck and the keepalive has gone silent: the vehicle's own
        failsafes have had their say. Logged, and the mission ends with the safe stop (never the task's sticks)."""
        silence = self.link.keepalive_silence
        if silence is None:
            return
        now = self.link.clock.now()
        self.event("keepalive_silenced", expired_at=silence.expired_at, silent_at=silence.silent_at,
                   neutral_window=silence.neutral_window, resumed_at=now, stuck_s=now - silence.expired_at)
        raise Abort(f"murk stopped making progress (its lease ran out at t = {silence.expired_at:.1f} s): neutral "
                    f"sticks, then silence from t = {silence.silent_at:.1f} s so the vehicle's failsafes could act; "
                    f"resumed at t = {now:.1f} s")

    def _task_guard(self, what: str):
        """A task's call (start, tick, on_event) under the tick watchdog: bounded by the lease's span, where wall
        time means something for the vehicle (a lockstep vehicle waits for us; a learner may wait for its fit)."""
        if self.watchdog is None or not self.watchdog.armed or not self.link.clock.measures_deadlines \
                or self.lease is None:
            return contextlib.nullcontext()
        return self.watchdog.guard(self.lease.span()[1], what)

    def on_signal(self, name: str) -> None:
        """SIGINT / SIGTERM / SIGHUP / SIGQUIT (from run.py's handler, in the main thread): the first starts the safe
        stop, a second skips its waits (it still disarms); a task's call in progress is interrupted at once."""
        self.stop_requested = KILLED if self.stop_requested else f"interrupted by {name}"
        if self.watchdog is not None:
            self.watchdog.interrupt(self.stop_requested)

    # ------------------------------------------------------------------ commands
    def send_command(self, cmd: Command, obs: Observation) -> None:
        link = self.link
        if cmd.manual is not None:
            link.manual_axes = manual_axes(self.gain_compensated(cmd.manual))
        if cmd.upload_auto is not None:
            self._upload_auto(cmd.upload_auto, obs)
        if cmd.mode is not None and link.mode != cmd.mode and obs.mode != cmd.mode:
            self._expected_mode = cmd.mode
            link.set_mode(cmd.mode)
            self.event("mode", mode=cmd.mode)
        elif cmd.mode is not None:  # in it; or it was at this tick's check and left it since: someone's change,
            self._expected_mode = cmd.mode  # never undone here (the next tick's check decides whose it is)
        if cmd.speed is not None and cmd.speed != self._speed:
            self._change_speed(cmd.speed)
        if cmd.position is not None or cmd.velocity is not None:
            self._send_guided(cmd, obs)

    def _change_speed(self, speed: float) -> None:
        """DO_CHANGE_SPEED (horizontal, m/s) for GUIDED legs; the vehicle's own speed is read first, so the
        task's end can restore it."""
        link = self.link
        if self._default_speed is None:
            self._default_speed = self._vehicle_speed()
        result = link.command(mavlink.MAV_CMD_DO_CHANGE_SPEED, SPEED_TYPE_GROUND, speed, -1)
        if result != mavlink.MAV_RESULT_ACCEPTED:
            raise TaskFailed(f"the vehicle refused DO_CHANGE_SPEED {speed:g} m/s (MAV_RESULT {result})")
        self._speed = speed
        self.event("speed", speed=speed)

    def _vehicle_speed(self) -> float:
        """The vehicle's own horizontal waypoint speed, m/s, read before murk first changes it: WPNAV_SPEED (cm/s,
        ArduSub 4.5 and before) or, where the vehicle has no such parameter, WP_SPD (m/s, ArduPilot 4.7's name);
        NaN when it answers neither."""
        for name, to_m_s in WP_SPEED_PARAMS:
            value = self.link.get_param(name)
            if value is not None and math.isfinite(value) and value > 0:
                return value * to_m_s
        return math.nan

    def _restore_speed(self) -> None:
        """After a task that changed the speed (GUIDED legs or an AUTO mission's DO_CHANGE_SPEED): the vehicle's
        own waypoint speed again, so the next task flies as it would have."""
        if self._speed is None:
            return
        default = self._default_speed
        self._speed = None
        if default is None or not math.isfinite(default):
            self.rec.log(self.link.clock.now(), "warning", "the vehicle's waypoint speed (WPNAV_SPEED, WP_SPD) is "
                         "unknown: the speed a plan set stays", "executor")
            return
        result = self.link.command(mavlink.MAV_CMD_DO_CHANGE_SPEED, SPEED_TYPE_GROUND, default, -1)
        if result != mavlink.MAV_RESULT_ACCEPTED:
            raise TaskFailed(f"the vehicle refused DO_CHANGE_SPEED {default:g} m/s (MAV_RESULT {result})")
        self.event("speed", speed=default, restored=True)

    def drift_offset(self, obs: Observation) -> tuple[float, float, float]:
        """(autopilot - filter) position, m: add it to a target in our frame to get the autopilot's frame."""
        if obs.ap_position is None:
            return 0.0, 0.0, 0.0
        ap = obs.ap_position
        return ap[0] - float(obs.position[0]), ap[1] - float(obs.position[1]), ap[2] - float(obs.position[2])

    def _send_guided(self, cmd: Command, obs: Observation) -> None:
        link = self.link
        if cmd.position is not None:
            off = self.drift_offset(obs)
            if abs(off[2]) > MAX_DEPTH_OFFSET_M:  # both depths come from the pressure sensor: one of them is wrong
                raise TaskFailed(f"the autopilot's depth and murk's differ by {off[2]:.1f} m (more than "
                                 f"{MAX_DEPTH_OFFSET_M:g} m): a GUIDED target shifted by it would be no target")
            n, e, d = (cmd.position[i] + off[i] for i in range(3))
            mask = GUIDED_POS_YAW_MASK if cmd.yaw is not None else GUIDED_POS_MASK
            msg = mavlink.MAVLink_set_position_target_local_ned_message(
                0, link.target_system, link.target_component, mavlink.MAV_FRAME_LOCAL_NED, mask, n, e, max(d, 0.0),
                0, 0, 0, 0, 0, 0, cmd.yaw or 0.0, 0)
        else:
            vn, ve, vd = cmd.velocity
            msg = mavlink.MAVLink_set_position_target_local_ned_message(
                0, link.target_system, link.target_component, mavlink.MAV_FRAME_LOCAL_NED, GUIDED_VEL_MASK, 0, 0, 0,
                vn, ve, vd, 0, 0, 0, 0, 0)
        link.send(msg)

    def _upload_auto(self, legs: list[Leg], obs: Observation) -> None:
        """The legs as one AUTO mission (tasks/api.py: auto_layout), shifted once by the current drift: home, then
        per leg a DO_CHANGE_SPEED where its speed changes and a NAV_WAYPOINT, or a NAV_LOITER_TIME where it holds.
        Depths go as altitudes relative to home (the surface)."""
        origin = self.feed.origin
        if origin is None:
            raise TaskFailed("no EKF origin: cannot upload an AUTO mission")
        off = self.drift_offset(obs)
        ts, tc = self.link.target_system, self.link.target_component
        items = [mavlink.MAVLink_mission_item_int_message(ts, tc, 0, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                                          mavlink.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0,
                                                          int(origin.lat * 1e7), int(origin.lon * 1e7), 0.0, 0)]
        if self._default_speed is None and any(leg.speed is not None for leg in legs):
            self._default_speed = self._vehicle_speed()
        for seq, (what, i) in enumerate(auto_layout(legs), start=1):
            leg = legs[i]
            if what == "speed":
                items.append(mavlink.MAVLink_mission_item_int_message(
                    ts, tc, seq, mavlink.MAV_FRAME_MISSION, mavlink.MAV_CMD_DO_CHANGE_SPEED, 0, 1,
                    SPEED_TYPE_GROUND, leg.speed, -1, 0, 0, 0, 0, 0))
                self._speed = leg.speed
                continue
            lat, lon = origin.to_latlon(leg.n + off[0], leg.e + off[1])
            cmd = mavlink.MAV_CMD_NAV_LOITER_TIME if leg.hold > 0 else mavlink.MAV_CMD_NAV_WAYPOINT
            items.append(mavlink.MAVLink_mission_item_int_message(
                ts, tc, seq, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, cmd, 0, 1, leg.hold, 0, 0, 0,
                int(round(lat * 1e7)), int(round(lon * 1e7)), -leg.depth, 0))
        started = self.link.clock.now()
        if self.strangers is not None:
            self.strangers.own_upload(started, None)
        try:
            self.link.upload_mission(items)
        finally:
            if self.strangers is not None:
                self.strangers.own_upload(started, self.link.clock.now())
        self.event("auto_uploaded", items=len(legs), shift_n=off[0], shift_e=off[1])

    # ------------------------------------------------------------------ phases
    def preflight(self) -> None:
        link = self.link
        self._ask_streams()
        for name, value in self.m.params.items():
            got = link.set_param(name, value)
            if abs(got - value) > 1e-4 * max(1.0, abs(value)):
                raise PreflightError(f"{self.m.path}: params.{name}: the vehicle kept {got:g}, not {value:g}")
        self._check_failsafes()
        spec_grav = self._vehicle_surface()
        try:  # a nudge only: the vehicle also sends its origin at boot, and the loop below waits for it
            link.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN)
        except LinkError as exc:
            self.rec.log(link.clock.now(), "warning", f"preflight: origin request unanswered: {exc}", "executor")
        start = link.clock.now()
        due = start
        said_at = start
        while True:
            due += TICK_S
            obs = self.next_tick(due)
            if self.stop_requested:
                raise Abort(self.stop_requested)
            missing = self._not_ready(obs)
            if not missing:
                break
            if obs.t - said_at >= PREFLIGHT_SAY_S:  # the EKF of an ArduSub SITL takes ~40 s for a position
                said_at = obs.t
                self.say(f"preflight: waiting {obs.t - start:.0f} s for {'; '.join(missing)}")
            if obs.t - start > PREFLIGHT_TIMEOUT_S:
                raise PreflightError(f"{self.m.path}: preflight: after {PREFLIGHT_TIMEOUT_S:g} s still "
                                     f"{'; '.join(missing)}")
        self._depth_reference(spec_grav)
        n, e = float(obs.position[0]), float(obs.position[1])
        if not self.m.safety.geofence.contains(n, e):
            raise PreflightError(f"{self.m.path}: safety.geofence: the vehicle is outside it at "
                                 f"({n:.1f}, {e:.1f}) m")
        try:  # every target again, about the vehicle's own origin (at load it may not have been known)
            check_targets(self.m, self.feed.origin)
        except MissionError as exc:
            raise PreflightError(f"{exc} (checked at preflight, about the vehicle's own EKF origin)") from None
        # last, so nothing refuses after the probe: a log still being written, room for the largest AUTO mission
        refused = self.rec.problem or auto_capacity_problem(self.m, link.probe_mission_capacity)
        if refused:
            raise PreflightError(refused)
        self.event("preflight_ok", position=[n, e], std=self.estimator.position_std())
        link = self.link
        self.strangers = StrangerWatch((link.sysid, link.compid), (link.target_system, link.target_component),
                                       self.m.params)
        self.strangers.start()

    def _not_ready(self, obs: Observation) -> list[str]:
        """What the vehicle still lacks before murk may arm it, each said as what is missing (empty: ready)."""
        link, missing = self.link, []
        if obs.mode is None:
            missing.append("the vehicle's mode (no HEARTBEAT)")
        if link.system_status == mavlink.MAV_STATE_CRITICAL:
            missing.append(f"the vehicle's failsafe to clear ({link.last_critical_text or 'system_status CRITICAL'})")
        if self.feed.origin is None:
            missing.append("an EKF origin (GPS_GLOBAL_ORIGIN / HOME_POSITION)")
        ekf = link.latest.get("EKF_STATUS_REPORT")
        if ekf is not None and (not ekf.msg.flags & EKF_HAS_POSITION or ekf.msg.flags & mavlink.EKF_CONST_POS_MODE):
            missing.append("the vehicle's own position (EKF_STATUS_REPORT without a horizontal position: GUIDED and "
                           "AUTO are refused until it has one)")
        elif ekf is None and "LOCAL_POSITION_NED" not in link.latest:
            missing.append("the vehicle's own position (no LOCAL_POSITION_NED, no EKF_STATUS_REPORT)")
        if not obs.converged:
            missing.append(f"the filter's position (std {self.estimator.position_std():.1f} m > "
                           f"{self.estimator.cfg.converged_std:g} m: no USBL fixes?)")
        return missing

    def _vehicle_surface(self) -> float | None:
        """The vehicle's own depth reference, read before the wait for its position: the ground pressure it
        calibrated at boot for the sensor SCALED_PRESSURE2 carries (BARO2_GND_PRESS, Pa) and BARO_SPEC_GRAV, so that
        murk's depth is the autopilot's; returns the specific gravity (None where the vehicle has none)."""
        spec_grav = self.link.get_param("BARO_SPEC_GRAV")
        ground_pa = self.link.get_param(GROUND_PRESSURE_PARAM)
        if ground_pa is not None and math.isfinite(ground_pa) and ground_pa != 0.0:
            self.feed.set_surface(ground_pa / PA_PER_HPA, spec_grav)
        return spec_grav

    def _depth_reference(self, spec_grav: float | None) -> None:
        """The depth reference, said: the vehicle's own, or else the surface pressure murk read before the dive
        (the vehicle floats at the surface while it is disarmed); the standard atmosphere is off by the weather."""
        surface = self.feed.calibrate_surface(spec_grav)
        self.event("depth_reference", surface_hpa=surface, specific_gravity=spec_grav, hpa_per_m=self.feed.hpa_per_m)
        if surface is not None and not self.feed.surface_plausible:
            self.rec.log(self.link.clock.now(), "warning", f"the vehicle's pressure sensor reads {surface:.0f} hPa at "
                         "the surface, no atmosphere's (ArduSub SITL homed above sea level does): depth is taken "
                         "relative to it", "executor")

    def _check_failsafes(self) -> None:
        """Read (never write) the vehicle's GCS and pilot-input failsafes and log them. Should murk die, they are
        what acts: refused when neither would disarm or surface (FS_GCS_ENABLE 0 or 1, warn only, and FS_PILOT_INPUT
        0 or 1), which would leave the vehicle armed and powered with no ground station."""
        link = self.link
        values = {name: link.get_param(name) for name in FAILSAFE_PARAMS}
        self.failsafes = values
        self.event("vehicle_failsafes", **values)
        self._say_freeze_plan(values)
        gcs, pilot = values["FS_GCS_ENABLE"], values["FS_PILOT_INPUT"]
        if gcs is None or pilot is None:
            self.rec.log(link.clock.now(), "warning", "preflight: the vehicle did not report FS_GCS_ENABLE / "
                         "FS_PILOT_INPUT: nothing is known of what it does should murk die", "executor")
            return
        if int(gcs) in GCS_FS_NO_ACTION and int(pilot) in PILOT_FS_NO_ACTION:
            raise PreflightError(f"{self.m.path}: preflight: the vehicle would stay armed with no ground station "
                                 f"should murk die (FS_GCS_ENABLE {gcs:g}, FS_PILOT_INPUT {pilot:g}): set "
                                 "FS_PILOT_INPUT 2 (disarm) or FS_GCS_ENABLE 2 (disarm) / 4 (surface) on the vehicle "
                                 "or in the mission's params")

    def _say_freeze_plan(self, failsafes: dict[str, float | None]) -> None:
        """What a freeze of murk will do with these failsafes (autonomy/lease.py), said and logged; and a warning
        where another station sending as the vehicle's GCS sysid would keep those failsafes quiet."""
        if self.lease is None:
            return
        text = freeze_plan(self.lease.neutral_vehicle_s(), self.lease.expiry_vehicle_s(), failsafes)
        self.event("freeze_plan", text=text)
        self.say(text)
        link = self.link
        others = sorted({f"{s}/{c}" for s, c in link.stats.last_heard if s == link.sysid and c != link.compid})
        why = []
        if others:
            why.append(f"another station as sysid {link.sysid} is on the link ({', '.join(others)}: QGroundControl, "
                       "a BlueOS router's client)")
        if self.relay_commands:
            why.append("--gcs-udp-commands relays a ground station's frames to the vehicle")
        if why:
            warning = (f"warning: {'; '.join(why)}: its heartbeats and sticks would keep the vehicle's failsafes "
                       "quiet should murk freeze")
            self.rec.log(link.clock.now(), "warning", warning, "executor")
            self.say(warning)

    def run(self) -> int:
        """Fly the mission. Returns the exit code: 0 completed, 1 failed or aborted, 130 interrupted."""
        code = 1
        try:
            self.event("connect", connection=self.link.connection, timeout_s=self.link.connect_timeout)
            v = self.m.vehicle
            self.link.pilot_hold_s = self.m.safety.pilot_override.hold  # before start: the keepalive inherits it

            def identity(hb) -> None:
                self.connected = True
                check_identity(hb, v.target_system, v.type, v.autopilot)

            try:
                hb = self.link.start(heartbeat_timeout=self.link.connect_timeout, check=identity)
            except LinkError as exc:
                raise NeverConnected(str(exc)) from None
            self._t0 = self.link.clock.now()
            if self.link.stats.bad_data:
                self.rec.log(self._t0, "info", f"{self.link.stats.bad_data} pieces of the stream before the vehicle's "
                             "first heartbeat were no MAVLink (ArduPilot SITL prints its boot text on SERIAL0): "
                             "counted as bad_data", "link")
            self._take_lease()
            child = self.link.keepalive_process
            self.event("connected", mode=self.link.mode, vehicle=describe(hb),
                       keepalive="thread" if child is None else "process",
                       keepalive_realtime=None if child is None else child.realtime)
            self.preflight()
            self._arm_attempted = True  # from here on, the finish disarms whatever the heartbeats say
            self.link.arm()
            self.event("armed")
            self.fly_tasks()
            self.outcome = "completed" + self._estimate_doubt()
            code = 0
        except NeverConnected as exc:
            self.outcome = f"{NEVER_CONNECTED}: {exc}"
        except Yielded as exc:
            self.outcome = f"{YIELDED}: {exc}"
        except IdentityRefused as exc:
            self.outcome = f"{REFUSED}: {exc}"
            self.event("identity_refused", why=str(exc))
        except Abort as exc:
            self.outcome = f"aborted: {exc}"
            code = 130 if str(exc).startswith("interrupted") else 1
        except (PreflightError, LinkError, TaskFailed) as exc:
            self.outcome = f"aborted: {exc}"
        except (TickOverrun, TickInterrupted) as exc:  # outside a task's call (a signal's race): the same stop
            self.outcome = f"aborted: {exc}"
            code = 130 if isinstance(exc, TickInterrupted) else 1
        except Exception as exc:  # a bug in a task or in murk: safe stop, the traceback goes to the log
            self.outcome = f"aborted: {type(exc).__name__}: {exc}"
            self.rec.log(self.link.clock.now(), "error", traceback.format_exc(), "executor")
        finally:
            self.finish()
        return code

    def _take_lease(self) -> None:
        """From here on the keepalive speaks for the vehicle only while this thread renews the lease, and a task's
        call that overruns is interrupted (autonomy/lease.py, autonomy/tick_watchdog.py)."""
        self.lease = Lease(self.link.clock, TICK_S, self.link.grant_lease, self.link.resume_keepalive)
        self.link.before_blocking = self.lease.renew
        self.lease.renew()
        self.watchdog = TickWatchdog()
        if not self.watchdog.armed:
            self.rec.log(self.link.clock.now(), "warning", "the executor runs outside the main thread: a task's tick "
                         "that overruns cannot be interrupted (the lease still silences the keepalive)", "executor")

    def fly_tasks(self) -> None:
        safety = self.m.safety
        origin = self.feed.origin
        tasks = [build_task(spec.kind, spec.options, self._context(spec.kind), origin) for spec in self.m.tasks]
        self._tasks = tasks
        self._record_plan(tasks)
        due = self.link.clock.now()
        for i, task in enumerate(tasks):
            self._task = task
            obs = self.observe()
            self._call_task(task, "start", task.start, obs)
            self.event("task_start", index=i, kind=task.kind)
            self._tell_station(f"murk: task {i + 1}/{len(tasks)} {task.kind} started", mavlink.MAV_SEVERITY_INFO)
            while not task.done:
                due += TICK_S
                self.wait_tick(due)
                tick_wall = time.monotonic()
                obs = self.next_tick(due)
                self._check_safety(obs, safety)
                if self._stranger_abort:
                    raise Abort(self._stranger_abort)
                self._watch_streams(obs)
                due = self._late_tick(obs, due, task)
                if obs.link_silent_s > LINK_SILENT_S:
                    due = self._ride_out_link_loss(due)
                    continue
                if obs.pilot_override:
                    if not self._paused:
                        self._paused = True
                        self._override_since = obs.t
                        self.event("pilot_override", task=task.kind)
                    self._override_too_long(obs)
                    continue  # a pilot at another ground station has the sticks: the task waits
                if self._paused:
                    self._paused = False
                    self._expected_mode = None
                    released = self.link.override_released_at  # the link's instant; this tick comes after it
                    self.event("pilot_released", task=task.kind, after_s=obs.t - self._override_since,
                               hold_s=self.m.safety.pilot_override.hold,
                               released_at=round(released if released is not None else obs.t, 3))
                for kind, data in self._vehicle_events:
                    self._call_task(task, "on_event", task.on_event, kind, data)
                self._vehicle_events.clear()
                t_task = time.perf_counter()
                cmd = self._call_task(task, "tick", task.tick, obs)
                task_ms = (time.perf_counter() - t_task) * 1000.0
                budget_ms = self.link.clock.wall_for(TICK_S) * 1000.0
                if self.link.clock.measures_deadlines and task_ms > budget_ms:
                    self.stats.deadline_misses += 1
                    self.event("deadline_miss", task=task.kind, ms=task_ms)
                    cmd = Command.neutral()
                self.send_command(cmd, obs)
                latency = (time.monotonic() - tick_wall) * 1000.0
                self.stats.latencies_ms.append(latency)
                self.stats.ticks += 1
                unread = self._unread(obs.t)
                self.rec.record("/executor/tick", "murk.Tick", obs.t, {"t": obs.t, "latency_ms": latency,
                                                                      "task": task.kind, "task_ms": task_ms,
                                                                      "unread_bytes": unread})
                self.rec.record(f"/tasks/{task.kind}/step", "murk.TaskStep", obs.t,
                                {"t": obs.t, "index": i, "info": _jsonable(cmd.info),
                                 "offset": list(self.drift_offset(obs))})
                if self.progress:
                    target = cmd.position
                    self.progress({"task": f"{i + 1}/{len(tasks)} {task.kind}", "t": obs.t,
                                   "mode": obs.mode, "pos": obs.position,
                                   "std": math.sqrt(max(obs.position_cov[0, 0], obs.position_cov[1, 1])),
                                   "to_target": None if target is None else math.hypot(
                                       target[0] - obs.position[0], target[1] - obs.position[1]),
                                   "loss": obs.loss_percent, "silent": obs.link_silent_s})
            self._restore_speed()
            self.event("task_done", index=i, kind=task.kind, summary=_jsonable(task.summary()))
            self._tell_station(f"murk: task {i + 1}/{len(tasks)} {task.kind} done", mavlink.MAV_SEVERITY_INFO)

    def _tell_station(self, text: str, severity: int) -> None:
        """murk's progress for a relayed ground station (--gcs-udp): a STATUSTEXT of murk's own sysid/compid (the
        vehicle's messages cannot say which task murk is on)."""
        if self.station is not None:
            self.station.tell(text, severity)

    def _call_task(self, task: Task, name: str, fn, *args):
        """A task's own code, under the tick watchdog: an overrun or a signal ends the mission with the safe stop."""
        try:
            with self._task_guard(f"task {task.kind}: {name}()"):
                return fn(*args)
        except TickOverrun as exc:
            self.event("tick_overrun", task=task.kind, call=name, why=str(exc))
            raise Abort(f"{exc}: interrupted by the tick watchdog") from None
        except TickInterrupted as exc:
            raise Abort(str(exc)) from None

    def _estimate_doubt(self) -> str:
        """What a completed mission must add when the filter ended refusing every USBL fix (after a stall, a
        wrong sensor): its estimate, and so where the tasks believed the vehicle was, may have diverged."""
        gated = self.estimator.stats.gated_in_a_row
        if gated < DIVERGED_GATED_FIXES:
            return ""
        self.event("estimate_doubtful", usbl_gated_in_a_row=gated)
        return (f", but the filter gated the last {gated} USBL fixes in a row: its estimate may have diverged "
                "from the vehicle's position")

    def _ask_streams(self) -> None:
        """The streams the executor and the filter use, at the rates they need (MAV_CMD_SET_MESSAGE_INTERVAL); what
        the vehicle answered is the `streams` event, and what it accepted is watched in flight."""
        answers = {}
        for kind, hz in NEEDED_STREAMS.items():
            try:
                result = self.link.set_message_interval(message_id(kind), hz)
            except LinkError:
                answers[kind] = StreamAnswer(hz, "no answer")
                continue
            answers[kind] = StreamAnswer(hz, result_name(result))
            if result == mavlink.MAV_RESULT_ACCEPTED:
                self.streams.asked[kind] = hz
        self.event("streams", **{kind: {"hz": a.hz, "result": a.result} for kind, a in answers.items()})
        refused = [kind for kind, a in answers.items() if a.result != "MAV_RESULT_ACCEPTED"]
        if refused:
            self.rec.log(self.link.clock.now(), "warning", f"the vehicle did not accept the stream rates murk asked "
                         f"for {', '.join(refused)}: its own rates stand", "executor")

    def _watch_streams(self, obs: Observation) -> None:
        """A stream murk asked for that arrives at under half its rate was changed under us (another station's
        request, a router's reset): the event says so and murk asks again."""
        for kind, measured in self.streams.check(obs.t).items():
            hz = self.streams.asked[kind]
            self.event("stream_rate_changed", stream=kind, measured_hz=round(measured, 2), asked_hz=hz)
            try:
                self.link.set_message_interval(message_id(kind), hz)
            except LinkError as exc:
                self.rec.log(obs.t, "warning", f"asking again for {kind} at {hz:g} Hz: {exc}", "executor")

    def _stranger(self, change: Change) -> None:
        """A change someone else made to the vehicle (autonomy/strangers.py): an event, then the mission's
        safety.strangers.action (abort: the safe stop at the next tick; warn: the mission goes on)."""
        action = self.m.safety.strangers.action
        self.event("stranger_change", change=change.what, text=change.text, action=action, **change.detail)
        if action == "abort" and not self._finishing and self._stranger_abort is None:
            self._stranger_abort = f"{change.text} (safety.strangers.action: abort)"

    def _late_tick(self, obs: Observation, due: float, task: Task) -> float:
        """A tick that starts more than LATE_TICK_S after it was due (murk was stopped, or starved) is a deadline miss
        too, logged with how late it was; the ticks go on from now rather than catching up in a burst."""
        late = obs.t - due
        if not (self.link.clock.measures_deadlines and late > LATE_TICK_S):
            return due
        self.stats.deadline_misses += 1
        self.event("deadline_miss", task=task.kind, late_s=late)
        return obs.t

    def _override_too_long(self, obs: Observation) -> None:
        """A pilot override that outlasts safety.pilot_override.timeout ends the mission as it says: abort (the
        safe stop) or yield (murk ends and leaves the vehicle, armed, to the pilot)."""
        po = self.m.safety.pilot_override
        if obs.t - self._override_since <= po.timeout:
            return
        self.event("pilot_override_timeout", timeout_s=po.timeout, action=po.sticks_action)
        if po.sticks_action == "yield":
            raise Yielded(f"pilot override for more than {po.timeout:g} s: the vehicle is left to the pilot "
                          "(safety.pilot_override.action: yield)")
        raise Abort(f"pilot override for more than {po.timeout:g} s (safety.pilot_override.action: abort)")

    def _record_plan(self, tasks: list[Task]) -> None:
        """What the mission will fly, for the log's map, 3D view and plots (autonomy/logs/plan.py)."""
        t = self.link.clock.now()
        rec = plan.plan_record(self.m.safety.geofence, [(task.kind, task.markers()) for task in tasks], t)
        self.rec.record("/mission/plan", "murk.MissionPlan", t, rec)
        self.rec.foxglove("/mission/plan_scene", "foxglove.SceneUpdate", t,
                          plan.scene_update(rec, stamp(self.rec.log_time_ns(t))))
        self.rec.foxglove("/mission/plan_geojson", "foxglove.GeoJSON", t, plan.geojson(rec, self.feed.origin))

    def _context(self, kind: str) -> TaskContext:
        def emit(name: str, data: dict) -> None:
            self.rec.record(f"/learning/{kind}/{name}", f"murk.learning.{name}", self.link.clock.now(), _jsonable(data))

        def log(level: str, text: str) -> None:
            self.rec.log(self.link.clock.now(), level, text, kind)

        return TaskContext(geofence=self.m.safety.geofence, clock=self.link.clock, emit=emit, log=log, jobs=self.jobs)

    def _check_safety(self, obs: Observation, safety) -> None:
        if self.stop_requested:
            raise Abort(self.stop_requested)
        if self.rec.problem:  # the log is failing (disk full or nearly, file removed): stop while the finish can run
            raise Abort(f"the log: {self.rec.problem}")
        dead = self.link.dead_threads()
        if dead:  # the watchdog: a link thread that died leaves us deaf or silent
            raise Abort(f"link thread {', '.join(dead)} died")
        if obs.t - self._t0 > safety.max_duration:
            raise Abort(f"max_duration {safety.max_duration:g} s reached")
        n, e, d = (float(v) for v in obs.position)
        if not safety.geofence.contains(n, e):
            raise Abort(f"geofence breach at ({n:.1f}, {e:.1f}) m")
        if d > safety.max_depth:
            raise Abort(f"max_depth breach: {d:.1f} m > {safety.max_depth:g} m")
        if safety.min_battery and obs.battery_volts is not None and obs.battery_volts < safety.min_battery:
            raise Abort(f"battery {obs.battery_volts:.1f} V below min_battery {safety.min_battery:g} V")
        replaced = self._vehicle_replaced()
        if replaced is not None:  # a new vehicle answered within the silence that starts a ride-out
            raise Abort(f"the vehicle answering is not the one murk armed: {replaced.describe()}")
        if obs.link_silent_s <= LINK_SILENT_S and obs.t >= self._grace_until:
            if not obs.armed:  # neither murk's, nor (it would have said CRITICAL) a failsafe of the vehicle's
                self.event("stranger_change", change="disarmed", text="the vehicle disarmed underneath us",
                           action="abort")
                raise Abort("the vehicle disarmed underneath us")
            if self._expected_mode and obs.mode != self._expected_mode:
                self._mode_changed(obs)
            if self.link.system_status == mavlink.MAV_STATE_CRITICAL:
                raise Abort(f"the vehicle reports a failsafe: {self._failsafe_text()}")

    def _failsafe_text(self) -> str:
        return self.link.last_critical_text or "system_status CRITICAL"

    def _mode_changed(self, obs: Observation) -> None:
        """A mode murk did not set: whose it is (autonomy/mode_change.py) and what follows. The end of murk's own
        surfacing goes on; the vehicle's own (a failsafe) ends with the safe stop, which lets it complete; an
        operator's is the hand-over safety.pilot_override.action says (yield: Yielded, no SURFACE, no disarm); a
        stranger's is a stranger_change and safety.strangers.action."""
        link, expected = self.link, self._expected_mode
        seen = self._mode_seen
        change = ModeChange(obs.mode, expected, seen[1], seen[2]) if seen is not None and seen[0] == obs.mode \
            else ModeChange(obs.mode, expected, obs.t)
        relayed = list(self.station.mode_requests) if self.station is not None else []
        verdict = whose(change, Evidence(link.system_status, list(self._vehicle_texts), dict(link.stats.last_heard),
                                         (link.sysid, link.compid), relayed))
        if verdict.whose == SURFACED:  # the vehicle's own end of a surfacing, not a stranger's
            self._expected_mode = SURFACE_COMPLETE_MODE
            self.event("surface_complete", depth=float(obs.position[2]))
            self._vehicle_events.append(("surface_complete", {"depth": float(obs.position[2])}))
            return
        detail = {"mode": obs.mode, "expected": expected, "why": verdict.why, "changed_at": round(change.at, 3)}
        if verdict.whose == VEHICLE:  # murk stops commanding; the safe stop lets the vehicle's SURFACE complete
            self.event("vehicle_mode_change", **detail)
            if link.system_status == mavlink.MAV_STATE_CRITICAL:
                raise Abort(f"the vehicle reports a failsafe: {self._failsafe_text()}")
            raise Abort(f"the vehicle changed mode to {obs.mode} by itself: {verdict.why}")
        if verdict.whose == OPERATOR:
            action = self.m.safety.pilot_override.mode_action
            self.event("operator_mode_change", by=verdict.who, action=action, **detail)
            if action == "yield":
                self.handover = verdict
                raise Yielded(f"an operator ({verdict.who}) changed the mode to {obs.mode}: the vehicle is left to "
                              "them (safety.pilot_override.action: yield)")
            raise Abort(f"an operator ({verdict.who}) changed the mode to {obs.mode} "
                        "(safety.pilot_override.action: abort)")
        action = self.m.safety.strangers.action
        self.event("stranger_change", change="mode", text=f"the vehicle changed mode to {obs.mode} (murk had set "
                   f"{expected}): {verdict.why}", action=action, mode=obs.mode, expected=expected)
        if action == "abort":
            raise Abort(f"the vehicle changed mode to {obs.mode} underneath us")
        self._expected_mode = None  # warn: the task's next command sets its mode again

    def _ride_out_link_loss(self, due: float) -> float:
        """Neutral sticks, heartbeats go on, wait for the vehicle; continue or abort as the mission says. A
        connection that dropped is reopened by the link meanwhile (a failed try is more silence); a vehicle that
        answers but is not the one murk armed (rebooted, a new process on the port) ends the mission."""
        link, ll = self.link, self.m.safety.link_loss
        link.manual_axes = NEUTRAL_STICKS
        lost_at = link.clock.now()
        self.event("link_lost", silent_s=LINK_SILENT_S)
        checks = 0  # ticks waited on a reopened connection for the vehicle's boot time and heartbeat
        while True:
            due += TICK_S
            obs = self.next_tick(due)
            if self.stop_requested:
                raise Abort(self.stop_requested)
            dead = self.link.dead_threads()
            if dead:
                raise Abort(f"link thread {', '.join(dead)} died")
            replaced = self._vehicle_replaced()
            if replaced is not None:
                raise Abort(f"the vehicle answering after the link loss is not the one murk armed: "
                            f"{replaced.describe()}")
            if obs.link_silent_s < TICK_S:
                if link.checking_vehicle and checks < VEHICLE_CHECK_TICKS:
                    checks += 1  # heard, but whether it is our vehicle is known only once its boot time comes
                    continue
                self.event("link_restored", after_s=obs.t - lost_at)
                if ll.action == "abort":
                    raise Abort("link lost (link_loss.action: abort)")
                self._grace_until = obs.t + RESTORE_GRACE_S
                self._expected_mode = None  # the task's next command sets its mode again
                return due
            if obs.t - lost_at > ll.timeout:
                raise Abort(f"the vehicle was silent for more than {ll.timeout:g} s (link_loss.timeout)")

    _replaced: VehicleChange | None = None  # set once the vehicle_replaced event is recorded

    def _vehicle_replaced(self) -> VehicleChange | None:
        """The link's evidence that a new vehicle answers (Link.vehicle_change: its boot time went back, or its
        identity changed); the first time, the `vehicle_replaced` event names the evidence. None: no new vehicle."""
        if self._replaced is None:
            change = self.link.vehicle_change
            if change is None or not change.new_vehicle:
                return None
            self._replaced = change
            self.event("vehicle_replaced", evidence=change.evidence, since=change.vehicle_time,
                       text=f"the vehicle answering is not the one murk armed: {change.describe()}")
        return self._replaced

    def finish(self) -> None:
        """The safe stop. Each step runs on its own and the next still runs after a failure: neutral sticks (and
        the keepalive back, should it have gone silent), SURFACE (or POSHOLD for `finish: hold` after a completed
        mission), the tasks' and jobs' close (learners save; bounded, so a slow save never keeps the vehicle
        waiting), the surfacing wait (bounded; skipped when killed or the vehicle cannot be heard), disarm, the
        final event. A hand-over to an operator (a pilot's sticks, a mode change): nothing more from murk at all,
        no neutral sticks, no SURFACE, no disarm (`_hand_over`)."""
        self._finishing = True
        if self.outcome.startswith(YIELDED):  # the operator has the vehicle: murk neither surfaces nor disarms it
            self._finish_step("hand-over", self._hand_over)
            self._close_tasks()
            self.event("finish", action="yield")
        else:
            self._finish_step("neutral sticks", self._neutral)
            surfacing = self._finish_step("surface", self._surface_or_hold) == "surface"
            self._close_tasks()
            if surfacing:
                self._finish_step("surfacing wait", self._wait_surfaced)
            self._finish_step("disarm", self._disarm)
        self._finish_step("final event", self._final_event)
        if self.watchdog is not None:
            self.watchdog.close()
        self._closed = True

    def _hand_over(self) -> None:
        """The vehicle is the operator's: murk's keepalive goes silent (no MANUAL_CONTROL over their joystick, no
        heartbeats keeping the vehicle's failsafes quiet), latched and confirmed by the keepalive process; then a
        STATUSTEXT to the vehicle's link (and to a relayed station), murk's last frame; the console and the log say
        whose the vehicle is and what its failsafes will do."""
        link = self.link
        confirmed = link.hand_over()
        who = self.handover.who if self.handover is not None else "the pilot"
        warning = handover_warning(self.failsafes)
        self.event("handed_over", to=who, mode=link.mode, armed=link.armed, keepalive_confirmed=confirmed,
                   failsafes=warning)
        if not confirmed:
            self.rec.log(link.clock.now(), "warning", "hand-over: the keepalive process did not confirm within "
                         "1 s that it sends nothing more: it was stopped", "executor")
        self.say(f"murk: handed the vehicle over to {who} ({link.mode}, {'armed' if link.armed else 'disarmed'}): "
                 "murk stopped its task and sends nothing more to the vehicle")
        text = handover_text(self.failsafes)
        try:
            link.send(mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_WARNING, text.encode()))
        finally:
            if self.station is not None:
                self.station.tell(text)

    def _close_tasks(self) -> None:
        """Each task's close, then the background jobs', each within TASK_CLOSE_WALL_S (the watchdog interrupts
        one that overruns; a second signal interrupts it at once)."""
        steps = [(f"{task.kind}.close", task.close) for task in self._tasks] + [("background jobs", self.jobs.close)]
        for name, step in steps:
            self._renew(TASK_CLOSE_WALL_S)
            guard = self.watchdog.guard(TASK_CLOSE_WALL_S, f"finish: {name}") \
                if self.watchdog is not None and self.watchdog.armed else contextlib.nullcontext()
            try:
                with guard:
                    self._finish_step(name, step)
            except (TickOverrun, TickInterrupted) as exc:
                self._finish_step(f"{name} (log)", lambda exc=exc, name=name: self.rec.log(
                    self.link.clock.now(), "error", f"finish: {name}: {exc}: given up", "executor"))

    def _finish_step(self, name: str, step):
        try:
            return step()
        except Exception as exc:  # noqa: BLE001 - the vehicle must still get the next step: log it and go on
            what = f"finish: {name}: {type(exc).__name__}: {exc}"
            try:  # this handler must never raise itself, or the steps after it (the disarm) never run
                self.rec.log(self.link.clock.now(), "error", f"{what}\n{traceback.format_exc()}", "executor")
            except Exception as also:  # noqa: BLE001 - said on stderr below instead
                what += f" (not logged: {type(also).__name__}: {also})"
            with contextlib.suppress(OSError, ValueError):  # stderr closed or broken: nowhere left to say it
                print(f"murk: {what}", file=sys.stderr, flush=True)
            return None

    def _neutral(self) -> None:
        """Neutral sticks; a keepalive that went silent on an expired lease speaks again (with them)."""
        self.link.manual_axes = NEUTRAL_STICKS
        self._expected_mode = None
        silence = self.link.keepalive_silence
        if silence is not None and self.lease is not None:
            self.event("keepalive_resumed", silent_at=silence.silent_at, purpose="the safe stop")
            self.lease.resume()

    def _surface_or_hold(self) -> str | None:
        link = self.link
        if not link.armed:
            return None
        if self._vehicle_replaced() is not None:
            self.rec.log(link.clock.now(), "warning", "finish: SURFACE goes to a vehicle murk did not arm (it answers "
                         "armed after the link loss)", "executor")
        if self.m.finish == "surface" or not self.outcome.startswith("completed"):
            try:
                link.set_mode("SURFACE")
            finally:
                self.event("finish", action="surface")
            return "surface"
        link.set_mode("POSHOLD")
        self.event("finish", action="hold")
        return "hold"

    def _wait_surfaced(self) -> None:
        link = self.link
        if self.stop_requested == KILLED or link.dead_threads():
            return  # a second signal, or a deaf link: nothing to wait for
        end = link.clock.now() + FINISH_SURFACE_S
        due = link.clock.now()
        if self.lease is not None:  # SURFACE is confirmed: should we freeze now, the keepalive lets it finish
            self.lease.hold(FINISH_SURFACE_S)
        while link.clock.now() < end and self.stop_requested != KILLED:
            due += TICK_S
            obs = self.next_tick(due)
            if obs.position[2] < SURFACED_DEPTH or (self._depth is not None and self._depth < SURFACED_DEPTH):
                return
            if obs.mode == SURFACE_COMPLETE_MODE:  # ArduSub's own hand-over at the surface (SURFACE_COMPLETE)
                self.event("surface_complete", depth=float(obs.position[2]))
                return

    def _disarm(self) -> None:
        """Disarm; should that fail (no ACK, not confirmed, an error), once more with ArduPilot's force. A vehicle
        that is not the one murk armed (_vehicle_replaced) is disarmed only if it says it is armed, and the events
        say whose it was (never `disarmed`, which is murk's own vehicle)."""
        link = self.link
        if self._vehicle_replaced() is not None:
            self._disarm_replaced()
            return
        if not (link.armed or self._arm_attempted or link.dead_threads()):
            return
        try:
            link.disarm()
        except Exception as exc:  # noqa: BLE001 - whatever went wrong, the forced disarm below is still tried
            self.rec.log(link.clock.now(), "error", f"finish: disarm: {type(exc).__name__}: {exc}; forcing it",
                         "executor")
            try:
                link.disarm(force=True)
            except LinkError as forced:  # sent, but no answer: a deaf link, or a vehicle that is gone
                self.event("disarm_unconfirmed", why=str(forced))
                raise
        change = link.vehicle_change  # our vehicle (no proof of a new one), but it may have disarmed on its own
        if change is not None and "disarmed" in change.evidence:
            self.event("disarmed", before=f"{change.evidence['disarmed']} after the connection was reopened: it "
                       "had disarmed on its own (a failsafe?), murk's disarm only confirmed it")
            return
        self.event("disarmed")

    def _disarm_replaced(self) -> None:
        """The finish's disarm when the vehicle on the link is not the one murk armed: nothing is sent to a heard,
        disarmed one; an armed (or unheard) one gets the disarm, and the event says it was not murk's."""
        link, replaced = self.link, self._replaced
        heard = link.stats.last_heard.get((link.target_system, link.target_component), -math.inf)
        whose = f"the vehicle on the link is not the one murk armed ({replaced.describe()})"
        if not link.armed and link.clock.now() - heard <= LINK_SILENT_S:
            self.event("disarm_not_sent", why=f"{whose}; it is disarmed, so nothing was sent to it")
            return
        self.rec.log(link.clock.now(), "warning", f"finish: disarming a vehicle murk did not arm: {whose}",
                     "executor")
        try:
            link.disarm()
        except LinkError as exc:  # unanswered or unconfirmed: once more with force, as for murk's own
            self.rec.log(link.clock.now(), "error", f"finish: disarm: {exc}; forcing it", "executor")
            try:
                link.disarm(force=True)
            except LinkError as forced:
                self.event("disarm_unconfirmed", why=f"{forced} ({whose})")
                raise
        self.event("replaced_vehicle_disarmed", why=f"{whose}: murk disarmed a vehicle it did not arm")

    def _unread(self, t: float) -> int | None:
        """What the vehicle has sent that the link has not read yet (Link.unread_bytes), kept for the finished
        event; the first time it passes UNREAD_WARN_BYTES the log says that murk is acting on late telemetry."""
        unread = self.link.unread_bytes()
        if unread is None:
            return None
        before = self.stats.unread_max or 0
        self.stats.unread_max = max(unread, before)
        if unread > UNREAD_WARN_BYTES >= before:  # crossing the line for the first time
            self.rec.log(t, "warning", f"murk is reading the vehicle's telemetry late: {unread} bytes waited unread "
                         "at this tick (the receive thread cannot keep up with the streams: a busy machine, or a "
                         "speed-up too high for it); commands are answered as late", "executor")
        return unread

    def _final_event(self) -> None:
        link = self.link
        p50, p99 = self.stats.percentile(50), self.stats.percentile(99)
        self._log_link_news()
        self.event("finished", outcome=self.outcome, ticks=self.stats.ticks, deadline_misses=self.stats.deadline_misses,
                   tick_p50_ms=p50, tick_p99_ms=p99, usbl_used=self.estimator.stats.usbl_used,
                   usbl_gated=self.estimator.stats.usbl_gated, duration_s=link.clock.now() - self._t0,
                   link_loss_percent=link.stats.loss_percent, link_hostile=link.stats.hostile,
                   link_unknown_values=link.stats.unknown_values,
                   link_duplicates=link.stats.duplicates, estimator_late_replays=self.estimator.stats.late_replays,
                   link=link.stats.counts(), time_fields_refused=self.time_fields_refused,
                   measurements_refused=self.feed.refused, origins_refused=self.feed.origins_refused,
                   clock_implausible=link.clock.implausible,
                   recorder_bad_times=self.rec.bad_times, unread_bytes_max=self.stats.unread_max,
                   recorder_write_failures=self.rec.write_failures, recorder_dropped=self.rec.messages_dropped,
                   recorder_problem=self.rec.problem)


def manual_axes(axes) -> tuple[int, int, int, int]:
    """A task's MANUAL_CONTROL axes, clamped to what MANUAL_CONTROL carries and ArduSub reads (x, y, r in
    -1000..1000; z 0..1000); a non-finite axis is neutral."""
    out = []
    for v, (lo, hi), neutral in zip(axes, AXIS_RANGES, NEUTRAL_STICKS, strict=True):
        out.append(int(min(max(v, lo), hi)) if isinstance(v, int | float) and math.isfinite(v) else neutral)
    return tuple(out)


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, float | np.floating):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    return x
