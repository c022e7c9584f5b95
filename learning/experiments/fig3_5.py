"""Fig. 3.5: WGF vs quantile regression (QR) control with function approximation on Gymnasium's CartPole-v1 and
MountainCar-v0 (learning/distributional/wgf.py NetworkDistributional: two layers of 256 units, 16 particles).

Off-policy and online as Algorithm 2, with what a network needs: a 20,000-transition replay buffer, minibatches of
32, one update per environment step after 500 warm-up steps, a target network copied every 200 updates,
epsilon-greedy behaviour from 1.0 down to 0.05 over the first half, gamma = 0.99. WGF's update is a JKO step in
parameter space (2 Adam steps on the proximal loss, h = 1, eps = 0.5); QR one Adam step on the pinball loss. The
curve is the undiscounted return per episode.
"""

from __future__ import annotations

import numpy as np

from .common import Claim, finish, parse
from .sweep import Trial, run_trials

ENVS = ("CartPole-v1", "MountainCar-v0")


def trial(job) -> dict:
    env_id, loss, steps, seed = job
    import gymnasium as gym
    import torch

    from ..distributional.wgf import NetworkDistributional

    torch.set_num_threads(1)
    env = gym.make(env_id)
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    agent = NetworkDistributional(env.observation_space.shape[0], env.action_space.n, 16, loss=loss, seed=seed)
    cap = 20_000
    S = np.zeros((cap, len(obs)), np.float32)
    S2 = np.zeros_like(S)
    A, R, D = np.zeros(cap, np.int64), np.zeros(cap, np.float32), np.zeros(cap, np.float32)
    n, returns, ep_ret = 0, [], 0.0
    for t in range(steps):
        eps = max(0.05, 1.0 - t / (0.5 * steps))
        a = int(rng.integers(env.action_space.n)) if rng.random() < eps else int(agent.atoms(obs).mean(1).argmax())
        obs2, r, term, trunc, _ = env.step(a)
        k = n % cap
        S[k], A[k], R[k], S2[k], D[k] = obs, a, r, obs2, float(term)
        n += 1
        ep_ret += r
        obs = obs2
        if term or trunc:
            returns.append(ep_ret)
            ep_ret = 0.0
            obs, _ = env.reset(seed=int(rng.integers(1 << 30)))
        if n >= 500:
            idx = rng.integers(min(n, cap), size=32)
            agent.update(S[idx], A[idx], R[idx], S2[idx], D[idx])
    return {"env": env_id, "loss": loss, "seed": seed, "returns": returns}


def main(argv: list[str] | None = None) -> list[Claim]:
    args = parse("fig3_5", argv, __doc__)
    steps, trials = (600, 1) if args.quick else (10_000, 3)
    mode = f"{'quick' if args.quick else 'full'}, {trials} trials, {steps} steps"
    jobs = [(e, lo, steps, args.seed + k) for e in ENVS for lo in ("wgf", "qr") for k in range(trials)]
    res, report = run_trials("fig3_5", trial, [Trial(j, seed=j[3]) for j in jobs], args.sweep)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    rows, claims = [], []
    for ax, e in zip(axes, ENVS, strict=True):
        last = {}
        for lo, style in (("wgf", "-"), ("qr", "--")):
            runs = [r["returns"] for r in res if r["env"] == e and r["loss"] == lo]
            k = min(len(x) for x in runs) if runs and all(runs) else 0
            m = np.mean([x[:k] for x in runs], 0) if k else np.zeros(0)
            ax.plot(m, style, label=lo.upper())
            rows += [[e, lo, i, v] for i, v in enumerate(m)]
            last[lo] = float(np.mean([np.mean(x[-10:]) for x in runs if x])) if any(runs) else float("nan")
        ax.set_title(e)
        ax.set_xlabel("episode")
        ax.set_ylabel("return")
        ax.legend()
        claims.append(Claim(f"{e}: WGF control performs on par with QR under function approximation",
                            f"mean return over the last 10 episodes: WGF {last['wgf']:.1f}, QR {last['qr']:.1f}",
                            last["wgf"] >= 0.9 * last["qr"] if last["qr"] > 0 else last["wgf"] >= 1.1 * last["qr"],
                            mode))
    return finish("fig3_5", args.out, fig, ["env", "loss", "episode", "mean_return"], rows, claims, [report])


if __name__ == "__main__":
    main()
