"""What the learner tasks share between episodes: a perturbed start (position jittered about a centre, heading
towards the goal jittered) that GUIDED flies to, and the check that the vehicle has settled there."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from learning.angles import wrap

from .api import NEUTRAL_STICKS, Command, Observation

SETTLE_TICKS = 2  # consecutive ticks within tolerance before an episode starts
YAW_TOL = 0.2  # rad


@dataclass
class PerturbedStart:
    target: tuple[float, float, float]  # n, e, d in the filter frame (m)
    yaw: float  # rad
    settle: int = 0

    @classmethod
    def draw(cls, rng: np.random.Generator, centre: np.ndarray, goal: np.ndarray, jitter: float,
             heading_jitter: float, depth: float) -> PerturbedStart:
        off = rng.uniform(-jitter, jitter, 2)
        to_goal = math.atan2(*(goal - centre)[::-1])
        return cls((float(centre[0] + off[0]), float(centre[1] + off[1]), depth),
                   to_goal + float(rng.uniform(-heading_jitter, heading_jitter)))

    def settled(self, obs: Observation, tol_m: float) -> bool:
        """Count this tick towards SETTLE_TICKS (within tol_m and YAW_TOL of the start); True once there."""
        n, e, _ = self.target
        close = math.hypot(obs.position[0] - n, obs.position[1] - e) < tol_m
        yaw_err = abs(wrap(obs.yaw - self.yaw))
        self.settle = self.settle + 1 if close and yaw_err < YAW_TOL else 0
        return self.settle >= SETTLE_TICKS

    def command(self) -> Command:
        """GUIDED to the start, sticks neutral."""
        return Command(mode="GUIDED", position=self.target, yaw=self.yaw, manual=NEUTRAL_STICKS)
