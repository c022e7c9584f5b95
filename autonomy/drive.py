"""`murk drive`: the companion driving module, continual off-policy QTD on the road network (dissertation ch. 4,
Algorithm 4) with no episodic resets.

Each step the behaviour policy takes action 0 with probability 0.7, the learner updates action a's atoms towards
r + gamma * (the target policy's atoms at the next observation), or towards r alone when the step arrives at a goal
vertex (the target's return ends there, section 4.1; the stream goes on), and the target policy (greedy, SSD or
tolerance-SSD) only chooses a'. The loop is learning/distributional/continual.run, shared with the chapter-4
experiments; this module adds the log, the progress bar, loading and saving. Step size, start value and halving
interval: continual.LINEAR_ALPHA, DRIVE_ATOM_INIT (pessimistic, below), continual.HALVE_EVERY (the linear cells
of fig4_4 are not yet run: see docs/results/chapter4.md); every EVAL_EVERY steps a
counterfactual evaluation runs the target policy in a separate world instance from the evaluation start (at most
1,000 steps, discounted return, ending at a goal vertex). Taxi protocol (4.1): now and then a request for a goal
arrives; the robot stops learning, follows the target policy until it reaches a goal (or 1,000 steps pass), then
goes back to the behaviour policy and learning. The learner sees only the 131,073-dim
observation.

One step is one second of notional vehicle time in the MCAP: `/drive/split` (the atoms of both actions and the SSD
classification whenever the robot stands at the split vertex), `/drive/evaluation`, `/drive/progress`,
`/drive/taxi`, and `/mission/events` (started / finished) so `murk logs summary` reads it.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field

import numpy as np

from learning.distributional import continual, policies
from learning.distributional.qtd import LinearQTD
from learning.worlds.road_network import GAMMA, OBS_DIM, RoadNetwork

from .logs.write import Recorder

EVAL_EVERY = 10_000
TAXI_EVERY = 2_500  # mean steps between taxi requests
POLICIES = ("greedy", "ssd", "tolerance")

# where every atom starts: pessimistic, -1/(1 - gamma), below every goal-terminated return. From the upper bound 0
# (continual.ATOM_INIT, the experiments' start) the atoms of edges the behaviour policy rarely takes stay optimistic
# for the first tens of thousands of steps and the target policy loops instead of reaching a goal (measured: murk
# drive --steps 20000 from 0 never reaches one; from -100 it does in 8 steps, return -6.59 against -6.79; the
# tabular cells of fig4_4 show the same, docs/results/chapter4.md)
DRIVE_ATOM_INIT = -1.0 / (1.0 - GAMMA)


@dataclass
class DriveConfig:
    steps: int = 100_000
    atoms: int = 32
    policy: str = "greedy"  # the target policy: greedy | ssd | tolerance
    margin: float = 0.05  # tolerance-SSD's margin (return units)
    alpha: float = continual.LINEAR_ALPHA  # step size per observation: divided by the number of active features
    init: float = DRIVE_ATOM_INIT  # where every atom starts (through the bias feature)
    halve_every: int = continual.HALVE_EVERY  # steps between halvings of the step size
    seed: int = 0
    log_path: str | None = None
    load: str | None = None  # start from a saved learner (LinearQTD.save) instead of `init`
    save: str | None = None  # save the learner at the end
    progress: bool = True


@dataclass
class DriveResult:
    evaluations: list[tuple[int, float, int, bool]] = field(default_factory=list)  # (step, return, steps, at goal)
    optimal_return: float = 0.0
    split_visits: int = 0
    ssd_classes: list[int] = field(default_factory=list)  # ssd_classification at each split visit
    taxi_rides: int = 0
    steps_per_s: float = 0.0
    log_path: str | None = None


def evaluate(q: LinearQTD, cfg: DriveConfig, town: RoadNetwork, seed: int) -> tuple[float, int, bool]:
    """The counterfactual evaluation: the target policy in a separate world instance (continual.evaluate)."""
    return continual.evaluate(q, town, cfg.policy, cfg.margin, seed, GAMMA)[:3]


class _LogSink:
    """The loop's records into the MCAP, with what only murk drive knows: the optimal return beside each
    evaluation, the throughput beside each progress record."""

    def __init__(self, rec: Recorder, optimal_return: float):
        self.rec, self.optimal, self.t0 = rec, optimal_return, time.perf_counter()

    def record(self, topic: str, schema: str, t: float, data: dict) -> None:
        if topic == "/drive/evaluation":
            data = {**data, "optimal_return": self.optimal}
        elif topic == "/drive/progress":
            data = {**data, "steps_per_s": data["step"] / (time.perf_counter() - self.t0)}
        self.rec.record(topic, schema, t, data)


def drive(cfg: DriveConfig) -> DriveResult:
    if cfg.policy not in POLICIES:
        raise ValueError(f"policy must be one of {', '.join(POLICIES)}")
    if cfg.steps < 1 or cfg.atoms < 1:
        raise ValueError("steps and atoms must be positive")
    import torch

    torch.set_num_threads(1)  # see LinearQTD.update
    world = RoadNetwork(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    obs, _ = world.reset(seed=cfg.seed)
    active = float(len(obs))
    if cfg.load:
        q = LinearQTD.load(cfg.load)
        if q.dim != OBS_DIM or q.n_actions != 2 or q.n_atoms != cfg.atoms:
            raise ValueError(f"{cfg.load}: a learner of {q.n_atoms} atoms over {q.dim} features, not this drive's")
    else:
        q = continual.linear_learner(OBS_DIM, 2, cfg.atoms, GAMMA, active, cfg.alpha, cfg.init)
    Q = world.value_iteration()
    res = DriveResult(optimal_return=float(Q[world.start].max()), log_path=cfg.log_path)
    rec = _open_log(cfg)
    sink = _LogSink(rec, res.optimal_return) if rec else continual.NULL_SINK
    margin = cfg.margin if cfg.policy == "tolerance" else 0.0

    def at_split(q, x, step: int) -> None:
        Z = q.all_atoms(x)
        cls = policies.ssd_classification(Z, margin)
        res.split_visits += 1
        res.ssd_classes.append(cls)
        sink.record("/drive/split", "murk.DriveSplit", float(step), {
            "step": step, "atoms_a0": Z[0].tolist(), "atoms_a1": Z[1].tolist(), "ssd_class": cls,
            "mean_a0": float(Z[0].mean()), "mean_a1": float(Z[1].mean())})

    bar = None
    if cfg.progress:
        from tqdm import tqdm

        bar = tqdm(total=cfg.steps, unit="step", desc=f"murk drive ({cfg.policy})", mininterval=0.5)
    sched = continual.Schedule(cfg.steps, halve_every=cfg.halve_every, evaluate_every=EVAL_EVERY,
                               eval_seed=lambda step: cfg.seed * 7919 + step, taxi_every=TAXI_EVERY)
    t0 = time.perf_counter()
    try:
        sink.record("/mission/events", "murk.MissionEvent", 0.0, {"event": "started", "t": 0.0, "detail": {
            "steps": cfg.steps, "atoms": cfg.atoms, "policy": cfg.policy, "seed": cfg.seed}})
        out = continual.run(q, world, obs, cfg.policy, cfg.margin, rng, sched, GAMMA, sink=sink, at_split=at_split,
                            on_step=(lambda step: bar.update(1)) if bar is not None else None)  # one per step
        res.evaluations, res.taxi_rides = out.evaluations, out.taxi_rides
        res.steps_per_s = cfg.steps / (time.perf_counter() - t0)
        if cfg.save:
            q.save(cfg.save)
        last = res.evaluations[-1]
        sink.record("/mission/events", "murk.MissionEvent", float(cfg.steps), {
            "event": "finished", "t": float(cfg.steps), "detail": {
                "outcome": "completed", "duration_s": float(cfg.steps), "final_return": last[1],
                "optimal_return": res.optimal_return, "split_visits": res.split_visits}})
    finally:
        if bar is not None:
            bar.close()
        if rec:
            rec.close()
    return res


def _open_log(cfg: DriveConfig) -> Recorder | None:
    if not cfg.log_path:
        return None
    os.makedirs(os.path.dirname(os.path.abspath(cfg.log_path)), exist_ok=True)
    return Recorder(cfg.log_path, metadata={"mission_name": f"drive-{cfg.policy}", "kind": "murk drive",
                                            "steps": str(cfg.steps), "atoms": str(cfg.atoms), "seed": str(cfg.seed)})
