"""The one table of task kinds. Each kind is declared once, beside its task class: its options (name, type,
default, unit, check, what it is for) and the class that flies it. `autonomy/mission.py` validates a mission's
tasks from this table alone, and the executor builds tasks from it.

    KIND = TaskKind("hold", "autonomy.tasks.basic:Hold", "hold position for a while", options=(
        Option("duration", NUM, required=True, unit="s", check=positive, doc="how long"),
        Option("depth", NUM, unit="m", check=depth, doc="hold at this depth (default: where it is)")))

The class is named by its import path and imported only when a mission is flown, so validating a mission imports
no learner (neither scipy nor torch). `register(kind)` adds a kind (a test's, or a plug-in's); built-in kinds are
the `KIND`/`KINDS` of the modules in BUILTIN_MODULES.
"""

from __future__ import annotations

import importlib
import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

# option types, as mission files write them
NUM, INT, STR, BOOL = "number", "integer", "string", "boolean"
NUMBERS = "numbers"  # a list of numbers (Option.length fixes how many)
POINTS = "points"  # a list of [a, b] pairs (waypoints)
RECORDS = "records"  # a list of mappings whose keys and types Option.fields gives (a pattern's steps)
BUILTIN_MODULES = ("autonomy.tasks.basic", "autonomy.tasks.learn_spgp", "autonomy.tasks.learn_hetero_pg")


@dataclass(frozen=True)
class CheckEnv:
    """What a check may know besides the value: the mission's safety limits, where the mission file is."""

    max_depth: float
    base_dir: str = "."
    homes: list = field(default_factory=list)  # (home or None, plan path) of each plan a task read


Check = Callable[[Any, CheckEnv], str | None]  # the value -> what is wrong with it, or None


@dataclass(frozen=True)
class Option:
    name: str
    type: str  # NUM | INT | STR | BOOL | NUMBERS | POINTS | RECORDS
    default: Any = None  # None: no default (absent unless given)
    required: bool = False
    unit: str = ""
    check: Check | None = None
    doc: str = ""
    length: int | None = None  # NUMBERS: exactly this many
    fields: dict[str, str] = field(default_factory=dict)  # RECORDS: key -> scalar type
    record_check: Callable[[dict, CheckEnv], list[tuple[str, str]]] | None = None  # RECORDS: [(key, problem)]


@dataclass(frozen=True)
class TaskKind:
    name: str
    target: str  # "module:Class"
    doc: str
    options: tuple[Option, ...] = ()
    # whole-task checks after each option passed its own: (values, env) -> [(option or "", problem)]
    validate: Callable[[dict[str, Any], CheckEnv], list[tuple[str, str]]] | None = None
    # where it sends the vehicle: (values, origin) -> [places.Target], held against the geofence, the depth limit
    # and the wire's range at load and at preflight (autonomy/mission.py: check_targets)
    targets: Callable[[dict[str, Any], Any], list] | None = None

    def option(self, name: str) -> Option | None:
        return next((o for o in self.options if o.name == name), None)

    def defaults(self) -> dict[str, Any]:
        return {o.name: o.default for o in self.options if o.default is not None}

    def load(self) -> type:
        module, _, cls = self.target.partition(":")
        return getattr(importlib.import_module(module), cls)


_KINDS: dict[str, TaskKind] = {}
_loaded = False


def register(kind: TaskKind) -> None:
    _KINDS[kind.name] = kind


def kinds() -> dict[str, TaskKind]:
    global _loaded
    if not _loaded:
        _loaded = True
        for name in BUILTIN_MODULES:
            module = importlib.import_module(name)
            for kind in getattr(module, "KINDS", ()) or (module.KIND,):
                _KINDS.setdefault(kind.name, kind)
    return _KINDS


def get(name: str) -> TaskKind | None:
    return kinds().get(name)


# ---------------------------------------------------------------------- common checks
def positive(v, env: CheckEnv) -> str | None:
    return None if v > 0 else f"must be > 0, got {v:g}"


def non_negative(v, env: CheckEnv) -> str | None:
    return None if v >= 0 else f"must be >= 0, got {v:g}"


def depth(v, env: CheckEnv) -> str | None:
    if v < 0:
        return f"{v:g} is above the surface (depth is metres below it, >= 0)"
    if v > env.max_depth:
        return f"{v:g} m is deeper than safety.max_depth ({env.max_depth:g} m)"
    return None


def one_of(*allowed: str) -> Check:
    def check(v, env: CheckEnv) -> str | None:
        return None if v in allowed else f"'{v}' is not allowed (allowed: {', '.join(allowed)})"
    return check


def within(lo: float, hi: float) -> Check:
    def check(v, env: CheckEnv) -> str | None:
        return None if lo <= v <= hi else f"must be {lo:g}..{hi:g}, got {v:g}"
    return check


MAX_NAME_BYTES = 255  # one path component, as Linux allows
MAX_PATH_CHARS = 1024


def saved_path(v, env: CheckEnv) -> str | None:
    """A file a task writes (`save:`): a path relative to the log directory, where `murk run` puts it (or the
    path `murk run --save` names instead)."""
    parts = v.replace("\\", "/").split("/")
    if not v.strip() or not parts[-1]:
        return "must name a file"
    if "\x00" in v:
        return "contains a NUL character"
    if os.path.isabs(v) or v.startswith("~"):
        return "must be relative: it is saved under the log directory (to save elsewhere: murk run --save PATH)"
    if ".." in parts:
        return "must stay under the log directory (no '..'; to save elsewhere: murk run --save PATH)"
    if len(v) > MAX_PATH_CHARS or any(len(p.encode()) > MAX_NAME_BYTES for p in parts):
        return f"too long (at most {MAX_PATH_CHARS} characters, {MAX_NAME_BYTES} bytes a name)"
    return None


def finite_numbers(v, env: CheckEnv) -> str | None:
    return None if all(math.isfinite(x) for x in v) else "every number must be finite"
