"""The road network of dissertation 4.3.1: a directed waypoint graph of 134 vertices laid out like a small town
of one-way lanes, observed only through a 131,072-dim lidar occupancy vector (worlds/lidar.py) plus a bias.

Layout (murk's; the seed's Town-02 graph is not published): a 4 x 4 grid of intersections 40 m apart on
alternating one-way streets (even rows east, odd rows west, even columns north, odd columns south); the end of
each street turns back into its paired neighbour through a half-circle U-turn lane, so every intersection has two
ways out and two ways in and the graph is strongly connected (continual learning has no resets). Street segments
carry 3 straight waypoints (10 m apart), U-turns 5 or 6: 16 + 72 + 46 = 134 vertices.
Actions at every vertex: 0 = a1, the edge in the body-centric left-hand plane (at a straight: straight on), 1 = a2,
the right-hand edge or, on straights only, a braking self-loop. Reward -1 per step; +1 bonus on arriving at either
goal vertex (the seed's 58, 59); on the crosswalk waypoints the step reward is N(-1, 0.2^2) clipped to [-2, 0]
(mean exactly -1: the clip is symmetric).

The split as printed (4.3.1-4.3.2, Fig. 4.6): the start vertex START (the seed's state 123, Fig. 4.3) lies 4 steps
before the split intersection SPLIT (the seed's 117); there a1, the left turn the behaviour policy takes with
Pr 0.7, is the *left path*, which crosses the crosswalk (dispersed returns), and a2 is the *forward path*, straight
on with deterministic rewards. Each reaches its goal in 4 steps: equal expected return -2.9701 (value iteration,
returns ending at a goal: tests compute it). gamma = 0.99 (ERRATA ch. 4).

The crosswalk (the seed's 88 and 90), `crosswalk=`:
- "base": it crosses the whole road, so it affects the left path's lane (its three straight waypoints) and the
  opposite lane beside it, the paired one-way street of the same road (joined to it by the U-turn lanes) over
  the same block, running the other way;
- "reduced" (4.3.3, "the crosswalk affected only one direction of traffic"): the left path's lane only.
The return distributions at the split are the same in both (the opposite lane is on no path from the split to
its goals); what changes is the noise elsewhere in the stream, which a learner that shares weights across
vertices (the linear one) feels.

Observations: the static scan is cached per vertex inside the world (the scene does not move); every step drops
each lit cell with probability DROPOUT and lights CLUTTER random cells, so the learner never sees a lookup table.
`observe()` returns the active indices (each once), the bias index OBS_DIM - 1 last.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import lidar

_STATIC_SCANS: dict[int, dict[int, np.ndarray]] = {}  # town seed -> vertex -> the static scan (pure geometry)
ROWS = COLS = 4
SPACING, STEP = 40.0, 10.0
UTURN_POINTS = (6, 6, 6, 6, 6, 6, 5, 5)
GAMMA = 0.99
DROPOUT, CLUTTER = 0.05, 20
OBS_DIM = lidar.OBS_DIM + 1  # 131,073 with the bias
_BIAS = np.array([lidar.OBS_DIM], dtype=np.int64)
CROSSWALKS = ("base", "reduced")
CROSSWALK_MEAN, CROSSWALK_STD, CROSSWALK_CLIP = -1.0, 0.2, (-2.0, 0.0)


@dataclass
class Vertex:
    x: float
    y: float
    heading: float  # rad, the lane direction (for an intersection: its row's)
    intersection: bool
    sidewalk: bool = False


def _row_dir(r: int) -> int:
    return 1 if r % 2 == 0 else -1  # +1 east, -1 west


def _col_dir(c: int) -> int:
    return 1 if c % 2 == 0 else -1  # +1 north, -1 south


class RoadNetwork:
    n_actions = 2

    def __init__(self, seed: int = 0, crosswalk: str = "base", observing: bool = True):
        """`observing=False`: step() and reset() return no observation (None) and draw no dropout or clutter, for a
        learner that is told the vertex (the tabular baseline); the rewards are the same process."""
        if crosswalk not in CROSSWALKS:
            raise ValueError(f"crosswalk must be one of {', '.join(CROSSWALKS)}")
        self.crosswalk, self.observing = crosswalk, observing
        self.vertices: list[Vertex] = []
        self.succ: list[list[int]] = []
        self._build()
        self.scene = _town_scene(self, np.random.default_rng(seed))
        self._scans: dict[int, np.ndarray] = _STATIC_SCANS.setdefault(seed, {})  # the town is static per seed
        self.rng = np.random.default_rng(seed)
        self.state = self.start

    # ------------------------------------------------------------------ graph
    def _add(self, v: Vertex) -> int:
        self.vertices.append(v)
        self.succ.append([])
        return len(self.vertices) - 1

    def _build(self) -> None:
        inter = {(r, c): self._add(Vertex(c * SPACING, r * SPACING, 0.0 if _row_dir(r) > 0 else math.pi, True))
                 for r in range(ROWS) for c in range(COLS)}
        outs: dict[int, list[tuple[float, int]]] = {i: [] for i in inter.values()}  # (turn angle, first vertex)

        def lane(a: tuple[float, float], b: tuple[float, float], n: int, curve: tuple | None = None) -> list[int]:
            ids = []
            for k in range(1, n + 1):
                f = k / (n + 1)
                if curve is None:
                    x, y = a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])
                    h = math.atan2(b[1] - a[1], b[0] - a[0])
                else:  # half circle about centre cx, cy from angle t0 sweeping by sweep
                    cx, cy, rad, t0, sweep = curve
                    t = t0 + f * sweep
                    x, y = cx + rad * math.cos(t), cy + rad * math.sin(t)
                    h = t + math.copysign(math.pi / 2, sweep)
                ids.append(self._add(Vertex(x, y, h, False)))
            for u, v in zip(ids, ids[1:], strict=False):
                self.succ[u] = [v, u]
            return ids

        def connect(src: int, ids: list[int], dst: int) -> None:
            self.succ[ids[-1]] = [dst, ids[-1]]
            v0, v1 = self.vertices[src], self.vertices[ids[0]]
            turn = math.atan2(v1.y - v0.y, v1.x - v0.x) - v0.heading
            outs[src].append(((turn + math.pi) % (2 * math.pi) - math.pi, ids[0]))

        for r in range(ROWS):  # streets along rows
            d = _row_dir(r)
            cs = list(range(COLS)) if d > 0 else list(range(COLS - 1, -1, -1))
            for c0, c1 in zip(cs, cs[1:], strict=False):
                a, b = inter[(r, c0)], inter[(r, c1)]
                connect(a, lane(self._xy(a), self._xy(b), 3), b)
        for c in range(COLS):  # streets along columns
            d = _col_dir(c)
            rs = list(range(ROWS)) if d > 0 else list(range(ROWS - 1, -1, -1))
            for r0, r1 in zip(rs, rs[1:], strict=False):
                a, b = inter[(r0, c)], inter[(r1, c)]
                connect(a, lane(self._xy(a), self._xy(b), 3), b)
        k = 0
        for r in range(0, ROWS, 2):  # row pairs (r east, r+1 west): U-turns at the east and west ends
            for src, dst, side in ((inter[(r, COLS - 1)], inter[(r + 1, COLS - 1)], 1),
                                   (inter[(r + 1, 0)], inter[(r, 0)], -1)):
                (x0, y0), (x1, y1) = self._xy(src), self._xy(dst)
                cx, cy = x0, (y0 + y1) / 2
                t0 = -math.pi / 2 if side > 0 else math.pi / 2
                # a half circle bulging outwards: the east end to +x, the west end to -x
                ids = lane((x0, y0), (x1, y1), UTURN_POINTS[k], (cx, cy, SPACING / 2, t0, math.pi * side))
                connect(src, ids, dst)
                k += 1
        for c in range(0, COLS, 2):  # column pairs (c north, c+1 south): U-turns at the north and south ends
            for src, dst, side in ((inter[(ROWS - 1, c)], inter[(ROWS - 1, c + 1)], 1),
                                   (inter[(0, c + 1)], inter[(0, c)], -1)):
                (x0, y0), (x1, y1) = self._xy(src), self._xy(dst)
                cx, cy = (x0 + x1) / 2, y0
                t0 = math.pi if side > 0 else 0.0
                ids = lane((x0, y0), (x1, y1), UTURN_POINTS[k], (cx, cy, SPACING / 2, t0, -math.pi * side))
                connect(src, ids, dst)
                k += 1
        for i, o in outs.items():  # action 0: the edge more to the left (larger signed turn)
            o.sort(key=lambda t: -t[0])
            self.succ[i] = [o[0][1], o[1][1]]
        self.inter = inter
        # roles: the split is intersection (1, 1) on the westbound row 1; a1 turns left (south, down column 1), a2
        # goes straight on (west); each branch reaches the next intersection, a goal, in 4 steps
        self.split = inter[(1, 1)]
        self.goals = {self._chain_end(self.split, 0), self._chain_end(self.split, 1)}
        self.left_path, self.forward_path = self._chain(self.split, 0), self._chain(self.split, 1)
        self.crosswalk_lane = self.left_path[:-1]
        # the opposite lane beside it: column 0, the northbound half of column 1's road, over the same block
        self.opposite_lane = self._chain(inter[(0, 0)], next(a for a in (0, 1) if
                                                             self._chain_end(inter[(0, 0)], a) == inter[(1, 0)]))[:-1]
        for v in self.crosswalk_lane + (self.opposite_lane if self.crosswalk == "base" else []):
            self.vertices[v].sidewalk = True
        self.start = self._upstream(self.split, 4)

    def _xy(self, i: int) -> tuple[float, float]:
        return self.vertices[i].x, self.vertices[i].y

    def _chain(self, i: int, action: int) -> list[int]:
        """The vertices from intersection i along `action` up to and including the next intersection."""
        out, v = [], self.succ[i][action]
        while True:
            out.append(v)
            if self.vertices[v].intersection:
                return out
            v = self.succ[v][0]

    def _chain_end(self, i: int, action: int) -> int:
        return self._chain(i, action)[-1]

    def _upstream(self, i: int, steps: int) -> int:
        """A vertex `steps` edges before i (straights preferred), following the row street into the split."""
        v = i
        for _ in range(steps):
            pred = [u for u in range(len(self.vertices)) if v in self.succ[u] and u != v]
            v = next((u for u in pred if not self.vertices[u].intersection), pred[0])
        return v

    def is_straight(self, v: int) -> bool:
        return not self.vertices[v].intersection

    # ------------------------------------------------------------------ dynamics
    def reward(self, v_next: int, rng: np.random.Generator) -> float:
        if self.vertices[v_next].sidewalk:
            r = min(max(float(rng.normal(CROSSWALK_MEAN, CROSSWALK_STD)), CROSSWALK_CLIP[0]), CROSSWALK_CLIP[1])
        else:
            r = -1.0
        return r + (1.0 if v_next in self.goals else 0.0)

    def expected_reward(self, v_next: int) -> float:
        return -1.0 + (1.0 if v_next in self.goals else 0.0)

    def reset(self, seed: int | None = None, start: int | None = None):
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self.state = self.start if start is None else int(start)
        return (self.observe() if self.observing else None), {}

    def step(self, action: int):
        """The stream never ends (terminated is always False: no resets); info["goal"] says the step arrived at a
        goal vertex, where the target policy's return ends (continual.run treats it as terminal for the update)."""
        if action not in (0, 1):
            raise ValueError("action must be 0 or 1")
        nxt = self.succ[self.state][action]
        r = self.reward(nxt, self.rng)
        self.state = nxt
        return (self.observe() if self.observing else None), r, False, False, {"vertex": nxt, "goal": nxt in self.goals}

    def instance(self, seed: int) -> RoadNetwork:
        """A separate world instance (its own state and noise) on the same town, sharing the static scan cache:
        for counterfactual evaluations while the learning world carries on."""
        import copy

        other = copy.copy(self)
        other.rng = np.random.default_rng(seed)
        other.state = self.start
        return other

    # ------------------------------------------------------------------ observations
    def static_scan(self, v: int) -> np.ndarray:
        if v not in self._scans:
            vx = self.vertices[v]
            self._scans[v] = lidar.scan(self.scene, vx.x, vx.y, vx.heading)
        return self._scans[v]

    def observe(self) -> np.ndarray:
        """The active indices, each once: the static scan's survivors of the dropout (ascending), then the clutter
        cells not already lit, then the bias index OBS_DIM - 1. Not sorted as a whole (the learner sums rows)."""
        base = self.static_scan(self.state)
        keep = base[self.rng.random(len(base)) >= DROPOUT]
        c = np.sort(self.rng.integers(0, lidar.OBS_DIM, CLUTTER))
        c = c[np.concatenate(([True], c[1:] != c[:-1]))]
        if len(keep):
            c = c[keep[np.minimum(np.searchsorted(keep, c), len(keep) - 1)] != c]
        return np.concatenate([keep, c, _BIAS])

    # ------------------------------------------------------------------ the truth, for tests and evaluation
    def value_iteration(self, gamma: float = GAMMA, tol: float = 1e-10) -> np.ndarray:
        """Optimal Q (n_vertices, 2) of the expected rewards, returns ending at a goal (the taxi request served)."""
        n = len(self.vertices)
        Q = np.zeros((n, 2))
        succ = np.array(self.succ)
        rew = np.array([[self.expected_reward(s) for s in row] for row in self.succ])
        term = np.array([[s in self.goals for s in row] for row in self.succ])
        for _ in range(100000):
            V = Q.max(1)
            Qn = rew + gamma * np.where(term, 0.0, V[succ])
            if np.max(np.abs(Qn - Q)) < tol:
                return Qn
            Q = Qn
        return Q

    def return_samples(self, v: int, a: int, n: int, rng: np.random.Generator, gamma: float = GAMMA) -> np.ndarray:
        """n draws of the return that ends at a goal: take a at v, then the optimal policy (value iteration; the
        paths from here on are unique) until a goal is reached, the crosswalk's rewards sampled: the distribution
        the split's atoms should learn."""
        greedy = self.value_iteration(gamma).argmax(1)
        g, disc, u, act = np.zeros(n), 1.0, v, a
        for _ in range(10 * len(self.vertices)):
            u = self.succ[u][act]
            if self.vertices[u].sidewalk:
                r = np.clip(rng.normal(CROSSWALK_MEAN, CROSSWALK_STD, n), *CROSSWALK_CLIP)
            else:
                r = np.full(n, -1.0)
            g += disc * (r + (1.0 if u in self.goals else 0.0))
            if u in self.goals:
                return g
            disc *= gamma
            act = int(greedy[u])
        raise RuntimeError("the optimal policy reaches no goal")

    def true_quantiles(self, v: int, a: int, n_atoms: int, samples: int = 400_000, seed: int = 0) -> np.ndarray:
        """The tau_i = (2i - 1) / 2n quantiles of the goal-terminated return of (v, a) (Monte Carlo)."""
        tau = (2.0 * np.arange(n_atoms) + 1.0) / (2.0 * n_atoms)
        return np.quantile(self.return_samples(v, a, samples, np.random.default_rng(seed)), tau)


def _town_scene(net: RoadNetwork, rng: np.random.Generator) -> lidar.Scene:
    """Buildings and houses inside the blocks, trees and poles along the kerbs, signs at intersections, and a
    ring of trees and houses outside; hedges and benches near the kerbs; nothing within 5 m of a lane's waypoints."""
    pts = np.array([[v.x, v.y] for v in net.vertices])
    boxes, circles = [], []

    def clear(x, y, r):
        return np.min(np.hypot(pts[:, 0] - x, pts[:, 1] - y)) > 5.0 + r

    lo, hi = -SPACING, (COLS - 1) * SPACING + SPACING
    for bx in np.arange(lo, hi, SPACING):
        for by in np.arange(lo, hi, SPACING):
            cx, cy = bx + SPACING / 2, by + SPACING / 2
            for _ in range(rng.integers(14, 20)):
                w, d = rng.uniform(4, 12, 2)
                x, y = cx + rng.uniform(-10, 10), cy + rng.uniform(-10, 10)
                if clear(x, y, max(w, d) / 2 * 1.42):
                    tall = rng.random() < 0.4
                    boxes.append([x - w / 2, y - d / 2, x + w / 2, y + d / 2, 0.0,
                                  rng.uniform(8, 20) if tall else rng.uniform(3, 6)])
            for _ in range(rng.integers(30, 42)):
                x, y = cx + rng.uniform(-15, 15), cy + rng.uniform(-15, 15)
                if clear(x, y, 1.5):
                    kind = rng.random()
                    if kind < 0.6:
                        circles.append([x, y, rng.uniform(1.0, 2.5), 0.0, rng.uniform(4, 9)])  # tree
                    elif kind < 0.85:
                        circles.append([x, y, 0.15, 0.0, rng.uniform(4, 7)])  # pole / lamppost
                    elif kind < 0.93:
                        boxes.append([x - 0.8, y - 0.1, x + 0.8, y + 0.1, 1.5, 2.8])  # sign
                    else:
                        boxes.append([x - 0.9, y - 0.3, x + 0.9, y + 0.3, 0.0, 0.9])  # bench / rock
            for side in range(4):  # hedges and garden walls along the block's edges
                if rng.random() < 0.9:
                    o = rng.uniform(-8, 8)
                    if side < 2:
                        y = cy + (13.0 if side == 0 else -13.0)
                        box = [cx + o - 6, y - 0.4, cx + o + 6, y + 0.4, 0.0, rng.uniform(1.0, 1.6)]
                    else:
                        x = cx + (13.0 if side == 2 else -13.0)
                        box = [x - 0.4, cy + o - 6, x + 0.4, cy + o + 6, 0.0, rng.uniform(1.0, 1.6)]
                    if clear((box[0] + box[2]) / 2, (box[1] + box[3]) / 2, 6.0):
                        boxes.append(box)
    return lidar.Scene(np.array(boxes, float).reshape(-1, 6), np.array(circles, float).reshape(-1, 5))
