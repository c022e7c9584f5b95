"""The planar autonomous surface vehicle of dissertation 5.5.3 (as corrected in ERRATA).

State (x, y, theta, theta_dot); constant speed V = 3 m/s, step DELTA = 1 s, the commanded rate omega in
[-15, 15] deg/s realised through a T = 3 step lag:
    x += DELTA V cos(theta),  y += DELTA V sin(theta),  theta += DELTA theta_dot,
    theta_dot += (DELTA / T)(omega - theta_dot).
Reward R = R_min + (R_goal - R_min) exp(-d / delta) + eps (highest at the goal), R_min = -1, R_goal = 10,
delta = 10 m, eps ~ N(0, 0.001); the episode ends within 10 m of (50, 50) or after 100 steps. The policy is linear,
omega = K e_theta with e_theta = atan2(50 - y, 50 - x) - theta wrapped to (-pi, pi]; the learner's "action" is the
gain K (a line search picks it).
"""

from __future__ import annotations

import math

import numpy as np

from ..angles import wrap

V, DELTA, T_LAG = 3.0, 1.0, 3.0
OMEGA_MAX = math.radians(15.0)
GOAL = np.array([50.0, 50.0])
GOAL_RADIUS = 10.0
R_MIN, R_GOAL, REWARD_SCALE = -1.0, 10.0, 10.0
NOISE_VAR = 0.001
MAX_STEPS = 100


def heading_error(x: float, y: float, theta: float) -> float:
    return wrap(math.atan2(GOAL[1] - y, GOAL[0] - x) - theta)


def shaped_reward(d: float) -> float:
    return R_MIN + (R_GOAL - R_MIN) * math.exp(-d / REWARD_SCALE)


class ASV:
    state_dim = 4
    action_dim = 1  # the gain K
    angle_dims = (2,)

    def __init__(self, max_steps: int = MAX_STEPS, start=(0.0, 0.0, 0.0)):
        self.max_steps, self.start = max_steps, start
        self.rng = np.random.default_rng()
        self.state = np.zeros(4)
        self.steps = 0

    def reset(self, seed: int | None = None):
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        x, y, th = self.start
        self.state = np.array([x, y, th + 0.2 * float(self.rng.standard_normal()), 0.0])
        self.steps = 0
        return self.state.copy(), {}

    def omega(self, gain: float) -> float:
        x, y, th, _ = self.state
        return min(max(gain * heading_error(x, y, th), -OMEGA_MAX), OMEGA_MAX)

    def step(self, action):
        gain = float(np.asarray(action).reshape(-1)[0])
        if not math.isfinite(gain):
            raise ValueError("the gain must be finite")
        w = self.omega(gain)
        x, y, th, thd = self.state
        x, y = x + DELTA * V * math.cos(th), y + DELTA * V * math.sin(th)
        th = wrap(th + DELTA * thd)
        thd = thd + DELTA / T_LAG * (w - thd)
        self.state = np.array([x, y, th, thd])
        self.steps += 1
        d = float(np.hypot(*(GOAL - self.state[:2])))
        reward = shaped_reward(d) + math.sqrt(NOISE_VAR) * float(self.rng.standard_normal())
        done = d <= GOAL_RADIUS
        return self.state.copy(), reward, done, self.steps >= self.max_steps and not done, {"omega": w}
