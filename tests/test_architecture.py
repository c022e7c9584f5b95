"""The map in docs/architecture.md, checked where a test can check it: autonomy's import graph has no circle, the
packages' arrows point one way, and the copies that two packages keep of one fact (they must not import each
other) agree."""

from __future__ import annotations

import ast
import os

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _modules(package: str) -> dict[str, str]:
    """Module name -> file, for every module of `package`."""
    out = {}
    for dirpath, _, files in os.walk(os.path.join(ROOT, package)):
        for f in files:
            if f.endswith(".py"):
                path = os.path.join(dirpath, f)
                name = os.path.relpath(path, ROOT)[:-3].replace(os.sep, ".")
                out[name.removesuffix(".__init__")] = path
    return out


def _imports(name: str, path: str, known: dict[str, str]) -> set[str]:
    """The modules of `known` that a module imports anywhere: at the top, in a function, under TYPE_CHECKING."""
    tree = ast.parse(open(path).read(), filename=path)
    package = name if path.endswith("__init__.py") else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[:len(parts) - (node.level - 1)])
                base = f"{base}.{node.module}" if node.module else base
            else:
                base = node.module or ""
            for a in node.names:
                sub = f"{base}.{a.name}"
                found.add(sub if sub in known else base)
    return {m for m in found if m in known and m != name}


def _circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    return out


def test_the_circle_finder_finds_a_circle():
    assert _circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _circles({"a": {"b"}, "b": set()}) == []


def test_autonomys_imports_have_no_circle():
    """Counting every import (a function's, and those under TYPE_CHECKING: a type that needs its user's module is
    a seam drawn the wrong way). A package imports its own modules from __init__ and they may import names back
    from it only where the package is not importing them: here, none does."""
    mods = _modules("autonomy")
    graph = {name: _imports(name, path, mods) for name, path in mods.items()}
    assert _circles(graph) == []


def test_the_link_loads_no_task_registry():
    """The link, its keepalive, its clock and its wire constants import nothing of the tasks or the mission files."""
    mods = _modules("autonomy")
    graph = {name: _imports(name, path, mods) for name, path in mods.items()}
    seen, todo = set(), ["autonomy.link"]
    while todo:
        m = todo.pop()
        if m not in seen:
            seen.add(m)
            todo.extend(graph[m])
    assert not {m for m in seen if m.startswith(("autonomy.tasks", "autonomy.mission", "autonomy.plans"))}, seen


def test_packages_point_one_way():
    """learning and vehicle_sim import nothing of ours; autonomy imports learning, and vehicle_sim nowhere but where
    it launches the simulator."""
    for pkg, banned in (("vehicle_sim", ("autonomy", "learning")), ("learning", ("autonomy", "vehicle_sim"))):
        for name, path in _modules(pkg).items():
            tree = ast.parse(open(path).read(), filename=path)
            for node in ast.walk(tree):
                if isinstance(node, ast.Import | ast.ImportFrom):
                    names = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module or ""]
                    assert not any(n.split(".")[0] in banned for n in names if n) or getattr(node, "level", 0), \
                        (name, names)


def test_the_mode_tables_agree():
    """autonomy/wire.py and vehicle_sim/autopilot.py each build ArduSub's mode table from pymavlink's."""
    from autonomy import wire
    from vehicle_sim import autopilot

    assert wire.MODE_NAMES == autopilot.MODE_NAMES
    assert wire.FORCE_ARM_MAGIC == autopilot.FORCE_ARM_MAGIC
