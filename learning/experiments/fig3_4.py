"""Fig. 3.4: how well quantile regression (QR) and WGF particles recover the first two moments of a Gaussian
mixture (appendix 8.1.1), for 5, 10, 20 and 50 atoms.

The mixture: the seed lists six means and six stds for "five components"; murk takes the first five (ERRATA):
means (-5, -3, 0, 5, 6), stds (1, 2, 1, 2, 1), equal weights (mean 0.6, std 4.42). Both learners see the same
stream: K rounds of N fresh samples (N = the atom count). QR takes one quantile step per sample (alpha = 0.05 x
the mixture's std, the usual constant step); WGF takes one proximal step (3.11) per round towards the round's
samples (h = 0.5, eps = 0.01, at most 50 gradient steps). Error: the RMSE over trials of the particles' mean and std
from the mixture's.
"""

from __future__ import annotations

import numpy as np

from ..distributional.wgf import prox_step, qr_step
from .common import Claim, finish, parse
from .sweep import Trial, run_trials

MEANS = np.array([-5.0, -3.0, 0.0, 5.0, 6.0])
STDS = np.array([1.0, 2.0, 1.0, 2.0, 1.0])
TRUE_MEAN = float(MEANS.mean())
TRUE_STD = float(np.sqrt(np.mean(STDS ** 2 + MEANS ** 2) - TRUE_MEAN ** 2))


def sample(rng: np.random.Generator, n: int) -> np.ndarray:
    k = rng.integers(len(MEANS), size=n)
    return rng.normal(MEANS[k], STDS[k])


def trial(job) -> dict:
    n, rounds, seed, max_steps = job
    import torch

    torch.set_num_threads(1)  # tiny tensors: intra-op threads only cost
    rng = np.random.default_rng(seed)
    tau = (2.0 * np.arange(n) + 1.0) / (2.0 * n)
    qr = np.zeros(n)
    wgf = 1e-3 * rng.standard_normal(n)
    for _ in range(rounds):
        y = sample(rng, n)
        for yi in y:
            qr = qr_step(qr, np.array([yi]), tau, 0.05 * TRUE_STD)
        wgf = prox_step(wgf, y, h=0.5, eps=1e-2, max_steps=max_steps).z
    return {"n": n, "seed": seed, "qr_mean": qr.mean(), "qr_std": qr.std(), "wgf_mean": wgf.mean(),
            "wgf_std": wgf.std()}


def main(argv: list[str] | None = None) -> list[Claim]:
    args = parse("fig3_4", argv, __doc__)
    atoms, trials, rounds, max_steps = ([5, 10], 2, 5, 8) if args.quick else ([5, 10, 20, 50], 30, 40, 30)
    mode = f"{'quick' if args.quick else 'full'}, {trials} trials, {rounds} rounds"
    jobs = [(n, rounds, args.seed + 1000 * n + k, max_steps) for n in atoms for k in range(trials)]
    res, report = run_trials("fig3_4", trial, [Trial(j, seed=j[2]) for j in jobs], args.sweep)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6))
    rows, claims = [], []
    for name, idx in (("mean", 0), ("std", 1)):
        truth = (TRUE_MEAN, TRUE_STD)[idx]
        for method, style in (("qr", "s--"), ("wgf", "o-")):
            rmse = [float(np.sqrt(np.mean([(r[f"{method}_{name}"] - truth) ** 2 for r in res if r["n"] == n])))
                    for n in atoms]
            axes[idx].plot(atoms, rmse, style, label=method.upper())
            rows += [[name, method, n, v] for n, v in zip(atoms, rmse, strict=True)]
        axes[idx].set_xlabel("atoms")
        axes[idx].set_ylabel(f"RMSE of the {name}")
        axes[idx].legend()
    for name in ("mean", "std"):
        q = [v for m, meth, _, v in rows if m == name and meth == "qr"]
        w = [v for m, meth, _, v in rows if m == name and meth == "wgf"]
        claims.append(Claim(f"WGF estimates the {name} more accurately than QR",
                            "RMSE WGF / QR by atoms " + ", ".join(f"{n}: {a:.2f}/{b:.2f}" for n, a, b in
                                                                 zip(atoms, w, q, strict=True)),
                            bool(np.mean(w) < np.mean(q)), mode))
    return finish("fig3_4", args.out, fig, ["moment", "method", "atoms", "rmse"], rows, claims, [report])


if __name__ == "__main__":
    main()
