"""Mission files: YAML (missions/*.yaml), validated into typed dataclasses before anything touches a vehicle.

A static error names the file, the line, the field, what is wrong and what is allowed, e.g.
    missions/x.yaml:14: tasks[1].tolerence: unknown key 'tolerence' (did you mean 'tolerance'?)
and `murk run` exits 2 with that one line. QGroundControl `.plan` files give waypoint lists (`survey: plan:`).
The task kinds and their options come from one table (autonomy/tasks/registry.py), declared beside each task.

    name: demo
    vehicle: {connection: tcp:127.0.0.1:5760, sysid: 255, compid: 191}   # connection omitted: embedded sim
    safety:
      geofence: {radius: 120}            # or {polygon: [[n, e], ...]}, local NED metres about the origin
      max_depth: 20                      # m
      max_duration: 900                  # s of vehicle time
      min_battery: 13.5                  # V
      link_loss: {action: continue, timeout: 30}
    estimator: {usbl_model: eq6_11, converged_std: 3.0}
    finish: surface                      # or hold
    params: {FS_PILOT_INPUT: 2}          # set at preflight
    tasks:
      - {kind: goto, n: 10, e: 0, depth: 3, tolerance: 1.5, timeout: 120}
      - {kind: goto, lat: -35.363161, lon: 149.165330, depth: 3}
      - {kind: hold, duration: 10}
      - {kind: pattern, steps: [{duration: 5, x: 300, z: 500}]}
      - {kind: survey, waypoints: [[0, 10], [10, 10]], depth: 3, via: guided}
      - {kind: survey, plan: lake.plan, via: auto}   # a QGroundControl plan: per-item depths, speeds, loiters
      - {kind: surface}
      - {kind: orbit, module: orbit_task.py, radius: 5}   # a plug-in kind (docs/writing-a-task.md)

Every place a task sends the vehicle (`TaskKind.targets`) is held against the geofence, the depth limit and the
wire's range by `check_targets`: at load when the EKF origin is known (`murk run --origin`, a plan's home, the
embedded simulator's), and again at preflight against the vehicle's own origin.
"""

from __future__ import annotations

import difflib
import json
import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import yaml

from .geodesy import Origin
from .geofence import Geofence
from .identity import AUTOPILOTS, MAV_TYPES
from .tasks import registry
from .tasks.api import auto_item_count
from .tasks.places import Source, Target, with_source
from .tasks.registry import NUMBERS, POINTS, RECORDS, CheckEnv, TaskKind
from .yaml_check import BOOL, FLOAT32_MAX, INT, NUM, STR, Checker, MissionError, compose, read_text, shown

if TYPE_CHECKING:
    from .vehicle_protocol import MissionProbe

__all__ = ["AutoMission", "Geofence", "Mission", "MissionError", "PlanFlight", "Safety", "TaskSpec", "VehicleSpec",
           "auto_capacity_problem", "auto_missions", "check_targets", "is_plan", "load_mission", "mission_from_plan"]

MAX_MISSION_BYTES = 2 ** 20
PARAM_ID_CHARS = 16  # MAVLink's param_id


@dataclass
class LinkLoss:
    action: str = "continue"  # continue | abort
    timeout: float = 30.0  # s of vehicle time to wait for the link to come back


@dataclass
class PilotOverride:
    """An operator taking the vehicle: a pilot's sticks, or a mode change (autonomy/mode_change.py), one policy.
    `action` unset: an override that outlasts `timeout` aborts, an operator's mode change yields."""

    hold: float = 3.0  # s of vehicle time with the pilot's sticks neutral (or silent) before the task resumes
    timeout: float = 120.0  # s of vehicle time an override may last before `action`
    action: str | None = None  # abort (the safe stop: surface, disarm) | yield (murk ends, the vehicle stays theirs)

    @property
    def sticks_action(self) -> str:
        """What a stick override that outlasts `timeout` does (abort unless the mission says)."""
        return self.action or "abort"

    @property
    def mode_action(self) -> str:
        """What an operator's mode change does (yield, a hand-over, unless the mission says)."""
        return self.action or "yield"


@dataclass
class Strangers:
    action: str = "abort"  # what a stranger's change to the vehicle does (autonomy/strangers.py): abort | warn


@dataclass
class Safety:
    geofence: Geofence = field(default_factory=Geofence)
    max_depth: float = 50.0
    max_duration: float = 3600.0
    min_battery: float = 0.0
    link_loss: LinkLoss = field(default_factory=LinkLoss)
    pilot_override: PilotOverride = field(default_factory=PilotOverride)
    strangers: Strangers = field(default_factory=Strangers)


@dataclass
class VehicleSpec:
    connection: str | None = None
    sysid: int = 255
    compid: int = 191
    target_system: int = 1
    type: str = "submarine"  # the MAV_TYPE the vehicle must heartbeat (autonomy/identity.py)
    autopilot: str = "ardupilotmega"  # the MAV_AUTOPILOT it must heartbeat


@dataclass
class TaskSpec:
    kind: str
    options: dict[str, Any]
    line: int | None = None
    index: int = 0


@dataclass
class Mission:
    name: str
    path: str
    text: str
    vehicle: VehicleSpec
    safety: Safety
    estimator: dict[str, Any]
    finish: str
    params: dict[str, float]
    tasks: list[TaskSpec]
    home: tuple[float, float, float] | None = None  # the first plan's home (lat, lon, alt AMSL), if any
    origin: Origin | None = None  # the EKF origin the targets were checked against at load (None: not known yet)
    chosen: list[str] = field(default_factory=list)  # what murk chose for the person (a plan flown directly)


# ----------------------------------------------------------------------- the schema
TOP_KEYS = {"name": STR, "vehicle": dict, "safety": dict, "estimator": dict, "finish": STR, "params": dict,
            "tasks": list}
VEHICLE_KEYS = {"connection": STR, "sysid": INT, "compid": INT, "target_system": INT, "type": STR, "autopilot": STR}
SAFETY_KEYS = {"geofence": dict, "max_depth": NUM, "max_duration": NUM, "min_battery": NUM, "link_loss": dict,
               "pilot_override": dict, "strangers": dict}
GEOFENCE_KEYS = {"radius": NUM, "polygon": list}
LINK_LOSS_KEYS = {"action": STR, "timeout": NUM}
PILOT_OVERRIDE_KEYS = {"hold": NUM, "timeout": NUM, "action": STR}
STRANGERS_KEYS = {"action": STR}
ESTIMATOR_KEYS = {"usbl_model": STR, "alpha_a": NUM, "alpha_x": NUM, "floor": NUM, "k": NUM, "constant_sigma": NUM,
                  "beacon": list, "processing_delay": NUM, "dvl_sigma": NUM, "heading_sigma_deg": NUM,
                  "depth_sigma": NUM, "converged_std": NUM, "initial_std": NUM, "gate": BOOL,
                  "experimental_learned": BOOL}
USBL_MODELS = ("eq6_11", "linear", "reported", "constant", "learned")
# usbl_model: learned is refused until it beats a mis-configured model (issue 16; docs/results/vehicle.md)
LEARNED_REFUSED = ("'learned' does not yet beat a mis-configured eq6_11 (docs/results/vehicle.md); to fly it "
                   "anyway add experimental_learned: true to estimator")


def _positive(ck: Checker, vals: dict, key: str, where: str, allow_zero: bool = False) -> None:
    if key in vals:
        v, node = vals[key]
        if v < 0 or (v == 0 and not allow_zero):
            ck.fail(node, f"{where}.{key}", f"must be {'>= 0' if allow_zero else '> 0'}, got {v:g}")


def _action(ck: Checker, vals: dict, where: str, allowed: tuple[str, ...]) -> str:
    """The mapping's `action`, one of `allowed` (a refusal in one line otherwise)."""
    v, node = vals["action"]
    if v not in allowed:
        ck.fail(node, f"{where}.action", f"'{v}' is not an action (allowed: {', '.join(allowed)})")
    return v


def load_mission(path: str, origin: Origin | None = None) -> Mission:
    """Parse and validate a mission file; raises MissionError (one line) for anything a person got wrong. Its
    targets are checked against `origin`, else against the first plan's home when a plan has one (else later:
    `check_targets`)."""
    return _load(path, read_text(path, MAX_MISSION_BYTES, "mission"), origin)


def _load(path: str, text: str, origin: Origin | None) -> Mission:
    """The mission `text` (of the file `path`, whose folder relative paths start from), validated."""
    ck = Checker(path)
    root = compose(path, text)
    if root is None:
        raise MissionError(path, None, "", "the file is empty (a mission needs at least name and tasks)", "syntax")
    top = ck.mapping(root, "", TOP_KEYS)
    for req in ("name", "tasks"):
        if req not in top:
            ck.fail(root, req, f"missing (a mission needs {req})")

    vehicle = VehicleSpec()
    if "vehicle" in top:
        v = ck.mapping(top["vehicle"][0], "vehicle", VEHICLE_KEYS)
        for key in VEHICLE_KEYS:
            if key in v:
                setattr(vehicle, key, v[key][0])
        for key in ("sysid", "compid", "target_system"):
            if key in v and not 1 <= v[key][0] <= 255:
                ck.fail(v[key][1], f"vehicle.{key}", f"must be 1..255, got {v[key][0]}")
        for key, names in (("type", MAV_TYPES), ("autopilot", AUTOPILOTS)):
            if key in v and v[key][0] not in names:
                near = difflib.get_close_matches(str(v[key][0])[:64], list(names), n=1)
                ck.fail(v[key][1], f"vehicle.{key}", f"unknown {key} {shown(v[key][0])} "
                        + (f"(did you mean '{near[0]}'?)" if near else "(pymavlink's enum names, lower case)"))

    safety = Safety()
    if "safety" in top:
        s = ck.mapping(top["safety"][0], "safety", SAFETY_KEYS)
        for key in ("max_depth", "max_duration"):
            _positive(ck, s, key, "safety")
            if key in s:
                setattr(safety, key, s[key][0])
        _positive(ck, s, "min_battery", "safety", allow_zero=True)
        if "min_battery" in s:
            safety.min_battery = s["min_battery"][0]
        if "geofence" in s:
            g = ck.mapping(s["geofence"][0], "safety.geofence", GEOFENCE_KEYS)
            if ("radius" in g) == ("polygon" in g):
                ck.fail(s["geofence"][1], "safety.geofence", "give exactly one of radius or polygon")
            if "radius" in g:
                _positive(ck, g, "radius", "safety.geofence")
                safety.geofence = Geofence(radius=g["radius"][0])
            else:
                pts = [tuple(ck.numbers(p, f"safety.geofence.polygon[{i}]", 2))
                       for i, p in enumerate(g["polygon"][0].value)]
                if len(pts) < 3:
                    ck.fail(g["polygon"][1], "safety.geofence.polygon", "needs at least 3 [n, e] points")
                safety.geofence = Geofence(polygon=pts)
        if "link_loss" in s:
            ll = ck.mapping(s["link_loss"][0], "safety.link_loss", LINK_LOSS_KEYS)
            if "action" in ll:
                safety.link_loss.action = _action(ck, ll, "safety.link_loss", ("continue", "abort"))
            _positive(ck, ll, "timeout", "safety.link_loss")
            if "timeout" in ll:
                safety.link_loss.timeout = ll["timeout"][0]
        if "pilot_override" in s:
            po = ck.mapping(s["pilot_override"][0], "safety.pilot_override", PILOT_OVERRIDE_KEYS)
            if "action" in po:
                safety.pilot_override.action = _action(ck, po, "safety.pilot_override", ("abort", "yield"))
            for key in ("hold", "timeout"):
                _positive(ck, po, key, "safety.pilot_override")
                if key in po:
                    setattr(safety.pilot_override, key, po[key][0])
        if "strangers" in s:
            st = ck.mapping(s["strangers"][0], "safety.strangers", STRANGERS_KEYS)
            if "action" in st:
                safety.strangers.action = _action(ck, st, "safety.strangers", ("abort", "warn"))

    estimator: dict[str, Any] = {}
    if "estimator" in top:
        est = ck.mapping(top["estimator"][0], "estimator", ESTIMATOR_KEYS)
        for key, (v, node) in est.items():
            if key == "beacon":
                v = tuple(ck.numbers(node, "estimator.beacon", 3))
            elif key == "usbl_model" and v not in USBL_MODELS:
                ck.fail(node, "estimator.usbl_model", f"'{v}' is not a model (allowed: {', '.join(USBL_MODELS)})")
            elif key == "usbl_model" and v == "learned" and not est.get("experimental_learned", (False,))[0]:
                ck.fail(node, "estimator.usbl_model", LEARNED_REFUSED)
            elif key not in ("gate", "usbl_model", "experimental_learned") and v <= 0:
                ck.fail(node, f"estimator.{key}", f"must be > 0, got {v:g}")
            if key != "experimental_learned":
                estimator[key] = v

    finish = "surface"
    if "finish" in top:
        finish, node = top["finish"]
        if finish not in ("surface", "hold"):
            ck.fail(node, "finish", f"'{finish}' is not a way to finish (allowed: surface, hold)")

    params: dict[str, float] = {}
    if "params" in top:
        pnode = top["params"][0]
        for knode, vnode in pnode.value:
            name = ck.key(knode, "params")
            if not name.isascii() or not name.isprintable() or not 0 < len(name) <= PARAM_ID_CHARS:
                ck.fail(knode, f"params.{name}", f"'{shown(name)}' is not a parameter name (ASCII, 1 to "
                        f"{PARAM_ID_CHARS} characters)")
            if name in params:
                ck.fail(knode, f"params.{name}", "given twice")
            params[name] = ck.value(vnode, f"params.{name}", NUM)

    tasks_node = top["tasks"][0]
    if not tasks_node.value:
        ck.fail(tasks_node, "tasks", "the list is empty (a mission needs at least one task)")
    env = CheckEnv(max_depth=safety.max_depth, base_dir=os.path.dirname(path))
    tasks = [_task(ck, node, i, env) for i, node in enumerate(tasks_node.value)]
    home = next((h for h, _ in env.homes if h is not None), None)
    mission = Mission(name=top["name"][0], path=path, text=text, vehicle=vehicle, safety=safety,
                      estimator=estimator, finish=finish, params=params, tasks=tasks, home=home)
    origin = origin or (Origin(*home) if home is not None else None)
    if origin is not None:
        check_targets(mission, origin)
        mission.origin = origin
    return mission


# ----------------------------------------------------------------------- a QGroundControl plan flown directly
PLAN_SUFFIX = ".plan"
PLAN_FENCE_MARGIN_M = 20.0  # the fence of a plan flown directly: a circle about the origin this far beyond its items
PLAN_DEPTH_MARGIN_M = 2.0  # its max depth: this far below its deepest item
PLAN_LINK_LOSS = LinkLoss(action="abort", timeout=20.0)  # as missions/lake_survey.yaml: no survey on a lost link
PLAN_VIA = "guided"
PLAN_TOLERANCE_M = 1.0  # m: a leg's end counts as reached this close (horizontally), as missions/lake_survey.yaml
MEASURE_DEPTH_M = 11_000.0  # the depth limit while the plan's extent is measured (any depth passes)


@dataclass(frozen=True)
class PlanFlight:
    """How `murk run FILE.plan` flies the plan: `murk run --tolerance`, `--via`."""

    tolerance: float = PLAN_TOLERANCE_M
    via: str = PLAN_VIA


def is_plan(path: str) -> bool:
    return path.endswith(PLAN_SUFFIX)


def plan_mission_text(plan_path: str, flight: PlanFlight, radius: float | None, max_depth: float) -> str:
    """The mission a plan flown directly is: one survey of the plan, then surface, with these safety limits."""
    fence = f", geofence: {{radius: {radius:.1f}}}" if radius is not None else ""
    ll = PLAN_LINK_LOSS
    return (f"# murk run {os.path.basename(plan_path)}: the plan flown as a survey, with the safety limits murk "
            f"chose (autonomy/mission.py: mission_from_plan)\n"
            f"name: {os.path.splitext(os.path.basename(plan_path))[0]}\n"
            f"safety: {{max_depth: {max_depth:.1f}{fence}, "
            f"link_loss: {{action: {ll.action}, timeout: {ll.timeout:g}}}}}\n"
            f"finish: surface\n"
            f"tasks:\n"
            f"  - {{kind: survey, plan: {json.dumps(os.path.basename(plan_path))}, via: {flight.via}, "
            f"tolerance: {flight.tolerance:g}}}\n"
            f"  - {{kind: surface}}\n")


def mission_from_plan(plan_path: str, origin: Origin | None = None, flight: PlanFlight = PlanFlight()) -> Mission:
    """A QGroundControl plan flown directly (`murk run lake_survey.plan`): the mission plan_mission_text writes,
    one survey of the plan's items (the survey task reads the plan, as from a mission file) and a surface, fenced
    by a circle about the origin (`origin`, else the plan's home) PLAN_FENCE_MARGIN_M beyond its farthest item,
    with max depth PLAN_DEPTH_MARGIN_M below its deepest. `Mission.chosen` says what was chosen, for murk run to
    print. A plan without a home needs `origin` (murk run --origin) to place its items."""
    measured = _load(plan_path + ".yaml", plan_mission_text(plan_path, flight, None, MEASURE_DEPTH_M), None)
    origin = origin or measured.origin
    if origin is None:
        raise MissionError(plan_path, None, "mission.plannedHomePosition", "the plan has no home, so murk cannot "
                           "place its items or fence them: give the EKF origin with murk run --origin LAT,LON[,ALT]",
                           "targets")
    survey = measured.tasks[0]
    targets = registry.get(survey.kind).targets(survey.options, origin)
    far = max((math.hypot(t.n, t.e) for t in targets if t.n is not None), default=0.0)
    deep = max((t.depth for t in targets if t.depth is not None), default=0.0)
    radius, max_depth = far + PLAN_FENCE_MARGIN_M, max(deep, 0.0) + PLAN_DEPTH_MARGIN_M
    mission = _load(plan_path + ".yaml", plan_mission_text(plan_path, flight, radius, max_depth), origin)
    s = mission.safety
    mission.chosen = [
        f"geofence: radius {radius:.1f} m about the origin ({origin.lat:.6f}, {origin.lon:.6f}): the plan's farthest "
        f"item {far:.1f} m + {PLAN_FENCE_MARGIN_M:g} m",
        f"max depth: {max_depth:.1f} m: its deepest item {deep:.1f} m + {PLAN_DEPTH_MARGIN_M:g} m",
        f"max duration {s.max_duration:g} s; link loss: {s.link_loss.action} after {s.link_loss.timeout:g} s; "
        f"legs via {flight.via}, reached within {flight.tolerance:g} m (--via, --tolerance); then surface",
        "to choose them yourself: a mission file with a survey of the plan (missions/lake_survey.yaml is one)"]
    return mission


def _task(ck: Checker, node, i: int, env: CheckEnv) -> TaskSpec:
    """One task, validated from its kind's declaration in the registry: known keys, types, required options,
    each option's check, then the kind's whole-task checks; defaults filled in."""
    where = f"tasks[{i}]"
    if not isinstance(node, yaml.MappingNode):
        ck.fail(node, where, "expected a mapping with a 'kind'")
    module_node = next((v for k, v in node.value if isinstance(k, yaml.ScalarNode) and k.value == "module"), None)
    if module_node is not None:  # a plug-in's kinds, registered before the kind is looked up
        try:
            registry.load_module(ck.value(module_node, f"{where}.module", STR), env.base_dir)
        except registry.PluginError as exc:
            ck.fail(module_node, f"{where}.module", str(exc))
    kind_node = next((v for k, v in node.value if isinstance(k, yaml.ScalarNode) and k.value == "kind"), None)
    if kind_node is None:
        ck.fail(node, f"{where}.kind", f"missing (allowed: {', '.join(registry.names())})")
    name = ck.value(kind_node, f"{where}.kind", STR)
    try:
        kind: TaskKind | None = registry.get(name)
    except registry.PluginError as exc:
        ck.fail(kind_node, f"{where}.kind", str(exc))
    if kind is None:
        near = difflib.get_close_matches(name, registry.names(), n=1) if len(name) <= 64 else []
        hint = f"did you mean '{near[0]}'?" if near else f"allowed: {', '.join(registry.names())}"
        ck.fail(kind_node, f"{where}.kind", f"unknown task kind '{shown(name)}' ({hint}; a plug-in kind needs its "
                                            "package installed or a module: field)")
    shapes = {o.name: (list if o.type in (NUMBERS, POINTS, RECORDS) else o.type) for o in kind.options}
    vals = ck.mapping(node, where, {"kind": STR, "module": STR, **shapes})
    values: dict[str, Any] = {}
    for opt in kind.options:
        if opt.name not in vals:
            if opt.required:
                ck.fail(node, f"{where}.{opt.name}", f"missing (a {name} task needs {opt.name})")
            continue
        value, vnode = vals[opt.name]
        at = f"{where}.{opt.name}"
        if opt.type == NUMBERS:
            value = ck.numbers(vnode, at, opt.length)
        elif opt.type == POINTS:
            value = [tuple(ck.numbers(p, f"{at}[{j}]", 2)) for j, p in enumerate(vnode.value)]
        elif opt.type == RECORDS:
            value = [_record(ck, r, f"{at}[{j}]", opt, env) for j, r in enumerate(vnode.value)]
        problem = opt.check(value, env) if opt.check is not None else None
        if problem:
            ck.fail(vnode, at, problem)
        values[opt.name] = value
    if kind.validate is not None:
        for key, problem in kind.validate(values, env):
            ck.fail(vals[key][1] if key in vals else node, f"{where}.{key}" if key else where, problem)
    return TaskSpec(kind=name, options={**kind.defaults(), **values}, line=node.start_mark.line + 1, index=i)


def _record(ck: Checker, rnode, where: str, opt, env: CheckEnv) -> dict[str, Any]:
    rv = ck.mapping(rnode, where, opt.fields)
    record = {k: v for k, (v, _) in rv.items()}
    for key, problem in (opt.record_check(record, env) if opt.record_check is not None else ()):
        ck.fail(rv[key][1] if key in rv else rnode, f"{where}.{key}", problem)
    return record


# ----------------------------------------------------------------------- where the tasks go
def check_targets(mission: Mission, origin: Origin) -> None:
    """Every target of every task, about `origin`: inside the geofence, between the surface and safety.max_depth,
    and within what the wire carries (finite; float32 local metres; int32 degE7 latitude and longitude). The first
    that is not raises MissionError at the line that planned it."""
    fence, max_depth = mission.safety.geofence, mission.safety.max_depth
    for spec in mission.tasks:
        kind = registry.get(spec.kind)
        if kind is None or kind.targets is None:
            continue
        own = Source(mission.path, spec.line, f"tasks[{spec.index}]")
        for t in with_source(kind.targets(spec.options, origin), own):
            problem = _target_problem(t, origin, fence, max_depth)
            if problem:
                raise MissionError(t.source.path, t.source.line, t.source.where, problem, "targets")


def _target_problem(t: Target, origin: Origin, fence: Geofence, max_depth: float) -> str | None:
    if t.depth is not None:
        if not math.isfinite(t.depth) or abs(t.depth) > FLOAT32_MAX:
            return f"depth {t.depth:g} m is not a number the vehicle can be sent"
        if t.depth < -1e-9:
            return f"depth {t.depth:g} m is above the surface{t.note}"
        if t.depth > max_depth:
            return f"depth {t.depth:g} m is deeper than safety.max_depth ({max_depth:g} m){t.note}"
    if t.n is None:
        return None
    if not all(math.isfinite(x) and abs(x) <= FLOAT32_MAX for x in (t.n, t.e)):
        return f"target ({t.n:g}, {t.e:g}) m is not a position the vehicle can be sent (float32 metres)"
    if not fence.contains(t.n, t.e):
        what = f"radius {fence.radius:g} m" if fence.radius is not None else "polygon"
        dist = math.hypot(t.n, t.e)
        far = f"{dist / 1000:.1f} km" if dist >= 10_000 else f"{dist:.1f} m"
        return (f"target ({t.n:.1f}, {t.e:.1f}) m, {far} from the origin ({origin.lat:.6f}, {origin.lon:.6f}), is "
                f"outside the geofence (safety.geofence {what})")
    lat, lon = origin.to_latlon(t.n, t.e)
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):  # no fence to stop it: the int32 degE7 range
        return (f"target ({t.n:.4g}, {t.e:.4g}) m from the origin ({origin.lat:g}, {origin.lon:g}) is off the "
                "globe (latitude beyond +-90 or longitude beyond +-180 degrees)")
    return None


# ----------------------------------------------------------------------- what the vehicle must hold
@dataclass(frozen=True)
class AutoMission:
    """An AUTO mission a task will upload: where the mission file plans it, and its size in items (home included,
    as tasks/api.py: auto_item_count counts what the executor uploads)."""

    where: str  # file:line: tasks[i]
    items: int


def auto_missions(mission: Mission) -> list[AutoMission]:
    """The AUTO missions of the mission's tasks: each task flown `via: auto` uploads its waypoints as one."""
    return [AutoMission(f"{mission.path}:{spec.line}: tasks[{spec.index}]", auto_item_count(spec.options["waypoints"]))
            for spec in mission.tasks if spec.options.get("via") == "auto" and spec.options.get("waypoints")]


def auto_capacity_problem(mission: Mission, probe: Callable[[int], MissionProbe]) -> str | None:
    """Whether the vehicle has room for the largest of the mission's AUTO missions, asked with `probe`
    (Link.probe_mission_capacity: a MISSION_COUNT of that size, cancelled once it is accepted); a refusal as one
    line. The largest alone is asked: a vehicle that takes it takes the smaller ones."""
    largest = max(auto_missions(mission), key=lambda a: a.items, default=None)
    if largest is None:
        return None
    answer = probe(largest.items)
    if answer.accepted:
        return None
    return (f"{largest.where}: the vehicle refused an AUTO mission of {largest.items} items (MISSION_COUNT "
            f"{largest.items} answered {answer.result_name}): it holds fewer; split the survey or fly it via: guided")
