"""Quantile temporal-difference regression (dissertation 4.2.1, eq. 4.1-4.2, Algorithms 4-5).

n atoms per action, each a linear function of the features, g_i(x, a) = w_{a,i}' x, at the quantile levels
tau_i = (2(i - 1) + 1) / (2n). For a transition (x, a, r, x', a'), with a' chosen by the target policy (off-policy):
    D_ij = r + gamma g_j(x', a') - g_i(x, a)                                     (TD errors, j the target atom)
    L_i  = (1/n) sum_j D_ij [tau_i - 1{D_ij < 0}]                                (4.1)
Loss reduction: a sum over atoms i (each atom's weights see only its own L_i) of a mean over the n target atoms
j. ERRATA: the printed update climbs the loss; murk descends it with the quantile-regression semi-gradient
    w_{a,i} += alpha (tau_i - (1/n) sum_j 1{D_ij < 0}) x                         (the target held fixed)
At a terminal transition the target is r alone. Features are sparse binary vectors given as their active indices
(the bias is one more always-active index) or dense vectors; the learner sees nothing but these.

Storage: one (dim, n_actions, n) float32 tensor, a row of every action's atoms per feature, so a sparse update
touches only the active rows. The continual loop's hot path (continual_update) sums and steps those rows with the
compiled loops of qtd_kernels.py on the tensor's numpy view; the general update() gathers them with torch
index_select and writes them back with index_put_; numpy's fancy-index gather and scatter are the slow path
(`update_plain` keeps it, for the benchmark's comparison). Torch's intra-op threads cost more than they give on
rows this small: run the learner with torch.set_num_threads(1) (murk drive, the experiments and the benchmark do).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


def quantile_levels(n: int) -> np.ndarray:
    """tau_i = (2(i - 1) + 1) / (2n), i = 1..n: the midpoints of n equal probability bins."""
    return (2.0 * np.arange(n) + 1.0) / (2.0 * n)


def qr_direction(z: np.ndarray, target: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """The descent direction of (4.1) per atom: tau_i - (1/n) sum_j 1{target_j < z_i}, (n,)."""
    return tau - (target[None, :] < z[:, None]).mean(1)


class LinearQTD:
    def __init__(self, dim: int, n_actions: int, n_atoms: int, gamma: float = 0.99, alpha: float = 0.1,
                 init: float = 0.0):
        import torch

        if dim < 1 or n_actions < 1 or n_atoms < 1:
            raise ValueError("dim, n_actions and n_atoms must be positive")
        self.dim, self.n_actions, self.n_atoms = dim, n_actions, n_atoms
        self.gamma, self.alpha = gamma, alpha
        self.tau = quantile_levels(n_atoms)
        self._tau_t = torch.tensor(self.tau, dtype=torch.float32)
        self._tau32 = self.tau.astype(np.float32)
        self._set_weights(torch.full((dim, n_actions, n_atoms), float(init), dtype=torch.float32))
        self.updates = 0

    def _set_weights(self, W) -> None:
        """W (dim, n_actions, n): a row of every action's atoms per feature, so the atoms of all actions at an
        observation are one gather of its active rows. _by_row / _by_action_row: views (dim, A n) and (dim A, n)."""
        self.W = W
        self._by_row = W.view(self.dim, self.n_actions * self.n_atoms)
        self._by_action_row = W.view(self.dim * self.n_actions, self.n_atoms)
        self._by_row_np, self._by_action_row_np = self._by_row.numpy(), self._by_action_row.numpy()  # shared memory
        self._next = None  # continual_update's carried atoms: (x2, all atoms at x2), valid until W changes otherwise
        self._mark = np.zeros(self.dim, dtype=bool)

    # -------------------------------------------------------------- evaluation
    def _rows(self, x: np.ndarray, a: int):
        import torch

        return torch.from_numpy(np.asarray(x, dtype=np.int64) * self.n_actions + a)

    def atoms(self, x, a: int) -> np.ndarray:
        """The n atoms of action a at features x (active indices, int; or a dense float vector), unsorted."""
        return self._atoms_t(x, a).numpy().astype(float)

    def _atoms_t(self, x, a: int):
        import torch

        x = np.asarray(x)
        if x.dtype.kind in "iu":
            return torch.index_select(self._by_action_row, 0, self._rows(x, a)).sum(0)
        if x.shape != (self.dim,):
            raise ValueError(f"a dense observation must have {self.dim} entries")
        return torch.as_tensor(x, dtype=torch.float32) @ self.W[:, a]

    def _all_atoms32(self, x) -> np.ndarray:
        """(n_actions, n) float32 atoms of every action at x: one gather of the active rows."""
        import torch

        x = np.asarray(x)
        if x.dtype.kind in "iu":
            from .qtd_kernels import sum_rows

            rows = np.ascontiguousarray(x, dtype=np.int64)
            return sum_rows(self._by_row_np, rows).reshape(self.n_actions, self.n_atoms)
        if x.shape != (self.dim,):
            raise ValueError(f"a dense observation must have {self.dim} entries")
        return (torch.as_tensor(x, dtype=torch.float32) @ self._by_row).numpy().reshape(self.n_actions,
                                                                                           self.n_atoms)

    def all_atoms(self, x) -> np.ndarray:
        """(n_actions, n) atoms of every action at x."""
        return self._all_atoms32(x).astype(float)

    # -------------------------------------------------------------- learning (Algorithm 5)
    def update(self, x, a: int, r: float, x2, a2: int, done: bool = False, next_atoms=None) -> np.ndarray:
        """One semi-gradient step for every atom of action a; returns the TD target atoms. `next_atoms`: the atoms
        of a2 at x2 when the caller already computed them (the target policy needed them to choose a2).
        The general path (any caller, any a'); the continual loop's hot path is continual_update."""
        import torch

        if not np.isfinite(r):
            raise ValueError("reward must be finite")
        self._next = None
        x = np.asarray(x)
        sparse = x.dtype.kind in "iu"
        if sparse:
            rows = self._rows(x, a)
            R = torch.index_select(self._by_action_row, 0, rows)
            z = R.sum(0)
        else:
            z = self._atoms_t(x, a)
        if done:
            target = torch.full_like(z, float(r))
        else:
            nxt = self._atoms_t(x2, a2) if next_atoms is None else torch.as_tensor(next_atoms, dtype=torch.float32)
            target = float(r) + self.gamma * nxt
        step = self.alpha * (self._tau_t - (target[None, :] < z[:, None]).float().mean(1))
        if sparse:
            self._by_action_row.index_put_((rows,), R + step)
        else:
            xt = torch.as_tensor(x, dtype=torch.float32)
            self.W[:, a] += xt[:, None] * step[None, :]
        self.updates += 1
        return target.numpy().astype(float)

    def continual_update(self, x: np.ndarray, a: int, r: float, x2: np.ndarray, done: bool,
                         choose: Callable[[np.ndarray], int]) -> int:
        """One step of Algorithm 4's stream for sparse features (the hot path of murk drive and the chapter-4
        experiments): a' = choose(atoms of every action at x2) (the target policy), then update() towards
        r + gamma g(x2, a'), or towards r alone when `done` (the step arrived where the target's return ends).
        x and x2 are int64 active indices. Returns a'.

        Cost: one sum of x2's rows for every action at once (the target policy needs them all) and one step added
        to x's rows of action a (qtd_kernels: compiled loops over the rows, on the numpy view of W). The atoms at
        x are not gathered again: they are the atoms the previous call gathered at its x2 (this call's x, the same
        array object), corrected for what the previous update added (its step times the number of features the
        two observations share, counted through a mark array as the step is added). Any other change of W drops
        that carry."""
        from .qtd_kernels import add_to_rows, quantile_step

        if not np.isfinite(r):
            raise ValueError("reward must be finite")
        nxt = self._next
        if nxt is not None and nxt[0] is x:
            z = nxt[1][a]
        else:
            z = self._all_atoms32(x)[a]
        Z2 = self._all_atoms32(x2)
        a2 = int(choose(Z2))
        step = quantile_step(z, Z2[a2], r, self.gamma, done, self._tau32, self.alpha)
        shared = add_to_rows(self._by_action_row_np, x, self.n_actions, a, step, self._mark, x2)
        if shared:
            Z2[a] += np.float32(shared) * step
        self._next = (x2, Z2)
        self.updates += 1
        return a2

    def update_plain(self, x: np.ndarray, a: int, r: float, x2: np.ndarray, a2: int, done: bool = False) -> None:
        """The same update written the straightforward numpy way (rows gathered and scattered at the active
        indices, one gather per use): the baseline `benchmarks/qtd_throughput.py` measures against. Sparse
        features only."""
        self._next = None
        W = self._by_action_row.numpy()  # shares memory with the tensor
        rows = np.asarray(x, dtype=np.int64) * self.n_actions + a
        z = W[rows].sum(0)
        target = np.full(self.n_atoms, r, np.float32) if done else \
            r + self.gamma * W[np.asarray(x2, dtype=np.int64) * self.n_actions + a2].sum(0)
        W[rows] += (self.alpha * qr_direction(z, target, self.tau)).astype(np.float32)
        self.updates += 1

    def init_bias(self, index: int, value: float) -> None:
        """Start every atom of every action at `value` through the always-active bias feature `index` (for the
        road network: -1/(1 - gamma), the return of paying the step cost forever, so an action the behaviour
        policy rarely takes does not look better merely for being visited less)."""
        self._next = None
        self.W[index] = float(value)

    def set_alpha(self, alpha: float) -> None:
        self.alpha = float(alpha)

    def set_all(self, value: float) -> None:
        """Every weight to `value` (for one-hot features: every atom of every state-action starts there)."""
        self._next = None
        self.W[:] = float(value)

    def save(self, path: str) -> None:
        from ..persistence import save_npz

        save_npz(path, "linear_qtd", {"dim": self.dim, "n_actions": self.n_actions, "n_atoms": self.n_atoms,
                                      "gamma": self.gamma, "alpha": self.alpha, "updates": self.updates},
                 W=self.W.numpy())

    @classmethod
    def load(cls, path: str) -> LinearQTD:
        import torch

        from ..persistence import load_npz

        meta, z = load_npz(path, "linear_qtd")
        q = LinearQTD(meta["dim"], meta["n_actions"], meta["n_atoms"], meta["gamma"], meta["alpha"])
        W = z["W"]
        if W.shape == (q.n_actions * q.dim, q.n_atoms):  # files before the (dim, action, atom) layout
            W = W.reshape(q.n_actions, q.dim, q.n_atoms).transpose(1, 0, 2)
        if W.shape != tuple(q.W.shape):
            raise ValueError(f"{path}: weights of shape {z['W'].shape}, expected {tuple(q.W.shape)}")
        q._set_weights(torch.from_numpy(np.ascontiguousarray(W, dtype=np.float32)))
        q.updates = meta["updates"]
        return q


class TabularQTD(LinearQTD):
    """The tabular variant: one-hot state features (x = [s], the oracle state), so each state-action has its own n
    atoms; the same update. Its continual_update works on the numpy view of W (one row: torch's per-call cost
    would dominate)."""

    def __init__(self, n_states: int, n_actions: int, n_atoms: int, gamma: float = 0.99, alpha: float = 0.1):
        super().__init__(n_states, n_actions, n_atoms, gamma, alpha)
        self._Wn = self.W.numpy()  # shares memory with the tensor

    def _set_weights(self, W) -> None:
        super()._set_weights(W)
        self._Wn = W.numpy()

    def all_atoms(self, x) -> np.ndarray:
        x = np.asarray(x)
        if x.dtype.kind in "iu" and x.shape == (1,):
            return self._Wn[int(x[0])].astype(float)
        return super().all_atoms(x)

    def continual_update(self, x: np.ndarray, a: int, r: float, x2: np.ndarray, done: bool,
                         choose: Callable[[np.ndarray], int]) -> int:
        """LinearQTD.continual_update for one-hot features ([s] -> [s'])."""
        if not np.isfinite(r):
            raise ValueError("reward must be finite")
        W = self._Wn
        s, s2 = int(x[0]), int(x2[0])
        a2 = int(choose(W[s2]))
        z = W[s, a]
        if done:
            below = (np.float32(r) < z).astype(np.float32)
        else:
            target = np.float32(r) + np.float32(self.gamma) * W[s2, a2]  # a new array: s2 may be s (braking)
            below = (target[None, :] < z[:, None]).mean(1, dtype=np.float32)
        z += np.float32(self.alpha) * (self._tau32 - below)
        self.updates += 1
        return a2

    def state_atoms(self, s: int, a: int) -> np.ndarray:
        return self.atoms(np.array([s]), a)

    def step(self, s: int, a: int, r: float, s2: int, a2: int, done: bool = False) -> np.ndarray:
        return self.update(np.array([s]), a, r, np.array([s2]), a2, done)
