"""SPGP-Sarsa's evidence maximisation (5.12) with a Gaussian prior on the log-hyperparameters centred on a guess.

learning/spgp_sarsa.py's `fit()` maximises L(Theta) - PENALTY ||log-hyperparameters||^2, section 5.3.2's
regulariser, which pulls every log length scale towards 0 (a length scale of 1 in whatever unit the feature has).
On the vehicle's rings task that pull, and the likelihood's own preference for explaining the rewards by the state
alone, drove the action length scale up and the greedy policy got worse (issue 16). Here the penalty is a prior
    log p(Theta) = -weight ||theta - centre||^2      (theta: the kernel's log-parameters and log sigma)
centred on the designer's initial guess, so the evidence moves a hyperparameter only as far as the data justify;
the pseudo inputs Z are not penalised, as in the parent. Everything else (the Woodbury likelihood, autograd,
L-BFGS-B, the rebuild) is the parent's.
"""

from __future__ import annotations

import numpy as np

from .spgp_sarsa import FitResult, SPGPSarsa


class PriorSPGPSarsa(SPGPSarsa):
    """SPGP-Sarsa whose fit() penalises the log-hyperparameters' distance from `prior_centre`."""

    prior_centre: np.ndarray | None = None  # kernel log-parameters then log sigma (n_params + 1)
    prior_weight: float = 1.0

    def _penalty(self, theta: np.ndarray) -> tuple[float, np.ndarray]:
        n = self.kernel.n_params + 1
        centre = np.zeros(n) if self.prior_centre is None else np.asarray(self.prior_centre, float)
        if centre.shape != (n,):
            raise ValueError(f"prior_centre must have {n} entries (kernel log-parameters, log sigma)")
        d = theta[:n] - centre
        grad = np.zeros_like(theta)
        grad[:n] = 2.0 * self.prior_weight * d
        return self.prior_weight * float(d @ d), grad


def fit_with_prior(arrays: tuple[dict, dict[str, np.ndarray]], centre, weight: float, max_iter: int,
                   only_z: bool = False) -> tuple[dict, FitResult]:
    """Rebuild a learner from `to_arrays()`, fit it under the prior; (its new hyperparameters, the FitResult)."""
    learner = PriorSPGPSarsa.from_arrays(*arrays)
    learner.prior_centre = np.asarray(centre, float)
    learner.prior_weight = float(weight)
    res = learner.fit(max_iter=max_iter, only_z=only_z)
    return learner.hyperparameters(), res
