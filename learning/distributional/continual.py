"""Algorithm 4 for a continual world with a sparse observation (the road network): the behaviour step with its
QTD update, the target policy's choice, a counterfactual evaluation in a separate world instance, and the one
learning loop (`run`) that `murk drive` (autonomy/drive.py) and the chapter-4 experiments share.

`run` steps the world `Schedule.steps` times without resets: the behaviour policy acts and the learner updates
off-policy towards the target policy (greedy, SSD or tolerance-SSD); the step size halves every `halve_every`
steps; at the steps `evaluate_every` names, a counterfactual evaluation; with `taxi_every`, now and then a request
for a goal arrives and the robot follows the target policy without learning until it reaches a goal (the taxi
protocol, section 4.1). What happens is told to a `sink` (`record(topic, schema, t, data)`; murk drive passes its
MCAP recorder, experiments the do-nothing NULL_SINK), and at the split vertex, before each action, to
`at_split(q, x)`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from . import policies
from .qtd import LinearQTD

BEHAVIOUR_P0 = 0.7  # the behaviour policy takes action 0 with this probability
EVAL_STEPS = 1000
HALVE_EVERY = 10_000  # steps between halvings of the step size


def behaviour_action(rng: np.random.Generator) -> int:
    return 0 if rng.random() < BEHAVIOUR_P0 else 1


def pessimistic_learner(obs_dim: int, n_actions: int, n_atoms: int, gamma: float, active: float,
                        alpha: float = 0.5) -> LinearQTD:
    """Linear QTD whose atoms all start at -1/(1 - gamma), the return of paying the step cost forever, through the
    always-active bias feature (the last index). Started at 0, the action the behaviour policy takes less looks
    better merely for being updated less, and a greedy target brakes forever. `alpha` is per observation: divided
    by the number of active features."""
    q = LinearQTD(obs_dim, n_actions, n_atoms, gamma=gamma, alpha=alpha / active)
    q.init_bias(obs_dim - 1, -1.0 / (1.0 - gamma))
    return q


def target_choice(q, obs, policy: str, margin: float, rng: np.random.Generator) -> tuple[int, np.ndarray]:
    """The target policy's action at obs (greedy | ssd | tolerance) and the atoms it read, (n_actions, n)."""
    Z = q.all_atoms(obs)
    if policy == "greedy":
        return policies.greedy(Z, rng), Z
    return policies.ssd(Z, rng, margin=margin if policy == "tolerance" else 0.0), Z


def learn_step(q, world, obs, policy: str, margin: float, rng: np.random.Generator):
    """One behaviour step and its off-policy QTD update (a' from the target policy): returns (obs', r, info)."""
    a = behaviour_action(rng)
    obs2, r, _, _, info = world.step(a)
    if policy == "greedy":  # the fused path: one gather and one write-back per step
        q.update_greedy(obs, a, r, obs2, rng)
    else:
        a2, Z2 = target_choice(q, obs2, policy, margin, rng)
        q.update(obs, a, r, obs2, a2, next_atoms=Z2[a2])
    return obs2, r, info


def evaluate(q, town, policy: str, margin: float, seed: int, gamma: float) -> tuple[float, int, bool]:
    """The target policy from the evaluation start in `town.instance(seed)`: the discounted return to a goal
    (at most EVAL_STEPS steps), the steps taken, and whether a goal was reached."""
    world = town.instance(seed)
    rng = np.random.default_rng(seed)
    obs, _ = world.reset(seed=seed)
    ret, disc = 0.0, 1.0
    for k in range(EVAL_STEPS):
        a, _ = target_choice(q, obs, policy, margin, rng)
        obs, r, _, _, info = world.step(a)
        ret += disc * r
        disc *= gamma
        if info["goal"]:
            return ret, k + 1, True
    return ret, EVAL_STEPS, False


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
    taxi_rides: int = 0


def run(q, world, obs, policy: str, margin: float, rng: np.random.Generator, sched: Schedule, gamma: float,
        sink: Sink = NULL_SINK, at_split: Callable[[Any, np.ndarray, int], None] | None = None,
        learner_input: Callable[[np.ndarray, int], np.ndarray] | None = None,
        on_step: Callable[[int], None] | None = None) -> RunResult:
    """Algorithm 4 on `world` from observation `obs` (module docstring). `learner_input(obs, vertex)`: what the
    learner sees instead of the observation (the tabular learner is told the vertex); then every update takes the
    target's atoms explicitly instead of the linear learner's fused greedy path."""
    res = RunResult()
    x = obs if learner_input is None else learner_input(obs, world.state)
    taxi, ride = False, 0
    for step in range(1, sched.steps + 1):
        if world.state == world.split and at_split is not None:
            at_split(q, x, step)
        if sched.taxi_every is not None and not taxi and rng.random() < 1.0 / sched.taxi_every:
            taxi, ride = True, 0
            res.taxi_rides += 1
        if taxi:  # serve the request: follow the target policy, no learning
            a, _ = target_choice(q, x, policy, margin, rng)
            obs, r, _, _, info = world.step(a)
            x = obs if learner_input is None else learner_input(obs, info["vertex"])
            ride += 1
            if info["goal"] or ride >= EVAL_STEPS:
                taxi = False
                sink.record("/drive/taxi", "murk.DriveTaxi", float(step),
                            {"step": step, "ride_steps": ride, "served": bool(info["goal"])})
        elif learner_input is None:
            obs, r, _ = learn_step(q, world, obs, policy, margin, rng)
            x = obs
        else:
            a = behaviour_action(rng)
            obs2, r, _, _, info = world.step(a)
            x2 = learner_input(obs2, info["vertex"])
            a2, Z2 = target_choice(q, x2, policy, margin, rng)
            q.update(x, a, r, x2, a2, next_atoms=Z2[a2])
            obs, x = obs2, x2
        if sched.halve_every is not None and step % sched.halve_every == 0:
            q.set_alpha(q.alpha / 2)
        if sched.evaluate_every is not None and (step % sched.evaluate_every == 0 or step == sched.steps):
            ev = evaluate(q, world, policy, margin, sched.eval_seed(step), gamma)
            res.evaluations.append((step, *ev))
            sink.record("/drive/evaluation", "murk.DriveEvaluation", float(step),
                        {"step": step, "return": ev[0], "steps": ev[1], "reached_goal": ev[2]})
        if step % sched.progress_every == 0:
            sink.record("/drive/progress", "murk.DriveProgress", float(step),
                        {"step": step, "alpha": q.alpha, "vertex": int(world.state)})
        if on_step is not None:
            on_step(step)
    return res
