"""The one table of task kinds. Each kind is declared once, beside its task class: its options (name, type,
default, unit, check, what it is for) and the class that flies it. `autonomy/mission.py` validates a mission's
tasks from this table alone, and the executor builds tasks from it.

    KIND = TaskKind("hold", "autonomy.tasks.basic:Hold", "hold position for a while", options=(
        Option("duration", NUM, required=True, unit="s", check=positive, doc="how long"),
        Option("depth", NUM, unit="m", check=depth, doc="hold at this depth (default: where it is)")))

The class is named by its import path and imported only when a mission is flown, so validating a mission imports
no learner (neither scipy nor torch). Built-in kinds are the `KIND`/`KINDS` of the modules in BUILTIN_MODULES;
`register(kind)` adds one (a test's). A plug-in kind comes from either of (docs/writing-a-task.md):
- an installed package's entry point in the group `murk.tasks`, named as the kind and naming its TaskKind
  (`orbit = my_package.orbit:KIND`), loaded the first time a mission names the kind;
- a mission task's `module:` field: a Python module name, or a .py file relative to the mission file, whose
  `KIND`/`KINDS` are registered before the task is validated (`load_module`).
A plug-in that fails to load, or that would replace a built-in kind, is a PluginError (one line). A plug-in's
task class is flown guarded (`_guarded`): an exception out of its own code ends the mission as a PluginFailed that
names the plug-in's file and line (`aborted: NameError: name 'Comand' is not defined (orbit_task.py:52, in tick,
the orbit plug-in)`), its traceback on the log's /log topic; and its summary() always starts with kind and done.
"""

from __future__ import annotations

import functools
import importlib
import importlib.util
import math
import os
import sys
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import metadata
from typing import Any

from .api import TaskFailed

# option types, as mission files write them
NUM, INT, STR, BOOL = "number", "integer", "string", "boolean"
NUMBERS = "numbers"  # a list of numbers (Option.length fixes how many)
POINTS = "points"  # a list of [a, b] pairs (waypoints)
RECORDS = "records"  # a list of mappings whose keys and types Option.fields gives (a pattern's steps)
BUILTIN_MODULES = ("autonomy.tasks.basic", "autonomy.tasks.learn_spgp", "autonomy.tasks.learn_hetero_pg")
ENTRY_POINT_GROUP = "murk.tasks"


class PluginError(RuntimeError):
    """A task plug-in could not be loaded: one line saying which and why."""


class PluginFailed(TaskFailed):
    """A plug-in task's own code raised: the exception, and where in the plug-in (file:line, the method)."""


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
        found = getattr(importlib.import_module(module), cls)
        return _guarded(found, self.name) if self.name in _PLUGINS else found


_KINDS: dict[str, TaskKind] = {}
_BUILTIN: set[str] = set()
_PLUGINS: set[str] = set()  # the kinds plug-ins registered (their task classes are flown _guarded)
GUARDED_CALLS = ("__init__", "start", "tick", "summary", "headline", "markers", "on_event", "close")
_loaded = False
_entry_points: dict[str, metadata.EntryPoint] | None = None


def register(kind: TaskKind) -> None:
    _KINDS[kind.name] = kind


def kinds() -> dict[str, TaskKind]:
    """The built-in kinds and those registered so far (plug-ins appear here once loaded)."""
    global _loaded
    if not _loaded:
        _loaded = True
        for name in BUILTIN_MODULES:
            for kind in _kinds_of(importlib.import_module(name)):
                _KINDS.setdefault(kind.name, kind)
                _BUILTIN.add(kind.name)
    return _KINDS


def names() -> list[str]:
    """Every kind a mission may name: built-in, registered, and the installed plug-ins' (not loaded)."""
    return sorted(set(kinds()) | set(plugin_entry_points()))


def get(name: str) -> TaskKind | None:
    """The kind called `name`, loading an installed plug-in's entry point the first time; None if none is."""
    kind = kinds().get(name)
    if kind is None and name in plugin_entry_points():
        kind = _load_entry_point(plugin_entry_points()[name])
    return kind


def plugin_entry_points() -> dict[str, metadata.EntryPoint]:
    """kind name -> the entry point of an installed package in the group murk.tasks (read once)."""
    global _entry_points
    if _entry_points is None:
        _entry_points = {ep.name: ep for ep in metadata.entry_points(group=ENTRY_POINT_GROUP)}
    return _entry_points


def _load_entry_point(ep: metadata.EntryPoint) -> TaskKind:
    dist = getattr(ep.dist, "name", None) or "an installed package"
    where = f"the task plug-in {ep.name!r} ({ENTRY_POINT_GROUP} entry point {ep.value!r} of {dist})"
    try:
        kind = ep.load()
    except Exception as exc:  # whatever the plug-in's import raises, the mission file gets one line
        raise PluginError(f"{where} failed to load: {type(exc).__name__}: {exc}") from None
    if not isinstance(kind, TaskKind):
        raise PluginError(f"{where} names a {type(kind).__name__}, not a TaskKind")
    if kind.name != ep.name:
        raise PluginError(f"{where} names the kind {kind.name!r}; the entry point must be called as its kind")
    _add_plugin(kind, where)
    return kind


def load_module(spec: str, base_dir: str = ".") -> list[TaskKind]:
    """A mission's `module:`: a module name (importable from sys.path or the mission file's folder) or a .py file
    (relative to the mission file); its KIND or KINDS are registered and returned."""
    where = f"the task module {spec!r}"
    try:
        if spec.endswith(".py"):
            module = _import_file(os.path.join(base_dir, spec))
        else:
            folder = os.path.abspath(base_dir)
            if folder not in sys.path:
                sys.path.append(folder)
            module = importlib.import_module(spec)
    except FileNotFoundError:
        raise PluginError(f"{where}: no such file {os.path.join(base_dir, spec)!r}") from None
    except Exception as exc:  # whatever the module's import raises, the mission file gets one line
        raise PluginError(f"{where} failed to load: {type(exc).__name__}: {exc}") from None
    found = _kinds_of(module)
    if not found or not all(isinstance(k, TaskKind) for k in found):
        raise PluginError(f"{where} has no KIND (a TaskKind) or KINDS (a tuple of them)")
    for kind in found:
        _add_plugin(kind, where)
    return list(found)


def _import_file(path: str):
    """Import a .py file as the module named by its file name (so a TaskKind target `orbit_task:Orbit` finds it)."""
    name = os.path.splitext(os.path.basename(path))[0]
    path = os.path.abspath(path)
    old = sys.modules.get(name)
    if old is not None and os.path.abspath(getattr(old, "__file__", "") or "") == path:
        return old
    if not os.path.isfile(path):
        raise FileNotFoundError(path)
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[name]
        raise
    return module


def _kinds_of(module) -> tuple[TaskKind, ...]:
    return tuple(getattr(module, "KINDS", ()) or ((module.KIND,) if hasattr(module, "KIND") else ()))


def _add_plugin(kind: TaskKind, where: str) -> None:
    kinds()
    if kind.name in _BUILTIN and _KINDS[kind.name] is not kind:
        raise PluginError(f"{where} declares {kind.name!r}, a built-in kind (a plug-in adds kinds, it replaces none)")
    register(kind)
    _PLUGINS.add(kind.name)


def _where(exc: BaseException, cls: type) -> str:
    """file:line and function of the innermost frame of the traceback in the plug-in's own module (else the
    innermost frame: where it called into something that raised)."""
    frames = traceback.extract_tb(exc.__traceback__)
    module_file = getattr(sys.modules.get(cls.__module__), "__file__", None)
    own = [f for f in frames if module_file and os.path.abspath(f.filename) == os.path.abspath(module_file)]
    frame = (own or frames or [None])[-1]
    return "unknown place" if frame is None else f"{frame.filename}:{frame.lineno}, in {frame.name}"


@functools.cache
def _guarded(cls: type, kind: str) -> type:
    """`cls` (a plug-in's task class) with each call the executor makes (GUARDED_CALLS) guarded: a TaskFailed it
    raises passes as it is; any other exception becomes a PluginFailed naming the plug-in's file and line, with
    the traceback on /log (the task's context's log). summary() always starts with the task's kind and done."""

    def guard(name: str, call):
        @functools.wraps(call)
        def guarded(self, *args, **kwargs):
            try:
                return call(self, *args, **kwargs)
            except TaskFailed:
                raise
            except Exception as exc:  # whatever a plug-in's code raises: one line that says where
                ctx = getattr(self, "ctx", None) or (args[1] if name == "__init__" and len(args) > 1 else None)
                if ctx is not None:
                    ctx.log("error", f"the {kind} plug-in's {name}() raised:\n{traceback.format_exc()}")
                raise PluginFailed(f"{type(exc).__name__}: {exc} ({_where(exc, cls)}, the {kind} plug-in)") from exc
        return guarded

    body = {name: guard(name, getattr(cls, name)) for name in GUARDED_CALLS if hasattr(cls, name)}
    summary = body.get("summary")
    if summary is not None:
        def with_kind(self):
            own = summary(self)
            return {"kind": self.kind, "done": self.done, **own} if isinstance(own, dict) else own
        body["summary"] = functools.wraps(summary)(with_kind)
    return type(cls.__name__, (cls,), {**body, "__module__": cls.__module__, "__qualname__": cls.__qualname__})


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
