"""Fig. 3.3's sweep, claim table and drawing; its protocol and trial: learning/experiments/fig3_3.py."""

from __future__ import annotations

import numpy as np

from .. import fig3_3 as protocol
from ..common import Claim, finish, parse
from ..sweep import Trial, run_trials


def draw(r: dict):
    """The three panels of one WGF run (a trial's result): loss per gradient step, squared value error per
    proximal step, the particles against the sampled returns."""
    import matplotlib.pyplot as plt

    losses, errors = r["losses"], r["errors"]
    z, truth = np.asarray(r["z"]), np.asarray(r["truth"])
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    fig.suptitle("Fig. 3.3: WGF policy evaluation on the CliffWalk with the 5% fall", fontsize=10)
    axes[0].plot(losses)
    axes[0].set_title(f"proximal loss ({len(r['loss_first'])} proximal solves in turn)", fontsize=9)
    axes[0].set_xlabel("gradient step (all proximal steps)")
    axes[0].set_ylabel("proximal loss")
    axes[1].semilogy(np.maximum(errors, 1e-12), "o-")
    axes[1].set_title(f"value error at s_1 (true value {r['v_true']:.2f})", fontsize=9)
    axes[1].set_xlabel("proximal step")
    axes[1].set_ylabel("squared value error at s_1")
    axes[2].hist(truth, bins=40, density=True, alpha=0.5, label=f"sampled returns ({len(truth)})")
    axes[2].hist(z, bins=20, density=True, alpha=0.7, label=f"WGF particles ({len(z)})")
    axes[2].set_title("return distribution at s_1", fontsize=9)
    axes[2].set_xlabel("return from s_1")
    axes[2].set_ylabel("density")
    axes[2].legend(fontsize=8)
    return fig


def main(argv: list[str] | None = None) -> list[Claim]:
    args = parse("fig3_3", argv, protocol.__doc__)
    outer, max_steps, n_true = (3, 10, 500) if args.quick else (30, 50, 4000)
    mode = f"{'quick' if args.quick else 'full'}, {outer} proximal steps, 1 run"
    out, report = run_trials("fig3_3", protocol.trial, [Trial((outer, max_steps, n_true, args.seed), seed=args.seed)],
                             args.sweep)
    r = out[0]
    losses, errors, loss_first, loss_last, v_true = (r[k] for k in ("losses", "errors", "loss_first", "loss_last",
                                                                     "v_true"))
    z, truth = np.asarray(r["z"]), np.asarray(r["truth"])
    fig = draw(r)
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
