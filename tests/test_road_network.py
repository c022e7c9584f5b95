"""The chapter-4 road network and its lidar: graph structure, equal branch values, and a geometric (not random)
observation: a wall lights the cells it should, turning rotates the scan, a neighbour's scan is this one shifted."""

import math

import numpy as np
import pytest

from learning.worlds import lidar
from learning.worlds.road_network import OBS_DIM, RoadNetwork


@pytest.fixture(scope="module")
def net():
    return RoadNetwork(0)


def test_graph_structure(net):
    n = len(net.vertices)
    assert n == 134
    assert all(len(s) == 2 for s in net.succ)
    for u, s in enumerate(net.succ):
        assert (u in s) == net.is_straight(u)  # a braking self-loop exactly on the straights
    indeg = np.zeros(n, int)
    for u, s in enumerate(net.succ):
        for v in s:
            indeg[v] += v != u
    assert indeg.max() <= 2 and indeg.min() >= 1
    # strongly connected: every vertex reaches every other (BFS forwards and backwards from vertex 0)
    fwd, bwd = {0}, {0}
    for _ in range(n):
        fwd |= {v for u in fwd for v in net.succ[u]}
        bwd |= {u for u in range(n) if any(v in bwd for v in net.succ[u])}
    assert len(fwd) == n and len(bwd) == n


def test_the_split_as_printed(net):
    """4.3.1-4.3.2: at the split (the seed's 117; ours vertex 5) a1 = action 0 is the left-hand edge, the one the
    behaviour policy takes with Pr 0.7, and it is the left path, across the crosswalk; a2 = action 1 goes straight
    on, the forward path, with deterministic rewards. The start (the seed's 123; ours vertex 6) is 4 steps before."""
    assert (net.start, net.split) == (6, 5) and net.goals == {1, 4}
    v = net.vertices[net.split]

    def turn(a):
        w = net.vertices[net.succ[net.split][a]]
        return (math.atan2(w.y - v.y, w.x - v.x) - v.heading + math.pi) % (2 * math.pi) - math.pi

    assert turn(0) == pytest.approx(math.pi / 2) and turn(1) == pytest.approx(0.0)  # left, then straight on
    assert net.left_path[0] == net.succ[net.split][0] and net.forward_path[0] == net.succ[net.split][1]
    assert all(net.vertices[u].sidewalk for u in net.left_path[:-1])
    assert not any(net.vertices[u].sidewalk for u in net.forward_path)
    assert {net.left_path[-1], net.forward_path[-1]} == net.goals
    u = net.start
    for _ in range(4):
        u = net.succ[u][0]
    assert u == net.split
    from learning.distributional.continual import BEHAVIOUR_P0
    assert BEHAVIOUR_P0 == 0.7


def test_equal_optimal_values_and_the_goal_terminated_returns(net):
    Q = net.value_iteration()
    assert Q[net.split, 0] == pytest.approx(Q[net.split, 1], abs=1e-12)  # the two branches: equal expected return
    assert Q[net.split, 0] == pytest.approx(-(1 + 0.99 + 0.99 ** 2), abs=1e-12)  # 3 steps of -1, then the goal's 0
    assert Q[net.start].max() == pytest.approx(-sum(0.99 ** k for k in range(7)), abs=1e-12)
    left = net.return_samples(net.split, 0, 200_000, np.random.default_rng(0))
    forward = net.return_samples(net.split, 1, 1000, np.random.default_rng(0))
    assert left.mean() == pytest.approx(Q[net.split, 0], abs=0.005) and 0.33 < left.std() < 0.35
    assert np.all(forward == Q[net.split, 1])  # a Dirac
    assert net.true_quantiles(net.split, 0, 4).std() == pytest.approx(0.289, abs=0.003)
    assert net.true_quantiles(net.split, 0, 32).std() == pytest.approx(0.336, abs=0.003)
    # the crosswalk's rewards: N(-1, 0.2) clipped to [-2, 0]
    rng = np.random.default_rng(0)
    draws = [net.reward(net.left_path[0], rng) for _ in range(4000)]
    assert np.mean(draws) == pytest.approx(-1.0, abs=0.02) and 0.15 < np.std(draws) < 0.25
    assert min(draws) >= -2.0 and max(draws) <= 0.0


def test_the_crosswalk_variants():
    """base: the left path's lane and the opposite lane beside it (column 0, northbound, the same block);
    reduced: the left path's lane only. The split's values and return distributions are the same."""
    base, reduced = RoadNetwork(0, observing=False), RoadNetwork(0, crosswalk="reduced", observing=False)
    lane = set(base.left_path[:-1])
    cross_b = {u for u, v in enumerate(base.vertices) if v.sidewalk}
    cross_r = {u for u, v in enumerate(reduced.vertices) if v.sidewalk}
    assert cross_r == lane and cross_b == lane | set(base.opposite_lane) and len(base.opposite_lane) == 3
    for u in base.opposite_lane:  # beside the lane (same block, 40 m over), running the other way
        w, v = base.vertices[u], base.vertices[base.left_path[0]]
        assert math.cos(w.heading - v.heading) == pytest.approx(-1.0) and abs(w.x - v.x) == 40.0
    assert np.allclose(base.value_iteration(), reduced.value_iteration())
    assert np.allclose(base.true_quantiles(5, 0, 8), reduced.true_quantiles(5, 0, 8))
    with pytest.raises(ValueError):
        RoadNetwork(0, crosswalk="none")
    o, r, *_ = reduced.step(0)
    assert o is None and r == -1.0  # observing=False: no observation drawn


def test_a_wall_lights_the_expected_cells():
    wall = lidar.Scene(np.array([[10.0, -5.0, 10.5, 5.0, 0.0, 2.0]]), np.zeros((0, 5)))  # 10 m ahead, 2 m tall
    idx = lidar.scan(wall, 0.0, 0.0, 0.0)
    g = lidar.grids(idx)
    rows, cols = np.nonzero(g[0])
    assert g[1].sum() == 0  # below SPLIT_Z: only the low grid
    x = (rows + 0.5) * lidar.CELL - lidar.RANGE
    y = (cols + 0.5) * lidar.CELL - lidar.RANGE
    assert np.all(np.abs(x - 10.0) < 2 * lidar.CELL) and np.all(np.abs(y) <= 5.0 + lidar.CELL)
    assert len(rows) > 0.8 * 10.0 / lidar.CELL  # the wall's 10 m width is lit nearly cell by cell
    tall = lidar.Scene(np.array([[10.0, -5.0, 10.5, 5.0, 0.0, 6.0]]), np.zeros((0, 5)))
    assert lidar.grids(lidar.scan(tall, 0.0, 0.0, 0.0))[1].sum() > 0  # a taller wall reaches the high grid


def test_turning_rotates_the_scan(net):
    v = net.vertices[net.start]
    a = lidar.grids(lidar.scan(net.scene, v.x, v.y, v.heading))
    b = lidar.grids(lidar.scan(net.scene, v.x, v.y, v.heading + math.pi / 2))
    # turning left by 90 degrees: what was to the left is now ahead
    rotated = np.rot90(a, k=1, axes=(1, 2))[:, :, ::-1][:, ::-1, ::-1]
    rot = np.stack([np.rot90(a[k], 1) for k in range(2)])
    overlap = max((r & b).sum() / max(b.sum(), 1) for r in (rotated, rot, np.stack([np.rot90(a[k], -1)
                                                                                      for k in range(2)])))
    assert overlap > 0.9


def test_a_neighbours_scan_is_this_one_shifted(net):
    """On a straight, the next waypoint is 10 m ahead with the same heading: shifting this scan's cells back by
    10 m puts most of them within a cell of the neighbour's (occlusion and the 50 m edge change the rest), far
    more than for unrelated vertices."""
    def shifted_match(u, v):
        a, b = lidar.grids(net.static_scan(u)), lidar.grids(net.static_scan(v))
        du = np.array([net.vertices[v].x - net.vertices[u].x, net.vertices[v].y - net.vertices[u].y])
        h = net.vertices[u].heading
        fwd = du @ np.array([math.cos(h), math.sin(h)]) / lidar.CELL
        left = du @ np.array([-math.sin(h), math.cos(h)]) / lidar.CELL
        hits = total = 0
        for k in range(2):
            r, c = np.nonzero(a[k])
            r2, c2 = np.round(r - fwd).astype(int), np.round(c - left).astype(int)
            inside = (r2 >= 1) & (r2 < lidar.GRID - 1) & (c2 >= 1) & (c2 < lidar.GRID - 1)
            near = np.zeros_like(b[k])
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    near |= np.roll(np.roll(b[k], dr, 0), dc, 1)
            hits += near[r2[inside], c2[inside]].sum()
            total += inside.sum()
        return hits / max(total, 1)

    pairs = [(u, net.succ[u][0]) for u in range(134) if net.is_straight(u) and net.is_straight(net.succ[u][0])
             and abs(net.vertices[u].heading - net.vertices[net.succ[u][0]].heading) < 1e-9][:8]
    assert len(pairs) >= 5
    near = np.mean([shifted_match(u, v) for u, v in pairs])
    far = np.mean([shifted_match(u, (u + 67) % 134) for u, _ in pairs])
    assert near > 0.6 and near > 3 * far


def test_observations(net):
    o, _ = net.reset(seed=1)
    assert o[-1] == OBS_DIM - 1 == 131072 and len(np.unique(o)) == len(o) and o.dtype == np.int64
    base = net.static_scan(net.state)
    kept = np.isin(base, o).mean()
    assert 0.9 < kept < 1.0 and 0 < len(np.setdiff1d(o[:-1], base)) <= 20  # 5% dropout, up to 20 clutter cells
    counts = [len(net.static_scan(v)) for v in range(0, 134, 7)]
    assert 800 < np.mean(counts) and max(counts) < 0.05 * OBS_DIM  # mostly zeros, but a realistic scene
    o2 = net.observe()
    assert not np.array_equal(o, o2)  # dropout and clutter: never a lookup table
    assert len(np.intersect1d(o, o2)) > 0.8 * len(o)
    with pytest.raises(ValueError):
        net.step(2)
