"""The regression comparison of dissertation 3.8.1 (Fig. 3.4) and its ablation (Fig. 8.1; appendix 8.1.1-8.1.2):
atoms learned from a stream of samples of a five-component Gaussian mixture, by quantile regression (QR) or by
WGF proximal steps (3.11), and their first two moments against the mixture's.

The mixture: the seed lists six means and six stds for "five components"; murk takes the first five (ERRATA):
means (-5, -3, 0, 5, 6), stds (1, 2, 1, 2, 1), equal weights; its mean 0.6 and std 4.57 are computed exactly
(the seed used 10,000-sample estimates). The stream: ROUNDS rounds of N fresh samples (N = the atom count), the
same stream for both methods in a trial (a paired design); both start from the same atoms, 1e-3 N(0, 1).
- QR: one quantile step per sample, z_i += alpha (tau_i - 1{y < z_i}), alpha = step x the mixture's std (QR's
  step has the data's units, h has none: so one dimensionless grid serves both);
- WGF: one proximal step (3.11) per round towards the round's N samples, h = step, minimum temperature beta^-1 =
  eps (annealed from the cost's scale by halving), gradient step 0.5 / (1 + h) per particle, at most 50 gradient
  steps unless the loss changes by less than 1e-8 (prox1d.py).
A trial returns the atoms' mean and std; the figures read their errors against the mixture's.
"""

from __future__ import annotations

import numpy as np

MEANS = np.array([-5.0, -3.0, 0.0, 5.0, 6.0])
STDS = np.array([1.0, 2.0, 1.0, 2.0, 1.0])
TRUE_MEAN = float(MEANS.mean())
TRUE_STD = float(np.sqrt(np.mean(STDS ** 2 + MEANS ** 2) - TRUE_MEAN ** 2))
ROUNDS = 40
GRAD_STEP, MAX_STEPS, TOL = 0.5, 50, 1e-8
INIT_SPREAD = 1e-3


def sample(rng: np.random.Generator, n: int) -> np.ndarray:
    k = rng.integers(len(MEANS), size=n)
    return rng.normal(MEANS[k], STDS[k])


def regression_trial(job) -> dict:
    """(method, n, step, eps, rounds, max_steps, seed) -> the learned atoms' mean and std and their errors."""
    from ..distributional.prox1d import prox_step
    from ..distributional.qtd import quantile_levels

    method, n, step, eps, rounds, max_steps, seed = job
    stream = np.random.default_rng([seed, n])
    z = INIT_SPREAD * np.random.default_rng([seed, n, 1]).standard_normal(n)
    tau = quantile_levels(n)
    alpha = step * TRUE_STD
    grad_steps = 0
    for _ in range(rounds):
        y = sample(stream, n)
        if method == "qr":
            for yi in y:
                z = z + alpha * (tau - (yi < z))
        elif method == "wgf":
            res = prox_step(z, y, h=step, eps=eps, lr=GRAD_STEP / (1.0 + step), max_steps=max_steps, tol=TOL)
            z, grad_steps = res.z, grad_steps + res.steps
        else:
            raise ValueError(f"unknown method {method!r} (qr or wgf)")
    if not np.all(np.isfinite(z)):
        raise FloatingPointError(f"{method} atoms diverged (step {step}, eps {eps})")
    return {"method": method, "n": n, "step": step, "eps": eps, "seed": seed, "mean": float(z.mean()),
            "std": float(z.std()), "mean_err": float(z.mean() - TRUE_MEAN), "std_err": float(z.std() - TRUE_STD),
            "grad_steps": grad_steps}


def rmse(rs: list[dict], moment: str) -> float:
    return float(np.sqrt(np.mean([r[f"{moment}_err"] ** 2 for r in rs]))) if rs else float("nan")
