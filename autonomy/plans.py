"""QGroundControl `.plan` files: the items of a survey (`survey: plan:` in a mission), read as QGroundControl and
ArduSub mean them.

A plan is JSON (QGroundControl's Plan File Format): `{"fileType": "Plan", "version": 1, "mission": {"version": 2,
"plannedHomePosition": [lat, lon, alt AMSL], "items": [...], ...}, "geoFence": {...}, "rallyPoints": {...}}`. A
`SimpleItem` is one MAVLink mission item: `command`, `frame`, `params` [param1..4, lat, lon, alt], `autoContinue`,
`doJumpId`, and QGroundControl's own `Altitude`/`AltitudeMode`/`AMSLAltAboveTerrain`, which it derives from the
others (type-checked, not used). Every field murk knows is type-checked; unknown keys are skipped.

Items, each either flown or refused with its line (never dropped):
- 16 NAV_WAYPOINT: fly there; param1 is ArduSub's hold time (s) there; params 2-4 ArduSub ignores, so does murk.
- 19 NAV_LOITER_TIME: fly there and stay param1 s.
- 178 DO_CHANGE_SPEED: param2 m/s horizontal (param1 0 or 1; -1: no change) for the items after it, as ArduSub.
- anything else (RTL, LAND, TAKEOFF, DO_JUMP, camera items, complex survey items, ...): refused.
lat = lon = 0 on a position item means "where the previous item left off", as in ArduPilot.
Frames of a position item: 0 GLOBAL (alt AMSL: depth = surface AMSL - alt, the surface being the plan's home
altitude, else the EKF origin's), 3 GLOBAL_RELATIVE_ALT (alt above home, which for a submarine is at the surface:
depth = -alt). 10 GLOBAL_TERRAIN_ALT is refused: murk has no terrain (bottom) model.
A non-empty plan geofence is refused (the mission's `safety.geofence` is the fence); rally points are read and
ignored (murk never returns to launch).
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import yaml
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from .yaml_check import BOOL, INT, MAX_NESTING, NUM, STR, Checker, MissionError, compose_json, read_text, shown

MAX_PLAN_BYTES = 4 * 2 ** 20  # a plan of 10^4 items is ~3 MB
MAX_PLAN_ITEMS = 10_000
MAX_SPEED = 10.0  # m/s: a DO_CHANGE_SPEED above this is a typo for an underwater vehicle
NO_CHANGE = -1.0  # DO_CHANGE_SPEED param2: keep the speed
NAV_WAYPOINT, NAV_LOITER_TIME = mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_CMD_NAV_LOITER_TIME
DO_CHANGE_SPEED = mavlink.MAV_CMD_DO_CHANGE_SPEED
FRAME_AMSL, FRAME_RELATIVE = mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT
PLAN_FRAMES = {FRAME_AMSL: "GLOBAL", FRAME_RELATIVE: "GLOBAL_RELATIVE_ALT"}
TERRAIN_FRAMES = (mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT, mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT)
SUPPORTED = {NAV_WAYPOINT: "NAV_WAYPOINT", NAV_LOITER_TIME: "NAV_LOITER_TIME", DO_CHANGE_SPEED: "DO_CHANGE_SPEED"}
WHY_NOT = {  # what murk says of a common item it does not fly
    mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH: "ArduSub has no return to launch (end the mission with finish: surface)",
    mavlink.MAV_CMD_NAV_LAND: "ArduSub does not land (add a {kind: surface} task after the survey)",
    mavlink.MAV_CMD_NAV_TAKEOFF: "a submarine does not take off",
    mavlink.MAV_CMD_NAV_LOITER_UNLIM: "it never ends, so the survey would never finish (use NAV_LOITER_TIME)",
    mavlink.MAV_CMD_DO_JUMP: "jumps are not flown (repeat the items instead)",
}

TOP_KEYS = {"fileType": STR, "version": INT, "groundStation": STR, "mission": dict, "geoFence": dict,
            "rallyPoints": dict}
MISSION_KEYS = {"version": INT, "firmwareType": INT, "vehicleType": INT, "cruiseSpeed": NUM, "hoverSpeed": NUM,
                "globalPlanAltitudeMode": INT, "plannedHomePosition": list, "items": list}
ITEM_KEYS = {"type": STR, "command": INT, "frame": INT, "params": list, "autoContinue": BOOL, "doJumpId": INT,
             "Altitude": NUM, "AltitudeMode": INT, "AMSLAltAboveTerrain": NUM}
FENCE_KEYS = {"version": INT, "circles": list, "polygons": list, "breachReturn": list}
RALLY_KEYS = {"version": INT, "points": list}
NULLABLE = {"AMSLAltAboveTerrain", "Altitude"}


@dataclass(frozen=True)
class PlanItem:
    """One position item as flown: a waypoint (hold 0) or a loiter, and the speed of the leg to it."""

    command: int  # NAV_WAYPOINT or NAV_LOITER_TIME
    lat: float | None  # degrees; None: where the previous item left off (0, 0 in the file)
    lon: float | None
    alt: float  # m, as the file gives it in `frame`
    frame: int  # FRAME_AMSL or FRAME_RELATIVE
    hold: float  # s to stay there
    speed: float | None  # m/s of the leg to it (the last DO_CHANGE_SPEED before it; None: the vehicle's own)
    line: int
    where: str  # mission.items[i]


@dataclass(frozen=True)
class Plan:
    path: str
    home: tuple[float, float, float] | None  # plannedHomePosition: lat, lon, alt AMSL of the surface
    items: tuple[PlanItem, ...]

    def depth(self, item: PlanItem, origin_alt: float) -> float:
        """Metres below the surface: frame 3 is above home (the surface), frame 0 is AMSL against the plan's home
        altitude, or the EKF origin's when the plan has no home."""
        if item.frame == FRAME_RELATIVE:
            return -item.alt
        surface = self.home[2] if self.home is not None else origin_alt
        return surface - item.alt

    def surface_source(self) -> str:
        return "the plan's home" if self.home is not None else "the EKF origin"


def command_name(cmd: int) -> str:
    entry = mavlink.enums["MAV_CMD"].get(cmd)
    return entry.name.replace("MAV_CMD_", "") if entry is not None and not entry.name.endswith("ENUM_END") \
        else "unknown"


def load_plan(path: str) -> Plan:
    """A QGroundControl .plan -> Plan, or MissionError naming the plan's file and line."""
    text = read_text(path, MAX_PLAN_BYTES, "plan")
    try:
        data = json.loads(text)
    except RecursionError:
        raise MissionError(path, None, "", f"not a QGroundControl plan: nested deeper than {MAX_NESTING} levels",
                           "syntax") from None
    except ValueError as exc:
        raise MissionError(path, getattr(exc, "lineno", None), "",
                           f"not a QGroundControl plan (JSON): {getattr(exc, 'msg', exc)}", "syntax") from None
    root = compose_json(path, text, data)  # JSON is YAML: its composer gives line numbers
    ck = Checker(path)
    if root is None:
        ck.fail(root, "", "not a QGroundControl plan (the file is empty)")
    top = ck.mapping(root, "", TOP_KEYS, others=True)
    if top.get("fileType", (None,))[0] != "Plan" or "mission" not in top:
        ck.fail(root, "", "not a QGroundControl plan (needs fileType: Plan and mission.items)")
    _fence(ck, top)
    mission = ck.mapping(top["mission"][0], "mission", MISSION_KEYS, others=True)
    if "items" not in mission:
        ck.fail(top["mission"][1], "mission.items", "missing (a plan needs its items)")
    home = _home(ck, mission["plannedHomePosition"][1]) if "plannedHomePosition" in mission else None
    items_node = mission["items"][1]
    if len(items_node.value) > MAX_PLAN_ITEMS:
        ck.fail(items_node, "mission.items", f"{len(items_node.value)} items: at most {MAX_PLAN_ITEMS}")
    items: list[PlanItem] = []
    speed: float | None = None
    for i, node in enumerate(items_node.value):
        item, speed = _item(ck, node, f"mission.items[{i}]", speed)
        if item is not None:
            items.append(item)
    if not items:
        ck.fail(items_node, "mission.items", "no NAV_WAYPOINT (16) or NAV_LOITER_TIME (19) item to fly")
    return Plan(path=path, home=home, items=tuple(items))


def _fence(ck: Checker, top: dict) -> None:
    if "geoFence" in top:
        fence = ck.mapping(top["geoFence"][0], "geoFence", FENCE_KEYS, others=True)
        for key in ("circles", "polygons"):
            if key in fence and fence[key][0].value:
                ck.fail(fence[key][1], f"geoFence.{key}", "murk does not read a plan's geofence: give it as "
                        "safety.geofence in the mission (local metres about the EKF origin) and remove it here")
    if "rallyPoints" in top:
        ck.mapping(top["rallyPoints"][0], "rallyPoints", RALLY_KEYS, others=True)


def _latlon(ck: Checker, node, where: str, lat: float, lon: float) -> None:
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        ck.fail(node, where, f"latitude {lat:g}, longitude {lon:g}: must be within +-90 and +-180 degrees")


def _home(ck: Checker, node) -> tuple[float, float, float]:
    vals = ck.numbers(node, "mission.plannedHomePosition", 3)
    _latlon(ck, node, "mission.plannedHomePosition", vals[0], vals[1])
    return vals[0], vals[1], vals[2]


def _item(ck: Checker, node, where: str, speed: float | None) -> tuple[PlanItem | None, float | None]:
    """One item -> (the PlanItem it flies or None for a speed change, the speed from here on)."""
    if not isinstance(node, yaml.MappingNode):
        ck.fail(node, where, "expected a mapping (a SimpleItem)")
    f = _item_fields(ck, node, where)
    kind = f.get("type", ("SimpleItem",))[0]
    if kind != "SimpleItem":
        sub = next((shown(v.value) for k, v in node.value if isinstance(k, yaml.ScalarNode)
                    and k.value == "complexItemType" and isinstance(v, yaml.ScalarNode)), None)
        ck.fail(node, where, f"a {shown(kind)}{f' ({sub})' if sub else ''} is not supported: only SimpleItem "
                "(in QGroundControl, convert the pattern to waypoints)")
    for key in ("command", "params"):
        if key not in f:
            ck.fail(node, f"{where}.{key}", f"missing (a SimpleItem needs {key})")
    cmd, cmd_node = f["command"]
    params = _params(ck, f["params"][1], f"{where}.params")
    if cmd not in SUPPORTED:
        why = WHY_NOT.get(cmd, "murk flies only " + ", ".join(f"{k} {v}" for k, v in SUPPORTED.items()))
        ck.fail(cmd_node, f"{where}.command", f"command {cmd} ({command_name(cmd)}) is not supported: {why}")
    if cmd == DO_CHANGE_SPEED:
        return None, _speed(ck, f["params"][1], where, params, speed)
    frame, frame_node = f.get("frame", (None, node))
    if frame in TERRAIN_FRAMES:
        ck.fail(frame_node, f"{where}.frame", f"frame {frame} (altitude above terrain) is not supported: murk has "
                "no terrain model (use 0 GLOBAL, altitude AMSL, or 3 GLOBAL_RELATIVE_ALT)")
    if frame not in PLAN_FRAMES:
        ck.fail(frame_node, f"{where}.frame", f"frame {'missing' if frame is None else frame} is not supported "
                f"(allowed: {', '.join(f'{k} {v}' for k, v in PLAN_FRAMES.items())})")
    lat, lon, alt = params[4:7]
    for j, v in zip((4, 5, 6), (lat, lon, alt), strict=True):
        if v is None:
            ck.fail(f["params"][1], f"{where}.params[{j}]", "needs a number (latitude, longitude, altitude)")
    here = lat == 0.0 and lon == 0.0
    if not here:
        _latlon(ck, f["params"][1], f"{where}.params", lat, lon)
    hold = params[0] or 0.0
    if hold < 0:
        ck.fail(f["params"][1], f"{where}.params[0]", f"hold time {hold:g} s must be >= 0")
    return PlanItem(command=cmd, lat=None if here else lat, lon=None if here else lon, alt=alt, frame=frame,
                    hold=hold, speed=speed, line=node.start_mark.line + 1, where=where), speed


def _item_fields(ck: Checker, node, where: str) -> dict:
    fields = {}
    for knode, vnode in node.value:
        key = ck.key(knode, where)
        if key not in ITEM_KEYS:
            continue  # QGroundControl's own additions
        if key in fields:
            ck.fail(knode, f"{where}.{key}", "given twice")
        fields[key] = (ck.value(vnode, f"{where}.{key}", ITEM_KEYS[key], nullable=key in NULLABLE), vnode)
    return fields


def _params(ck: Checker, node, where: str) -> list[float | None]:
    if not isinstance(node, yaml.SequenceNode) or len(node.value) != 7:
        ck.fail(node, where, "expected a list of 7 numbers (param1..4, latitude, longitude, altitude; null allowed "
                "for param1..4)")
    return [ck.value(p, f"{where}[{j}]", NUM, nullable=True) for j, p in enumerate(node.value)]


def _speed(ck: Checker, node, where: str, params: list, speed: float | None) -> float | None:
    kind, value = params[0], params[1]
    if kind not in (0.0, 1.0, None):
        ck.fail(node, f"{where}.params[0]", f"speed type {kind:g} is not supported (climb and descent speeds are "
                "the vehicle's WPNAV_SPEED_UP/DN; allowed: 0 or 1, horizontal speed)")
    if value is None or value == NO_CHANGE:
        return speed
    if not 0.0 < value <= MAX_SPEED:
        ck.fail(node, f"{where}.params[1]", f"speed {value:g} m/s: must be in (0, {MAX_SPEED:g}] (or -1: no change)")
    return value
