"""Policy improvement with the GP-Sarsa family (dissertation 5.5.3, Fig. 5.6; the optimism of 7.2.3): the trials
that Fig. 5.6 (fig5_6.py) and its optimism comparison (fig5_6_optimism.py) draw, in one sweep (SWEEP), so the
epsilon-greedy SPGP-Sarsa trials both figures need are computed once.

Set-up as 5.5.3 prints it, with ERRATA's corrections:
- worlds: Mountain Car (3 actions), the ASV (action: the gain K, a line search over GAINS_ASV) and the AUV (action:
  the gains (K_r, K_theta) on a 10 x 10 grid, GAINS_AUV, not the printed 100 x 100); episodes of at most 500, 100
  and 200 steps (STEPS);
- learners: exact GP-Sarsa, SPGP-Sarsa with m pseudo inputs and low-rank GP-Sarsa with threshold nu, the per-world
  m and nu of ERRATA (Mountain Car m = 5, nu = 0.1; ASV m = 50, nu = 0.1; AUV m = 50, nu = 5); SE kernel with the
  fixed length scales of WORLDS, signal std 5, noise std 0.5, gamma 0.95;
- pseudo inputs "initialized randomly" (ERRATA): each state component uniform within the world's declared
  STATE_BOUNDS (learning/worlds/), the action uniform from the action set. `pseudo="wide"` is the first version's
  draw (a reset state plus N(0, 10^2) noise on every component) for the ablation;
- SPGP-Sarsa refits its pseudo inputs Z by (5.12), FIT_ITERS L-BFGS-B iterations, the covariance parameters
  shared with the other two learners and fixed (as Fig. 5.5 does): exact GP-Sarsa fits nothing, so the
  comparison is of the approximations alone. Refits of every hyperparameter (Algorithm 7's Theta: kernel, noise
  and Z, what the first version did) and no refits are ablations (`refit="all"`, `"none"`). A refit comes at
  the end of an episode once the history has grown by a factor REFIT_GROWTH since the last one: Algorithm 7's
  T_fit, which 5.5.3 does not give, grows with t (a refit after each of the first episodes, then rarer), so all
  refits together cost a few times the last one (O(t m^2)) instead of O(t^2 m^2 / T_fit);
- exact GP-Sarsa learns until its capacity (the transitions whose factor fits EXACT_MEMORY_CAP, or a smaller
  `exact_cap` the figure names) and acts on its last posterior from then on;
- behaviour: epsilon-greedy on the posterior mean, epsilon = 0.1 (policy "egreedy"), or optimism in the face of
  uncertainty, the action of highest mean + KAPPA * std without random actions (policy "optimistic", 7.2.3).

A trial returns its per-episode returns and lengths, where exact GP-Sarsa stopped learning and, for SPGP-Sarsa,
its effective m: how many pseudo inputs have a kernel correlation above EFFECTIVE_CORR with some visited input
(at the start, against the first episode's inputs, and at the end, against all), beside the same count for the
wide draw (which the trial makes from its own generator, so it changes nothing else).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from ..gp_policies import best_gains, epsilon_greedy, optimistic
from ..gp_sarsa import GPSarsa, capacity_for
from ..kernels import Featurizer, SEKernel
from ..lowrank_gp_sarsa import LowRankGPSarsa
from ..spgp_sarsa import SPGPSarsa
from ..transition import Transition
from ..worlds import asv, auv, mountain_car

SWEEP = "ch5_control"  # the trial cache's name for these trials
EPSILON = 0.1
KAPPA = 1.0  # the optimistic policy's weight on the posterior std (prior std: SIGNAL_STD)
GAMMA, SIGNAL_STD, NOISE_STD = 0.95, 5.0, 0.5
FIT_ITERS = 30  # L-BFGS-B iterations of one refit of SPGP-Sarsa's hyperparameters and pseudo inputs (Alg. 7)
REFIT_GROWTH = 1.25  # refit at an episode's end once the history is this many times the last fit's
EXACT_MEMORY_CAP = 8e9  # bytes per trial for exact GP-Sarsa's factor and history
EFFECTIVE_CORR = 0.1  # a pseudo input counts as in reach of the data above this correlation with a visited input
WIDE_STD = {"mountain_car": np.array([0.3, 0.02]), "asv": 10.0, "auv": 10.0}  # the first version's draw
GAINS_ASV = np.linspace(0.0, 2.0, 21)[:, None]
GAINS_AUV = np.array(list(itertools.product(np.linspace(0.0, 0.05, 10), np.linspace(0.0, 2.0, 10))))
STEPS = {"mountain_car": mountain_car.MAX_STEPS, "asv": asv.MAX_STEPS, "auv": auv.MAX_STEPS}


@dataclass(frozen=True)
class World:
    make: type
    feat: Featurizer
    lengths: list[float]  # one per length-scale group of feat
    m: int
    nu: float
    bounds: np.ndarray  # (state_dim, 2): STATE_BOUNDS of the world's module
    actions: np.ndarray | None  # the gain grid; None: the discrete actions 0..n-1


WORLDS = {
    "mountain_car": World(mountain_car.MountainCar, Featurizer(2, n_actions=3), [0.3, 0.02, 1.0], 5, 0.1,
                          mountain_car.STATE_BOUNDS, None),
    "asv": World(asv.ASV, Featurizer(4, action_dim=1, angle_dims=(2,)), [20.0, 20.0, 1.0, 0.2, 0.5], 50, 0.1,
                 asv.STATE_BOUNDS, GAINS_ASV),
    "auv": World(auv.AUV, Featurizer(5, action_dim=2, angle_dims=(2,)), [20.0, 20.0, 1.0, 0.2, 1.0, 0.02, 0.5], 50,
                 5.0, auv.STATE_BOUNDS, GAINS_AUV),
}
ALGOS = ("gp_sarsa", "spgp_sarsa", "lowrank")


def random_action(world: str, rng: np.random.Generator):
    w = WORLDS[world]
    if w.actions is None:
        return int(rng.integers(w.feat.n_actions))
    return w.actions[int(rng.integers(len(w.actions)))]


def pseudo_states(world: str, m: int, rng: np.random.Generator) -> np.ndarray:
    """m states, each component uniform within the world's declared bounds (m, state_dim)."""
    b = WORLDS[world].bounds
    return rng.uniform(b[:, 0], b[:, 1], size=(m, len(b)))


def pseudo_inputs(world: str, rng: np.random.Generator, pseudo: str = "bounds", m: int | None = None) -> np.ndarray:
    """SPGP-Sarsa's initial pseudo inputs (m, feature dim): "bounds" (uniform within STATE_BOUNDS, actions from
    the action set) or "wide" (the first version: a reset state plus N(0, WIDE_STD^2) on every component)."""
    w = WORLDS[world]
    m = m or w.m
    if pseudo == "bounds":
        states = pseudo_states(world, m, rng)
    elif pseudo == "wide":
        env = w.make()
        states = np.stack([env.reset(seed=int(rng.integers(1 << 30)))[0] for _ in range(m)])
        states = states + rng.normal(0, 1, states.shape) * WIDE_STD[world]
    else:
        raise ValueError(f"pseudo must be 'bounds' or 'wide', got {pseudo!r}")
    return np.stack([w.feat(s, random_action(world, rng)) for s in states])


def kernel(world: str) -> SEKernel:
    w = WORLDS[world]
    return SEKernel.for_features(w.feat, length_scales=w.lengths, signal_std=SIGNAL_STD)


def make_learner(algo: str, world: str, rng: np.random.Generator, pseudo: str = "bounds",
                 exact_cap: int | None = None, m: int | None = None):
    w = WORLDS[world]
    if algo == "gp_sarsa":
        cap = capacity_for(EXACT_MEMORY_CAP, w.feat.dim)
        return GPSarsa(kernel(world), w.feat.dim, GAMMA, NOISE_STD, capacity=min(cap, exact_cap or cap),
                       memory_cap=EXACT_MEMORY_CAP)
    if algo == "lowrank":
        return LowRankGPSarsa(kernel(world), w.feat.dim, nu=w.nu, gamma=GAMMA, noise_std=NOISE_STD)
    if algo == "spgp_sarsa":
        return SPGPSarsa(kernel(world), pseudo_inputs(world, rng, pseudo, m), gamma=GAMMA, noise_std=NOISE_STD)
    raise ValueError(f"algo must be one of {ALGOS}, got {algo!r}")


def choose(world: str, learner, state, rng: np.random.Generator, policy: str):
    w = WORLDS[world]
    if policy == "egreedy":
        if w.actions is None:
            return epsilon_greedy(learner, w.feat, state, w.feat.n_actions, EPSILON, rng)
        if rng.random() < EPSILON:
            return random_action(world, rng)
        return best_gains(learner, w.feat, state, w.actions)
    if policy == "optimistic":
        if w.actions is None:
            return optimistic(learner, w.feat, state, w.feat.n_actions, KAPPA, rng)
        return best_gains(learner, w.feat, state, w.actions, kappa=KAPPA)
    raise ValueError(f"policy must be 'egreedy' or 'optimistic', got {policy!r}")


def effective_m(kern: SEKernel, Z: np.ndarray, X: np.ndarray) -> int:
    """Pseudo inputs whose kernel correlation with some row of X exceeds EFFECTIVE_CORR."""
    if not len(X):
        return 0
    best = np.zeros(len(Z))
    for i in range(0, len(X), 4096):
        best = np.maximum(best, kern(Z, X[i: i + 4096]).max(1) / kern.signal_var)
    return int((best > EFFECTIVE_CORR).sum())


def arm(world: str, algo: str, seed: int, episodes: int, policy: str = "egreedy", pseudo: str = "bounds",
        exact_cap: int | None = None, max_steps: int | None = None, m: int | None = None,
        refit: str = "z") -> dict:
    """One trial's config: only what its learner uses, so figures that share an arm share its cached trials. m and
    refit (SPGP-Sarsa's pseudo-input count, other than the world's, and whether it refits) only where they differ
    from the protocol's."""
    cfg = {"world": world, "algo": algo, "seed": seed, "episodes": episodes, "policy": policy,
           "max_steps": max_steps or STEPS[world]}
    if algo == "spgp_sarsa":
        cfg["pseudo"] = pseudo
        if m and m != WORLDS[world].m:
            cfg["m"] = m
        if refit != "z":
            cfg["refit"] = refit
    if algo == "gp_sarsa" and exact_cap:
        cfg["exact_cap"] = exact_cap
    return cfg


def trial(cfg: dict) -> dict:
    world, algo, seed, policy = cfg["world"], cfg["algo"], cfg["seed"], cfg["policy"]
    rng = np.random.default_rng(seed)
    w = WORLDS[world]
    env, feat = w.make(), w.feat
    learner = make_learner(algo, world, rng, cfg.get("pseudo", "bounds"), cfg.get("exact_cap"), cfg.get("m"))
    returns, lengths, stopped_at, stopped_episode, fits_not_done = [], [], None, None, 0
    eff_start, fitted_at, fits = None, 0, 0
    for ep in range(cfg["episodes"]):
        s, _ = env.reset(seed=seed * 1000 + ep)
        a = choose(world, learner, s, rng, policy)
        total, n = 0.0, 0
        for _ in range(cfg["max_steps"]):
            s2, r, done, trunc, _ = env.step(a)
            a2 = choose(world, learner, s2, rng, policy)
            total += r
            n += 1
            if algo != "gp_sarsa" or not learner.full:
                learner.update(Transition(feat(s, a), r, feat(s2, a2), terminal=done))
            elif stopped_at is None:
                stopped_at, stopped_episode = learner.t, ep
            s, a = s2, a2
            if done or trunc:
                break
        if algo == "spgp_sarsa":
            if eff_start is None:
                eff_start = effective_m(learner.kernel, learner.Z, learner.X[: learner.t])
            refit = cfg.get("refit", "z")
            if refit != "none" and learner.t >= max(2, REFIT_GROWTH * fitted_at):
                fitted_at, fits = learner.t, fits + 1
                if learner.fit(max_iter=FIT_ITERS, only_z=refit == "z").message.startswith("not fitted"):
                    fits_not_done += 1  # the start itself was numerically not positive definite
        returns.append(total)
        lengths.append(n)
    out = {**cfg, "returns": returns, "lengths": lengths, "transitions": int(learner.t), "stopped_at": stopped_at,
           "stopped_episode": stopped_episode}
    if algo == "spgp_sarsa":
        X = learner.X[: learner.t]
        wide = pseudo_inputs(world, np.random.default_rng([seed, 1]), "wide", cfg.get("m"))
        out.update(effective_m_start=eff_start, effective_m_end=effective_m(learner.kernel, learner.Z, X),
                   effective_m_wide=effective_m(kernel(world), wide, X), fits=fits, fits_not_done=fits_not_done)
    if algo == "lowrank":
        out["dictionary"] = len(learner.D)
    return out


def run(args, jobs: list[dict]):
    """Run the arms `jobs` (arm() configs) on the sweep engine under SWEEP, whichever figure asks: (results,
    report)."""
    from .sweep import Trial, run_trials

    return run_trials(SWEEP, trial, [Trial(j, seed=j["seed"]) for j in jobs], args.sweep)
