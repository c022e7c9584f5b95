"""The learned USBL noise (`estimator: {usbl_model: learned}`): the heteroscedastic GP of dissertation chapter 6
(learning/hetero_gp.py, eq. 6.1-6.9, Algorithm 8) fitted to the USBL fixes' errors, handed to the navigation
filter as `Estimator.learned_sigma` and refitted as fixes arrive.

What the GP sees. A fix's error cannot be read off the filter's own track (the filter fused that fix with the
very sigma we are learning), so the residual is taken between consecutive fixes against the DVL's dead reckoning:
    d_k = (z_k - z_(k-1)) - (DR(t_k) - DR(t_(k-1)))      per horizontal axis,
where DR integrates the DVL's body-frame displacements rotated by the filter's heading, interpolated to each fix's
measurement time. Over the ~1 s between fixes DR's own error (DVL noise 0.015 m/s) is two orders below a fix's, so
Var(d_k) = sigma^2(x_k) + sigma^2(x_(k-1)) ~ 2 sigma^2(x) and d_k / sqrt(2) samples the per-axis fix noise. The
GP's input is the fix's slant range to the beacon (eq. 6.11 and the linear vendor model are both functions of it);
north and east residuals are two samples at the same input. The learned per-axis std is the GP's noise std,
exp(g(r) / 2) (6.6), at the filter's range to the beacon, divided by the E-step's known bias (below).

The E-step's bias. The analytic E-step (6.8) sets z = log(0.5 ((o - f)^2 + s^2)); where the noise dominates s^2
(f is well known, s^2 ~ exp(g)) and the residual o - f is Gaussian with variance sigma^2, EM settles where
exp(g) = v sigma^2 with log v = E[log(0.5 (u^2 + v))], u ~ N(0, 1): v = 0.655, so the learned std is
sqrt(v) = 0.809 of the truth, whatever the range (murk's offline check: 0.77-0.81 at 10-40 m on residuals drawn
from the true model; ERRATA). `e_step_std_bias()` computes sqrt(v) by quadrature and the learned sigma is divided
by it. This corrects the fixed point of a Gaussian residual only.

Where the model has no data. Beyond the largest slant range a fit was trained on, the noise GP reverts to its
constant mean (the typical noise of the ranges flown so far, near the beacon early in a survey: 0.16 m where the
truth at 60 m is 0.61 m), so a filter handed that value trusts far fixes far too much. There the filter is handed
the configured fallback instead (`estimator.usbl_sigma`, `constant_sigma` for this model: the same as before the
first fit), until a refit covers the range.

When. A fit needs MIN_PAIRS residuals and is repeated every REFIT_EVERY new ones, on at most MAX_POINTS samples
(thinned evenly over everything seen, so ranges flown early are not forgotten). It runs in the mission's
background process (autonomy/tasks/jobs.py), never on the tick: free-running, its result is taken at the first
tick after it finished; in lockstep, COLLECT_AFTER_TICKS ticks after it was submitted (waited for there), so runs
stay deterministic. Until the first fit the filter uses `constant_sigma` (the configured fallback); a failed fit is
logged and the last model stays.
"""

from __future__ import annotations

import functools
import math
import time
from collections import deque
from dataclasses import dataclass

import numpy as np

from .estimator import IPSI, Estimator, usbl_sigma

MIN_PAIRS = 30  # residual pairs before the first fit
REFIT_EVERY = 60  # new pairs between fits
MAX_POINTS = 240  # GP training samples (two per pair) at most
COLLECT_AFTER_TICKS = 5  # lockstep: the fit is taken (waited for) this many ticks after it was submitted
MAX_PAIR_GAP_S = 3.0  # consecutive fixes further apart than this make no residual (DR error grows with time)
DR_HISTORY_S = 30.0
INIT_LENGTH_M = 20.0  # the GP's initial length scale over slant range
MIN_LENGTH_M = 5.0  # and its lower bound (a smoothness prior: the noise is no faster a function of range)
INIT_NOISE_M = 0.5
SIGMA_FLOOR_M = 0.02  # what the filter is handed at least
CURVE_RANGES_M = (0.0, 10.0, 20.0, 40.0, 60.0, 80.0, 100.0)  # where each fit's curve is logged


E_STEP_FIXED_POINT_SWEEPS = 60  # iterations of v <- exp(E[log(0.5 (u^2 + v))]) (converges to 1e-12 well before)


@functools.cache
def e_step_std_bias() -> float:
    """sqrt(v), v the fixed point of the analytic E-step (6.8) for a Gaussian residual of unit variance:
    log v = E[log(0.5 (u^2 + v))], u ~ N(0, 1) (the module's docstring). ~0.809."""
    from scipy.integrate import quad

    v = 1.0
    for _ in range(E_STEP_FIXED_POINT_SWEEPS):
        half, _err = quad(lambda u, v=v: math.log(0.5 * (u * u + v)) * math.exp(-0.5 * u * u), 0.0, math.inf)
        v = math.exp(2.0 * half / math.sqrt(2.0 * math.pi))
    return math.sqrt(v)


@dataclass(frozen=True)
class NoiseFit:
    """A fitted noise model and what it was fitted on (the background job's result)."""

    model: object  # learning.hetero_gp.HeteroscedasticGP
    max_range_m: float  # the largest slant range among the training samples: the model speaks up to here
    samples: int
    pairs: int
    em_iterations: int
    seconds: float


def fit_noise(payload: tuple[np.ndarray, np.ndarray, int]) -> NoiseFit:
    """Runs in the background process: fit the heteroscedastic GP to (slant range, residual / sqrt 2) samples."""
    from learning.hetero_gp import HeteroscedasticGP

    X, Y, pairs = payload
    t0 = time.perf_counter()
    model = HeteroscedasticGP([0], 1, init_length=INIT_LENGTH_M, init_signal=0.1, init_noise=INIT_NOISE_M,
                              min_length=[MIN_LENGTH_M])
    diag = model.fit(X, Y)
    return NoiseFit(model, float(np.max(X)), len(X), pairs, diag.em_iterations, time.perf_counter() - t0)


class LearnedUsblNoise:
    """Collects the fix residuals, fits in the background, hands the filter `learned_sigma`."""

    def __init__(self, estimator: Estimator, jobs, record=None):
        self.est = estimator
        self.jobs = jobs  # the mission's JobRunner: its clock decides when a finished fit is taken
        self.record = record  # record(data) -> the log's /estimator/usbl_noise, or None
        self._dr: deque[tuple[float, float, float]] = deque()  # (t, n, e) of the dead reckoning
        self._last_fix: tuple[float, np.ndarray] | None = None
        self._ranges: list[float] = []
        self._resid: list[tuple[float, float]] = []
        self._fitted_at = 0  # pairs at the last submission
        self._job = None
        self._job_ticks = 0
        self.fits = 0
        self.model = None

    # ------------------------------------------------------------------ data
    def dvl(self, t: float, delta: tuple[float, float, float]) -> None:
        """A DVL displacement (body frame at t, m) into the dead reckoning, rotated by the filter's heading."""
        psi = float(self.est.ekf.x[IPSI, 0])
        c, s = math.cos(psi), math.sin(psi)
        dn, de = c * delta[0] - s * delta[1], s * delta[0] + c * delta[1]
        n, e = (self._dr[-1][1], self._dr[-1][2]) if self._dr else (0.0, 0.0)
        if self._dr and t <= self._dr[-1][0]:
            return  # out of order: the dead reckoning only runs forwards
        self._dr.append((t, n + dn, e + de))
        while self._dr and self._dr[0][0] < t - DR_HISTORY_S:
            self._dr.popleft()

    def _dr_at(self, t: float) -> np.ndarray | None:
        dr = self._dr
        if len(dr) < 2 or not dr[0][0] <= t <= dr[-1][0]:
            return None
        times = [x[0] for x in dr]
        i = int(np.searchsorted(times, t))
        if i == 0:
            return np.array(dr[0][1:])
        (t0, n0, e0), (t1, n1, e1) = dr[i - 1], dr[i]
        w = (t - t0) / (t1 - t0) if t1 > t0 else 1.0
        return np.array([n0 + w * (n1 - n0), e0 + w * (e1 - e0)])

    def fix(self, measured_at: float, ned: np.ndarray) -> None:
        """A USBL fix (filter frame, m) measured at vehicle time `measured_at`."""
        z = np.asarray(ned, float)
        last, self._last_fix = self._last_fix, (measured_at, z)
        if last is None or not 0.0 < measured_at - last[0] <= MAX_PAIR_GAP_S:
            return
        a, b = self._dr_at(last[0]), self._dr_at(measured_at)
        if a is None or b is None:
            return
        d = (z[:2] - last[1][:2]) - (b - a)
        self._ranges.append(float(np.linalg.norm(z - np.asarray(self.est.cfg.beacon))))
        self._resid.append((float(d[0]) / math.sqrt(2.0), float(d[1]) / math.sqrt(2.0)))

    @property
    def pairs(self) -> int:
        return len(self._resid)

    def training_set(self) -> tuple[np.ndarray, np.ndarray]:
        """(X (n, 1) slant ranges, Y (n, 1) residuals / sqrt 2), at most MAX_POINTS, thinned evenly."""
        k = len(self._resid)
        keep = np.arange(k) if 2 * k <= MAX_POINTS else np.unique(np.linspace(0, k - 1, MAX_POINTS // 2).astype(int))
        r = np.asarray(self._ranges)[keep]
        res = np.asarray(self._resid)[keep]
        return np.concatenate([r, r])[:, None], np.concatenate([res[:, 0], res[:, 1]])[:, None]

    # ------------------------------------------------------------------ the tick
    def tick(self, t: float) -> None:
        """Take a finished fit (lockstep: at its fixed tick), or submit the next one when enough pairs came."""
        if self._job is not None:
            self._job_ticks += 1
            if not self.jobs.ready(self._job, fixed_tick=self._job_ticks >= COLLECT_AFTER_TICKS):
                return
            res = self.jobs.result(self._job)
            self._job = None
            if res.ok:
                self._take(t, res.value)
            return
        due = MIN_PAIRS if self._fitted_at == 0 else self._fitted_at + REFIT_EVERY
        if self.pairs >= due:
            X, Y = self.training_set()
            self._fitted_at = self.pairs
            self._job = self.jobs.submit("usbl noise fit", fit_noise, (X, Y, self.pairs))
            self._job_ticks = 0

    def _take(self, t: float, fit: NoiseFit) -> None:
        self.model = fit.model
        self.fits += 1
        beacon = np.asarray(self.est.cfg.beacon)
        model = fit.model
        bias = e_step_std_bias()
        reach, cfg = fit.max_range_m, self.est.cfg

        def learned_sigma(pos: np.ndarray) -> float:
            r = float(np.linalg.norm(np.asarray(pos, float) - beacon))
            if r > reach:  # beyond the data the fit saw: what the filter takes before a fit (the module's docstring)
                return usbl_sigma(cfg, pos)
            return max(float(model.noise_std(np.array([[r]]))[0, 0]) / bias, SIGMA_FLOOR_M)

        self.est.learned_sigma = learned_sigma
        if self.record is not None:
            raw = model.noise_std(np.array(CURVE_RANGES_M)[:, None])[:, 0]
            self.record({"t": t, "fit": self.fits, "pairs": fit.pairs, "samples": fit.samples,
                         "em_iterations": fit.em_iterations, "seconds": fit.seconds,
                         "ranges_m": list(CURVE_RANGES_M), "sigma_m": [float(v) / bias for v in raw],
                         "gp_noise_std_m": [float(v) for v in raw], "e_step_std_bias": bias,
                         "max_range_m": reach})
