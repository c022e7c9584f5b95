"""The mission's plan as the log shows it: what each task will fly to, along or around (its Markers) and the
geofence, in three forms written once at the start of the flight:

- `/mission/plan` (murk.MissionPlan, NED metres): what `murk logs plot` draws on its top view;
- `/mission/plan_scene` (foxglove.SceneUpdate, ENU, frame "world"): lines, spheres and cylinders for the 3D panel;
- `/mission/plan_geojson` (foxglove.GeoJSON): the same on the Map panel (longitude, latitude).
"""

from __future__ import annotations

import json
import math
from typing import Any

from ..geodesy import Origin
from ..geofence import Geofence
from ..tasks.api import Marker

FENCE_SIDES = 72  # a radius fence drawn as this many-sided polygon
COLORS = {"goto": (0.12, 0.47, 0.71), "path": (1.0, 0.5, 0.05), "circle": (0.17, 0.63, 0.17),
          "fence": (0.84, 0.15, 0.16)}
_IDENTITY = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}


def fence_outline(fence: Geofence) -> list[tuple[float, float]]:
    """The fence as a closed list of (n, e) points (empty: no fence)."""
    if fence.radius is not None:
        r = fence.radius
        return [(r * math.cos(2 * math.pi * k / FENCE_SIDES), r * math.sin(2 * math.pi * k / FENCE_SIDES))
                for k in range(FENCE_SIDES + 1)]
    if fence.polygon:
        return [*fence.polygon, fence.polygon[0]]
    return []


def plan_record(fence: Geofence, tasks: list[tuple[str, list[Marker]]], t: float) -> dict[str, Any]:
    """murk.MissionPlan: the fence and each task's markers, NED."""
    return {"t": t, "geofence": [list(p) for p in fence_outline(fence)],
            "tasks": [{"index": i, "kind": kind, "markers": [
                {"shape": m.shape, "label": m.label, "radius": m.radius, "points": [list(p) for p in m.points]}
                for m in markers]} for i, (kind, markers) in enumerate(tasks)]}


def _enu(p) -> dict[str, float]:
    n, e, d = p
    return {"x": float(e), "y": float(n), "z": -float(d)}


def _color(name: str, alpha: float = 1.0) -> dict[str, float]:
    r, g, b = COLORS[name]
    return {"r": r, "g": g, "b": b, "a": alpha}


def scene_update(plan: dict[str, Any], stamp: dict[str, int]) -> dict[str, Any]:
    """foxglove.SceneUpdate of a plan record: one entity per task, one for the fence."""
    entities = []
    fence = plan["geofence"]
    if fence:
        entities.append({"timestamp": stamp, "frame_id": "world", "id": "geofence", "frame_locked": False,
                         "lines": [{"type": 0, "pose": {"position": _enu((0, 0, 0)), "orientation": _IDENTITY},
                                    "thickness": 0.3, "scale_invariant": False,
                                    "points": [_enu((n, e, 0.0)) for n, e in fence], "color": _color("fence")}]})
    for task in plan["tasks"]:
        spheres, cylinders, lines, texts = [], [], [], []
        for m in task["markers"]:
            pts = m["points"]
            if m["shape"] == "path":
                lines.append({"type": 0, "pose": {"position": _enu((0, 0, 0)), "orientation": _IDENTITY},
                              "thickness": 0.15, "scale_invariant": False, "points": [_enu(p) for p in pts],
                              "color": _color("path")})
                spheres += [{"pose": {"position": _enu(p), "orientation": _IDENTITY},
                             "size": {"x": 0.6, "y": 0.6, "z": 0.6}, "color": _color("path")} for p in pts]
            elif m["shape"] == "circle":
                r = 2 * m["radius"]
                cylinders.append({"pose": {"position": _enu(pts[0]), "orientation": _IDENTITY},
                                  "size": {"x": r, "y": r, "z": 0.2}, "color": _color("circle", 0.35)})
            else:
                spheres.append({"pose": {"position": _enu(pts[0]), "orientation": _IDENTITY},
                                "size": {"x": 1.0, "y": 1.0, "z": 1.0}, "color": _color("goto")})
            texts.append({"pose": {"position": _enu(pts[0]), "orientation": _IDENTITY}, "billboard": True,
                          "font_size": 14.0, "scale_invariant": True, "color": _color("goto"),
                          "text": f"{task['index'] + 1} {m['label']}"})
        entities.append({"timestamp": stamp, "frame_id": "world", "id": f"task{task['index']}", "frame_locked": False,
                         "spheres": spheres, "cylinders": cylinders, "lines": lines, "texts": texts})
    return {"deletions": [], "entities": entities}


def geojson(plan: dict[str, Any], origin: Origin) -> dict[str, str]:
    """foxglove.GeoJSON of a plan record: a FeatureCollection in longitude, latitude."""

    def lonlat(n, e):
        lat, lon = origin.to_latlon(n, e)
        return [lon, lat]

    features = []
    if plan["geofence"]:
        features.append({"type": "Feature", "properties": {"name": "geofence"},
                         "geometry": {"type": "Polygon", "coordinates": [[lonlat(n, e) for n, e in plan["geofence"]]]}})
    for task in plan["tasks"]:
        for m in task["markers"]:
            name = f"{task['index'] + 1} {m['label']}"
            pts = m["points"]
            if m["shape"] == "path":
                geometry = {"type": "LineString", "coordinates": [lonlat(p[0], p[1]) for p in pts]}
            elif m["shape"] == "circle":
                n0, e0 = pts[0][0], pts[0][1]
                ring = [lonlat(n0 + m["radius"] * math.cos(a), e0 + m["radius"] * math.sin(a))
                        for a in (2 * math.pi * k / 36 for k in range(37))]
                geometry = {"type": "Polygon", "coordinates": [ring]}
            else:
                geometry = {"type": "Point", "coordinates": lonlat(pts[0][0], pts[0][1])}
            features.append({"type": "Feature", "properties": {"name": name}, "geometry": geometry})
    return {"geojson": json.dumps({"type": "FeatureCollection", "features": features})}
