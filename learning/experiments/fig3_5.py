"""Fig. 3.5: WGF vs quantile regression (QR) control with function approximation on Gymnasium's CartPole-v1,
MountainCar-v0 and LunarLander-v3 (gym_envs.py; LunarLander from the box2d wheel), with appendix 8.1.4's
constants: a two-layer network of 256 units per layer (wgf.py NetworkDistributional), "Both models regressed 2
quantiles" (as printed: ATOMS = 2), Adam with step 1e-3, a replay buffer of 10,000 transitions, minibatches of 32,
epsilon-greedy exploration with epsilon = 0.1, gamma = 0.99, 5 trials. Not printed, murk's: one update per
environment step after WARMUP steps, a target network copied every 200 updates, STEPS environment steps per
trial. WGF's update is a JKO step in parameter space (2 Adam steps on the proximal loss, h = 1, eps = 0.5); QR
one Adam step on the pinball loss. The curve is the undiscounted return per episode.

The claim row per environment tests 3.8.3's "the WGF method matches the performance of QR" (Fig. 3.5 caption:
"matches the final average return"): per trial, the mean return of the last 10 episodes, WGF minus QR, Welch test
and TOST with a margin of 10% of the environment's return range (RANGES: random to solved). A learner that does not
beat the random policy's return (RANDOM, Welch) has not learned: when neither does, the row reads not converged.
"""

from __future__ import annotations

import numpy as np

from . import claim_tests as T
from .common import Claim, finish, parse
from .sweep import Trial, run_trials

ENVS = ("CartPole-v1", "MountainCar-v0", "LunarLander-v3")
ATOMS = 2  # 8.1.4: "Both models regressed 2 quantiles"
CAPACITY, BATCH, EPSILON, GAMMA, LR = 10_000, 32, 0.1, 0.99, 1e-3  # 8.1.4
WARMUP, STEPS, TRIALS = 500, 10_000, 5
RANDOM = {"CartPole-v1": 22.0, "MountainCar-v0": -200.0, "LunarLander-v3": -180.0}  # the uniform policy's return
SOLVED = {"CartPole-v1": 500.0, "MountainCar-v0": -110.0, "LunarLander-v3": 200.0}  # the usual "solved" marks
MARGIN = 0.1  # x (SOLVED - RANDOM): the equivalence margin on the final return
LAST = 10


def trial(job) -> dict:
    env_id, loss, steps, seed = job
    import torch

    from ..distributional.wgf import NetworkDistributional
    from .gym_envs import make

    torch.set_num_threads(1)
    env = make(env_id)
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    agent = NetworkDistributional(env.observation_space.shape[0], env.action_space.n, ATOMS, loss=loss, gamma=GAMMA,
                                  lr=LR, seed=seed)
    S = np.zeros((CAPACITY, len(obs)), np.float32)
    S2 = np.zeros_like(S)
    A, R, D = np.zeros(CAPACITY, np.int64), np.zeros(CAPACITY, np.float32), np.zeros(CAPACITY, np.float32)
    n, returns, ep_ret = 0, [], 0.0
    for _ in range(steps):
        greedy = rng.random() >= EPSILON
        a = int(agent.atoms(obs).mean(1).argmax()) if greedy else int(rng.integers(env.action_space.n))
        obs2, r, term, trunc, _ = env.step(a)
        k = n % CAPACITY
        S[k], A[k], R[k], S2[k], D[k] = obs, a, r, obs2, float(term)
        n += 1
        ep_ret += float(r)
        obs = obs2
        if term or trunc:
            returns.append(ep_ret)
            ep_ret = 0.0
            obs, _ = env.reset(seed=int(rng.integers(1 << 30)))
        if n >= WARMUP:
            idx = rng.integers(min(n, CAPACITY), size=BATCH)
            agent.update(S[idx], A[idx], R[idx], S2[idx], D[idx])
    return {"env": env_id, "loss": loss, "seed": seed, "returns": returns}


def claim_for(env_id: str, res: list[dict], mode: str) -> Claim:
    final = {lo: [float(np.mean(r["returns"][-LAST:])) for r in res if r["env"] == env_id and r["loss"] == lo
                  and r["returns"]] for lo in ("wgf", "qr")}
    words = f"{env_id}: 3.8.3 (Fig. 3.5): \"the WGF method matches the performance of QR\" (final average return)"
    if min(len(v) for v in final.values()) < 2:
        return Claim(words, "fewer than 2 trials with a finished episode", False, mode, T.TIE)
    margin = MARGIN * (SOLVED[env_id] - RANDOM[env_id])
    c = T.difference(final["wgf"], final["qr"])
    learned = {lo: T.difference(v, [RANDOM[env_id]] * len(v), paired=True) for lo, v in final.items()}  # one-sample
    beat = {lo: k.diff > 0 and k.p < T.ALPHA for lo, k in learned.items()}
    verdict = T.NOT_CONVERGED if not any(beat.values()) else T.no_difference_verdict([c], margin)
    ours = (f"last-{LAST}-episode return WGF {np.mean(final['wgf']):.1f}, QR {np.mean(final['qr']):.1f} (random "
            f"{RANDOM[env_id]:g}); WGF - QR {c.text()} (Welch; TOST margin {margin:.1f}); beats random: WGF "
            f"{'yes' if beat['wgf'] else 'no'}, QR {'yes' if beat['qr'] else 'no'}")
    return Claim(words, ours, verdict == T.HOLDS, mode, verdict)


def main(argv: list[str] | None = None) -> list[Claim]:
    import argparse

    pre = argparse.ArgumentParser(prog="murk reproduce fig3_5", add_help=False)
    pre.add_argument("--trials", type=int, default=None)
    extra, rest = pre.parse_known_args(argv)
    if extra.trials is not None and extra.trials < 2:
        pre.error("--trials must be at least 2")
    args = parse("fig3_5", rest, __doc__ + f"\nAlso: --trials N (per environment and loss; default {TRIALS}).")
    envs, steps, trials = (("LunarLander-v3",), WARMUP + 20, 2) if args.quick else \
        (ENVS, STEPS, extra.trials or TRIALS)
    kind = "quick" if args.quick else "full" if args.full else "default"
    mode = f"{kind}, {trials} trials" + ("" if args.quick or trials == TRIALS else f" (the seed's {TRIALS})") + \
        f", {steps} steps, {ATOMS} quantiles"
    jobs = [(e, lo, steps, args.seed + k) for e in envs for lo in ("wgf", "qr") for k in range(trials)]
    res, report = run_trials("fig3_5", trial, [Trial(j, seed=j[3]) for j in jobs], args.sweep)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(envs), figsize=(5 * len(envs), 3.6), squeeze=False)
    rows, claims = [], []
    for ax, e in zip(axes[0], envs, strict=True):
        for lo, style in (("wgf", "-"), ("qr", "--")):
            runs = [r["returns"] for r in res if r["env"] == e and r["loss"] == lo]
            k = min(len(x) for x in runs) if runs and all(runs) else 0
            m = np.mean([x[:k] for x in runs], 0) if k else np.zeros(0)
            ax.plot(np.arange(1, len(m) + 1), m, style, label=lo.upper())
            rows += [[e, lo, i + 1, v] for i, v in enumerate(m)]
        ax.axhline(RANDOM[e], color="k", lw=0.6, ls=":")
        ax.set_title(e)
        ax.set_xlabel("episode")
        ax.set_ylabel("return")
        ax.legend()
        claims.append(claim_for(e, res, mode))
    return finish("fig3_5", args.out, fig, ["env", "loss", "episode", "mean_return"], rows, claims, [report])


if __name__ == "__main__":
    main()
