"""GP transition models (dissertation section 6.1, eq. 6.1-6.9, Algorithm 8; Kersting et al. 2007): one model,
`GPTransitionModel`, with a pluggable noise model, GPyTorch-style. `HeteroscedasticGP` has the learned
input-dependent noise of chapter 6 (`LearnedNoise`), `HomoscedasticGP` the baseline's constant noise
(`ConstantNoise`); everything else (the f kernels, the posterior, predictions, samples, persistence) is shared.

The protocol every transition model here keeps (learning/model_based_pg.py relies on it): `fit(X, Y) ->
FitDiagnostics` (X (T, d) inputs (o, a), Y (T, n) next observations), `predict(Xq) -> (mean, var)` of the next
observation, `sample(Xq, rng)`, `noise_std(Xq)` (the aleatoric part), `save(path)` / `load(path)`, and
`diagnostics` (EM iterations, clamps) of the last fit.

Per output dimension i, the next observation o'_i = f_i(x) + eps, eps ~ N(0, exp(g_i(x))), x = (o, a):
    mean  f_i(x)   = k_f' (K_f + K_g)^-1 o'_i                                   (6.1)
    var   s_i^2(x) = k_f(x, x) + exp(g_i(x)) - k_f' (K_f + K_g)^-1 k_f            (6.2)
    g_i(x) = k_h' (K_h + s_h^2 I)^-1 z_i  (the noise GP on log variances)        (6.6)
EM (Algorithm 8 as corrected in ERRATA): the E-step sets each log-variance target to the *analytic* expectation
    z_t = log(0.5 ((o_t - f(x_t))^2 + s^2(x_t)))                               (6.8, M -> infinity)
so every step is deterministic; the M-step maximises (6.9), log N(o'_i | 0, K_f + K_g) (ERRATA: o' on both
sides), in the f kernel's log-parameters, and the noise GP's own marginal likelihood in its log-parameters, each
output by its own L-BFGS-B warm-started from the last values (the outputs' parameters are independent; one
optimiser over all of them let one output's steps wreck another's fit: `_fit_batch`). EM stops by its `EMRule`:
the seed's (section 6.4: the hyperparameters move less than 1e-4 in the Euclidean norm, or 1,000 iterations;
`EMRule.seed()`, the chapter-6 experiments' default) or murk's faster max-norm rule (EM_TOL, EM_MAX_ITER). As
ERRATA notes, the log of a (near) single squared residual is biased low; the tests' tolerance states it. Log
variances are clamped to [LOG_VAR_MIN, LOG_VAR_MAX] (the noise floor); every clamp is counted in `clamps`.
Cholesky with jitter throughout.

Two choices the seed does not print (ERRATA, docs/results/chapter6.md):
- The E-step is iterated to its fixed point with Theta held (`EMRule.e_sweeps`, default 20 sweeps or until z
  moves < 1e-3): z depends on the noise GP's g through s^2 and f, so one sweep (the seed's single E-step,
  e_sweeps=1) leaves z short of where Theta puts it. Measured on Williams' data: both reach the same fixed point
  (test NLPD -0.3041 both, noise-std correlation 0.995), the sweeps in 13 EM iterations (3.2 s), one sweep in 32
  (6.2 s): the sweeps save M-steps, the expensive part.
- The noise GP has a constant prior mean, mean(z): g(x) = mean(z) + k_h' (K_h + s_h^2 I)^-1 (z - mean(z)),
  where (6.6) has mean 0. z is a log variance in the output's units squared, so a zero mean pulls g towards
  log 1 (a noise std of 1 unit, metres or radians alike) wherever the data thin out; the constant mean lets it
  revert to the data's own typical noise.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import cho_factor, cho_solve, lapack
from scipy.optimize import minimize
from threadpoolctl import threadpool_limits

from .kernels import SEKernel
from .persistence import load_npz, save_npz

JITTER = 1e-8
JITTER_TRIES = 6  # a factor that fails gets JITTER x 10^k of its scale added, k = 1 .. JITTER_TRIES - 1
LOG_VAR_MIN, LOG_VAR_MAX = math.log(1e-6), math.log(1e6)
EM_TOL, EM_MAX_ITER = 1e-2, 20  # murk's fast rule (max-norm)
SEED_EM_TOL, SEED_EM_MAX_ITER = 1e-4, 1000  # the seed's (section 6.4, Euclidean)
# The noise GP's own observation noise on the log-variance targets. log of a squared residual scatters by ~2.2
# (the std of log chi^2_1); at 0.5 the noise GP followed its targets so closely that EM drifted into interpolating
# (ship data: held-out NLPD of the positions 3.4 after 5 iterations, 7.0 after 20; warm refits as bad); at 1.0 EM
# converges in 8 iterations, a warm refit matches a cold one (NLPD 2.98 vs 2.96), Williams NLPD -0.31.
NOISE_GP_STD = 1.0
BOUNDS = (-8.0, 8.0)



def cholesky_jittered(C: np.ndarray, scale: float) -> np.ndarray:
    """Lower Cholesky factor of C; where rounding leaves C not positive definite (near-duplicate inputs with little
    noise: a vehicle at rest), add JITTER x scale x 10^k to the diagonal, k = 1, 2, ... (JITTER_TRIES in all)."""
    eye = np.eye(len(C))
    for k in range(JITTER_TRIES - 1):
        try:
            return np.linalg.cholesky(C if k == 0 else C + (JITTER * scale * 10.0 ** k) * eye)
        except np.linalg.LinAlgError:
            continue
    return np.linalg.cholesky(C + (JITTER * scale * 10.0 ** (JITTER_TRIES - 1)) * eye)  # raises if still not PD

def _inverse_weights(L: np.ndarray) -> np.ndarray:
    """A lower-triangular V with sum(V * M) = sum(K^-1 * M) for every symmetric M, from K's lower Cholesky factor
    (LAPACK potri fills only K^-1's lower triangle; doubling the strict part spares the symmetrisation)."""
    inv, info = lapack.dpotri(L, lower=1)
    if info != 0:
        raise np.linalg.LinAlgError(f"potri failed ({info})")
    d = np.diag(inv).copy()
    inv *= 2.0
    inv[np.diag_indices_from(inv)] = d
    return inv


def _diag_inverse(L: np.ndarray) -> np.ndarray:
    """diag(K^-1) from K's lower Cholesky factor: column sums of L^-1 squared (LAPACK trtri)."""
    Linv, info = lapack.dtrtri(L, lower=1)
    if info != 0:
        raise np.linalg.LinAlgError(f"trtri failed ({info})")
    return (np.tril(Linv) ** 2).sum(0)


def _sq_dists(X: np.ndarray, groups) -> np.ndarray:
    """Per length-scale group, the squared distances between all input pairs: (G, n, n), computed once per fit."""
    idx = np.asarray(groups)
    out = []
    for g in range(max(groups) + 1):
        A = X[:, idx == g]
        s = (A * A).sum(1)
        out.append(np.maximum(s[:, None] + s[None, :] - 2.0 * A @ A.T, 0.0))
    return np.stack(out)


def _nll_batch(flat: np.ndarray, D: np.ndarray, Y: np.ndarray, noise, extra_log_noise: bool):
    """Sum over output columns k of -log N(Y[:, k] | 0, K(theta_k) + diag(noise_k)) and its analytic gradient
    0.5 tr((K^-1 - a a') dK/dtheta) (Rasmussen & Williams eq. 5.9), one batched Cholesky for all outputs (their
    parameters are independent, so the gradient separates). D: `_sq_dists` of the inputs."""
    k_out, n = Y.shape[1], Y.shape[0]
    G = D.shape[0]
    P = flat.reshape(k_out, -1)
    ls2 = np.exp(2.0 * P[:, :G])  # (k, G) squared length scales
    sf2 = np.exp(2.0 * P[:, G])  # (k,)
    Kse = sf2[:, None, None] * np.exp(-0.5 * np.tensordot(1.0 / ls2, D, axes=(1, 0)))
    nv = np.exp(2.0 * P[:, G + 1])[:, None] * np.ones((1, n)) if extra_log_noise else np.stack(noise)
    K = Kse.copy()
    diag = np.arange(n)
    K[:, diag, diag] += nv + JITTER * sf2[:, None]
    L = np.linalg.cholesky(K)  # raises LinAlgError when not PD
    nll, grads = 0.0, np.zeros_like(P)
    for k in range(k_out):
        y = Y[:, k]
        alpha = cho_solve((L[k], True), y)
        nll += 0.5 * y @ alpha + np.log(np.diag(L[k])).sum()
        W = _inverse_weights(L[k])  # K^-1 - a a' as lower-triangular weights (both symmetric)
        W -= np.tril(np.outer(2.0 * alpha, alpha), -1) + np.diag(alpha * alpha)
        WK = W * Kse[k]
        grads[k, :G] = 0.5 * np.einsum("ij,gij->g", WK, D) / ls2[k]  # d/dlog l_g of 0.5 tr(W dK)
        grads[k, G] = WK.sum() + JITTER * sf2[k] * np.trace(W)  # d/dlog sigma_f (the jitter scales with sf^2)
        if extra_log_noise:
            grads[k, G + 1] = np.trace(W) * nv[k, 0]
    return float(nll + 0.5 * n * k_out * math.log(2 * math.pi)), grads.ravel()


def _bounds(n_groups: int, min_length, n_extra: int) -> list[tuple[float, float]]:
    """L-BFGS-B bounds of one output's log-parameters: per length-scale group, log(min_length[g]) (a smoothness
    prior: a length scale below it would let the GP tell trajectories apart by their commands) up to BOUNDS[1];
    the signal (and the extra noise) within BOUNDS."""
    lo = [BOUNDS[0] if min_length is None or min_length[g] is None else math.log(min_length[g])
          for g in range(n_groups)]
    return [(v, BOUNDS[1]) for v in lo] + [BOUNDS] * n_extra


def _fit_batch(params: list[np.ndarray], X, Y, noise, groups, extra_log_noise=False, max_iter=100, D=None,
               min_length=None):
    """Each output's log-parameters by its own L-BFGS-B (warm start), keeping its start if no better.

    The outputs' parameters are independent, so the problems are separate, and each gets its own line search,
    stopping test and fallback. One L-BFGS-B over all outputs at once (murk before issue 17) coupled them: on the
    AUV's 12 outputs at N = 20 (400 points) the steps sized for the noise-free outputs threw the x output into the
    white-noise mode (length scales of 9 mm, K_f = sigma_f^2 I), MSE 2,020 m^2 against 0.011 m^2 fitted alone or
    on its own line search (docs/results/chapter6.md)."""
    n_groups = max(groups) + 1
    bounds = _bounds(n_groups, min_length, len(params[0]) - n_groups)
    lo, hi = [b[0] for b in bounds], [b[1] for b in bounds]
    D = _sq_dists(X, groups) if D is None else D
    out = []
    for k, p0 in enumerate(params):
        y, nk = Y[:, k:k + 1], None if noise is None else [noise[k]]

        def f(flat, y=y, nk=nk):
            try:
                return _nll_batch(flat, D, y, nk, extra_log_noise)
            except (np.linalg.LinAlgError, ValueError, FloatingPointError):
                return 1e10, np.zeros_like(flat)

        x0 = np.clip(p0, lo, hi)
        res = minimize(f, x0, jac=True, method="L-BFGS-B", bounds=bounds, options={"maxiter": max_iter})
        out.append((res.x if res.fun <= f(x0)[0] else x0).copy())
    return out


@dataclass(frozen=True)
class EMRule:
    """When Algorithm 8 stops, and how hard each M-step climbs.

    norm="max" (murk's fast rule): the log-parameters and the log-variance targets z each move less than `tol`
    in max-norm. norm="euclid" (the seed's rule, section 6.4: "terminated either when subsequent parameters differ
    less than 10^-4 in terms of the Euclidean norm, or after 1000 iterations"; `EMRule.seed()`): the Euclidean norm
    of the change in all hyperparameters Theta (the f and noise kernels' log-parameters, every output, one vector,
    so each Theta_i of Algorithm 8 line 8 moves less than tol too) is below `tol`; z is not part of Theta.
    Either way at most `max_iter` iterations. `start_iter`: L-BFGS iterations of the homoscedastic start;
    `m_iter` (first, later, warm): L-BFGS iterations of each M-step (a generalised EM: each M-step improves (6.9),
    the seed's line 7 "maximize" is reached over the iterations)."""

    tol: float = EM_TOL
    max_iter: int = EM_MAX_ITER
    start_iter: int = 100
    norm: str = "max"
    m_iter: tuple[int, int, int] = (60, 15, 5)
    e_sweeps: int = 20  # E-step sweeps of z <- (6.8) with Theta held, to its fixed point (1: the seed's one E-step)

    def __post_init__(self):
        if self.norm not in ("max", "euclid"):
            raise ValueError(f"EMRule.norm must be 'max' or 'euclid', got {self.norm!r}")
        if not (self.tol > 0 and self.max_iter >= 1):
            raise ValueError("EMRule needs tol > 0 and max_iter >= 1")

    @classmethod
    def seed(cls, **kw) -> EMRule:
        """The dissertation's rule (section 6.4): 1e-4 in the Euclidean norm of Theta, or 1,000 iterations."""
        return cls(**{"tol": SEED_EM_TOL, "max_iter": SEED_EM_MAX_ITER, "norm": "euclid", **kw})

    def step(self, theta_before: np.ndarray, theta_after: np.ndarray) -> float:
        """How far Theta moved in this rule's norm."""
        d = np.asarray(theta_after, float) - np.asarray(theta_before, float)
        return float(np.linalg.norm(d) if self.norm == "euclid" else np.max(np.abs(d)))

    def converged(self, theta_step: float, z_step: float) -> bool:
        """Stop here? theta_step from `step`; z_step the max-norm move of z (only the max rule reads it)."""
        return theta_step < self.tol and (self.norm == "euclid" or z_step < self.tol)


@dataclass(frozen=True)
class FitDiagnostics:
    em_iterations: int  # 0 for a noise model without EM
    clamps: int  # log variances clamped to the noise floor, all fits so far
    em_trace: tuple[float, ...] = ()  # per EM iteration, how far Theta moved in the rule's norm
    converged: bool = True  # EM stopped by its tolerance, not by max_iter


class NoiseModel(ABC):
    """The part of the transition model that differs: how the observation noise depends on the input, how it is
    fitted together with the f kernels, and what of it is saved."""

    kind: str  # the learner file's kind
    clamps = 0

    @abstractmethod
    def init(self, model: GPTransitionModel, init_noise: float) -> None:
        """Initial noise parameters for each output."""

    @abstractmethod
    def fit(self, model: GPTransitionModel, X: np.ndarray, Y: np.ndarray) -> FitDiagnostics:
        """Take X, Y as the model's training data and fit the f kernels (model.f_params) and the noise on them;
        returns what the fit did (EM iterations, clamps so far, the EM trace)."""

    @abstractmethod
    def train_cov(self, model: GPTransitionModel, i: int, Kf: np.ndarray, signal_var: float) -> np.ndarray:
        """K_f + the noise (+ jitter) at the training inputs, output i."""

    @abstractmethod
    def variance(self, model: GPTransitionModel, i: int, Xq: np.ndarray):
        """The noise variance of output i at Xq (a scalar where it is constant)."""

    @abstractmethod
    def std(self, model: GPTransitionModel, Xq: np.ndarray) -> np.ndarray:
        """The noise std per output, (n, n_out)."""

    @abstractmethod
    def to_arrays(self, model: GPTransitionModel) -> tuple[dict, dict[str, np.ndarray]]:
        """(meta, arrays) to save, the f kernels' parameters included."""

    @abstractmethod
    def from_arrays(self, model: GPTransitionModel, meta: dict, z: dict[str, np.ndarray]) -> None:
        """Restore what to_arrays saved (before the posterior is rebuilt)."""


class GPTransitionModel:
    """Per output dimension i, o'_i = f_i(x) + eps, f_i ~ GP(0, k_f), eps from the noise model; x = (o, a)."""

    def __init__(self, groups: list[int], n_out: int, noise: NoiseModel, init_length: float = 1.0,
                 init_signal: float = 1.0, init_noise: float = 0.1, min_length: list[float | None] | None = None):
        """min_length: per length-scale group, a lower bound on its length scale (None: unbounded)."""
        self.groups, self.n_out = list(groups), n_out
        n_ls = max(groups) + 1
        if min_length is not None and len(min_length) != n_ls:
            raise ValueError(f"min_length needs {n_ls} entries, one per length-scale group")
        self.min_length = None if min_length is None else list(min_length)
        self.init_length = init_length
        f0 = np.concatenate([np.full(n_ls, math.log(init_length)), [math.log(init_signal)]])
        self.f_params = [f0.copy() for _ in range(n_out)]
        self.noise = noise
        noise.init(self, init_noise)
        self.X = np.zeros((0, len(groups)))
        self.Y = np.zeros((0, n_out))
        self._chol: list = []
        self._alpha: list = []
        self.diagnostics = FitDiagnostics(0, 0)

    def kernel(self, params: np.ndarray) -> SEKernel:
        return SEKernel(self.groups, params)

    # ------------------------------------------------------------------ fitting
    def fit(self, X: np.ndarray, Y: np.ndarray) -> FitDiagnostics:
        """The noise model's fit of kernels and noise, then the posterior. BLAS runs single-threaded here: on this
        project's 2-core machines OpenBLAS's threads made each 400 x 400 Cholesky 5-8x slower (measured,
        benchmarks/hetero_update), and the update shares the machine with the control loop anyway."""
        X, Y = np.asarray(X, float), np.asarray(Y, float).reshape(len(X), -1)
        if not (np.all(np.isfinite(X)) and np.all(np.isfinite(Y))):
            raise ValueError("the model's training data must be finite")
        if Y.shape[1] != self.n_out:
            raise ValueError(f"Y must have {self.n_out} columns, got {Y.shape[1]}")
        with threadpool_limits(1, user_api="blas"):
            self.diagnostics = self.noise.fit(self, X, Y)
            self._posterior()
        return self.diagnostics

    def condition_numbers(self) -> list[float]:
        """Per output, the 2-norm condition number of K_f + K_g (+ jitter) at the training inputs (the matrix the
        posterior factors): the evidence for or against ill-conditioning in a fit."""
        out = []
        for i in range(self.n_out):
            kf = self.kernel(self.f_params[i])
            ev = np.linalg.eigvalsh(self.noise.train_cov(self, i, kf(self.X, self.X), kf.signal_var))
            out.append(float(ev[-1] / ev[0]) if ev[0] > 0 else math.inf)
        return out

    def _posterior(self) -> None:
        self._chol, self._alpha = [], []
        for i in range(self.n_out):
            kf = self.kernel(self.f_params[i])
            C = self.noise.train_cov(self, i, kf(self.X, self.X), kf.signal_var)
            try:
                cf = cho_factor(C, lower=True)
            except np.linalg.LinAlgError:  # rounding broke it: the jittered factor
                cf = (cholesky_jittered(C, kf.signal_var), True)
            self._chol.append(cf)
            self._alpha.append(cho_solve(cf, self.Y[:, i]))

    # ------------------------------------------------------------------ predictions
    def _predict_dim(self, i: int, Xq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        kf = self.kernel(self.f_params[i])
        Ks = kf(Xq, self.X)
        v = cho_solve(self._chol[i], Ks.T)
        var = kf.signal_var + self.noise.variance(self, i, Xq) - (Ks * v.T).sum(1)
        return Ks @ self._alpha[i], np.maximum(var, 1e-12)

    def predict(self, Xq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Mean and variance (6.1, 6.2) of the next observation for a batch of inputs: (n, n_out) each."""
        Xq = np.atleast_2d(np.asarray(Xq, float))
        out = [self._predict_dim(i, Xq) for i in range(self.n_out)]
        return np.stack([m for m, _ in out], 1), np.stack([v for _, v in out], 1)

    def noise_std(self, Xq: np.ndarray) -> np.ndarray:
        """The learned aleatoric std per output, (n, n_out)."""
        return self.noise.std(self, np.atleast_2d(np.asarray(Xq, float)))

    def sample(self, Xq: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        m, v = self.predict(Xq)
        return m + np.sqrt(v) * rng.standard_normal(m.shape)

    # ------------------------------------------------------------------ persistence
    def save(self, path: str) -> None:
        save_npz(path, self.noise.kind, *self.noise.to_arrays(self))

    @classmethod
    def load(cls, path: str) -> GPTransitionModel:
        kind = cls.NOISE.kind
        meta, z = load_npz(path, kind)
        self = cls(meta["groups"], meta["n_out"], min_length=meta.get("min_length"))
        self.noise.from_arrays(self, meta, z)
        self.X, self.Y = z["X"], z["Y"]
        if len(self.X):
            self._posterior()
        self.noise.clamps = meta.get("clamps", 0)  # as saved, not counting the rebuild's
        return self


# ---------------------------------------------------------------------- heteroscedastic: the noise is learned
@dataclass
class _NoiseDim:
    """One output's noise GP: its log-params, the log-variance targets z and its posterior weights."""

    h_params: np.ndarray
    z: np.ndarray = field(default_factory=lambda: np.zeros(0))
    h_alpha: np.ndarray = field(default_factory=lambda: np.zeros(0))
    h_mean: float = 0.0


class LearnedNoise(NoiseModel):
    """eps_i ~ N(0, exp(g_i(x))), g_i(x) = k_h' (K_h + s_h^2 I)^-1 z_i, the noise GP on log variances (6.6),
    fitted with the f kernels by EM (Algorithm 8, module docstring)."""

    kind = "hetero_gp"

    def __init__(self, em: EMRule | None = None):
        self.em = em or EMRule()
        self.dims: list[_NoiseDim] = []
        self.clamps = 0
        self.fitted = False  # after the first fit, hyperparameters start warm and M-steps only polish

    def init(self, model, init_noise):
        n_ls = max(model.groups) + 1
        h0 = np.concatenate([np.full(n_ls, math.log(model.init_length)), [0.0]])
        self.dims = [_NoiseDim(h0.copy()) for _ in range(model.n_out)]
        self.init_log_var = 2 * math.log(init_noise)

    def _clamp(self, z: np.ndarray) -> np.ndarray:
        out = np.clip(z, LOG_VAR_MIN, LOG_VAR_MAX)
        self.clamps += int((out != z).sum())
        return out

    def _noise_gp(self, model, d: _NoiseDim) -> None:
        kh = model.kernel(d.h_params)
        K = kh(model.X, model.X) + (NOISE_GP_STD ** 2 + JITTER) * np.eye(len(model.X))
        d.h_alpha = cho_solve(cho_factor(K, lower=True), d.z - d.z.mean())
        d.h_mean = d.z.mean()

    def log_var(self, model, i: int, Xq: np.ndarray) -> np.ndarray:
        """g_i at Xq (6.6), clamped (counted)."""
        d = self.dims[i]
        return self._clamp(d.h_mean + model.kernel(d.h_params)(Xq, model.X) @ d.h_alpha)

    def fit(self, model, X, Y) -> int:
        n_out = model.n_out
        warm = self.fitted
        # warm (Algorithm 9's next update): the new data's log-variance targets start at the last noise GP's
        # prediction g(x); cold: the homoscedastic start below
        z_warm = [self.log_var(model, i, X) for i in range(n_out)] if warm else None
        model.X, model.Y = X, Y
        D = _sq_dists(X, model.groups)
        if warm:
            for d, z in zip(self.dims, z_warm, strict=True):
                d.z = z
        elif any(len(d.z) != len(X) for d in self.dims):
            self._start_homoscedastic(model, D)
        for d in self.dims:
            self._noise_gp(model, d)
        it, trace, converged = 0, [], False
        first, later, polish = self.em.m_iter
        while it < self.em.max_iter:
            it += 1
            before = self._theta(model)
            budget = (first if it == 1 else later) if not warm else polish  # warm starts: M-steps only polish
            noise = [np.exp(self.log_var(model, i, X)) for i in range(n_out)]
            fs = _fit_batch(model.f_params, X, Y, noise, model.groups, max_iter=budget, D=D,
                            min_length=model.min_length)  # (6.9)
            z_moved = 0.0
            for i, d in enumerate(self.dims):
                model.f_params[i] = fs[i]
                z_moved = max(z_moved, self._e_step(model, d, i, sweeps=self.em.e_sweeps))
            Z = np.stack([d.z - d.z.mean() for d in self.dims], 1)
            hs = _fit_batch([d.h_params for d in self.dims], X, Z, [np.full(len(X), NOISE_GP_STD ** 2)] * n_out,
                            model.groups, max_iter=budget, D=D, min_length=model.min_length)
            for d, h in zip(self.dims, hs, strict=True):
                d.h_params = h
                self._noise_gp(model, d)
            trace.append(self.em.step(before, self._theta(model)))
            if self.em.converged(trace[-1], z_moved):
                converged = True
                break
        self.fitted = True
        return FitDiagnostics(it, self.clamps, tuple(trace), converged)

    def _theta(self, model) -> np.ndarray:
        """Theta: every output's f and noise kernel log-parameters, one vector."""
        return np.concatenate([np.concatenate([f, d.h_params]) for f, d in zip(model.f_params, self.dims,
                                                                                 strict=True)])

    def _start_homoscedastic(self, model, D: np.ndarray) -> None:
        """Kersting et al.'s start: a homoscedastic GP fixes f and one noise level first; a flexible f fitted
        against a tiny initial noise would interpolate the data and EM would stay at 'no noise anywhere'."""
        start = [np.concatenate([f, [0.5 * self.init_log_var]]) for f in model.f_params]
        thetas = _fit_batch(start, model.X, model.Y, None, model.groups, extra_log_noise=True,
                            max_iter=self.em.start_iter, D=D, min_length=model.min_length)
        for i, (d, theta) in enumerate(zip(self.dims, thetas, strict=True)):
            model.f_params[i] = theta[:-1]
            d.z = np.full(len(model.X), 2.0 * theta[-1])
            self._noise_gp(model, d)
            self._e_step(model, d, i, sweeps=self.em.e_sweeps)

    def _e_step(self, model, d: _NoiseDim, i: int, sweeps: int = 20, tol: float = 1e-3) -> float:
        """z <- log(0.5((o - f)^2 + s^2)) (6.8, analytic) iterated to its fixed point with the hyperparameters held;
        returns how far z moved (max-norm). The kernel matrices and the noise GP's factor do not change while the
        hyperparameters are held, so they are computed once; each sweep refactors only K_f + diag(exp(g))."""
        start = d.z.copy()
        X, y = model.X, model.Y[:, i]
        kf = model.kernel(model.f_params[i])
        Kf = kf(X, X)
        Kh = model.kernel(d.h_params)(X, X)
        ch = cho_factor(Kh + (NOISE_GP_STD ** 2 + JITTER) * np.eye(len(X)), lower=True)
        jitter = JITTER * kf.signal_var
        diag = np.arange(len(X))
        for _ in range(sweeps):
            d.h_mean = float(d.z.mean())
            d.h_alpha = cho_solve(ch, d.z - d.h_mean)
            noise = np.exp(self._clamp(d.h_mean + Kh @ d.h_alpha))
            nvec = noise + jitter
            C = Kf.copy()
            C[diag, diag] += nvec
            L = cholesky_jittered(C, kf.signal_var)
            # with C = K_f + N: K_f C^-1 y = y - N C^-1 y and diag(K_f C^-1 K_f) = diag(K_f) - N + N^2 diag(C^-1),
            # so the predictive mean and variance (6.1, 6.2) at the training inputs need no n x n solve
            mean = y - nvec * cho_solve((L, True), y)
            var = np.maximum(noise + nvec - nvec * nvec * _diag_inverse(L), 1e-12)
            z = self._clamp(np.log(0.5 * ((y - mean) ** 2 + var)))
            step = float(np.max(np.abs(z - d.z)))
            d.z = z
            if step < tol:
                break
        self._noise_gp(model, d)
        return float(np.max(np.abs(d.z - start)))

    def train_cov(self, model, i, Kf, signal_var):
        noise = np.exp(self.log_var(model, i, model.X))
        return Kf + np.diag(noise) + JITTER * signal_var * np.eye(len(model.X))

    def variance(self, model, i, Xq):
        return np.exp(self.log_var(model, i, Xq))

    def std(self, model, Xq):
        return np.stack([np.exp(0.5 * self.log_var(model, i, Xq)) for i in range(model.n_out)], 1)

    def to_arrays(self, model):
        arrays = {"X": model.X, "Y": model.Y}
        for i, d in enumerate(self.dims):
            arrays.update({f"f{i}": model.f_params[i], f"h{i}": d.h_params, f"z{i}": d.z})
        return ({"groups": model.groups, "n_out": model.n_out, "clamps": self.clamps,
                 "init_log_var": self.init_log_var, "min_length": model.min_length}, arrays)

    def from_arrays(self, model, meta, z):
        self.init_log_var = meta["init_log_var"]
        model.X = z["X"]
        for i, d in enumerate(self.dims):
            model.f_params[i], d.h_params, d.z = z[f"f{i}"], z[f"h{i}"], z[f"z{i}"]
            if len(model.X):
                self._noise_gp(model, d)


class HeteroscedasticGP(GPTransitionModel):
    """Next-observation model with input-dependent noise (chapter 6)."""

    NOISE = LearnedNoise

    def __init__(self, groups: list[int], n_out: int, init_length: float = 1.0, init_signal: float = 1.0,
                 init_noise: float = 0.1, min_length: list[float | None] | None = None, em: EMRule | None = None):
        super().__init__(groups, n_out, LearnedNoise(em), init_length, init_signal, init_noise, min_length)

    def log_var(self, i: int, Xq: np.ndarray) -> np.ndarray:
        return self.noise.log_var(self, i, Xq)


# ---------------------------------------------------------------------- homoscedastic: one noise per output
class ConstantNoise(NoiseModel):
    """eps_i ~ N(0, sigma_i^2), sigma_i fitted with output i's f kernel by maximum likelihood."""

    kind = "homo_gp"

    def init(self, model, init_noise):
        self.log_noise = [math.log(init_noise)] * model.n_out

    def fit(self, model, X, Y) -> int:
        model.X, model.Y = X, Y
        params = [np.concatenate([f, [ln]]) for f, ln in zip(model.f_params, self.log_noise, strict=True)]
        params = _fit_batch(params, X, Y, None, model.groups, extra_log_noise=True, min_length=model.min_length)
        model.f_params = [p[:-1] for p in params]
        self.log_noise = [p[-1] for p in params]
        return FitDiagnostics(0, 0)

    def train_cov(self, model, i, Kf, signal_var):
        return Kf + (math.exp(2 * self.log_noise[i]) + JITTER * signal_var) * np.eye(len(model.X))

    def variance(self, model, i, Xq):
        return math.exp(2 * self.log_noise[i])

    def std(self, model, Xq):
        return np.tile([math.exp(ln) for ln in self.log_noise], (len(Xq), 1))

    def to_arrays(self, model):
        return ({"groups": model.groups, "n_out": model.n_out, "min_length": model.min_length},
                {"X": model.X, "Y": model.Y, **{f"p{i}": np.concatenate([f, [ln]]) for i, (f, ln) in
                                                enumerate(zip(model.f_params, self.log_noise, strict=True))}})

    def from_arrays(self, model, meta, z):
        params = [z[f"p{i}"] for i in range(meta["n_out"])]
        model.f_params = [p[:-1] for p in params]
        self.log_noise = [p[-1] for p in params]


class HomoscedasticGP(GPTransitionModel):
    """The baseline: one constant noise per output dimension, fitted with the kernel by maximum likelihood."""

    NOISE = ConstantNoise

    def __init__(self, groups: list[int], n_out: int, init_length: float = 1.0, init_signal: float = 1.0,
                 init_noise: float = 0.1, min_length: list[float | None] | None = None):
        super().__init__(groups, n_out, ConstantNoise(), init_length, init_signal, init_noise, min_length)
