"""The vehicle clock: vehicle time is the last plausible time_boot_ms heard from the autopilot, never running
backwards. How it moves between stamps and how murk waits on it is a pacer's (autonomy/vehicle_time.py: FreeTime,
LockstepTime); this module is what both keep the same way.

A stamp advances the clock only by what the link can justify: at most RATE_SLACK x speed-up x the wall time since the
last accepted stamp, plus FORWARD_SLACK_S (in lockstep: no further than the step in flight). A stamp that jumps
further ahead, or back by more than REBOOT_JUMP_S, is *implausible*: the message is still logged, but its time field
is not used (the estimator stamps it at receipt) and it is counted. One implausible stamp never moves the clock (a
bit flip under a valid CRC, a forged frame). If CONFIRM_STAMPS further stamps, from at least two message types, all
agree with the new timeline and none agrees with the old, the new timeline is real: backwards, a vehicle reboot (the
clock re-anchors so murk's time carries on); forwards, a clock correction. When the vehicle streams SYSTEM_TIME
(ArduSub does), one of the confirming stamps must be a SYSTEM_TIME. Either is a ClockEvent that the executor logs.
"""

from __future__ import annotations

import threading
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass

REBOOT_JUMP_S = 3.0  # a stamp this far behind the last one is not reordering
FORWARD_SLACK_S = 2.0  # vehicle s a stamp may run ahead of what wall time justifies
RATE_SLACK = 2.0  # the vehicle may run this much faster than its stated speed-up
AGREE_BEHIND_S = 0.5  # stamps of one timeline may arrive this far out of order
CONFIRM_STAMPS = 3  # stamps that must agree with a new timeline before the clock follows it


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


class VehicleClock(ABC):
    """The vehicle clock from the autopilot's stamps. Subclasses say how now() moves between them."""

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


