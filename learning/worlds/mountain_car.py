"""Mountain Car with a noisy reward (dissertation 5.5.3, as corrected in ERRATA).

Classic dynamics (Sutton & Barto): v <- clip(v + 0.001 (a - 1) - 0.0025 cos(3 x), -0.07, 0.07); x <- clip(x + v,
-1.2, 0.6), v = 0 at the left wall. Actions 0 push left, 1 none, 2 push right. R = -1 + eps per step,
eps ~ N(0, NOISE_VAR), and R = 1 on reaching x >= 0.5 (the printed R = eps - x paid more far from the goal).
Start (-0.5, 0); no policy reaches the goal in the printed 50 steps (about 100 at best), so episodes last up to
MAX_STEPS = 500.
"""

from __future__ import annotations

import math

import numpy as np

NOISE_VAR = 0.001
MAX_STEPS = 500
GOAL_X = 0.5
# (low, high) of each state component, as 5.5.3 prints them: x in [-1.2, 0.6], x_dot in [-0.07, 0.07]
STATE_BOUNDS = np.array([[-1.2, 0.6], [-0.07, 0.07]])


class MountainCar:
    n_actions = 3
    state_dim = 2

    def __init__(self, max_steps: int = MAX_STEPS):
        self.max_steps = max_steps
        self.rng = np.random.default_rng()
        self.state = np.array([-0.5, 0.0])
        self.steps = 0

    def reset(self, seed: int | None = None):
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self.state = np.array([-0.5, 0.0])
        self.steps = 0
        return self.state.copy(), {}

    @staticmethod
    def dynamics(x: float, v: float, a: int) -> tuple[float, float]:
        v = min(max(v + 0.001 * (a - 1) - 0.0025 * math.cos(3.0 * x), -0.07), 0.07)
        x = min(max(x + v, -1.2), 0.6)
        if x <= -1.2:
            v = 0.0
        return x, v

    def step(self, action: int):
        if action not in (0, 1, 2):
            raise ValueError(f"action must be 0, 1 or 2, got {action}")
        x, v = self.dynamics(*self.state, int(action))
        self.state = np.array([x, v])
        self.steps += 1
        done = x >= GOAL_X
        reward = 1.0 if done else -1.0 + math.sqrt(NOISE_VAR) * float(self.rng.standard_normal())
        return self.state.copy(), reward, done, self.steps >= self.max_steps and not done, {}
