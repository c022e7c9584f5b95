"""Compiled loops for linear QTD's continual update on sparse binary features (the hot path of Algorithm 4's
stream, qtd.LinearQTD.continual_update): the sum of a weight table's rows at the active features, the quantile
step of every atom (4.1's semi-gradient direction times the step size), and that step added to the rows of the
active features.

A sparse observation is its active indices; with weights stored one row per feature, the atoms at an observation
are the sum of its rows and the semi-gradient step adds the same vector to each of them. torch's index_select /
index_put_(accumulate=True) and numpy's fancy indexing do this in several passes with temporaries (the scatter-add
costs ~2x the gather: 194-232 us against 104-112 us for ~1,010 rows, on a loaded VM), and a handful of numpy calls
on 32 atoms cost more in dispatch than in arithmetic; these loops, compiled once by numba (eager signatures, cached
on disk), touch each row once.
Every index is checked against the table before any row is read or written: numba does not check bounds.
The row sum accumulates in the table's float32, row by row (a float64 accumulator cost 1.6x the time: 84-97 us
against 53-58 us for ~1,010 rows of 64); the quantile step is float32 arithmetic, operation for operation the
numpy expression of LinearQTD.update.
"""

from __future__ import annotations

import numba
import numpy as np

_SUM = "void(float32[:, ::1], int64[::1], float32[::1])"
_STEP = "void(float32[::1], float32[::1], float32, float32, boolean, float32[::1], float32, float32[::1])"
_ADD = "int64(float32[:, ::1], int64[::1], int64, int64, float32[::1], boolean[::1], int64[::1])"


@numba.njit(_SUM, cache=True, nogil=True)
def _sum_rows(table, rows, out):
    n_rows, width = table.shape
    for r in rows:
        if r < 0 or r >= n_rows:
            raise IndexError("feature index outside the weight table")
    out[:] = 0.0
    for r in rows:
        for k in range(width):
            out[k] += table[r, k]


@numba.njit(_STEP, cache=True, nogil=True)
def _quantile_step(z, next_atoms, r, gamma, done, tau, alpha, out):
    n, m = z.shape[0], next_atoms.shape[0]
    if tau.shape[0] != n or out.shape[0] != n:
        raise ValueError("atoms, levels and step differ in length")
    for i in range(n):
        if done:
            below = np.float32(1.0) if r < z[i] else np.float32(0.0)
        else:
            count = 0
            for j in range(m):
                if r + gamma * next_atoms[j] < z[i]:
                    count += 1
            below = np.float32(count) / np.float32(m)
        out[i] = alpha * (tau[i] - below)


@numba.njit(_ADD, cache=True, nogil=True)
def _add_to_rows(table, x, n_actions, a, step, mark, x2):
    n_rows, width = table.shape
    n_features = mark.shape[0]
    if a < 0 or a >= n_actions or step.shape[0] != width or n_features * n_actions != n_rows:
        raise ValueError("action, step or mark do not fit the weight table")
    for i in x:
        if i < 0 or i >= n_features:
            raise IndexError("feature index outside the weight table")
    for j in x2:
        if j < 0 or j >= n_features:
            raise IndexError("feature index outside the weight table")
    for i in x:
        mark[i] = True
    shared = 0
    for j in x2:
        if mark[j]:
            shared += 1
    for i in x:
        mark[i] = False
        row = i * n_actions + a
        for k in range(width):
            table[row, k] += step[k]
    return shared


def sum_rows(table: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """sum_r table[r] over the active indices `rows` (int64), a float32 vector of the table's width."""
    out = np.empty(table.shape[1], np.float32)
    _sum_rows(table, np.ascontiguousarray(rows, dtype=np.int64), out)
    return out


def quantile_step(z: np.ndarray, next_atoms: np.ndarray, r: float, gamma: float, done: bool, tau: np.ndarray,
                  alpha: float) -> np.ndarray:
    """alpha (tau_i - (1/m) sum_j 1{r + gamma next_j < z_i}) for each atom i (float32; 4.1's descent direction),
    or with the target r alone when `done`; z, next_atoms and tau float32."""
    out = np.empty(len(z), np.float32)
    _quantile_step(z, next_atoms, np.float32(r), np.float32(gamma), bool(done), tau, np.float32(alpha), out)
    return out


def add_to_rows(table: np.ndarray, x: np.ndarray, n_actions: int, a: int, step: np.ndarray, mark: np.ndarray,
                x2: np.ndarray) -> int:
    """table[i * n_actions + a] += step for every active index i of x (a repeated index adds twice, as a
    scatter-add does); returns how many indices of x2 are also in x (the carry's correction in
    LinearQTD.continual_update), counted through `mark` (bool, one per feature, all False; left so)."""
    as_rows = np.ascontiguousarray
    return int(_add_to_rows(table, as_rows(x, dtype=np.int64), n_actions, a, step, mark,
                            as_rows(x2, dtype=np.int64)))
