"""A one-off probe (eighth session; docs/results/chapter6.md, "fig6_4 at the seed's EM rule"). Not part of murk and
not tested: it records how a figure in that note was measured. From the repository root:

    .venv/bin/python docs/results/probes/em_ridge_probe.py 1020 1     # seed, number of warm fits (~3 CPU-minutes)

It runs fig6_4's point robot as printed at N = 20 with the fast EM rule, keeps a copy of the heteroscedastic model
before each fit, and refits copies of the warm fits under four EM rules. It prints each rule's EM iterations, time
and the f GPs' negative log marginal likelihood at the learned noise, then how far apart the rules' Theta end.
"""

import copy
import sys
import time

import numpy as np

from learning.experiments.ch6_setups import EM_RULES, SETUPS, VARIANTS
from learning.hetero_gp import EMRule, _nll_batch, _sq_dists
from learning.model_based_pg import PGConfig, train

RULES = {
    "fast (5 it, polish 5)": EM_RULES["fast"],
    "seed (polish 5)": EMRule.seed(),
    "seed, polish 50": EMRule.seed(m_iter=(60, 50, 50)),
    "fast, polish 50": EMRule(tol=0.05, max_iter=5, m_iter=(60, 50, 50)),
}


class EnoughFits(Exception):
    """Raised inside train() once the wanted fits are recorded."""


def snapshots(seed: int, n_warm: int):
    """(model before the fit, X, Y) for the cold fit and the first n_warm warm fits of one trial."""
    setup, variant = SETUPS["point"], VARIANTS["printed"]
    model = setup.model(True, EM_RULES["fast"], variant)
    fit, out = model.fit, []

    def recording_fit(X, Y):
        out.append((copy.deepcopy(model), np.array(X), np.array(Y)))
        if len(out) > n_warm:
            raise EnoughFits
        return fit(X, Y)

    model.fit = recording_fit
    cfg = PGConfig(n_traj=20, horizon=setup.horizon, updates=10, samples=10, max_fit=400, latent=variant.latent,
                   crn=variant.crn)
    try:
        train(setup.make_world, setup.action, setup.theta0, model, setup.start, setup.pos, setup.goal, cfg,
              np.random.default_rng(seed))
    except EnoughFits:
        pass
    for m, _, _ in out:
        del m.__dict__["fit"]  # the copies fit with the class's own method
    return out


def f_nll(model, X, Y) -> float:
    D = _sq_dists(X, model.groups)
    return sum(_nll_batch(model.f_params[k], D, Y[:, k:k + 1], [np.exp(model.noise.log_var(model, k, X))], False)[0]
               for k in range(model.n_out))


def main(seed: int, n_warm: int) -> None:
    snaps = snapshots(seed, n_warm)
    for idx in range(1, n_warm + 1):
        base, X, Y = snaps[idx]
        theta = {}
        for name, rule in RULES.items():
            m = copy.deepcopy(base)
            m.noise.em = rule
            t0 = time.perf_counter()
            d = m.fit(X, Y)
            dt = time.perf_counter() - t0
            theta[name] = m.noise._theta(m)
            print(f"warm fit {idx} {name:24s} EM {d.em_iterations:4d} converged {d.converged!s:5s} {dt:7.1f} s  "
                  f"f NLL {f_nll(m, X, Y):10.3f}", flush=True)
        for name, th in theta.items():
            print(f"   |Theta - Theta(seed, polish 5)| {name:24s} {np.linalg.norm(th - theta['seed (polish 5)']):.4f}")


if __name__ == "__main__":
    main(int(sys.argv[1]), int(sys.argv[2]))
