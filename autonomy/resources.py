"""The files murk ships beside its code: the mission files, the Foxglove layout, and (in a source checkout only)
the benchmarks.

An installed murk (the wheel) has the missions and the layout as package data, `autonomy/missions/` and
`autonomy/foxglove/` (setup.py puts them there); a source checkout has them as the top-level `missions/` and
`foxglove/` folders. Either way `murk run demo` flies the shipped demo, and `murk missions` lists what is shipped.
"""

from __future__ import annotations

import os
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent
CHECKOUT = PACKAGE.parent  # the repository root, when this is a source checkout
MISSION_SUFFIX = ".yaml"
LAYOUT = "murk_layout.json"


def is_checkout() -> bool:
    """True when autonomy/ is imported from a source checkout (its pyproject.toml beside it), not an install."""
    return (CHECKOUT / "pyproject.toml").is_file() and (CHECKOUT / "autonomy").resolve() == PACKAGE


def _shipped(name: str) -> Path | None:
    for folder in (PACKAGE / name, CHECKOUT / name if is_checkout() else None):
        if folder is not None and folder.is_dir():
            return folder
    return None


def missions_dir() -> Path | None:
    return _shipped("missions")


def shipped_missions() -> dict[str, Path]:
    """name -> path of every shipped mission file (demo, rings, ...)."""
    folder = missions_dir()
    if folder is None:
        return {}
    return {p.stem: p for p in sorted(folder.glob(f"*{MISSION_SUFFIX}"))}


def resolve_mission(arg: str) -> str:
    """MISSION as `murk run` takes it: a file that exists is itself; otherwise a shipped mission's name (`demo`),
    file name (`demo.yaml`) or source-checkout path (`missions/demo.yaml`) is the shipped file. Anything else is
    returned unchanged (load_mission then says there is no such file)."""
    if os.path.exists(arg):
        return arg
    head, base = os.path.split(arg)
    stem = base[: -len(MISSION_SUFFIX)] if base.endswith(MISSION_SUFFIX) else base
    if head.rstrip("/") in ("", "missions"):
        found = shipped_missions().get(stem)
        if found is not None:
            return str(found)
    return arg


def description(path: Path) -> str:
    """A mission file's first comment line (what it flies), without the '#'."""
    with open(path, encoding="utf-8") as fh:
        for line in fh:
            if line.startswith("#"):
                return line.lstrip("# ").strip()
            if line.strip():
                break
    return ""


def foxglove_layout() -> Path | None:
    folder = _shipped("foxglove")
    return folder / LAYOUT if folder is not None and (folder / LAYOUT).is_file() else None


def benchmarks_dir() -> Path | None:
    """benchmarks/ of a source checkout; an installed murk has none."""
    folder = CHECKOUT / "benchmarks"
    return folder if is_checkout() and folder.is_dir() else None
