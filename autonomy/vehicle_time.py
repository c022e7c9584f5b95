"""Vehicle time, and how murk waits for it: `FreeTime` (the vehicle's clock runs on its own, at SIM_SPEEDUP x wall
time, a real vehicle at 1x) or `LockstepTime` (a simulator whose clock moves only when murk steps it). The link,
the executor and the tasks ask this object to wait, step, sleep or collect a background job; none of them asks
which kind it is (docs/architecture.md, "Time").

Both keep the clock the same way (autonomy/vehicle_clock.py: stamps, plausibility, reboots). The link is reached
through the small protocols below (`PacedLink`), so this module imports nothing of the link.

What differs:
- FreeTime extrapolates the last stamp by wall time x the vehicle's measured rate (vehicle seconds per wall second
  over the last RATE_WINDOW_S of stamps, at most its stated speed-up: a simulator starved of CPU runs slower than
  it says, as ArduPilot SITL does), also while the vehicle is silent (so timeouts fire during a link loss);
  heartbeats and MANUAL_CONTROL go out from a keepalive process of their own (on a timer of vehicle time,
  autonomy/keepalive_process.py), watched by the link's keepalive thread; waiting is sleeping; a background job is
  collected when it is done; a task that overruns its tick is a deadline miss.
- LockstepTime is the time murk has stepped to, by the lockstep protocol (MAV_CMD_USER_1: param1 vehicle ms,
  param2 a sequence number the ACK's result_param2 returns); heartbeats and sticks go out from its stepping
  loop; waiting is stepping; a background job is waited for where it is collected (a fixed tick: runs are
  deterministic); there are no deadlines (wall time says nothing about vehicle time).
"""

from __future__ import annotations

import concurrent.futures as cf
import time
from abc import abstractmethod
from collections import deque
from collections.abc import Callable
from typing import Protocol

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from .link_errors import LinkError
from .vehicle_clock import FORWARD_SLACK_S, RATE_SLACK, VehicleClock
from .wire import LOCKSTEP_CMD

POLL_WALL_S = 0.02  # FreeTime: wall s between looks while waiting for something the vehicle does
POLL_STEP_MS = 100.0  # LockstepTime: vehicle ms stepped between looks
RETRY_STEP_MS = 600.0  # LockstepTime: vehicle ms stepped before a request is re-sent (lets latency pass)
RATE_WINDOW_S = 2.0  # FreeTime: wall s of stamps the vehicle's rate is measured over
RATE_MIN_SPAN_S = 0.5  # FreeTime: wall s of stamps needed before the measured rate replaces the stated speed-up
LOCKSTEP_SUB_STEP_MS = 250.0  # vehicle ms of one lockstep step: heartbeats and sticks go out between steps
LOCKSTEP_ACK_WAIT_S = 10.0  # wall s a step's ACK is waited for before the step is re-sent
LOCKSTEP_TRIES = 3  # sends of one step (the simulator never steps twice on one sequence number)


class PacedLink(Protocol):
    """What a pacer needs of the link (autonomy/link.py's Link has it)."""

    target_system: int
    target_component: int

    @property
    def keepalive_running(self) -> bool: ...

    def start_keepalive_thread(self) -> None: ...

    def keepalive(self, neutral: bool = False) -> None: ...

    def request(self, msg, pred: Callable[[mavlink.MAVLink_message], bool], timeout: float = 1.5,
                retries: int = 3, advance: bool = True) -> mavlink.MAVLink_message | None: ...


class VehicleTime(VehicleClock):
    """The vehicle clock and the ways of waiting on it: a pacer says how to wait, step, poll and collect."""

    @abstractmethod
    def start(self, link: PacedLink) -> None:
        """The link has opened: start whatever keeps heartbeats and sticks going."""

    @abstractmethod
    def settle(self, link: PacedLink) -> None:
        """Make sure what our earlier messages caused has been received (lockstep: a zero-length step)."""

    @abstractmethod
    def poll(self, link: PacedLink) -> None:
        """Let a little time pass while waiting for the vehicle to do something (a mode change, an ACK)."""

    @abstractmethod
    def before_retry(self, link: PacedLink) -> None:
        """A request went unanswered: let time pass so an answer held back in vehicle time can come."""

    @abstractmethod
    def advance_to(self, link: PacedLink, due: float, keep_waiting: Callable[[], bool]) -> None:
        """Wait until vehicle time `due` while keep_waiting() holds."""

    @abstractmethod
    def collect(self, future: cf.Future, fixed_tick: bool) -> bool:
        """Whether a background job's result is to be taken now. `fixed_tick`: this is the tick the task has set
        aside for it (lockstep waits for it there, and takes it nowhere else)."""

    @property
    @abstractmethod
    def measures_deadlines(self) -> bool:
        """Whether a task's wall time against its tick says anything (a deadline miss)."""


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

    def start(self, link: PacedLink) -> None:
        link.start_keepalive_thread()

    def settle(self, link: PacedLink) -> None:
        """Nothing to do: what the vehicle answers arrives on its own."""

    def poll(self, link: PacedLink) -> None:
        time.sleep(POLL_WALL_S)

    def before_retry(self, link: PacedLink) -> None:
        """Nothing to do: the vehicle's clock has been running while we waited."""

    def advance_to(self, link: PacedLink, due: float, keep_waiting: Callable[[], bool]) -> None:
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
        self._step_seq = 0  # the last step's sequence number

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

    # ------------------------------------------------------------------ the lockstep protocol
    def _step_command(self, link: PacedLink, ms: float) -> tuple[mavlink.MAVLink_command_long_message, int]:
        self._step_seq += 1
        return mavlink.MAVLink_command_long_message(link.target_system, link.target_component, LOCKSTEP_CMD, 0,
                                                    ms, self._step_seq, 0, 0, 0, 0, 0), self._step_seq

    @staticmethod
    def _acknowledges(seq: int) -> Callable[[mavlink.MAVLink_message], bool]:
        return lambda m: m.get_type() == "COMMAND_ACK" and m.command == LOCKSTEP_CMD and m.result_param2 == seq

    def sync(self, link: PacedLink) -> None:
        """A zero-length step. Its ACK comes after everything the vehicle sent before it, so what our earlier
        messages caused (a mode-change HEARTBEAT) has been received when this returns: no wall-clock race."""
        cmd, seq = self._step_command(link, 0.0)
        if link.request(cmd, self._acknowledges(seq), timeout=LOCKSTEP_ACK_WAIT_S, retries=LOCKSTEP_TRIES,
                        advance=False) is None:
            raise LinkError("the simulator did not acknowledge a lockstep sync")

    def step(self, link: PacedLink, ms: float, sub_ms: float = LOCKSTEP_SUB_STEP_MS) -> None:
        """Advance the vehicle clock by ms, heartbeats and sticks going out before every sub_ms of it."""
        done = 0.0
        while done < ms - 1e-9:
            span = min(sub_ms, ms - done)
            link.keepalive()
            cmd, seq = self._step_command(link, span)
            self.expect_step(self.now() + span / 1000.0)
            if link.request(cmd, self._acknowledges(seq), timeout=LOCKSTEP_ACK_WAIT_S, retries=LOCKSTEP_TRIES,
                            advance=False) is None:
                raise LinkError("the simulator did not acknowledge a lockstep step")
            done += span
            self.set_stepped(self.now() + span / 1000.0)

    # ------------------------------------------------------------------ pacing
    def start(self, link: PacedLink) -> None:
        """Nothing to start: heartbeats and sticks go out from the stepping loop (step)."""

    def settle(self, link: PacedLink) -> None:
        self.sync(link)

    def poll(self, link: PacedLink) -> None:
        self.step(link, POLL_STEP_MS)  # a lockstep vehicle only speaks when stepped

    def before_retry(self, link: PacedLink) -> None:
        self.step(link, RETRY_STEP_MS)

    def advance_to(self, link: PacedLink, due: float, keep_waiting: Callable[[], bool]) -> None:
        remaining = due - self.now()
        if remaining > 1e-6:
            self.step(link, remaining * 1000.0)

    def collect(self, future: cf.Future, fixed_tick: bool) -> bool:
        if not fixed_tick:
            return False  # when a job finishes in wall time must not change a lockstep run
        cf.wait([future])  # here, at the fixed tick: lockstep runs stay deterministic
        return True

    @property
    def measures_deadlines(self) -> bool:
        return False
