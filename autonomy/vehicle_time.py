"""Vehicle time, and how murk waits for it: `FreeTime` (the vehicle's clock runs on its own, at SIM_SPEEDUP x wall
time, a real vehicle at 1x) or `LockstepTime` (a simulator whose clock moves only when murk steps it). The link,
the executor and the tasks ask this object to wait, step, sleep or collect a background job; none of them asks
which kind it is (docs/architecture.md, "Time").

Both keep the clock the same way (`VehicleClock`): vehicle time is the last plausible time_boot_ms heard from
the autopilot, never running backwards. A stamp advances the clock only by what the link can justify: at most
RATE_SLACK x speed-up x the wall time since the last accepted stamp, plus FORWARD_SLACK_S (in lockstep: no further
than the step in flight). A stamp that jumps further ahead, or back by more than REBOOT_JUMP_S, is *implausible*:
the message is still logged, but its time field is not used (the estimator stamps it at receipt) and it is
counted. One implausible stamp never moves the clock (a bit flip under a valid CRC, a forged frame). If
CONFIRM_STAMPS further stamps, from at least two message types, all agree with the new timeline and none agrees
with the old, the new timeline is real: backwards, a vehicle reboot (the clock re-anchors so murk's time carries
on); forwards, a clock correction. When the vehicle streams SYSTEM_TIME (ArduSub does), one of the confirming
stamps must be a SYSTEM_TIME. Either is a ClockEvent that the executor logs.

What differs:
- FreeTime extrapolates the last stamp by wall time x the vehicle's measured rate (vehicle seconds per wall second
  over the last RATE_WINDOW_S of stamps, at most its stated speed-up: a simulator starved of CPU runs slower than
  it says, as ArduPilot SITL does), also while the vehicle is silent (so timeouts fire during a link loss);
  heartbeats and MANUAL_CONTROL go out from a keepalive process of their own (on a timer of vehicle time,
  autonomy/keepalive.py), watched by the link's keepalive thread; waiting is sleeping; a background job is
  collected when it is done; a task that overruns its tick is a deadline miss.
- LockstepTime is the time murk has stepped to; heartbeats and sticks go out from the stepping loop; waiting is
  stepping; a background job is waited for where it is collected (a fixed tick: runs are deterministic); there
  are no deadlines (wall time says nothing about vehicle time).
"""

from __future__ import annotations

import concurrent.futures as cf
import threading
import time
from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .link import Link

REBOOT_JUMP_S = 3.0  # a stamp this far behind the last one is not reordering
FORWARD_SLACK_S = 2.0  # vehicle s a stamp may run ahead of what wall time justifies
RATE_SLACK = 2.0  # the vehicle may run this much faster than its stated speed-up
AGREE_BEHIND_S = 0.5  # stamps of one timeline may arrive this far out of order
CONFIRM_STAMPS = 3  # stamps that must agree with a new timeline before the clock follows it
POLL_WALL_S = 0.02  # FreeTime: wall s between looks while waiting for something the vehicle does
POLL_STEP_MS = 100.0  # LockstepTime: vehicle ms stepped between looks
RETRY_STEP_MS = 600.0  # LockstepTime: vehicle ms stepped before a request is re-sent (lets latency pass)
RATE_WINDOW_S = 2.0  # FreeTime: wall s of stamps the vehicle's rate is measured over
RATE_MIN_SPAN_S = 0.5  # FreeTime: wall s of stamps needed before the measured rate replaces the stated speed-up


@dataclass(frozen=True)
class ClockEvent:
    kind: str  # "reboot" | "correction"
    jump_s: float  # new stamp - old stamp (vehicle s; negative for a reboot)
    text: str


@dataclass
class _Candidate:
    stamp: float  # the first stamp of the new timeline (vehicle s)
    wall: float  # when it arrived (monotonic s)
    latest: float
    kinds: set[str]
    agree: int = 0


class VehicleTime(ABC):
    """The vehicle clock and the ways of waiting on it. Subclasses say how now() moves and how to wait."""

    def __init__(self):
        self.speedup = 1.0  # vehicle time / wall time, as the vehicle states it (SIM_SPEEDUP; 1 for a real one)
        self.reboots = 0
        self.corrections = 0
        self.implausible = 0  # stamps refused
        self._lock = threading.Lock()
        self._offset = 0.0  # murk time = vehicle stamp + offset (changes only at a reboot)
        self._stamp: float | None = None  # last accepted vehicle stamp, s
        self._stamp_wall = time.monotonic()  # before the first stamp the clock runs from our start
        self._last_out = 0.0
        self._candidate: _Candidate | None = None
        self._kinds_seen: set[str] = set()

    # ------------------------------------------------------------------ what differs
    @abstractmethod
    def _raw_now(self) -> float:
        """Vehicle seconds before the never-backwards guard (called with the lock held)."""

    @abstractmethod
    def _ceiling(self, now_wall: float) -> float:
        """The largest vehicle stamp that can be true now (called with the lock held)."""

    @abstractmethod
    def start(self, link: Link) -> None:
        """The link has opened: start whatever keeps heartbeats and sticks going."""

    @abstractmethod
    def settle(self, link: Link) -> None:
        """Make sure what our earlier messages caused has been received (lockstep: a zero-length step)."""

    @abstractmethod
    def poll(self, link: Link) -> None:
        """Let a little time pass while waiting for the vehicle to do something (a mode change, an ACK)."""

    @abstractmethod
    def before_retry(self, link: Link) -> None:
        """A request went unanswered: let time pass so an answer held back in vehicle time can come."""

    @abstractmethod
    def advance_to(self, link: Link, due: float, keep_waiting: Callable[[], bool]) -> None:
        """Wait until vehicle time `due` while keep_waiting() holds."""

    @abstractmethod
    def collect(self, future: cf.Future, fixed_tick: bool) -> bool:
        """Whether a background job's result is to be taken now. `fixed_tick`: this is the tick the task has set
        aside for it (lockstep waits for it there, and takes it nowhere else)."""

    @property
    @abstractmethod
    def measures_deadlines(self) -> bool:
        """Whether a task's wall time against its tick says anything (a deadline miss)."""

    # ------------------------------------------------------------------ stamps
    def observe(self, boot_s: float, kind: str = "") -> tuple[bool, ClockEvent | None]:
        """A time_boot_ms stamp (seconds) of a `kind` message from the autopilot.

        Returns (plausible, event): whether the message's own time field may be used, and a ClockEvent when this
        stamp confirmed a reboot or a clock correction."""
        with self._lock:
            now_wall = time.monotonic()
            self._kinds_seen.add(kind)
            if self._stamp is None:
                self._anchor(boot_s, now_wall)
                return True, None
            if self._stamp - REBOOT_JUMP_S <= boot_s <= self._ceiling(now_wall):
                if boot_s >= self._stamp:
                    self._anchor(boot_s, now_wall)
                    self._candidate = None  # the old timeline goes on: whatever jumped was not real
                return True, None
            self.implausible += 1
            return False, self._consider(boot_s, kind, now_wall)

    def _anchor(self, boot_s: float, now_wall: float) -> None:
        self._stamp = boot_s
        self._stamp_wall = now_wall
        self._on_anchor(boot_s, now_wall)

    def _on_anchor(self, boot_s: float, now_wall: float) -> None:  # noqa: B027 - a hook, empty unless measured
        """A stamp was accepted (called with the lock held)."""

    def _consider(self, boot_s: float, kind: str, now_wall: float) -> ClockEvent | None:
        c = self._candidate
        if c is not None:
            allowed = (now_wall - c.wall) * self.speedup * RATE_SLACK + FORWARD_SLACK_S
            if boot_s - c.latest >= -AGREE_BEHIND_S and boot_s - c.stamp <= allowed:
                c.agree += 1
                c.kinds.add(kind)
                c.latest = max(c.latest, boot_s)
                needs_system_time = "SYSTEM_TIME" in self._kinds_seen
                if c.agree >= CONFIRM_STAMPS and len(c.kinds) >= 2 and \
                        (not needs_system_time or "SYSTEM_TIME" in c.kinds):
                    return self._follow(c, now_wall)
                return None
        self._candidate = _Candidate(boot_s, now_wall, boot_s, {kind})
        return None

    def _follow(self, c: _Candidate, now_wall: float) -> ClockEvent:
        old = self._stamp
        jump = c.latest - old
        agree = f"({c.agree + 1} stamps of {', '.join(sorted(c.kinds))} agree)"
        if jump < 0:
            self._offset = self._now_locked() - c.latest
            self.reboots += 1
            ev = ClockEvent("reboot", jump, f"vehicle reboot: time_boot_ms went from {old:.1f} s to "
                                            f"{c.latest:.1f} s {agree}")
        else:
            self.corrections += 1
            ev = ClockEvent("correction", jump, f"vehicle clock jumped ahead {jump:.1f} s {agree}")
        self._new_timeline()
        self._anchor(c.latest, now_wall)
        self._candidate = None
        return ev

    def _new_timeline(self) -> None:  # noqa: B027 - a hook, empty unless something is measured
        """A reboot or a correction: what was measured of the old timeline no longer applies."""

    # ------------------------------------------------------------------ reading the clock
    @property
    def offset(self) -> float:
        """murk vehicle time - the vehicle's own boot time (0 until a reboot re-anchors the clock)."""
        return self._offset

    def _now_locked(self) -> float:
        t = max(self._raw_now(), self._last_out)
        self._last_out = t
        return t

    def now(self) -> float:
        """Vehicle seconds, monotone."""
        with self._lock:
            return self._now_locked()

    def at_wall(self, wall: float) -> float:
        """Vehicle seconds at a recent wall instant (time.monotonic()), for what another process did then (the
        keepalive process's frames): here, now; a free-running clock maps it from its newest stamp."""
        return self.now()

    def plausible_time(self, t: float, history_s: float) -> bool:
        """Whether a measurement time (murk vehicle s) carried in a message's own field can be true now: not in
        the future beyond the slack, not older than history_s."""
        now = self.now()
        return now - history_s <= t <= now + FORWARD_SLACK_S

    @property
    def rate(self) -> float:
        """Vehicle seconds per wall second (the stated speed-up unless a subclass measures better)."""
        return self.speedup

    def wall_for(self, vehicle_seconds: float) -> float:
        """Wall seconds that a span of vehicle time takes at the vehicle's rate."""
        rate = self.rate
        return vehicle_seconds / rate if rate > 0 else vehicle_seconds


class FreeTime(VehicleTime):
    """A vehicle whose clock runs on its own (a real one, or `murk sim --speedup N`)."""

    def __init__(self):
        super().__init__()
        self._marks: deque[tuple[float, float]] = deque()  # (wall, stamp) of the stamps of the last RATE_WINDOW_S
        self._rate: float | None = None

    @property
    def rate(self) -> float:
        """The vehicle's measured rate over the last RATE_WINDOW_S of stamps, at most its stated speed-up (the
        stated speed-up until enough stamps have come)."""
        rate = self._rate
        return self.speedup if rate is None else min(rate, self.speedup)

    def _on_anchor(self, boot_s: float, now_wall: float) -> None:
        marks = self._marks
        marks.append((now_wall, boot_s))
        while len(marks) > 2 and now_wall - marks[1][0] >= RATE_WINDOW_S:
            marks.popleft()
        span = marks[-1][0] - marks[0][0]
        if span >= RATE_MIN_SPAN_S:
            self._rate = max(0.0, (marks[-1][1] - marks[0][1]) / span)

    def _new_timeline(self) -> None:
        self._marks.clear()
        self._rate = None

    def _raw_now(self) -> float:
        return self._raw_at(time.monotonic())

    def _raw_at(self, wall: float) -> float:
        """Vehicle seconds at a wall instant: from the newest stamp at the measured rate."""
        if self._stamp is None:
            return (wall - self._stamp_wall) * self.speedup
        return self._stamp + self._offset + (wall - self._stamp_wall) * self.rate

    def _ceiling(self, now_wall: float) -> float:
        return self._stamp + (now_wall - self._stamp_wall) * self.speedup * RATE_SLACK + FORWARD_SLACK_S

    def at_wall(self, wall: float) -> float:
        """As now() is, but at `wall` (never after now())."""
        with self._lock:
            return min(self._raw_at(wall), self._now_locked())

    def start(self, link: Link) -> None:
        link.start_keepalive_thread()

    def settle(self, link: Link) -> None:
        """Nothing to do: what the vehicle answers arrives on its own."""

    def poll(self, link: Link) -> None:
        time.sleep(POLL_WALL_S)

    def before_retry(self, link: Link) -> None:
        """Nothing to do: the vehicle's clock has been running while we waited."""

    def advance_to(self, link: Link, due: float, keep_waiting: Callable[[], bool]) -> None:
        while keep_waiting():
            if not link.keepalive_running:  # the keepalive thread died: its work is done from here
                link.keepalive()
            now = self.now()
            if now >= due:
                return
            time.sleep(min(0.05, max(0.001, self.wall_for(due - now))))

    def collect(self, future: cf.Future, fixed_tick: bool) -> bool:
        return future.done()

    @property
    def measures_deadlines(self) -> bool:
        return True


class LockstepTime(VehicleTime):
    """A simulator started with --lockstep: its clock stands still until murk steps it (MAV_CMD_USER_1)."""

    def __init__(self):
        super().__init__()
        self._stepped = 0.0
        self._step_ceiling = 0.0  # the time the step in flight will reach

    def _raw_now(self) -> float:
        return self._stepped

    def _ceiling(self, now_wall: float) -> float:
        return max(self._step_ceiling - self._offset, self._stamp) + FORWARD_SLACK_S

    def set_stepped(self, t: float) -> None:
        """The vehicle time the last acknowledged step reached (murk's time base)."""
        with self._lock:
            self._stepped = t
            self._step_ceiling = max(self._step_ceiling, t)

    def expect_step(self, t: float) -> None:
        """A step to vehicle time t is in flight; stamps up to t are plausible."""
        with self._lock:
            self._step_ceiling = max(self._step_ceiling, t)

    def start(self, link: Link) -> None:
        """Nothing to start: heartbeats and sticks go out from the stepping loop (Link.step)."""

    def settle(self, link: Link) -> None:
        link.sync()

    def poll(self, link: Link) -> None:
        link.step(POLL_STEP_MS)  # a lockstep vehicle only speaks when stepped

    def before_retry(self, link: Link) -> None:
        link.step(RETRY_STEP_MS)

    def advance_to(self, link: Link, due: float, keep_waiting: Callable[[], bool]) -> None:
        remaining = due - self.now()
        if remaining > 1e-6:
            link.step(remaining * 1000.0)

    def collect(self, future: cf.Future, fixed_tick: bool) -> bool:
        if not fixed_tick:
            return False  # when a job finishes in wall time must not change a lockstep run
        cf.wait([future])  # here, at the fixed tick: lockstep runs stay deterministic
        return True

    @property
    def measures_deadlines(self) -> bool:
        return False
