"""Gymnasium environments for Fig. 3.5 (CartPole, MountainCar, LunarLander), made the registry's way
(gymnasium.make: its time limit and wrappers) from the project's own install.

LunarLander needs the Box2D physics engine: murk depends on the `box2d` wheel directly (pyproject.toml), because
gymnasium's `[box2d]` extra pulls `box2d-py`, which has no wheels (a source build needing swig). Stepping needs
no pygame (only rendering does), but gymnasium's `gymnasium.envs.box2d` package imports CarRacing, which
imports pygame at module level. So LunarLander's module is loaded from its file under its registered name, and
`gymnasium.make` finds it already imported; the box2d package's __init__ never runs.
"""

from __future__ import annotations

import importlib.util
import os
import sys

LUNAR_MODULE = "gymnasium.envs.box2d.lunar_lander"


class MissingDependency(RuntimeError):
    """A Gymnasium environment whose physics package is not installed (one clear line)."""


def _load_lunar_lander() -> None:
    if LUNAR_MODULE in sys.modules:
        return
    try:
        import Box2D  # noqa: F401  the physics engine the module imports at its top
    except ImportError as exc:
        raise MissingDependency(f"LunarLander needs the box2d wheel: pip install box2d ({exc})") from None
    import gymnasium.envs

    path = os.path.join(os.path.dirname(gymnasium.envs.__file__), "box2d", "lunar_lander.py")
    spec = importlib.util.spec_from_file_location(LUNAR_MODULE, path)
    if spec is None or spec.loader is None:
        raise MissingDependency(f"gymnasium has no LunarLander module at {path}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[LUNAR_MODULE] = module
    try:
        spec.loader.exec_module(module)
    except Exception:
        del sys.modules[LUNAR_MODULE]
        raise


def make(env_id: str):
    """gymnasium.make(env_id), LunarLander included without pygame."""
    import gymnasium as gym

    if env_id.startswith("LunarLander"):
        _load_lunar_lander()
    return gym.make(env_id)
