"""Where tasks send the vehicle: points as a mission or a plan gives them (`Waypoint`: local metres or degrees, a
depth or a plan's altitude in its frame), resolved against the EKF origin into `Leg`s a task flies, and the
`Target`s that `autonomy/mission.py: check_targets` holds against the geofence, the depth limit and the wire's
range, at load (when the origin is known: `murk run --origin`, a plan's home, the embedded simulator's) and again
at preflight with the vehicle's own origin.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

from ..plans import FRAME_AMSL, Plan, PlanItem
from .api import Leg

if TYPE_CHECKING:
    from ..geodesy import Origin


@dataclass(frozen=True)
class Source:
    """Where a file says it: path, line, field."""

    path: str
    line: int | None
    where: str

    def __str__(self) -> str:
        return f"{self.path}:{self.line}" if self.line else self.path


@dataclass(frozen=True)
class Waypoint:
    """One point of a survey before the origin is known: n/e metres, or lat/lon degrees, or neither (where the
    previous point left off); a depth, or a plan item whose altitude its plan turns into one."""

    n: float | None = None
    e: float | None = None
    lat: float | None = None
    lon: float | None = None
    depth: float | None = None
    plan: Plan | None = None
    item: PlanItem | None = None
    hold: float = 0.0
    speed: float | None = None
    source: Source | None = None

    @staticmethod
    def from_plan(plan: Plan, item: PlanItem, depth: float | None = None) -> Waypoint:
        """A plan item; `depth` (the task's) overrides the item's altitude."""
        return Waypoint(lat=item.lat, lon=item.lon, depth=depth, plan=plan, item=item, hold=item.hold,
                        speed=item.speed, source=Source(plan.path, item.line, item.where))

    def depth_for(self, origin_alt: float) -> float:
        if self.depth is not None:
            return self.depth
        return self.plan.depth(self.item, origin_alt)

    def describe_depth(self, origin_alt: float) -> str:
        """How the depth came about, for a message."""
        if self.depth is not None or self.item is None:
            return ""
        if self.item.frame == FRAME_AMSL:
            surface = self.plan.home[2] if self.plan.home is not None else origin_alt
            return f" (altitude {self.item.alt:g} m AMSL, frame 0, against the surface at {surface:g} m AMSL, " \
                   f"{self.plan.surface_source()})"
        return f" (altitude {self.item.alt:g} m relative to home, frame 3)"


@dataclass(frozen=True)
class Target:
    """A point a task will send the vehicle to; n/e None: wherever the vehicle is."""

    n: float | None
    e: float | None
    depth: float | None
    source: Source | None = None  # None: the task's own line
    note: str = ""  # how the depth came about


def resolve_options(options: dict[str, Any], origin: Origin) -> dict[str, Any]:
    """Options with lat/lon turned into n/e about `origin`, and `waypoints` into Legs (depths from their plan's
    frames)."""
    opts = dict(options)
    if "lat" in opts:
        opts["n"], opts["e"] = origin.to_ne(opts.pop("lat"), opts.pop("lon"))
    if "waypoints" in opts:
        opts["waypoints"] = legs(opts["waypoints"], origin)
    return opts


def legs(waypoints: list[Waypoint], origin: Origin) -> list[Leg]:
    out: list[Leg] = []
    prev: tuple[float | None, float | None] = (None, None)
    for w in waypoints:
        if w.n is not None:
            ne = (w.n, w.e)
        elif w.lat is not None:
            ne = origin.to_ne(w.lat, w.lon)
        else:
            ne = prev  # lat = lon = 0 in a plan: where the previous item left off
        out.append(Leg(n=ne[0], e=ne[1], depth=w.depth_for(origin.alt), hold=w.hold, speed=w.speed,
                       source=str(w.source) if w.source else ""))
        prev = ne
    return out


def leg_targets(waypoints: list[Waypoint], origin: Origin) -> list[Target]:
    return [Target(leg.n, leg.e, leg.depth, w.source, w.describe_depth(origin.alt))
            for w, leg in zip(waypoints, legs(waypoints, origin), strict=True)]


TargetsOf = Callable[[dict[str, Any], "Origin"], list[Target]]  # a kind's (options as validated, origin) -> targets


def with_source(targets: list[Target], source: Source) -> list[Target]:
    return [t if t.source is not None else replace(t, source=source) for t in targets]
