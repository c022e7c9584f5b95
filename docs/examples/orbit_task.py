"""An orbit: circle a centre point at a radius and a depth, in GUIDED, for a number of turns (clockwise seen from
above). The worked example of docs/writing-a-task.md, and a test (tests/test_task_plugins.py flies it with
`murk run`): a task kind that lives outside murk, loaded by a mission's `module:` field or, once it is in an
installed package, by an entry point in the group `murk.tasks`.

    tasks:
      - {kind: orbit, module: orbit_task.py, n: 0, e: 0, radius: 5, depth: 3}
"""

from __future__ import annotations

import math

from autonomy.tasks.api import Command, Observation, Task, TaskFailed
from autonomy.tasks.registry import NUM, Option, TaskKind, depth, positive
from learning.angles import wrap

LEAD = math.radians(40)  # the GUIDED target runs this far ahead of the vehicle around the circle
PUSH = 1.0  # the target sits this many times the vehicle's radius error outside the circle (it cuts corners)
ON_CIRCLE = 1.0  # m: within this of the radius the vehicle is on the circle, and the turns start counting


class Orbit(Task):
    kind = "orbit"

    def __init__(self, options, ctx):
        super().__init__(options, ctx)
        self.centre = (options["n"], options["e"])
        self.radius = options["radius"]
        self.depth = options["depth"]
        self.goal = 2.0 * math.pi * options["turns"]  # rad to sweep around the centre
        self.swept = 0.0  # rad swept so far, counted from the moment the vehicle reached the circle
        self.bearing: float | None = None  # the vehicle's bearing from the centre at the last tick (on the circle)
        self.radius_errors: list[float] = []

    def tick(self, obs: Observation) -> Command:
        if obs.t - self.started_at > self.options["timeout"]:
            raise TaskFailed(f"orbit timed out after {self.options['timeout']:.0f} s "
                             f"({math.degrees(self.swept):.0f} of {math.degrees(self.goal):.0f} degrees)")
        dn, de = obs.position[0] - self.centre[0], obs.position[1] - self.centre[1]
        r = math.hypot(dn, de)
        bearing = math.atan2(de, dn) if r > 0.1 else 0.0
        if self.bearing is not None:
            self.swept += wrap(bearing - self.bearing)  # clockwise is positive (NED bearings grow clockwise)
            self.radius_errors.append(r - self.radius)
            self.bearing = bearing
        elif abs(r - self.radius) <= ON_CIRCLE:
            self.bearing = bearing
        if self.swept >= self.goal:
            self.done = True
        if self.bearing is None:  # not on the circle yet: its nearest point
            ahead, aim = bearing, self.radius
        else:
            ahead, aim = bearing + LEAD, self.radius + PUSH * (self.radius - r)
        target = (self.centre[0] + aim * math.cos(ahead), self.centre[1] + aim * math.sin(ahead), self.depth)
        return Command(mode="GUIDED", position=target, yaw=ahead + math.pi / 2,
                       info={"swept_deg": math.degrees(self.swept), "radius_m": r})

    def summary(self):
        errs = self.radius_errors
        return {**super().summary(), "swept_deg": math.degrees(self.swept),
                "radius_rms_error_m": math.sqrt(sum(e * e for e in errs) / len(errs)) if errs else None}


KIND = TaskKind("orbit", "orbit_task:Orbit", "circle a point at a radius and depth, GUIDED", options=(
    Option("n", NUM, 0.0, unit="m", doc="centre, north of the origin"),
    Option("e", NUM, 0.0, unit="m", doc="centre, east of the origin"),
    Option("radius", NUM, required=True, unit="m", check=positive),
    Option("depth", NUM, required=True, unit="m", check=depth, doc="metres below the surface"),
    Option("turns", NUM, 1.0, check=positive, doc="how many times around"),
    Option("timeout", NUM, 600.0, unit="s", check=positive, doc="fail after this long")))
