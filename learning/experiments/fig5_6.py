"""Fig. 5.6: learning curves of GP-Sarsa, SPGP-Sarsa and low-rank GP-Sarsa on Mountain Car, the ASV and the AUV,
epsilon-greedy with epsilon = 0.1, the per-world m and nu of ERRATA (MC m=5 nu=0.1; ASV m=50 nu=0.1; AUV m=50
nu=5). Mountain Car picks among its 3 actions; the ASV's action is its gain K (a line search over GAINS_ASV), the
AUV's its gains (K_r, K_theta) on a grid (10 x 10 here, not the printed 100 x 100: say so). SPGP-Sarsa refits
(5.12) after every episode (Algorithm 7 with T_fit = one episode, FIT_ITERS L-BFGS iterations). Exact GP-Sarsa
stops learning at EXACT_CAP transitions (memory and O(t^2) per step); the table says where it stopped.
"""

from __future__ import annotations

import itertools

import numpy as np

from ..gp_policies import best_gains, epsilon_greedy
from ..gp_sarsa import GPSarsa
from ..kernels import Featurizer, SEKernel
from ..lowrank_gp_sarsa import LowRankGPSarsa
from ..spgp_sarsa import SPGPSarsa
from ..transition import Transition
from ..worlds.asv import ASV
from ..worlds.auv import AUV
from ..worlds.mountain_car import MountainCar
from .common import Claim, finish, parse
from .sweep import Trial, run_trials

EPSILON = 0.1
DEFAULT_TRIALS, FULL_TRIALS = 5, 10  # the dissertation's protocol is 100 episodes x 10 trials (--full)
EXACT_CAP = 3000
FIT_ITERS = 30  # SPGP-Sarsa refits its hyperparameters and pseudo inputs after every episode (Alg. 7, T_fit)
GAINS_ASV = np.linspace(0.0, 2.0, 21)[:, None]
GAINS_AUV = np.array(list(itertools.product(np.linspace(0.0, 0.05, 10), np.linspace(0.0, 2.0, 10))))
WORLDS = {
    "mountain_car": dict(make=lambda: MountainCar(), feat=Featurizer(2, n_actions=3), lengths=[0.3, 0.02, 1.0],
                         m=5, nu=0.1),
    "asv": dict(make=lambda: ASV(), feat=Featurizer(4, action_dim=1, angle_dims=(2,)),
                lengths=[20.0, 20.0, 1.0, 0.2, 0.5], m=50, nu=0.1),
    "auv": dict(make=lambda: AUV(), feat=Featurizer(5, action_dim=2, angle_dims=(2,)),
                lengths=[20.0, 20.0, 1.0, 0.2, 1.0, 0.02, 0.5], m=50, nu=5.0),
}


def make_learner(algo: str, world: str, rng):
    w = WORLDS[world]
    feat = w["feat"]
    kern = SEKernel.for_features(feat, length_scales=w["lengths"], signal_std=5.0)
    if algo == "gp_sarsa":
        return GPSarsa(kern, feat.dim, gamma=0.95, noise_std=0.5)
    if algo == "lowrank":
        return LowRankGPSarsa(kern, feat.dim, nu=w["nu"], gamma=0.95, noise_std=0.5)
    env = w["make"]()
    Z = []
    for _ in range(w["m"]):
        s, _ = env.reset(seed=int(rng.integers(1 << 30)))
        s = s + rng.normal(0, 1, len(s)) * (np.array([0.3, 0.02]) if world == "mountain_car" else 10.0)
        if world == "mountain_car":
            a = int(rng.integers(3))
        else:
            grid = GAINS_ASV if world == "asv" else GAINS_AUV
            a = grid[int(rng.integers(len(grid)))]
        Z.append(feat(s, a))
    return SPGPSarsa(kern, np.stack(Z), gamma=0.95, noise_std=0.5)


def choose(world: str, learner, state, rng):
    feat = WORLDS[world]["feat"]
    if world == "mountain_car":
        return epsilon_greedy(learner, feat, state, 3, EPSILON, rng)
    grid = GAINS_ASV if world == "asv" else GAINS_AUV
    if rng.random() < EPSILON:
        return grid[int(rng.integers(len(grid)))]
    return best_gains(learner, feat, state, grid)


def trial(job) -> dict:
    world, algo, seed, episodes, max_steps = job
    rng = np.random.default_rng(seed)
    env, feat = WORLDS[world]["make"](), WORLDS[world]["feat"]
    learner = make_learner(algo, world, rng)
    returns, stopped_at = [], None
    for ep in range(episodes):
        s, _ = env.reset(seed=seed * 1000 + ep)
        a = choose(world, learner, s, rng)
        total = 0.0
        for _ in range(max_steps):
            s2, r, done, trunc, _ = env.step(a)
            a2 = choose(world, learner, s2, rng)
            total += r
            if algo != "gp_sarsa" or learner.t < EXACT_CAP:
                learner.update(Transition(feat(s, a), r, feat(s2, a2), terminal=done))
            elif stopped_at is None:
                stopped_at = learner.t
            s, a = s2, a2
            if done or trunc:
                break
        if algo == "spgp_sarsa" and learner.t >= 2:
            learner.fit(max_iter=FIT_ITERS)
        returns.append(total)
    return {"world": world, "algo": algo, "seed": seed, "returns": returns, "stopped_at": stopped_at}


def main(argv: list[str] | None = None) -> list[Claim]:
    import argparse

    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--episodes", type=int, default=None)
    pre.add_argument("--trials", type=int, default=None)
    extra, rest = pre.parse_known_args(argv)
    args = parse("fig5_6", rest, __doc__ + "\nAlso: --episodes N, --trials N (in any mode).",
                 full=f"the dissertation's protocol: 100 episodes x {FULL_TRIALS} trials (the default runs "
                      f"{DEFAULT_TRIALS} trials)")
    if args.quick:
        worlds, episodes, trials, steps = ["mountain_car"], extra.episodes or 3, extra.trials or 1, {"mountain_car": 60}
    else:
        worlds, episodes = list(WORLDS), extra.episodes or 100
        trials = extra.trials or (FULL_TRIALS if args.full else DEFAULT_TRIALS)
        steps = {"mountain_car": 500, "asv": 100, "auv": 200}
    algos = ["gp_sarsa", "spgp_sarsa", "lowrank"]
    jobs = [(w, a, args.seed + k, episodes, steps[w]) for w in worlds for a in algos for k in range(trials)]
    res, report = run_trials("fig5_6", trial, [Trial(j, seed=j[2]) for j in jobs], args.sweep)
    mode = f"{'quick' if args.quick else 'full' if args.full else 'default'}, {episodes} episodes x {trials} trials"
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(worlds), figsize=(5 * len(worlds), 3.6), squeeze=False)
    rows, claims = [], []
    for ax, w in zip(axes[0], worlds, strict=True):
        final = {}
        for a in algos:
            R = np.array([r["returns"] for r in res if r["world"] == w and r["algo"] == a])
            if not len(R):  # every trial of this pair failed (reported above)
                final[a] = float("nan")
                continue
            mean, std = R.mean(0), R.std(0)
            ax.plot(mean, label=a)
            ax.fill_between(np.arange(len(mean)), mean - std, mean + std, alpha=0.2)
            tail = max(1, episodes // 5)
            final[a] = float(R[:, -tail:].mean())
            rows += [[w, a, ep, float(mean[ep]), float(std[ep])] for ep in range(len(mean))]
        stops = [r["stopped_at"] for r in res if r["world"] == w and r["algo"] == "gp_sarsa" and r["stopped_at"]]
        ax.set_title(w)
        ax.set_xlabel("episode")
        ax.legend(fontsize=8)
        spread = abs(final["gp_sarsa"]) + 1e-9
        on_par = abs(final["spgp_sarsa"] - final["gp_sarsa"]) <= 0.1 * spread
        stop_txt = f"; exact stopped learning at t={stops[0]}" if stops else ""
        claims.append(Claim(f"{w}: SPGP-Sarsa learns on par with GP-Sarsa",
                            f"final mean return SPGP {final['spgp_sarsa']:.1f} vs exact {final['gp_sarsa']:.1f}"
                            f"{stop_txt}", on_par, mode))
        claims.append(Claim(f"{w}: low-rank GP-Sarsa is the least optimal",
                            f"final mean return low-rank {final['lowrank']:.1f} vs SPGP {final['spgp_sarsa']:.1f}, "
                            f"exact {final['gp_sarsa']:.1f}", final["lowrank"] <= min(final["spgp_sarsa"],
                                                                                       final["gp_sarsa"]), mode))
    axes[0][0].set_ylabel("total reward per episode")
    return finish("fig5_6", args.out, fig, ["world", "algo", "episode", "mean_return", "std_return"], rows, claims,
                  [report])


if __name__ == "__main__":
    main()
