"""Policies on a GP-Sarsa family posterior (dissertation 5.3.3, Algorithm 7).

- epsilon_greedy: the action of highest posterior mean with probability 1 - epsilon (ties broken at random).
- optimistic: the action of highest mean + kappa * std (the seed's future work 7.2.3: optimism in the face of
  epistemic uncertainty instead of random exploration; measured against epsilon-greedy in a claim table).
- best_gains: for a parametric policy whose "action" is its gain vector (the ASV and AUV of 5.5.3), the gains on
  a grid that maximise the posterior mean at the current state (a line search for one gain, a grid for two), or
  with kappa > 0 the mean + kappa * std (the optimistic policy over gains).

Greedy choices ask the learner for its mean alone (`predict_mean`): exact GP-Sarsa's variance costs one O(t^2)
solve per candidate action, its mean O(t).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


def action_values(learner, featurize: Callable, state, n_actions: int) -> tuple[np.ndarray, np.ndarray]:
    X = np.stack([featurize(state, a) for a in range(n_actions)])
    return learner.predict(X)


def _argmax_random_tie(v: np.ndarray, rng: np.random.Generator) -> int:
    best = np.flatnonzero(v >= v.max() - 1e-12)
    return int(rng.choice(best))


def epsilon_greedy(learner, featurize, state, n_actions: int, epsilon: float, rng: np.random.Generator) -> int:
    if rng.random() < epsilon:
        return int(rng.integers(n_actions))
    mean = learner.predict_mean(np.stack([featurize(state, a) for a in range(n_actions)]))
    return _argmax_random_tie(mean, rng)


def optimistic(learner, featurize, state, n_actions: int, kappa: float, rng: np.random.Generator) -> int:
    mean, var = action_values(learner, featurize, state, n_actions)
    return _argmax_random_tie(mean + kappa * np.sqrt(np.maximum(var, 0.0)), rng)


def best_gains(learner, featurize, state, grid: np.ndarray, kappa: float = 0.0) -> np.ndarray:
    """grid: (n, k) candidate gain vectors; returns the row with the highest posterior mean (kappa = 0) or
    mean + kappa * std (kappa > 0) at `state`."""
    grid = np.atleast_2d(grid)
    X = np.stack([featurize(state, g) for g in grid])
    if kappa == 0.0:
        return grid[int(np.argmax(learner.predict_mean(X)))]
    mean, var = learner.predict(X)
    return grid[int(np.argmax(mean + kappa * np.sqrt(np.maximum(var, 0.0))))]
