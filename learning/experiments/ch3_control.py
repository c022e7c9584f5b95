"""Control on the modified CliffWalk (dissertation 3.8.3-3.8.4, Figs. 3.6-3.7): behaviour policies that read the
return distributions differently gather the data for one greedy target policy.

Learner: tabular QTD (learning/distributional/qtd.py), 16 atoms, alpha = 1.0 (ALPHA), gamma = 1, episodes of at most 500
steps; a' for the bootstrap is greedy on the mean (off-policy). Behaviour policies: epsilon-greedy (0.1), SSD and
CVaR_alpha for alpha in 0.05, 0.25, 0.45; SSD and CVaR also explore with probability 0.1 (uniform action) or they
would never leave a tie-free start. Per episode: steps, undiscounted return and cliff falls.
"""

from __future__ import annotations

import numpy as np

from ..distributional import policies as P
from ..distributional.qtd import TabularQTD
from ..worlds.cliffwalk import CliffWalk

BEHAVIOURS = ("egreedy", "ssd", "cvar0.05", "cvar0.25", "cvar0.45")
EXPLORE = 0.1
SWEEP = "ch3_control"  # the trial cache's name for these trials
ALPHA = 1.0  # returns span -13 to -600: a quantile step of 0.1 needs thousands of visits per state


def behave(name: str, Z: np.ndarray, rng: np.random.Generator) -> int:
    if rng.random() < EXPLORE:
        return int(rng.integers(len(Z)))
    if name == "egreedy":
        return P.greedy(Z, rng)
    if name == "ssd":
        return P.ssd(Z, rng)
    return P.cvar_policy(Z, rng, alpha=float(name[4:]))


def control_trial(job) -> dict:
    name, episodes, seed = job
    import torch

    torch.set_num_threads(1)
    rng = np.random.default_rng(seed)
    env = CliffWalk("modified")
    q = TabularQTD(env.n_states, env.n_actions, 16, gamma=1.0, alpha=ALPHA)
    steps, returns, falls = [], [], []
    for ep in range(episodes):
        s, _ = env.reset(seed=seed * 1000 + ep)
        env.falls = 0
        total, n = 0.0, 0
        while True:
            a = behave(name, q.all_atoms(np.array([s])), rng)
            s2, r, done, trunc, _ = env.step(a)
            a2 = P.greedy(q.all_atoms(np.array([s2])), rng)
            q.step(s, a, r, s2, a2, done)
            total += r
            n += 1
            s = s2
            if done or trunc:
                break
        steps.append(n)
        returns.append(total)
        falls.append(env.falls)
    return {"policy": name, "seed": seed, "steps": steps, "returns": returns, "falls": falls}


def ci95(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and the half-width of the normal 95% interval over trials (axis 0)."""
    x = np.asarray(x, float)
    if not len(x):  # every trial failed (reported by the sweep)
        return np.zeros(0), np.zeros(0)
    return x.mean(0), 1.96 * x.std(0, ddof=1) / np.sqrt(len(x)) if len(x) > 1 else np.zeros(x.shape[1])


def run(args, quick: bool):
    """The control trials of Figs. 3.6 and 3.7: (results, mode, the sweep's report). Both figures draw the same
    trials, so they share one sweep name (SWEEP) and one set of cached trials: the second figure computes none."""
    from .sweep import Trial, run_trials

    episodes, trials = (10, 2) if quick else (100, 50)
    mode = f"{'quick' if quick else 'full'}, {trials} trials, {episodes} episodes"
    jobs = [(b, episodes, args.seed + k) for b in BEHAVIOURS for k in range(trials)]
    res, report = run_trials(SWEEP, control_trial, [Trial(j, seed=j[2]) for j in jobs], args.sweep)
    return res, mode, report
