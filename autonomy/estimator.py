"""Navigation filter: an extended Kalman filter after filterpy's, over DVL, USBL, depth and heading, with late-fix
replay.

State (NED, body frame for velocities):  x = [n, e, d, psi, u, v, w, b_u, b_v]
  n, e, d  position, m (d = depth)           psi  heading, rad
  u, v, w  body velocity over ground, m/s    b_u, b_v  DVL velocity bias, m/s (a random walk)
Process: constant velocity in the body frame (random-walk accelerations), positions integrate the rotated
velocity. Measurements: DVL velocity (position delta / time delta) = (u + b_u, v + b_v, w); heading; depth from
pressure; USBL fix = (n, e, d) with a covariance from the configured model (eq. 6.11, the linear vendor model,
the fix's reported horiz_accuracy, or the learned model autonomy/usbl_noise.py hands over as `learned_sigma`,
constant_sigma until its first fit), chi-square gated. A USBL fix is measured
range / 1500 m/s + a processing delay before it arrives: the filter keeps HISTORY_S of measurements with the
state after each, rewinds to the fix's own time, applies it there and replays what came after (filterpy has no
such buffer). With neither DVL nor USBL (a real ArduSub without them) it fuses LOCAL_POSITION_NED instead.

`_Ekf` holds the state and covariance and makes the nonlinear prediction as filterpy's ExtendedKalmanFilter
(filterpy/kalman/EKF.py) does, operation for operation, so the two agree bit for bit (tests compare them); it is
murk's own because importing filterpy imports scipy.stats and scipy.ndimage, ~0.6 s of every start. Every
measurement is linear in the state, so the updates are the Kalman update itself (Joseph form, the gain from a
Cholesky solve, a scalar form for heading and depth): filterpy's general update to rounding (tests), at about half
the cost, which a free-running tick at speed-up 20 needs (it shares one interpreter with the receive thread).

What the filter does not model of the simulator's DVL errors: the scale-factor error (0.4% at the defaults, up to
2 mm/s at 0.5 m/s) enters as white velocity noise, and the compass noise as white heading noise.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from learning.angles import wrap

SOUND_SPEED = 1500.0
HISTORY_S = 15.0
CHI2_3DOF_999 = 16.27  # 99.9% gate for a 3-D fix
MAX_EXPONENT = 50.0  # eq. 6.11 at 5e21 times alpha_a: far beyond any real fix, and finite
N_STATE = 9
IN, IE, ID, IPSI, IU, IV, IW, IBU, IBV = range(N_STATE)
DVL_ROWS = np.zeros((3, N_STATE))  # the DVL measures (u + b_u, v + b_v, w)
DVL_ROWS[0, IU] = DVL_ROWS[0, IBU] = DVL_ROWS[1, IV] = DVL_ROWS[1, IBV] = DVL_ROWS[2, IW] = 1.0
POSITION_ROWS = np.eye(3, N_STATE)  # a USBL fix or LOCAL_POSITION_NED measures (n, e, d)


@dataclass
class EstimatorConfig:
    usbl_model: str = "eq6_11"  # eq6_11 | linear | reported | constant | learned
    alpha_a: float = 1.0  # m        (eq. 6.11)
    alpha_x: float = 1e-4  # m^-2    (eq. 6.11)
    floor: float = 0.1  # m          (linear)
    k: float = 0.01  # per m         (linear)
    constant_sigma: float = 2.0  # m
    beacon: tuple[float, float, float] = (0.0, 0.0, 0.0)  # NED, m
    processing_delay: float = 0.1  # s, used when a fix carries no time
    dvl_sigma: float = 0.015  # m/s per axis
    heading_sigma_deg: float = 0.5
    depth_sigma: float = 0.03  # m
    accel_sigma: float = 0.15  # m/s^2 random-walk intensity of the body velocity
    bias_sigma: float = 5e-4  # m/s/sqrt(s) random walk of the DVL bias
    converged_std: float = 3.0  # m: converged once the horizontal position std is below this
    initial_std: float = 10.0  # m
    gate: bool = True


def usbl_sigma(cfg: EstimatorConfig, pos: np.ndarray) -> float:
    """Per-axis USBL std (m) the configured model predicts at a NED position."""
    rel = pos - np.asarray(cfg.beacon)
    r2 = float(rel @ rel)
    if cfg.usbl_model == "eq6_11":
        return cfg.alpha_a * math.exp(min(cfg.alpha_x * r2, MAX_EXPONENT))
    if cfg.usbl_model == "linear":
        return math.sqrt(cfg.floor ** 2 + cfg.k ** 2 * r2)
    return cfg.constant_sigma


@dataclass(frozen=True)
class Measurement:
    t: float  # vehicle s at which it was measured
    kind: str  # dvl | heading | depth | usbl | local
    z: np.ndarray
    sigma: np.ndarray  # per-component std


@dataclass(frozen=True)
class Estimate:
    t: float
    x: np.ndarray  # the state vector above
    P: np.ndarray  # its covariance
    converged: bool

    @property
    def position(self) -> np.ndarray:
        return self.x[:3]

    @property
    def position_cov(self) -> np.ndarray:
        return self.P[:3, :3]


@dataclass
class EstimatorStats:
    usbl_used: int = 0
    usbl_gated: int = 0
    gated_in_a_row: int = 0  # USBL fixes gated since the last one used (many: the estimate has left the fixes)
    late_replays: int = 0
    refused: int = 0  # measurements whose update would have made the state non-finite (state kept)
    dvl_used: int = 0
    fallback_used: int = 0
    nis: list[float] = field(default_factory=list)


class _Ekf:
    """What the estimator uses of filterpy's ExtendedKalmanFilter: the state x (N_STATE x 1), its covariance P, the
    transition Jacobian F and process noise Q of the step, and predict(): predict_x() (the nonlinear motion model
    below, which replaced filterpy's linear one), then P = dot(F, P).dot(F.T) + Q, the same numpy calls in the same
    order as filterpy's predict, so the results are bit-identical (tests/test_link_estimator.py compares them).
    filterpy's x_prior/P_prior copies, its control input and the update's fields are left out: nothing reads them."""

    def __init__(self):
        self.x = np.zeros((N_STATE, 1))
        self.P = np.eye(N_STATE)
        self.F = np.eye(N_STATE)
        self.Q = np.eye(N_STATE)
        self.dt = 0.0

    def predict(self):
        self.predict_x()
        self.P = np.dot(self.F, self.P).dot(self.F.T) + self.Q

    def predict_x(self, u=0):  # u: filterpy's predict passes one (the tests fly this motion model on filterpy's)
        x, dt = self.x[:, 0], self.dt
        c, s = math.cos(x[IPSI]), math.sin(x[IPSI])
        x[IN] += (c * x[IU] - s * x[IV]) * dt
        x[IE] += (s * x[IU] + c * x[IV]) * dt
        x[ID] += x[IW] * dt


class Estimator:
    def __init__(self, cfg: EstimatorConfig | None = None):
        self.cfg = cfg or EstimatorConfig()
        self.stats = EstimatorStats()
        # usbl_model "learned": per-axis std (m) at a NED position, set by autonomy/usbl_noise.py once fitted
        self.learned_sigma: Callable[[np.ndarray], float] | None = None
        self.last_usbl: tuple[float, np.ndarray] | None = None  # (measured at, NED) of the newest fix taken
        self.ekf = _Ekf()
        self.t: float | None = None
        self._init_state()
        self._events: list[tuple[float, int, Measurement]] = []  # time-ordered
        self._snaps: list[tuple[np.ndarray, np.ndarray, float]] = []  # state after each event
        self._base: tuple[np.ndarray, np.ndarray, float | None] = (self.ekf.x.copy(), self.ekf.P.copy(), None)
        self._n = 0
        self._positioned = False

    def _init_state(self) -> None:
        c = self.cfg
        self.ekf.x = np.zeros((N_STATE, 1))
        self.ekf.P = np.diag([c.initial_std ** 2, c.initial_std ** 2, 4.0, math.pi ** 2, 1.0, 1.0, 1.0,
                              0.02 ** 2, 0.02 ** 2])

    # ------------------------------------------------------------------ filter mechanics
    def _predict_to(self, t: float) -> None:
        if self.t is None:
            self.t = t
            return
        dt = t - self.t
        if dt <= 0:
            return
        f = self.ekf
        x = f.x[:, 0]
        c, s = math.cos(x[IPSI]), math.sin(x[IPSI])
        F = np.eye(N_STATE)
        F[IN, IPSI] = (-s * x[IU] - c * x[IV]) * dt
        F[IN, IU], F[IN, IV] = c * dt, -s * dt
        F[IE, IPSI] = (c * x[IU] - s * x[IV]) * dt
        F[IE, IU], F[IE, IV] = s * dt, c * dt
        F[ID, IW] = dt
        qa, qb = self.cfg.accel_sigma ** 2 * dt, self.cfg.bias_sigma ** 2 * dt
        Q = np.diag([1e-4 * dt, 1e-4 * dt, 1e-4 * dt, 1e-5 * dt, qa, qa, qa, qb, qb])
        f.F, f.Q, f.dt = F, Q, dt
        f.predict()
        f.x[IPSI, 0] = wrap(f.x[IPSI, 0])
        self.t = t

    def _apply(self, m: Measurement) -> None:
        """One measurement at its time; an update that would leave the state or covariance non-finite is undone."""
        x, P, t = self.ekf.x.copy(), self.ekf.P.copy(), self.t
        self._update(m)
        if not (np.all(np.isfinite(self.ekf.x)) and np.all(np.isfinite(self.ekf.P))):
            self.ekf.x, self.ekf.P, self.t = x, P, t
            self.stats.refused += 1

    def _update(self, m: Measurement) -> None:
        self._predict_to(m.t)
        f, cfg = self.ekf, self.cfg
        if m.kind == "dvl":
            self._linear_update(DVL_ROWS, m.z, m.sigma)
            self.stats.dvl_used += 1
        elif m.kind == "heading":
            self._scalar_update(IPSI, wrap(float(m.z[0]) - f.x[IPSI, 0]), float(m.sigma[0]))
            f.x[IPSI, 0] = wrap(f.x[IPSI, 0])
        elif m.kind == "depth":
            self._scalar_update(ID, float(m.z[0]) - f.x[ID, 0], float(m.sigma[0]))
        elif m.kind in ("usbl", "local"):
            y = m.z - f.x[:3, 0]
            S = f.P[:3, :3] + np.diag(m.sigma ** 2)
            nis = float(y @ np.linalg.solve(S, y))
            if m.kind == "usbl":
                if cfg.gate and self._positioned and nis > CHI2_3DOF_999:
                    self.stats.usbl_gated += 1
                    self.stats.gated_in_a_row += 1
                    return
                self.stats.nis.append(nis)
                self.stats.usbl_used += 1
                self.stats.gated_in_a_row = 0
            else:
                self.stats.fallback_used += 1
            self._linear_update(POSITION_ROWS, m.z, m.sigma)
            if self.position_std() < cfg.converged_std:
                self._positioned = True
        f.P = 0.5 * (f.P + f.P.T)

    def _scalar_update(self, i: int, innovation: float, sigma: float) -> None:
        """The Kalman update for a measurement of state component i alone (heading, depth), in Joseph form:
        a few 9-vectors instead of filterpy's general matrix update (a measurement costs ~0.2 ms against ~0.38)."""
        f = self.ekf
        x, P = f.x[:, 0], f.P
        r = sigma * sigma
        pht = P[:, i].copy()
        k = pht / (pht[i] + r)
        x += k * innovation
        a = P - np.outer(k, pht)  # (I - k h) P
        f.P = a - np.outer(a[:, i], k) + r * np.outer(k, k)  # (I - k h) P (I - k h)^T + k r k^T

    def _linear_update(self, H: np.ndarray, z: np.ndarray, sigma: np.ndarray) -> None:
        """The Kalman update for z = H x + noise (std `sigma` per component; every measurement here is linear in
        the state), Joseph form, the gain from a Cholesky solve of the innovation covariance (not its inverse)."""
        f = self.ekf
        x, P = f.x[:, 0], f.P
        R = np.diag(sigma * sigma)
        pht = P @ H.T
        S = H @ pht + R
        K = scipy.linalg.cho_solve(scipy.linalg.cho_factor(S), pht.T).T
        x += K @ (z - H @ x)
        a = np.eye(N_STATE) - K @ H
        f.P = a @ P @ a.T + K @ R @ K.T

    def add(self, m: Measurement) -> None:
        """Feed one measurement; one older than the newest is applied at its own time and the rest replayed."""
        if not all(np.isfinite(m.z)) or not all(np.isfinite(m.sigma)) or not math.isfinite(m.t):
            raise ValueError(f"non-finite {m.kind} measurement")
        self._n += 1
        late = self._events and m.t < self._events[-1][0]
        if not late:
            self._apply(m)
            self._events.append((m.t, self._n, m))
            self._snaps.append((self.ekf.x.copy(), self.ekf.P.copy(), self.t))
        else:
            self.stats.late_replays += 1
            i = bisect.bisect_right([e[0] for e in self._events], m.t)
            x, P, t = self._snaps[i - 1] if i > 0 else self._base
            self.ekf.x, self.ekf.P, self.t = x.copy(), P.copy(), t
            self._events.insert(i, (m.t, self._n, m))
            del self._snaps[i:]
            for _, _, ev in self._events[i:]:
                self._apply(ev)
                self._snaps.append((self.ekf.x.copy(), self.ekf.P.copy(), self.t))
        self._trim()

    def _trim(self) -> None:
        newest = self._events[-1][0]
        k = 0
        while k < len(self._events) - 1 and self._events[k][0] < newest - HISTORY_S:
            k += 1
        if k:
            x, P, t = self._snaps[k - 1]
            self._base = (x.copy(), P.copy(), t)
            del self._events[:k]
            del self._snaps[:k]

    # ------------------------------------------------------------------ measurement builders
    def dvl(self, t: float, delta: tuple[float, float, float], dt: float) -> None:
        if dt <= 0:
            return
        self.add(Measurement(t, "dvl", np.asarray(delta, float) / dt, np.full(3, self.cfg.dvl_sigma)))

    def heading(self, t: float, psi: float) -> None:
        self.add(Measurement(t, "heading", np.array([psi]), np.array([math.radians(self.cfg.heading_sigma_deg)])))

    def depth(self, t: float, d: float) -> None:
        self.add(Measurement(t, "depth", np.array([d]), np.array([self.cfg.depth_sigma])))

    def usbl(self, t_arrival: float, pos: tuple[float, float, float], measured_at: float | None = None,
             reported_sigma: float | None = None) -> None:
        p = np.asarray(pos, float)
        rel = p - np.asarray(self.cfg.beacon)
        if measured_at is None:  # no time on the fix (BlueOS sends 0): infer the acoustic latency
            measured_at = t_arrival - (math.sqrt(float(rel @ rel)) / SOUND_SPEED + self.cfg.processing_delay)
        model = self.cfg.usbl_model
        if model == "reported" and reported_sigma and reported_sigma > 0:
            sigma = reported_sigma
        elif model == "learned" and self.learned_sigma is not None:
            sigma = self.learned_sigma(self.ekf.x[:3, 0].copy())
        else:
            sigma = usbl_sigma(self.cfg, self.ekf.x[:3, 0] if self._positioned else p)
        self.last_usbl = (measured_at, p)
        self.add(Measurement(measured_at, "usbl", p, np.full(3, max(sigma, 1e-3))))

    def local_position(self, t: float, pos: tuple[float, float, float], sigma: float = 0.3) -> None:
        self.add(Measurement(t, "local", np.asarray(pos, float), np.full(3, sigma)))

    # ------------------------------------------------------------------ output
    def position_std(self) -> float:
        P = self.ekf.P
        return math.sqrt(max(P[IN, IN], P[IE, IE]))

    def estimate(self, t: float) -> Estimate:
        """The state propagated to vehicle time t (without changing the filter)."""
        x, P = self.ekf.x.copy(), self.ekf.P.copy()
        saved_t = self.t
        if self.t is not None and t > self.t:
            self._predict_to(t)
        est = Estimate(t, self.ekf.x[:, 0].copy(), self.ekf.P.copy(), self.position_std() < self.cfg.converged_std)
        self.ekf.x, self.ekf.P, self.t = x, P, saved_t
        return est
