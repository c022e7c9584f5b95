"""Fig. 3.3: WGF policy evaluation on the CliffWalk with the 5% fall (section 3.8.2): the proximal loss per
gradient step, the squared value error per proximal step, and the learned particles against the returns.

The evaluated policy walks the short path (up, right x 11, down); from the cells above the cliff it slips in with
probability 0.05 and starts over, so the return from s_1 = (2, 0) is multi-modal (-12, then -100 per fall). The
targets are Monte Carlo: each outer proximal step (3.11) moves 16 particles towards 16 fresh sampled returns
(h = 0.5, eps = 0.01, at most 50 gradient steps, tolerance 1e-8). The true value is the mean of 4,000 returns.
"""

from __future__ import annotations

import numpy as np

from ..distributional.wgf import prox_step
from ..worlds.cliffwalk import CliffWalk
from .common import Claim, finish, parse
from .sweep import Trial, run_trials


def policy_action(pos: tuple[int, int]) -> int:
    r, c = pos
    if r == 3 and c == 0:
        return 0
    if r == 2 and c < 11:
        return 1
    if c == 11:
        return 2
    return 2 if r < 2 else 1


def returns_from_s1(env: CliffWalk, n: int) -> np.ndarray:
    out = np.empty(n)
    for k in range(n):
        env.reset()
        env.pos = (2, 0)
        total = 0.0
        while True:
            _, r, done, trunc, _ = env.step(policy_action(env.pos))
            total += r
            if done or trunc:
                break
        out[k] = total
    return out


def trial(job) -> dict:
    """One WGF run of `outer` proximal steps against Monte Carlo targets (the figure is one trial)."""
    outer, max_steps, n_true, seed = job
    env = CliffWalk("fall")
    env.reset(seed=seed)
    truth = returns_from_s1(env, n_true)
    v_true = float(truth.mean())
    rng = np.random.default_rng(seed)
    z = -12.0 + 1e-3 * rng.standard_normal(16)
    losses, errors, loss_first, loss_last = [], [(z.mean() - v_true) ** 2], [], []
    for _ in range(outer):
        tz = returns_from_s1(env, 16)
        res = prox_step(z, tz, h=0.5, eps=1e-2, max_steps=max_steps, tol=1e-8)
        losses += res.losses
        loss_first.append(res.losses[0])
        loss_last.append(res.losses[-1])
        z = res.z
        errors.append(float((z.mean() - v_true) ** 2))
    return {"losses": losses, "errors": errors, "loss_first": loss_first, "loss_last": loss_last, "z": z,
            "truth": truth, "v_true": v_true}


def main(argv: list[str] | None = None) -> list[Claim]:
    args = parse("fig3_3", argv, __doc__)
    outer, max_steps, n_true = (3, 10, 500) if args.quick else (30, 50, 4000)
    mode = f"{'quick' if args.quick else 'full'}, {outer} proximal steps, 1 run"
    out, report = run_trials("fig3_3", trial, [Trial((outer, max_steps, n_true, args.seed), seed=args.seed)],
                             args.sweep)
    r = out[0]
    losses, errors, loss_first, loss_last, v_true = (r[k] for k in ("losses", "errors", "loss_first", "loss_last",
                                                                     "v_true"))
    z, truth = np.asarray(r["z"]), np.asarray(r["truth"])
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    axes[0].plot(losses)
    axes[0].set_xlabel("gradient step (all proximal steps)")
    axes[0].set_ylabel("proximal loss")
    axes[1].semilogy(np.maximum(errors, 1e-12), "o-")
    axes[1].set_xlabel("proximal step")
    axes[1].set_ylabel("squared value error at s_1")
    axes[2].hist(truth, bins=40, density=True, alpha=0.5, label="sampled returns")
    axes[2].hist(z, bins=20, density=True, alpha=0.7, label="WGF particles")
    axes[2].set_xlabel("return from s_1")
    axes[2].legend(fontsize=8)
    rows = [["loss", k, v] for k, v in enumerate(losses)] + [["value_error", k, v] for k, v in enumerate(errors)]
    decreased = sum(b <= a for a, b in zip(loss_first, loss_last, strict=True))
    claims = [Claim("each proximal step lowers its loss (the free energy decreases)",
                    f"{decreased} of {outer} proximal solves ended below their start", decreased == outer, mode),
              Claim("WGF recovers the return distribution's value at s_1",
                    f"value error {errors[0]:.3g} -> {errors[-1]:.3g} (true value {v_true:.2f}, particles' mean "
                    f"{z.mean():.2f})", errors[-1] < errors[0], mode),
              Claim("the particles capture the bimodal return (a fall costs -100)",
                    f"particles below -60: {np.mean(z < -60):.2f}, returns below -60: {np.mean(truth < -60):.2f}",
                    abs(np.mean(z < -60) - np.mean(truth < -60)) < 0.15, mode)]
    return finish("fig3_3", args.out, fig, ["series", "index", "value"], rows, claims, [report])


if __name__ == "__main__":
    main()
