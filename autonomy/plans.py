"""QGroundControl `.plan` files: the waypoints of a survey (`survey: plan:` in a mission)."""

from __future__ import annotations

import json
import math

import yaml

from .yaml_check import NUM, Checker, MissionError

PLAN_FRAMES = {0: "GLOBAL", 3: "GLOBAL_RELATIVE_ALT"}


def load_plan(path: str) -> list[tuple[float, float, float]]:
    """A QGroundControl .plan -> [(lat, lon, depth)] of its NAV_WAYPOINT items (alt <= 0 is depth)."""
    try:
        with open(path, encoding="utf-8") as fh:
            text = fh.read()
    except FileNotFoundError:
        raise MissionError(path, None, "", "no such plan file") from None
    ck = Checker(path)
    try:
        json.loads(text)
        root = yaml.compose(text)  # JSON is YAML: the composer gives line numbers
    except (ValueError, yaml.YAMLError) as exc:
        raise MissionError(path, getattr(exc, "lineno", None), "", f"not a QGroundControl plan (JSON): {exc}") \
            from None

    def child(node, key):
        if isinstance(node, yaml.MappingNode):
            for k, v in node.value:
                if k.value == key:
                    return v
        return None

    mission = child(root, "mission")
    items = child(mission, "items") if mission is not None else None
    if child(root, "fileType") is None or child(root, "fileType").value != "Plan" or items is None:
        ck.fail(root, "", "not a QGroundControl plan (needs fileType: Plan and mission.items)")
    out = []
    for i, item in enumerate(items.value):
        where = f"mission.items[{i}]"
        if (child(item, "type") or item).value != "SimpleItem":
            ck.fail(item, where, "only SimpleItem waypoints are supported (no complex survey items)")
        cmd = child(item, "command")
        if cmd is None or int(cmd.value) != 16:
            continue  # not a waypoint (speed changes etc.)
        frame = child(item, "frame")
        if frame is None or int(frame.value) not in PLAN_FRAMES:
            ck.fail(frame or item, f"{where}.frame", f"frame {frame.value if frame else '?'} is not supported "
                    f"(allowed: {', '.join(f'{k} {v}' for k, v in PLAN_FRAMES.items())})")
        params = child(item, "params")
        vals = [ck.value(p, f"{where}.params[{j}]", NUM) if p.value not in ("null", "") else float("nan")
                for j, p in enumerate(params.value)] if params is not None else []
        if len(vals) != 7 or not all(math.isfinite(v) for v in vals[4:7]):
            ck.fail(params or item, f"{where}.params", "needs 7 numbers with finite lat, lon, alt")
        lat, lon, alt = vals[4:7]
        if alt > 0:
            ck.fail(params, f"{where}.params[6]", f"altitude {alt:g} is above the surface (use 0 or a negative "
                    "altitude: it is minus the depth)")
        out.append((lat, lon, -alt))
    if not out:
        ck.fail(items, "mission.items", "no NAV_WAYPOINT (16) items")
    return out
