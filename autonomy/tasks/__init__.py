"""Task plug-ins. `build_task(kind, options, ctx, to_ne)` makes one from a mission's validated options; the kinds
and their options are in registry.py (declared beside each task class)."""

from __future__ import annotations

from collections.abc import Callable

from . import registry
from .api import Task, TaskContext


def build_task(kind: str, options: dict, ctx: TaskContext,
               to_ne: Callable[[float, float], tuple[float, float]]) -> Task:
    """Resolve lat/lon options to the filter's NED frame with to_ne, then construct the task."""
    opts = dict(options)
    if "lat" in opts:
        opts["n"], opts["e"] = to_ne(opts.pop("lat"), opts.pop("lon"))
    if "waypoints" in opts:
        opts["waypoints"] = [(w["n"], w["e"]) if "n" in w else to_ne(w["lat"], w["lon"]) for w in opts["waypoints"]]
    return registry.get(kind).load()(opts, ctx)
