"""The keepalive's schedule: which HEARTBEAT and MANUAL_CONTROL frames are due at a vehicle instant, and whose the
sticks are. ArduSub disarms when MANUAL_CONTROL stops for FS_PILOT_TIMEOUT and acts when heartbeats stop for
FS_GCS_TIMEOUT, so murk sends a heartbeat every 1/HEARTBEAT_HZ and sticks every 1/MANUAL_HZ of vehicle time.

One `Keepalive` is owned by whoever sends: the link (its keepalive thread, or the lockstep stepping loop) and, where
there is one, the forked keepalive process (autonomy/keepalive_process.py), which takes a copy with its own send
path at the fork and hears what changes (sticks, a pilot's override, the target, a hand-over) as records. Whether
a frame may go at all is the executor's lease's call (autonomy/lease.py), asked by the sender before each tick.
After a hand-over to an operator (`hand_over`) nothing is due at all, latched: no MANUAL_CONTROL (ArduSub takes
sticks from any sender with its GCS sysid: ours would overwrite the operator's joystick) and no heartbeats (they
would keep the vehicle's failsafes quiet for an operator who streams nothing).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from .wire import HEARTBEAT_HZ, MANUAL_HZ, NEUTRAL_STICKS, PILOT_DEADBAND

PILOT_RELEASE_S = 3.0  # vehicle s of the other pilot's sticks neutral (or silent) before we take them back (default)

Send = Callable[[mavlink.MAVLink_message, float], None]  # (frame, the vehicle time it goes out at)


def _no_send(msg: mavlink.MAVLink_message, at: float) -> None:
    raise RuntimeError("this Keepalive has no send path (Keepalive.with_send)")


def is_pilot_input(msg, sysid: int, compid: int, target_system: int) -> bool:
    """MANUAL_CONTROL the vehicle obeys from someone else: its GCS sysid (ours) from another component, aimed at our
    vehicle, with a stick outside PILOT_DEADBAND or a button pressed. A neutral stream (QGroundControl sends one
    whenever a joystick is connected) is no input."""
    if msg.get_srcSystem() != sysid or msg.get_srcComponent() == compid or msg.target != target_system:
        return False
    sticks = (msg.x - NEUTRAL_STICKS[0], msg.y - NEUTRAL_STICKS[1], msg.z - NEUTRAL_STICKS[2],
              msg.r - NEUTRAL_STICKS[3])
    return any(abs(v) > PILOT_DEADBAND for v in sticks) or msg.buttons != 0


@dataclass
class Keepalive:
    """Heartbeats at HEARTBEAT_HZ and MANUAL_CONTROL at MANUAL_HZ of vehicle time, with the sticks' owner."""

    target_system: int = 1
    axes: tuple[int, int, int, int] = NEUTRAL_STICKS  # murk's sticks (x, y, z, r)
    pilot_hold_s: float = PILOT_RELEASE_S  # an override lasts this long after the pilot's last input
    hands_off: bool = False  # no MANUAL_CONTROL at all (set by a hand-over)
    handed_over: bool = False  # handed over to an operator: nothing at all from murk's sysid, latched
    override: bool = False  # another ground station's pilot has the sticks
    pilot_seen_at: float = -math.inf  # vehicle s of the pilot's last input
    released_at: float | None = None  # vehicle s at which the last override's hold ran out
    next_heartbeat: float = 0.0
    next_manual: float = 0.0
    send: Send = field(default=_no_send, repr=False)

    def with_send(self, send: Send) -> Keepalive:
        """A copy with the same schedule and state that sends through `send` (the keepalive process's own)."""
        return replace(self, send=send)

    # ------------------------------------------------------------------ whose the sticks are
    def pilot_input(self, now: float) -> None:
        """A pilot's input was seen at vehicle time `now`: the sticks are theirs for pilot_hold_s."""
        self.pilot_seen_at = now
        self.override = True

    def pilot_override(self, now: float) -> bool:
        """Whether the other pilot still has the sticks; the hold runs out pilot_hold_s after their last input."""
        if self.override and now - self.pilot_seen_at > self.pilot_hold_s:
            self.released_at = self.pilot_seen_at + self.pilot_hold_s  # murk's sticks resume from here
            self.override = False
        return self.override

    def holds_sticks(self, now: float) -> bool:
        """murk's MANUAL_CONTROL is the vehicle's: no other pilot has the sticks and nobody was handed them."""
        return not self.hands_off and not self.pilot_override(now)

    def hand_over(self) -> None:
        """The vehicle is an operator's: no frame is due from here on, ever (latched)."""
        self.hands_off = self.handed_over = True

    # ------------------------------------------------------------------ the schedule
    def hurry_sticks(self, now: float) -> None:
        """The next MANUAL_CONTROL is due now at the latest (a vehicle running faster than measured)."""
        self.next_manual = min(self.next_manual, now)

    def due(self, now: float, neutral: bool = False) -> list[mavlink.MAVLink_message]:
        """The frames due at vehicle time `now`, in order, with the schedule moved on past them (`neutral`: neutral
        sticks instead of murk's, for an overdue lease). Nothing after a hand-over."""
        out = []
        if self.handed_over:
            return out
        if now >= self.next_heartbeat:
            self.next_heartbeat = max(self.next_heartbeat + 1.0 / HEARTBEAT_HZ, now)
            out.append(mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                                         mavlink.MAV_STATE_ACTIVE, 3))
        if now >= self.next_manual and self.holds_sticks(now):
            self.next_manual = max(self.next_manual + 1.0 / MANUAL_HZ, now)
            x, y, z, r = NEUTRAL_STICKS if neutral else self.axes
            out.append(mavlink.MAVLink_manual_control_message(self.target_system, x, y, z, r, 0))
        return out

    def tick(self, now: float, neutral: bool = False) -> None:
        """Send what is due at vehicle time `now` (nothing once handed over, even one computed just before)."""
        for msg in self.due(now, neutral):
            if self.handed_over:
                return
            self.send(msg, now)
