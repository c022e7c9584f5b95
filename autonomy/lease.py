"""The executor's lease on the vehicle: the keepalive speaks for a murk that makes progress, not one that exists.

Heartbeats and MANUAL_CONTROL come from a keepalive of their own (autonomy/keepalive.py: a forked process, or the
link's keepalive thread in its place), so that nothing murk does can delay them. The price: a murk whose main thread
is stuck (a task's tick() that never returns, a SIGSTOP, a deadlock) would keep ArduSub's GCS and pilot-input
failsafes quiet and repeat its last sticks while the vehicle drives away armed. So the executor's main thread holds
a lease: it renews it on every loop iteration of every phase and before each bounded blocking call (for that
call's timeout), and nothing else may renew it. The keepalive asks its `LeaseGuard` before each send:

- `SENDING`: the lease holds: heartbeats and the sticks.
- `NEUTRAL`: the next renewal is overdue (NEUTRAL_AFTER_TICKS ticks of vehicle time and NEUTRAL_MIN_WALL_S after
  the last) and murk holds the sticks: neutral MANUAL_CONTROL with heartbeats, so the vehicle stops where it is
  (at x = 600 a BlueROV2 makes 1 m/s: every tick of the task's sticks is a metre). A renewal now gives the task its
  sticks back (murk was slow, not stuck).
- `SILENT`: once the lease has expired on both clocks and neutral has gone out for NEUTRAL_WINDOW_S: nothing at all
  from murk's sysid, latched until the executor resumes it (for the safe stop, with neutral sticks): the vehicle's
  own failsafes (FS_PILOT_INPUT, FS_GCS_ENABLE) act as for a dead murk. Where a pilot has the sticks (an override,
  or after a hand-over) there is no neutral: murk never sends neutral over an operator's joystick.

A lease lasts LEASE_TICKS ticks of vehicle time and at least LEASE_MIN_WALL_S of wall time: it has expired only
when both have passed (a lockstep vehicle waits for murk, so its clock never runs out a frozen murk's lease; at
20x a scheduling hiccup of 100 ms gets neutral sticks, not a disarm). Terms
are on time.monotonic(), which the forked keepalive process reads alike. A renewal replaces the terms (a blocking
call's longer terms end with the call); the finish's surfacing lease (`Lease.hold`) is a floor no renewal lowers.
"""

from __future__ import annotations

import enum
import math
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Protocol

LEASE_TICKS = 2  # ticks of vehicle time one renewal lasts
LEASE_MIN_WALL_S = 0.5  # ... and at least this much wall time (at 20x two ticks are 100 ms of wall time)
NEUTRAL_AFTER_TICKS = 1.25  # ticks of vehicle time after a renewal that the next one is overdue: neutral sticks
NEUTRAL_MIN_WALL_S = 0.1  # ... and at least this much wall time (a scheduling hiccup at 20x is no freeze)
NEUTRAL_WINDOW_S = 1.0  # vehicle s of neutral sticks with heartbeats between the expiry and the silence
PILOT_ACTIONS = {1: "neutral and a warning", 2: "disarm"}  # ArduSub's FS_PILOT_INPUT (0: off)
GCS_ACTIONS = {1: "a warning", 2: "disarm", 3: "depth hold", 4: "surface"}  # ArduSub's FS_GCS_ENABLE (0: off)


class KeepaliveState(enum.Enum):
    """What the keepalive may send now."""

    SENDING = "sending"  # heartbeats and murk's sticks
    NEUTRAL = "neutral"  # heartbeats and neutral sticks: the lease expired, the silence is coming
    SILENT = "silent"  # nothing: latched until the executor resumes it


@dataclass(frozen=True)
class LeaseTerms:
    """Until when the executor has promised to be alive: vehicle s (murk's clock) and wall s (time.monotonic())."""

    vehicle_until: float
    wall_until: float
    neutral_vehicle: float = math.nan  # when the next renewal is overdue (NaN: at vehicle_until)
    neutral_wall: float = math.nan

    def expired(self, vehicle_now: float, wall_now: float) -> bool:
        return vehicle_now > self.vehicle_until and wall_now > self.wall_until

    def overdue(self, vehicle_now: float, wall_now: float) -> bool:
        """The next renewal is late on both clocks: the vehicle gets neutral sticks."""
        return vehicle_now > self._neutral()[0] and wall_now > self._neutral()[1]

    def _neutral(self) -> tuple[float, float]:
        return (self.vehicle_until if math.isnan(self.neutral_vehicle) else self.neutral_vehicle,
                -math.inf if math.isnan(self.neutral_wall) else self.neutral_wall)

    def shorter_than(self, other: LeaseTerms) -> bool:
        """These terms end earlier than `other` on some clock (a blocking call's lease given back)."""
        (nv, nw), (ov, ow) = self._neutral(), other._neutral()
        return self.vehicle_until < other.vehicle_until or self.wall_until < other.wall_until or nv < ov or nw < ow

    def longest(self, other: LeaseTerms | None) -> LeaseTerms:
        """These terms or `other`, whichever lasts longer on each clock."""
        if other is None:
            return self
        (nv, nw), (ov, ow) = self._neutral(), other._neutral()
        return LeaseTerms(max(self.vehicle_until, other.vehicle_until), max(self.wall_until, other.wall_until),
                          max(nv, ov), max(nw, ow))


@dataclass(frozen=True)
class Silence:
    """When the keepalive went silent because the lease ran out (vehicle s on its clock)."""

    expired_at: float  # the lease ran out
    silent_at: float  # the last frame went out (after the neutral window, where murk held the sticks)
    neutral_window: bool  # whether neutral sticks went out first (False: a pilot had the sticks)


class LeaseGuard:
    """The keepalive's side of the lease: steps SENDING -> NEUTRAL -> SILENT as the terms run out."""

    def __init__(self):
        self.terms: LeaseTerms | None = None  # None: no lease taken yet (connecting): the keepalive always sends
        self.floor: LeaseTerms | None = None  # the surfacing lease: renewals do not shorten it
        self.state = KeepaliveState.SENDING
        self.silence: Silence | None = None
        self.neutral_episodes = 0  # times the terms ran out and neutral sticks went out (a stall, or a freeze)
        self._expired_at = math.nan
        self._neutral_until = -math.inf

    def renew(self, terms: LeaseTerms, hold: bool = False) -> None:
        """New terms (`hold`: a floor that later renewals do not lower). A keepalive that has gone NEUTRAL or SILENT
        stays so (latched): only `resume` ends that."""
        if hold:
            self.floor = terms.longest(self.floor)
        else:
            self.terms = terms

    def effective(self) -> LeaseTerms | None:
        return self.floor if self.terms is None else self.terms.longest(self.floor)

    def resume(self, terms: LeaseTerms) -> None:
        """The executor has seen the silence and takes the vehicle back for the safe stop (it set neutral sticks
        first): sending again, on fresh terms."""
        self.terms = terms
        self.state = KeepaliveState.SENDING
        self.silence = None

    def latch(self, silence: Silence) -> None:
        """Silent from here on, as another keepalive already is (the process told the thread before dying)."""
        self.state, self.silence = KeepaliveState.SILENT, silence

    def step(self, vehicle_now: float, wall_now: float, holds_sticks: bool) -> KeepaliveState:
        """The state for a send now. `holds_sticks`: murk's sticks are the vehicle's (no pilot, no hand-over).

        Neutral begins once the terms' vehicle time has passed (the vehicle stops where it is, whatever the wall
        clock says); a renewal before the silence gives the sticks back (a short stall). The silence begins once
        both clocks have passed and neutral has gone out for NEUTRAL_WINDOW_S, at once where a pilot has the
        sticks (no neutral over an operator's joystick), and is latched."""
        terms = self.effective()
        if self.state is KeepaliveState.SILENT or terms is None:
            return self.state
        overdue = terms.overdue(vehicle_now, wall_now)
        expired = overdue and terms.expired(vehicle_now, wall_now)
        if self.state is KeepaliveState.SENDING and overdue:
            self._expired_at = vehicle_now
            if holds_sticks:
                self.state, self._neutral_until = KeepaliveState.NEUTRAL, vehicle_now + NEUTRAL_WINDOW_S
                self.neutral_episodes += 1
            elif expired:
                self.latch(Silence(vehicle_now, vehicle_now, False))
        elif self.state is KeepaliveState.NEUTRAL:
            if not overdue:
                self.state = KeepaliveState.SENDING  # renewed in time: murk was slow, not stuck
            elif expired and (vehicle_now >= self._neutral_until or not holds_sticks):
                self.latch(Silence(self._expired_at, vehicle_now, True))
        return self.state


class Clock(Protocol):
    speedup: float

    def now(self) -> float: ...

    def wall_for(self, vehicle_seconds: float) -> float: ...


class Lease:
    """The executor's side: `renew` on every loop iteration and before each bounded blocking call. Only the thread
    that took the lease renews it: a call from any other thread (the keepalive's, a relay's) does nothing."""

    def __init__(self, clock: Clock, tick_s: float, grant: Callable[[LeaseTerms, bool], None],
                 resume: Callable[[LeaseTerms], None]):
        """grant: hands new terms to the keepalive (Link.grant_lease); resume: ends a silence
        (Link.resume_keepalive)."""
        self.clock, self.tick_s, self._grant, self._resume = clock, tick_s, grant, resume
        self.owner = threading.current_thread()

    def span(self) -> tuple[float, float]:
        """(vehicle s, wall s) one renewal lasts at the vehicle's present rate."""
        vehicle = LEASE_TICKS * self.tick_s
        return vehicle, max(self.clock.wall_for(vehicle), LEASE_MIN_WALL_S)

    def expiry_vehicle_s(self) -> float:
        """Vehicle seconds from a renewal to the lease's expiry at the vehicle's present rate (both spans passed)."""
        vehicle, wall = self.span()
        return max(vehicle, wall * self.clock.speedup)

    def neutral_span(self) -> tuple[float, float]:
        """(vehicle s, wall s) after a renewal at which the next one is overdue."""
        vehicle = NEUTRAL_AFTER_TICKS * self.tick_s
        return vehicle, max(self.clock.wall_for(vehicle), NEUTRAL_MIN_WALL_S)

    def neutral_vehicle_s(self) -> float:
        """Vehicle seconds from a renewal to neutral sticks, should the next renewal not come."""
        vehicle, wall = self.neutral_span()
        return max(vehicle, wall * self.clock.speedup)

    def _terms(self, blocking_wall_s: float) -> LeaseTerms:
        (vehicle, wall), (n_vehicle, n_wall) = self.span(), self.neutral_span()
        extra_vehicle = blocking_wall_s * max(self.clock.speedup, 1.0)  # the vehicle may run at its stated rate
        now_v, now_w = self.clock.now(), time.monotonic()
        return LeaseTerms(now_v + vehicle + extra_vehicle, now_w + wall + blocking_wall_s,
                          now_v + n_vehicle + extra_vehicle, now_w + n_wall + blocking_wall_s)

    def renew(self, blocking_wall_s: float = 0.0) -> None:
        """Alive now, and for a blocking call of up to `blocking_wall_s` wall seconds beyond the usual span."""
        if threading.current_thread() is self.owner:
            self._grant(self._terms(blocking_wall_s), False)

    def resume(self) -> None:
        """After a silence the executor has seen: the keepalive sends again (neutral sticks), on fresh terms."""
        if threading.current_thread() is self.owner:
            self._resume(self._terms(0.0))

    def hold(self, vehicle_s: float) -> None:
        """The finish's surfacing lease: the keepalive goes on for `vehicle_s` whatever the executor does, so a
        murk that freezes during the surfacing wait does not cut the vehicle's SURFACE short."""
        if threading.current_thread() is not self.owner:
            return
        wall = self.clock.wall_for(vehicle_s)
        self._grant(LeaseTerms(self.clock.now() + vehicle_s, time.monotonic() + wall), True)


@dataclass(frozen=True)
class FailsafeAction:
    """One of the vehicle's failsafes that acts on silence from murk: `action` after `timeout` s without `wanted`."""

    enable_param: str  # FS_PILOT_INPUT | FS_GCS_ENABLE
    value: float  # its setting
    timeout_param: str
    timeout: float  # s
    action: str  # what it does (PILOT_ACTIONS, GCS_ACTIONS)
    wanted: str  # what its silence is: "MANUAL_CONTROL" | "heartbeats"


def acting_failsafes(failsafes: Mapping[str, float | None]) -> list[FailsafeAction]:
    """The vehicle's failsafes that act when nothing comes (FAILSAFE_PARAMS as read at preflight): pilot input,
    then GCS heartbeat; one that is off, warns only by a setting murk does not know, or has no timeout is left out."""
    out = []
    for enable, timeout, actions, wanted in (("FS_PILOT_INPUT", "FS_PILOT_TIMEOUT", PILOT_ACTIONS, "MANUAL_CONTROL"),
                                             ("FS_GCS_ENABLE", "FS_GCS_TIMEOUT", GCS_ACTIONS, "heartbeats")):
        on, after = failsafes.get(enable), failsafes.get(timeout)
        if on is not None and after is not None and int(on) in actions:
            out.append(FailsafeAction(enable, on, timeout, after, actions[int(on)], wanted))
    return out


def freeze_plan(neutral_s: float, expiry_s: float, failsafes: dict[str, float | None]) -> str:
    """What a freeze of murk will do with the vehicle's failsafe parameters, in vehicle seconds from the freeze (at
    most one lease span after the last renewal): neutral sticks once the lease's vehicle time has passed
    (`neutral_s`), silence once its wall time has too (`expiry_s`) and the neutral window has gone out:
    "if murk freezes: neutral at +2 s, silent at +3 s, disarm at +6 s (FS_PILOT_INPUT 2), ..." (ArduSub's
    failsafe.cpp: FS_PILOT_INPUT 1 neutral and warn, 2 disarm; FS_GCS_ENABLE 1 warn, 2 disarm, 3 depth hold,
    4 surface; each after its timeout of silence)."""
    silent = max(expiry_s, neutral_s + NEUTRAL_WINDOW_S)
    parts = [f"neutral at +{neutral_s:g} s", f"silent at +{silent:g} s"]
    actions = [(silent + f.timeout, f"{f.action} at +{silent + f.timeout:g} s ({f.enable_param} {f.value:g})")
               for f in acting_failsafes(failsafes)]
    if not actions:
        actions.append((math.inf, "no failsafe of the vehicle acts (FS_PILOT_INPUT and FS_GCS_ENABLE off or unknown)"))
    return "if murk freezes: " + ", ".join(parts + [text for _, text in sorted(actions)])
