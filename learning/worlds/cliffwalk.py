"""The CliffWalk of Sutton & Barto (Example 6.6) in the two variants of dissertation chapter 3.

Grid 4 x 12, start (3, 0), goal (3, 11), the cliff (3, 1..10): stepping into it costs -100 and returns the agent to
the start (a fall, counted). Actions 0 up, 1 right, 2 down, 3 left; moves off the grid stay put. Every step costs
-1 except where the variant says otherwise; rewards are clipped to [-10, 10] except the fall.

- `modified` (Fig. 8.2, section 3.8.3): two optimal paths. Entering a cell of the bottom path, row 2 columns 1..10
  (above the cliff), pays N(-1, BOTTOM_STD^2) (the seed's N(-1, 1e-3), read as the std per its figure's notation);
  entering a cell of the top row pays TOP_REWARD = -2/3, so the top path (17 steps: -5 + 12 (-2/3)) and the bottom
  path (13 steps: -13) have exactly equal expected return (ERRATA: as printed they do not).
- `fall` (section 3.8.2): the classic rewards, plus a 5% chance that a step from a cell next to the cliff (row 2,
  columns 1..10) falls in regardless of the action.
Episodes end at the goal or after `horizon` steps (MAX_STEPS = 500, appendix 8.1.5); gamma = 1.
"""

from __future__ import annotations

import numpy as np

ROWS, COLS = 4, 12
START, GOAL = (3, 0), (3, 11)
TOP_REWARD = -2.0 / 3.0
BOTTOM_STD = 1e-3
FALL_P = 0.05
MAX_STEPS = 500
MOVES = ((-1, 0), (0, 1), (1, 0), (0, -1))


def index(r: int, c: int) -> int:
    return r * COLS + c


def is_cliff(r: int, c: int) -> bool:
    return r == 3 and 1 <= c <= 10


def on_bottom_path(r: int, c: int) -> bool:
    return r == 2 and 1 <= c <= 10


class CliffWalk:
    n_states = ROWS * COLS
    n_actions = 4

    def __init__(self, variant: str = "modified", bottom_std: float = BOTTOM_STD, horizon: int = MAX_STEPS):
        if variant not in ("modified", "fall", "classic"):
            raise ValueError("variant must be modified, fall or classic")
        if horizon < 1:
            raise ValueError("horizon must be at least 1 step")
        self.variant, self.bottom_std, self.horizon = variant, bottom_std, horizon
        self.rng = np.random.default_rng()
        self.pos = START
        self.steps = 0
        self.falls = 0

    def reset(self, seed: int | None = None):
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self.pos, self.steps = START, 0
        return index(*self.pos), {}

    def expected_reward(self, r: int, c: int) -> float:
        if self.variant == "modified" and r == 0:
            return TOP_REWARD
        return -1.0

    def step(self, action: int):
        if action not in range(4):
            raise ValueError("action must be 0..3")
        r0, c0 = self.pos
        if self.variant == "fall" and on_bottom_path(r0, c0) and self.rng.random() < FALL_P:
            r, c = r0 + 1, c0  # slips into the cliff below
        else:
            dr, dc = MOVES[action]
            r, c = min(max(r0 + dr, 0), ROWS - 1), min(max(c0 + dc, 0), COLS - 1)
        self.steps += 1
        if is_cliff(r, c):
            self.falls += 1
            self.pos = START
            return index(*START), -100.0, False, self.steps >= self.horizon, {"fall": True}
        if self.variant == "modified" and on_bottom_path(r, c):
            rew = float(np.clip(self.rng.normal(-1.0, self.bottom_std), -10.0, 10.0))
        else:
            rew = self.expected_reward(r, c)
        self.pos = (r, c)
        done = self.pos == GOAL
        return index(r, c), rew, done, self.steps >= self.horizon and not done, {"fall": False}

    def optimal_values(self) -> np.ndarray:
        """Q* (n_states, 4) of the expected rewards by value iteration (gamma = 1, the goal absorbing)."""
        Q = np.zeros((self.n_states, 4))
        for _ in range(2000):
            V = Q.max(1)
            Qn = np.zeros_like(Q)
            for r in range(ROWS):
                for c in range(COLS):
                    if (r, c) == GOAL:
                        continue
                    for a, (dr, dc) in enumerate(MOVES):
                        r2, c2 = min(max(r + dr, 0), ROWS - 1), min(max(c + dc, 0), COLS - 1)
                        if is_cliff(r2, c2):
                            Qn[index(r, c), a] = -100.0 + V[index(*START)]
                        else:
                            nxt = 0.0 if (r2, c2) == GOAL else V[index(r2, c2)]
                            Qn[index(r, c), a] = self.expected_reward(r2, c2) + nxt
            if np.max(np.abs(Qn - Q)) < 1e-12:
                break
            Q = Qn
        return Q
