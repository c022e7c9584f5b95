"""Continual off-policy QTD on the road network (Algorithm 4): the behaviour policy takes action 0 with
probability 0.7, the target policy is greedy on the mean, 32 atoms, 131,073-dim sparse observations, torch
single-threaded. Three measurements in one run:

- the update alone, over a pre-generated observation stream: the loop's path (LinearQTD.continual_update: one
  sum of x2's rows for both actions and one step added to x's rows, the compiled loops of qtd_kernels.py, x's
  atoms carried from the previous step; timed after WARMUP updates, the one-off import is `warmup_s`) against the
  plain numpy path (a gather per use, numpy's fancy-index scatter: LinearQTD.update_plain), same stream, same run;
- `end_to_end_steps_per_s`: the loop murk drive runs (continual.run: the world's step with the real observe() and
  its dropout and clutter draws, the update and the target policy), the world's static scans built beforehand;
- `obs_gen_us`: observe() alone.

Rates are wall clock (`*_per_s`) and, since the team's machine is shared, per CPU second of this process
(`cpu_*`: time.process_time). The same-run reference is the plain path (`speedup` = steps_per_s /
plain_steps_per_s); `cpu` names the machine's CPU. Prints one JSON line.

    python benchmarks/qtd_throughput.py [--smoke]

`--smoke`: 10 updates each way (after the 10 warm-up ones), 10 end-to-end steps, 10 observe() calls, and the
static scans built as the stream visits their vertices (in its rates), not up front.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from reference import cpu_model  # noqa: E402

from learning.distributional import continual  # noqa: E402
from learning.distributional.policies import greedy  # noqa: E402
from learning.distributional.qtd import LinearQTD  # noqa: E402
from learning.worlds.road_network import GAMMA, OBS_DIM, RoadNetwork  # noqa: E402

ATOMS = 32
STEPS, E2E_STEPS, OBS_CALLS = 3000, 10_000, 3000  # updates timed each way, end-to-end steps, observe() calls
WARMUP = 10  # updates before the clocks start, so the rates leave out the kernels' one-off import (warmup_s)
SMOKE_STEPS, SMOKE_E2E_STEPS, SMOKE_OBS_CALLS = WARMUP, 10, 10  # the stream holds at least the warm-up's


def clocks() -> tuple[float, float]:
    return time.perf_counter(), time.process_time()


def rates(t0: tuple[float, float], n: int) -> tuple[float, float]:
    wall, cpu = clocks()
    return n / (wall - t0[0]), n / (cpu - t0[1])


def stream(net: RoadNetwork, rng: np.random.Generator, steps: int):
    o, _ = net.reset(seed=0)
    out = []
    for _ in range(steps):
        a = continual.behaviour_action(rng)
        o2, r, _, _, info = net.step(a)
        out.append((o, a, r, o2, info["goal"]))
        o = o2
    return out


def run_update(q: LinearQTD, data, plain: bool, rng) -> tuple[float, float]:
    choose = continual.chooser("greedy", 0.0, rng)
    W = q._by_action_row.numpy()
    t0 = clocks()
    for o, a, r, o2, done in data:
        if plain:
            a2 = greedy(np.stack([W[o2 * q.n_actions + b].sum(0) for b in range(q.n_actions)]), rng)
            q.update_plain(o, a, r, o2, a2, done)
        else:
            q.continual_update(o, a, r, o2, done, choose)
    return rates(t0, len(data))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--smoke", action="store_true", help="a few hundred steps of each")
    smoke = ap.parse_args().smoke
    steps, e2e_steps, obs_calls = (SMOKE_STEPS, SMOKE_E2E_STEPS, SMOKE_OBS_CALLS) if smoke else \
        (STEPS, E2E_STEPS, OBS_CALLS)
    import torch

    torch.set_num_threads(1)  # intra-op threads slow these small gathers down (qtd.py)
    net = RoadNetwork(0)
    if not smoke:  # the world's static scans (per vertex, inside the world) built up front; --smoke: as visited
        for v in range(len(net.vertices)):
            net.static_scan(v)
    rng = np.random.default_rng(0)
    data = stream(net, rng, steps)
    active = float(np.mean([len(o) for o, *_ in data]))
    t0 = clocks()  # the compiled row loops' import and load (compiled once, then from numba's disk cache)
    run_update(continual.linear_learner(OBS_DIM, 2, ATOMS, GAMMA, active, 0.5, 0.0), data[:WARMUP], False, rng)
    warmup_s = time.perf_counter() - t0[0]
    fast, fast_cpu = run_update(continual.linear_learner(OBS_DIM, 2, ATOMS, GAMMA, active, 0.5, 0.0), data, False,
                                rng)
    plain, plain_cpu = run_update(continual.linear_learner(OBS_DIM, 2, ATOMS, GAMMA, active, 0.5, 0.0), data, True,
                                  rng)
    net.reset(seed=1)
    t0 = clocks()
    for _ in range(obs_calls):
        net.observe()
    obs_per_s, obs_cpu = rates(t0, obs_calls)
    world = net.instance(2)
    obs, _ = world.reset(seed=2)
    q = continual.linear_learner(OBS_DIM, 2, ATOMS, GAMMA, float(len(obs)), continual.LINEAR_ALPHA,
                                 continual.ATOM_INIT)
    t0 = clocks()
    continual.run(q, world, obs, "greedy", 0.0, np.random.default_rng(2), continual.Schedule(e2e_steps), GAMMA)
    e2e, e2e_cpu = rates(t0, e2e_steps)
    print(json.dumps({"benchmark": "qtd_throughput", "obs_dim": OBS_DIM, "active_features": round(active, 1),
                      "atoms": ATOMS, "steps_per_s": round(fast, 1), "plain_steps_per_s": round(plain, 1),
                      "speedup": round(fast / plain, 2), "end_to_end_steps_per_s": round(e2e, 1),
                      "obs_gen_us": round(1e6 / obs_per_s, 1), "cpu_steps_per_s": round(fast_cpu, 1),
                      "cpu_plain_steps_per_s": round(plain_cpu, 1), "cpu_speedup": round(fast_cpu / plain_cpu, 2),
                      "cpu_end_to_end_steps_per_s": round(e2e_cpu, 1), "cpu_obs_gen_us": round(1e6 / obs_cpu, 1),
                      "warmup_s": round(warmup_s, 3), "cpu": cpu_model()}))


if __name__ == "__main__":
    main()
