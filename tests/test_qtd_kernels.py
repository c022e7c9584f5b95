"""The compiled loops of linear QTD's continual update (learning/distributional/qtd_kernels.py) against the numpy
expressions they replace: the row sum, the quantile step (bit for bit), the step added to rows (np.add.at, repeated
indices included) with the shared-feature count, and the bounds checks numba itself does not make."""

import numpy as np
import pytest

from learning.distributional.qtd import quantile_levels
from learning.distributional.qtd_kernels import add_to_rows, quantile_step, sum_rows


def test_sum_rows_matches_numpy():
    rng = np.random.default_rng(0)
    table = rng.normal(size=(500, 64)).astype(np.float32)
    for _ in range(50):
        rows = rng.choice(500, 120, replace=True).astype(np.int64)
        got = sum_rows(table, rows)
        assert got.dtype == np.float32 and got.shape == (64,)
        assert np.allclose(got, table[rows].astype(np.float64).sum(0), rtol=0, atol=1e-4)
    assert np.array_equal(sum_rows(table, np.array([], np.int64)), np.zeros(64, np.float32))


def test_quantile_step_is_the_numpy_expression_bit_for_bit():
    rng = np.random.default_rng(1)
    for n in (1, 4, 32):
        tau = quantile_levels(n).astype(np.float32)
        for _ in range(200):
            z = rng.normal(size=n).astype(np.float32)
            nxt = rng.normal(size=n).astype(np.float32)
            r, gamma, alpha = float(rng.normal()), 0.99, float(rng.uniform(0.001, 2.0))
            target = np.float32(r) + np.float32(gamma) * nxt
            below = (target[None, :] < z[:, None]).mean(1, dtype=np.float32)
            want = np.float32(alpha) * (tau - below)
            assert np.array_equal(quantile_step(z, nxt, r, gamma, False, tau, alpha), want)
            want_done = np.float32(alpha) * (tau - (np.float32(r) < z).astype(np.float32))
            assert np.array_equal(quantile_step(z, nxt, r, gamma, True, tau, alpha), want_done)


def test_add_to_rows_is_a_scatter_add_and_counts_shared_features():
    rng = np.random.default_rng(2)
    dim, n_actions, n = 300, 2, 8
    table = rng.normal(size=(dim * n_actions, n)).astype(np.float32)
    mark = np.zeros(dim, bool)
    for _ in range(100):
        x = rng.integers(0, dim, 40).astype(np.int64)  # repeats included: each adds once more
        x2 = rng.choice(dim, 30, replace=False).astype(np.int64)
        a, step = int(rng.integers(n_actions)), rng.normal(size=n).astype(np.float32)
        want = table.copy()
        np.add.at(want, x * n_actions + a, step)
        shared = add_to_rows(table, x, n_actions, a, step, mark, x2)
        assert np.array_equal(table, want)
        assert shared == int(np.isin(x2, x).sum())
        assert not mark.any()


def test_out_of_range_indices_are_refused_before_anything_is_written():
    table = np.zeros((20, 4), np.float32)
    mark = np.zeros(10, bool)
    step = np.ones(4, np.float32)
    with pytest.raises(IndexError):
        sum_rows(table, np.array([0, 20], np.int64))
    with pytest.raises(IndexError):
        sum_rows(table, np.array([-1], np.int64))
    for x, x2 in (([1, 10], [0]), ([1, 2], [11]), ([-1], [0])):
        with pytest.raises(IndexError):
            add_to_rows(table, np.array(x, np.int64), 2, 0, step, mark, np.array(x2, np.int64))
        assert not table.any() and not mark.any()
    with pytest.raises(ValueError):
        add_to_rows(table, np.array([1], np.int64), 2, 2, step, mark, np.array([0], np.int64))
    with pytest.raises(ValueError):
        add_to_rows(table, np.array([1], np.int64), 2, 0, np.ones(3, np.float32), mark, np.array([0], np.int64))
