"""Task plug-ins. `build_task(kind, options, ctx, origin)` makes one from a mission's validated options; the kinds
and their options are in registry.py (declared beside each task class), where they go in places.py."""

from __future__ import annotations

from typing import TYPE_CHECKING

from . import registry
from .api import Task, TaskContext
from .places import resolve_options

if TYPE_CHECKING:
    from ..geodesy import Origin


def build_task(kind: str, options: dict, ctx: TaskContext, origin: Origin) -> Task:
    """Resolve lat/lon options and waypoints to the filter's NED frame about `origin`, then construct the task."""
    return registry.get(kind).load()(resolve_options(options, origin), ctx)
