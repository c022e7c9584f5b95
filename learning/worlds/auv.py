"""The differential-drive AUV of dissertation 5.5.3: the ASV with a speed state, V_{t+1} = V_t + DELTA v_t.

Port and starboard actions map to v = K_v (a_port + a_star), omega = K_w (a_port - a_star), K_v = K_w = 1, so the
policy's v and omega are the actions. The policy (Fourier-type basis, e_theta as the ASV, e_r = distance):
    v = K_r e_r cos(e_theta),   omega = K_r cos(e_theta) sin(e_theta) + K_theta e_theta,
with the gains (K_r, K_theta) the learner's "action" (a grid search maximises the posterior mean). Episodes of
200 steps; the same shaped reward as the ASV; omega limited to +-15 deg/s and the speed to [0, V_MAX].
"""

from __future__ import annotations

import math

import numpy as np

from .asv import DELTA, GOAL, GOAL_RADIUS, NOISE_VAR, OMEGA_MAX, T_LAG, heading_error, shaped_reward, wrap
from .asv import STATE_BOUNDS as ASV_BOUNDS

MAX_STEPS = 200
V_MAX = 3.0
ACCEL_MAX = 0.5  # m/s^2
# (low, high) of each state component: the ASV's region (asv.STATE_BOUNDS) and the speed's clip [0, V_MAX]
STATE_BOUNDS = np.vstack([ASV_BOUNDS, [[0.0, V_MAX]]])


class AUV:
    state_dim = 5  # x, y, theta, theta_dot, V
    action_dim = 2  # gains K_r, K_theta
    angle_dims = (2,)

    def __init__(self, max_steps: int = MAX_STEPS, start=(0.0, 0.0, 0.0)):
        self.max_steps, self.start = max_steps, start
        self.rng = np.random.default_rng()
        self.state = np.zeros(5)
        self.steps = 0

    def reset(self, seed: int | None = None):
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        x, y, th = self.start
        self.state = np.array([x, y, th + 0.2 * float(self.rng.standard_normal()), 0.0, 0.0])
        self.steps = 0
        return self.state.copy(), {}

    def controls(self, k_r: float, k_theta: float) -> tuple[float, float]:
        x, y, th, _, _ = self.state
        e_th = heading_error(x, y, th)
        e_r = float(np.hypot(*(GOAL - self.state[:2])))
        v = min(max(k_r * e_r * math.cos(e_th), -ACCEL_MAX), ACCEL_MAX)
        w = min(max(k_r * math.cos(e_th) * math.sin(e_th) + k_theta * e_th, -OMEGA_MAX), OMEGA_MAX)
        return v, w

    def step(self, action):
        k_r, k_theta = (float(a) for a in np.asarray(action, dtype=float).reshape(2))
        if not (math.isfinite(k_r) and math.isfinite(k_theta)):
            raise ValueError("the gains must be finite")
        v, w = self.controls(k_r, k_theta)
        x, y, th, thd, speed = self.state
        x, y = x + DELTA * speed * math.cos(th), y + DELTA * speed * math.sin(th)
        th = wrap(th + DELTA * thd)
        thd = thd + DELTA / T_LAG * (w - thd)
        speed = min(max(speed + DELTA * v, 0.0), V_MAX)
        self.state = np.array([x, y, th, thd, speed])
        self.steps += 1
        d = float(np.hypot(*(GOAL - self.state[:2])))
        reward = shaped_reward(d) + math.sqrt(NOISE_VAR) * float(self.rng.standard_normal())
        done = d <= GOAL_RADIUS
        return self.state.copy(), reward, done, self.steps >= self.max_steps and not done, {"v": v, "omega": w}
