"""The executor's own tasks: goto, hold, pattern (timed manual commands), survey (GUIDED legs or AUTO, from
waypoints or a QGroundControl plan), surface.

Positions are in the navigation filter's frame; the executor shifts GUIDED targets by the autopilot's drift so
the vehicle arrives where *our* estimate says.
"""

from __future__ import annotations

import math
import os
from dataclasses import replace

from ..plans import load_plan
from .api import MISSION_COUNT_MAX, Command, Leg, Marker, Observation, Task, TaskFailed, auto_item_count, auto_layout
from .places import Target, Waypoint, leg_targets, resolve_options
from .registry import INT, NUM, POINTS, RECORDS, STR, CheckEnv, Option, TaskKind, depth, one_of, positive

DEFAULT_TOLERANCE = 1.5  # m
DEFAULT_TIMEOUT = 300.0  # s (a survey: per waypoint)
DEPTH_TOLERANCE = 0.5  # m
SURFACE_TIMEOUT = 120.0  # s
SURFACED_DEPTH = 0.3  # m
PATTERN_MODES = ("MANUAL", "STABILIZE", "ALT_HOLD")
AXIS_RANGES = {"x": (-1000, 1000), "y": (-1000, 1000), "z": (0, 1000), "r": (-1000, 1000)}
VIA_DEFAULT = "guided"  # a survey's legs: GUIDED targets unless via: auto


def _arrived(obs: Observation, n: float, e: float, d: float, tol: float) -> bool:
    p = obs.position
    return math.hypot(p[0] - n, p[1] - e) <= tol and abs(p[2] - d) <= max(DEPTH_TOLERANCE, tol / 2)


class Goto(Task):
    kind = "goto"

    def __init__(self, options, ctx):
        super().__init__(options, ctx)
        self.target = (options["n"], options["e"], options["depth"])
        self.tolerance = options["tolerance"]
        self.timeout = options["timeout"]
        self.closest = math.inf

    def tick(self, obs):
        n, e, d = self.target
        dist = math.hypot(obs.position[0] - n, obs.position[1] - e)
        self.closest = min(self.closest, dist)
        if _arrived(obs, n, e, d, self.tolerance):
            self.done = True
            return Command(mode="GUIDED", position=self.target)
        if obs.t - self.started_at > self.timeout:
            raise TaskFailed(f"goto ({n:.1f}, {e:.1f}, {d:.1f}) timed out after {self.timeout:.0f} s "
                             f"(closest {self.closest:.1f} m)")
        yaw = math.atan2(e - obs.position[1], n - obs.position[0]) if dist > 3.0 else None
        return Command(mode="GUIDED", position=self.target, yaw=yaw, info={"distance": dist})

    def summary(self):
        return {**super().summary(), "target": list(self.target), "closest_m": self.closest}

    def markers(self):
        return [Marker("point", (self.target,), "goto")]


class Hold(Task):
    kind = "hold"

    def start(self, obs):
        super().start(obs)
        p = obs.position
        self.where = (float(p[0]), float(p[1]), self.options.get("depth", float(p[2])))

    def tick(self, obs):
        if obs.t - self.started_at >= self.options["duration"]:
            self.done = True
        return Command(mode="GUIDED", position=self.where)


class Pattern(Task):
    kind = "pattern"

    def tick(self, obs):
        elapsed = obs.t - self.started_at
        for step in self.options["steps"]:
            if elapsed < step["duration"]:
                axes = (step.get("x", 0), step.get("y", 0), step.get("z", 500), step.get("r", 0))
                return Command(mode=self.options["mode"], manual=axes)
            elapsed -= step["duration"]
        self.done = True
        return Command(mode=self.options["mode"], manual=Command.neutral().manual)


class Survey(Task):
    """A list of legs, each at its own depth and speed with its own hold: offset-corrected GUIDED legs (default),
    or one AUTO mission shifted once (autonomy/tasks/api.py: auto_layout)."""

    kind = "survey"

    def __init__(self, options, ctx):
        super().__init__(options, ctx)
        self.legs: list[Leg] = list(options["waypoints"])
        self.tolerance = options["tolerance"]
        self.timeout = options.get("timeout", DEFAULT_TIMEOUT * len(self.legs) + sum(leg.hold for leg in self.legs))
        self.via = options["via"]
        self.leg = 0
        self.arrived_at: float | None = None  # GUIDED: when the current leg's point was reached (its hold began)
        self.uploaded = False
        self.residuals: list[float] = []  # AUTO: distance of our estimate from each waypoint when reached
        self._leg_of_seq = {seq: i for seq, (what, i) in enumerate(auto_layout(self.legs), start=1) if what == "nav"}
        self._last_obs: Observation | None = None

    def start(self, obs):
        super().start(obs)
        prev = (float(obs.position[0]), float(obs.position[1]))
        legs = []
        for leg in self.legs:  # a leg without n, e (a plan's lat = lon = 0) is where the previous one ended
            if leg.n is None:
                leg = replace(leg, n=prev[0], e=prev[1])
            legs.append(leg)
            prev = (leg.n, leg.e)
        self.legs = legs

    def tick(self, obs):
        if obs.t - self.started_at > self.timeout:
            raise TaskFailed(f"survey timed out after {self.timeout:.0f} s at leg {self.leg + 1}/{len(self.legs)}")
        if self.via == "auto":
            if not self.uploaded:
                self.uploaded = True
                return Command(upload_auto=list(self.legs), mode="AUTO")
            if self.leg >= len(self.legs):
                self.done = True
            self._last_obs = obs
            return Command(mode="AUTO", info={"leg": self.leg})
        leg = self.legs[self.leg]
        if self.arrived_at is None and _arrived(obs, leg.n, leg.e, leg.depth, self.tolerance):
            self.arrived_at = obs.t
        if self.arrived_at is not None and obs.t - self.arrived_at >= leg.hold:
            self.leg += 1
            self.arrived_at = None
            if self.leg >= len(self.legs):
                self.done = True
                return Command(mode="GUIDED", position=(leg.n, leg.e, leg.depth))
            leg = self.legs[self.leg]
        info = {"leg": self.leg} if self.arrived_at is None else {"leg": self.leg, "holding_s": obs.t - self.arrived_at}
        return Command(mode="GUIDED", position=(leg.n, leg.e, leg.depth), speed=leg.speed, info=info)

    def on_event(self, kind, data):
        if kind == "item_reached" and self.via == "auto" and self._leg_of_seq.get(data.get("seq")) == self.leg:
            obs = self._last_obs
            if obs is not None:
                leg = self.legs[self.leg]
                self.residuals.append(math.hypot(obs.position[0] - leg.n, obs.position[1] - leg.e))
            self.leg += 1

    def markers(self):
        """The legs as a path (a leg that starts where the last one ended adds no point); each hold a ring."""
        pts = tuple((leg.n, leg.e, leg.depth) for leg in self.legs if leg.n is not None)
        holds = [Marker("circle", ((leg.n, leg.e, leg.depth),), f"hold {leg.hold:g} s", self.tolerance)
                 for leg in self.legs if leg.n is not None and leg.hold > 0]
        return ([Marker("path", pts, f"survey via {self.via}")] if pts else []) + holds

    def summary(self):
        out = {**super().summary(), "via": self.via, "legs": len(self.legs), "legs_done": self.leg}
        if self.residuals:
            out["auto_residual_m"] = self.residuals
        return out


class Surface(Task):
    """SURFACE until the vehicle is at the surface: by our depth, or by ArduSub's own hand-over to ALT_HOLD there
    (SURFACE_COMPLETE, which the executor passes on as the event `surface_complete`)."""

    kind = "surface"
    handed_over = False

    def on_event(self, kind, data):
        if kind == "surface_complete":
            self.handed_over = True

    def tick(self, obs):
        if self.handed_over:  # the vehicle's mode is its own now: ask for none
            self.done = True
            return Command(manual=Command.neutral().manual)
        if obs.position[2] < SURFACED_DEPTH:
            self.done = True
        elif obs.t - self.started_at > self.options["timeout"]:
            raise TaskFailed("surface timed out")
        return Command(mode="SURFACE", manual=Command.neutral().manual)


# ---------------------------------------------------------------------- the kinds, for the registry
def _goto_checks(v: dict, env: CheckEnv) -> list[tuple[str, str]]:
    has_ne, has_ll = ("n" in v or "e" in v), ("lat" in v or "lon" in v)
    if has_ne == has_ll or (has_ne and not ("n" in v and "e" in v)) or (has_ll and not ("lat" in v and "lon" in v)):
        return [("", "a goto needs either n and e (local NED metres) or lat and lon")]
    if has_ll and (abs(v["lat"]) > 90 or abs(v["lon"]) > 180):
        return [("lat", "latitude must be within +-90 and longitude within +-180")]
    return []


def _survey_checks(v: dict, env: CheckEnv) -> list[tuple[str, str]]:
    """Exactly one of waypoints and plan; a plan is read here (its own errors name the plan file and line). Both
    become Waypoints: n/e at the task's depth, or the plan's items at their own altitudes (the task's depth, when
    given, overrides them)."""
    if ("waypoints" in v) == ("plan" in v):
        return [("", "a survey needs exactly one of waypoints or plan")]
    source = "waypoints"
    if "waypoints" in v:
        if not v["waypoints"]:
            return [("waypoints", "the list is empty")]
        if "depth" not in v:
            return [("depth", "missing (a survey of waypoints needs depth; a plan's items carry their own)")]
        v["waypoints"] = [Waypoint(n=n, e=e, depth=v["depth"]) for n, e in v["waypoints"]]
    else:
        plan = load_plan(os.path.join(env.base_dir, v.pop("plan")))
        env.homes.append((plan.home, plan.path))
        v["waypoints"] = [Waypoint.from_plan(plan, item, v.get("depth")) for item in plan.items]
        source = "plan"
    if v.get("via", VIA_DEFAULT) == "auto":  # one AUTO mission: its item count must fit MISSION_COUNT's uint16
        items = auto_item_count(v["waypoints"])
        if items > MISSION_COUNT_MAX:
            return [(source, f"as one AUTO mission (via: auto) this survey is {items} items (home, an item per "
                     f"point, a DO_CHANGE_SPEED where the speed changes), more than MAVLink's MISSION_COUNT carries "
                     f"({MISSION_COUNT_MAX}): split it into several surveys, or fly it via: guided")]
    return []


def _goto_targets(v: dict, origin) -> list[Target]:
    o = resolve_options(v, origin)
    return [Target(o["n"], o["e"], o["depth"])]


def _hold_targets(v: dict, origin) -> list[Target]:
    return [Target(None, None, v["depth"])] if "depth" in v else []


def _survey_targets(v: dict, origin) -> list[Target]:
    return leg_targets(v["waypoints"], origin)


def _step_checks(step: dict, env: CheckEnv) -> list[tuple[str, str]]:
    out = []
    if "duration" not in step:
        out.append(("duration", "missing (each step needs a duration)"))
    elif step["duration"] <= 0:
        out.append(("duration", f"must be > 0, got {step['duration']:g}"))
    for axis, (lo, hi) in AXIS_RANGES.items():
        if axis in step and not lo <= step[axis] <= hi:
            out.append((axis, f"must be {lo}..{hi}"))
    return out


TOLERANCE = Option("tolerance", NUM, DEFAULT_TOLERANCE, unit="m", check=positive,
                   doc="arrived when the estimate is this close horizontally")
KINDS = (
    TaskKind("goto", "autonomy.tasks.basic:Goto", "GUIDED to one point (n, e or lat, lon) at a depth", options=(
        Option("n", NUM, unit="m", doc="north of the origin"), Option("e", NUM, unit="m", doc="east of the origin"),
        Option("lat", NUM, unit="deg"), Option("lon", NUM, unit="deg"),
        Option("depth", NUM, required=True, unit="m", check=depth, doc="metres below the surface"),
        TOLERANCE,
        Option("timeout", NUM, DEFAULT_TIMEOUT, unit="s", check=positive, doc="fail after this long")),
        validate=_goto_checks, targets=_goto_targets),
    TaskKind("hold", "autonomy.tasks.basic:Hold", "hold position (GUIDED) for a while", options=(
        Option("duration", NUM, required=True, unit="s", check=positive),
        Option("depth", NUM, unit="m", check=depth, doc="hold at this depth (default: where it is)")),
        targets=_hold_targets),
    TaskKind("pattern", "autonomy.tasks.basic:Pattern", "timed MANUAL_CONTROL steps", options=(
        Option("steps", RECORDS, required=True, fields={"duration": NUM, "x": INT, "y": INT, "z": INT, "r": INT},
               record_check=_step_checks, doc="[{duration, x, y, z, r}], MANUAL_CONTROL units"),
        Option("mode", STR, "ALT_HOLD", check=one_of(*PATTERN_MODES)))),
    TaskKind("survey", "autonomy.tasks.basic:Survey", "waypoints, or a QGroundControl plan's items (each at its own "
             "depth, speed and hold), as GUIDED legs or one AUTO mission", options=(
        Option("waypoints", POINTS, unit="m", doc="[[n, e], ...] at `depth`"),
        Option("plan", STR, doc="a QGroundControl .plan, relative to the mission file (see below)"),
        Option("depth", NUM, unit="m", check=depth, doc="the depth of `waypoints` (required with them); with a "
               "plan, an optional override of every item's own altitude"),
        TOLERANCE,
        Option("via", STR, VIA_DEFAULT, check=one_of("guided", "auto")),
        Option("timeout", NUM, unit="s", check=positive, doc=f"fail after this long (default {DEFAULT_TIMEOUT:g} s "
                                                             "per waypoint, plus the holds)")),
        validate=_survey_checks, targets=_survey_targets),
    TaskKind("surface", "autonomy.tasks.basic:Surface", "SURFACE mode until the vehicle is up", options=(
        Option("timeout", NUM, SURFACE_TIMEOUT, unit="s", check=positive),)),
)
