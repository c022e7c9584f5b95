"""The vehicle's message streams murk needs: asked for at preflight, watched in flight.

ArduSub's default rates on a link are ATTITUDE 10 Hz, LOCAL_POSITION_NED 3 Hz (once the EKF has an origin),
SCALED_PRESSURE2 2 Hz, SYSTEM_TIME and SYS_STATUS about 1-2 Hz; on BlueOS murk shares the autopilot's channel
with QGroundControl through the router, and QGC's own stream requests when it connects reset them. So preflight
asks for each stream in NEEDED with MAV_CMD_SET_MESSAGE_INTERVAL and records what the vehicle answered, and in
flight `StreamWatch` measures what arrives over each WINDOW_S of vehicle time: a stream that falls below
LOW_FRACTION of its rate is an event (`stream_rate_changed`) and is asked for again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mavlink

# message -> Hz murk asks for, and why: never below ArduSub's own default (a ground station sharing the channel
# sees what it would without murk)
NEEDED: dict[str, float] = {
    "ATTITUDE": 10.0,  # the filter's heading (ArduSub: 10)
    "SCALED_PRESSURE2": 2.0,  # the filter's depth (Bar30; ArduSub: 2, the rate the filter's noise model is for)
    "LOCAL_POSITION_NED": 5.0,  # the GUIDED drift offset, the filter's fallback (ArduSub: 3)
    "SYSTEM_TIME": 3.0,  # the vehicle clock's reboot check (ArduSub: 3)
    "SYS_STATUS": 2.0,  # the battery (ArduSub: 2)
    "EKF_STATUS_REPORT": 3.0,  # whether the vehicle has a position (preflight; ArduSub: 3)
}
WINDOW_S = 10.0  # vehicle s over which a stream's rate is measured in flight
LOW_FRACTION = 0.5  # a stream below this fraction of its asked rate has been changed under us


@dataclass
class StreamAnswer:
    hz: float
    result: str  # the COMMAND_ACK's MAV_RESULT name, or "no answer"


@dataclass
class StreamWatch:
    """Counts the vehicle's messages of each needed kind; `check` once per tick says which fell low."""

    asked: dict[str, float] = field(default_factory=dict)  # kind -> Hz the vehicle accepted
    _counts: dict[str, int] = field(default_factory=dict)
    _since: float = math.nan

    def seen(self, kind: str) -> None:
        if kind in self.asked:
            self._counts[kind] = self._counts.get(kind, 0) + 1

    def check(self, t: float) -> dict[str, float]:
        """At vehicle time t: once a window has passed, {kind: measured Hz} of the streams that fell low."""
        if math.isnan(self._since):
            self._since = t
            return {}
        span = t - self._since
        if span < WINDOW_S:
            return {}
        low = {kind: self._counts.get(kind, 0) / span for kind, hz in self.asked.items()
               if self._counts.get(kind, 0) / span < LOW_FRACTION * hz}
        self._counts.clear()
        self._since = t
        return low


def message_id(kind: str) -> int:
    return getattr(mavlink, f"MAVLINK_MSG_ID_{kind}")
