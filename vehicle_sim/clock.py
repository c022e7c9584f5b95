"""Vehicle time. Free-running, it advances at `speedup` x wall time; in lockstep it stands still until a client
steps it (MAV_CMD_USER_1, param1 = milliseconds, param2 = a sequence number; a repeated number never steps twice).
The physics runs in whole steps of DT; a step request that is not a multiple of DT carries its remainder over."""

from __future__ import annotations

import time

MAX_DEBT_S = 0.5  # vehicle s: free-running and further behind than this, drop the debt (run slower), never burst


class FreeClock:
    def __init__(self, speedup: float):
        if not speedup > 0:
            raise ValueError("speedup must be positive")
        self.speedup = speedup
        self._wall0 = time.monotonic()
        self._veh0 = 0.0

    def target(self, vehicle_time: float) -> float:
        """The vehicle time it should be now; re-anchors when the simulator has fallen too far behind."""
        now = time.monotonic()
        target = self._veh0 + (now - self._wall0) * self.speedup
        if target - vehicle_time > MAX_DEBT_S:
            self._wall0, self._veh0 = now, vehicle_time
            target = vehicle_time
        return target

    def wall_until(self, vehicle_time: float) -> float:
        """Wall seconds until the clock reaches vehicle_time."""
        return (vehicle_time - self._veh0) / self.speedup - (time.monotonic() - self._wall0)


class LockstepClock:
    def __init__(self, dt: float):
        self.dt = dt
        self.last_seq: int | None = None
        self._remainder = 0.0

    def steps_for(self, ms: float, seq: int) -> int | None:
        """Physics steps to run for a request, or None for a repeated sequence number."""
        if seq == self.last_seq:
            return None
        self.last_seq = seq
        total = ms / 1000.0 + self._remainder
        steps = int(total / self.dt + 1e-9)
        self._remainder = total - steps * self.dt
        return steps
