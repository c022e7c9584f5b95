"""Algorithm 4 for a continual world with a sparse observation (the road network): the behaviour step with its
QTD update, the target policy's choice, a counterfactual evaluation in a separate world instance, and the one
learning loop (`run`) that `murk drive` (autonomy/drive.py) and the chapter-4 experiments share.

`run` steps the world `Schedule.steps` times without resets: the behaviour policy acts and the learner updates
off-policy towards the target policy (greedy, SSD or tolerance-SSD), whose return ends at a goal vertex (a
behaviour step into a goal is a terminal transition for the update; the stream itself goes on); the step size
halves every `halve_every` steps; at the steps `evaluate_every` names, a counterfactual evaluation; with
`taxi_every`, now and then a request for a goal arrives and the robot follows the target policy without learning
until it reaches a goal (the taxi protocol, section 4.1). What happens is told to a `sink` (`record(topic,
schema, t, data)`; murk drive passes its MCAP recorder, experiments the do-nothing NULL_SINK), and at the split
vertex, before each action, to `at_split(q, x, step)`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from . import policies
from .qtd import LinearQTD, TabularQTD

BEHAVIOUR_P0 = 0.7  # the behaviour policy takes a1 (action 0, the left-hand edge) with this probability (4.3.1)
EVAL_STEPS = 1000
HALVE_EVERY = 10_000  # steps between halvings of the step size (4.3.1)
# murk drive's defaults: the linear learner's step size per observation and where every atom starts (0: the upper
# bound of the goal-terminated returns, every reward being <= 0); the chapter-4 figures take theirs from fig4_4's
# ablation (learning/experiments/ch4_drive.SETTINGS, docs/results/chapter4.md)
LINEAR_ALPHA = 0.5
ATOM_INIT = 0.0


def behaviour_action(rng: np.random.Generator) -> int:
    return 0 if rng.random() < BEHAVIOUR_P0 else 1


def linear_learner(obs_dim: int, n_actions: int, n_atoms: int, gamma: float, active: float, alpha: float,
                   init: float) -> LinearQTD:
    """Linear QTD whose atoms all start at `init` through the always-active bias feature (the last index).
    `alpha` is per observation: divided by the number of active features `active`."""
    q = LinearQTD(obs_dim, n_actions, n_atoms, gamma=gamma, alpha=alpha / active)
    q.init_bias(obs_dim - 1, init)
    return q


def tabular_learner(n_states: int, n_actions: int, n_atoms: int, gamma: float, alpha: float,
                    init: float) -> TabularQTD:
    """Tabular QTD (the oracle-state baseline of 4.3.3) with every atom of every state-action at `init`."""
    q = TabularQTD(n_states, n_actions, n_atoms, gamma=gamma, alpha=alpha)
    q.set_all(init)
    return q


def chooser(policy: str, margin: float, rng: np.random.Generator) -> Callable[[np.ndarray], int]:
    """The target policy as a function of the atoms (n_actions, n) at one observation, for the loop's hot path:
    greedy on the mean (ties uniform), SSD, or tolerance-SSD with `margin`; the same choices, and the same draws
    from rng, as policies.greedy / policies.ssd (tests compare them)."""
    if policy not in ("greedy", "ssd", "tolerance"):
        raise ValueError("policy must be greedy, ssd or tolerance")
    m = margin if policy == "tolerance" else 0.0

    def greedy(Z: np.ndarray) -> int:
        means = np.add.reduce(Z, axis=1, dtype=np.float64) / Z.shape[1]  # Z.mean(1, dtype=float), bit for bit
        if len(means) == 2:
            return int(means[1] > means[0]) if means[0] != means[1] else int(rng.integers(2))
        best = np.flatnonzero(means == means.max())
        return int(best[0]) if len(best) == 1 else int(best[rng.integers(len(best))])

    def ssd(Z: np.ndarray) -> int:
        if len(Z) == 2:  # (3.5) both ways at once: the one action that dominates, else greedy (policies.ssd)
            S = np.cumsum(np.sort(Z.astype(float), 1), 1) / Z.shape[1]
            ok = (S >= S[::-1] - m - 1e-12 * (1.0 + np.abs(S[::-1]))).all(1)
            return (0 if ok[0] else 1) if ok[0] != ok[1] else greedy(Z)
        dom = policies.dominant_set(Z, m)
        if len(dom) == 1:
            return int(dom[0])
        return greedy(Z) if len(dom) == 0 else int(dom[policies._argmax_random(Z[dom].mean(1, dtype=float), rng)])

    return greedy if policy == "greedy" else ssd


def target_choice(q, obs, policy: str, margin: float, rng: np.random.Generator) -> tuple[int, np.ndarray]:
    """The target policy's action at obs (greedy | ssd | tolerance) and the atoms it read, (n_actions, n)."""
    Z = q.all_atoms(obs)
    if policy == "greedy":
        return policies.greedy(Z, rng), Z
    return policies.ssd(Z, rng, margin=margin if policy == "tolerance" else 0.0), Z


def evaluate(q, town, policy: str, margin: float, seed: int, gamma: float,
             learner_input: Callable[[np.ndarray, int], np.ndarray] | None = None) -> tuple[float, int, bool, int]:
    """The target policy from the evaluation start in `town.instance(seed)`: the discounted return to a goal
    (at most EVAL_STEPS steps), the steps taken, whether a goal was reached, and the action it took at the
    first visit of the split vertex (-1: never there)."""
    world = town.instance(seed)
    rng = np.random.default_rng(seed)
    obs, _ = world.reset(seed=seed)
    ret, disc, at_split = 0.0, 1.0, -1
    choose = chooser(policy, margin, rng)  # the same choices and draws as target_choice, faster
    for k in range(EVAL_STEPS):
        x = obs if learner_input is None else learner_input(obs, world.state)
        a = choose(q.all_atoms(x))
        if at_split < 0 and world.state == world.split:
            at_split = a
        obs, r, _, _, info = world.step(a)
        ret += disc * r
        disc *= gamma
        if info["goal"]:
            return ret, k + 1, True, at_split
    return ret, EVAL_STEPS, False, at_split


# ---------------------------------------------------------------------- the loop
class Sink(Protocol):
    def record(self, topic: str, schema: str, t: float, data: dict[str, Any]) -> None: ...


class _NullSink:
    """Where an experiment's loop reports: nowhere."""

    def record(self, topic: str, schema: str, t: float, data: dict[str, Any]) -> None:
        return None


NULL_SINK = _NullSink()


@dataclass(frozen=True)
class Schedule:
    steps: int
    halve_every: int | None = HALVE_EVERY  # None: a constant step size
    evaluate_every: int | None = None  # also at the last step; None: no evaluations
    eval_seed: Callable[[int], int] = lambda step: step  # the evaluation instance's seed at a step
    taxi_every: float | None = None  # mean steps between taxi requests; None: no requests
    progress_every: int = 1000  # steps between progress records


@dataclass
class RunResult:
    evaluations: list[tuple[int, float, int, bool]] = field(default_factory=list)  # (step, return, steps, goal)
    split_actions: list[int] = field(default_factory=list)  # each evaluation's action at the split (-1: not there)
    taxi_rides: int = 0


def run(q, world, obs, policy: str, margin: float, rng: np.random.Generator, sched: Schedule, gamma: float,
        sink: Sink = NULL_SINK, at_split: Callable[[Any, np.ndarray, int], None] | None = None,
        learner_input: Callable[[np.ndarray, int], np.ndarray] | None = None,
        on_step: Callable[[int], None] | None = None) -> RunResult:
    """Algorithm 4 on `world` from observation `obs` (module docstring). `learner_input(obs, vertex)`: what the
    learner sees instead of the observation (the tabular learner is told the vertex).

    The target's return ends at a goal (section 4.1: each request is served by a policy that terminates at a
    goal-point): a behaviour step that arrives at a goal vertex (info["goal"]) is a terminal transition for the
    update (target r alone), and the behaviour stream goes on from that goal vertex without a reset."""
    res = RunResult()
    choose = chooser(policy, margin, rng)

    def feats(o: np.ndarray, v: int) -> np.ndarray:
        return o if learner_input is None else learner_input(o, v)

    x = feats(obs, world.state)
    taxi, ride = False, 0
    for step in range(1, sched.steps + 1):
        if world.state == world.split and at_split is not None:
            at_split(q, x, step)
        if sched.taxi_every is not None and not taxi and rng.random() < 1.0 / sched.taxi_every:
            taxi, ride = True, 0
            res.taxi_rides += 1
        if taxi:  # serve the request: follow the target policy, no learning
            a = choose(q.all_atoms(x))
            obs, r, _, _, info = world.step(a)
            x = feats(obs, info["vertex"])
            ride += 1
            if info["goal"] or ride >= EVAL_STEPS:
                taxi = False
                sink.record("/drive/taxi", "murk.DriveTaxi", float(step),
                            {"step": step, "ride_steps": ride, "served": bool(info["goal"])})
        else:  # a behaviour step and its off-policy update (a' from the target policy)
            a = behaviour_action(rng)
            obs, r, _, _, info = world.step(a)
            x2 = feats(obs, info["vertex"])
            q.continual_update(x, a, r, x2, info["goal"], choose)
            x = x2
        if sched.halve_every is not None and step % sched.halve_every == 0:
            q.set_alpha(q.alpha / 2)
        if sched.evaluate_every is not None and (step % sched.evaluate_every == 0 or step == sched.steps):
            ev = evaluate(q, world, policy, margin, sched.eval_seed(step), gamma, learner_input)
            res.evaluations.append((step, *ev[:3]))
            res.split_actions.append(ev[3])
            sink.record("/drive/evaluation", "murk.DriveEvaluation", float(step),
                        {"step": step, "return": ev[0], "steps": ev[1], "reached_goal": ev[2],
                         "split_action": ev[3]})
        if step % sched.progress_every == 0:
            sink.record("/drive/progress", "murk.DriveProgress", float(step),
                        {"step": step, "alpha": q.alpha, "vertex": int(world.state)})
        if on_step is not None:
            on_step(step)
    return res
