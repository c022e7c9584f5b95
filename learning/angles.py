"""One angle convention for all of murk's learning and navigation code: wrapped to (-pi, pi]."""

from __future__ import annotations

import math

import numpy as np


def wrap(a: float) -> float:
    """An angle (rad) wrapped to (-pi, pi]."""
    a = math.atan2(math.sin(a), math.cos(a))
    return math.pi if a == -math.pi else a


def wrap_array(a: np.ndarray) -> np.ndarray:
    """Angles (rad) wrapped to (-pi, pi], elementwise."""
    out = np.arctan2(np.sin(a), np.cos(a))
    return np.where(out == -np.pi, np.pi, out)
