"""`murk logs replay`: feed a run's logged transitions to a learner offline (docs/architecture.md, section 5: the
same learner runs on a world, the vehicle, or a log).

For `learn_spgp` the log holds the learner's initial model (hyperparameters, Z, featurizer) on
`/learning/learn_spgp/model` and every transition on `/learning/learn_spgp/step`; later model records say after how
many transitions a fit was swapped in. Replaying rebuilds the online learner exactly; with `load` a saved learner
is evaluated on (and, unless learn is False, updated with) another run's transitions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from learning.kernels import Featurizer, SEKernel
from learning.spgp_sarsa import SPGPSarsa
from learning.transition import Transition

from .read import RunLog

TASKS = ("learn_spgp",)


class ReplayError(ValueError):
    pass


@dataclass
class ReplayResult:
    learner: SPGPSarsa
    transitions: int
    predictions: np.ndarray  # (n, 2): value mean and variance of each replayed (s, a), before its update
    rewards: np.ndarray


def _featurizer(rec: dict) -> Featurizer:
    f = rec["featurizer"]
    return Featurizer(f["state_dim"], n_actions=f["n_actions"], angle_dims=tuple(f["angle_dims"]))


def _apply_model(learner: SPGPSarsa, rec: dict) -> None:
    learner.set_hyperparameters(log_params=rec["log_params"], log_noise=float(rec["log_noise"]), Z=rec["Z"])


def replay(log: RunLog, task: str, load: str | None = None, learn: bool = True) -> ReplayResult:
    if task not in TASKS:
        raise ReplayError(f"replay knows the tasks {', '.join(TASKS)}, not {task!r}")
    models = [d for _, d in log.messages(f"/learning/{task}/model") if "Z" in d]
    steps = [d for _, d in log.messages(f"/learning/{task}/step")]
    if not models or not steps:
        raise ReplayError(f"{log.path} has no {task} model and steps to replay")
    initial = next((m for m in models if m.get("initial")), models[0])
    feat = _featurizer(initial)
    if load:
        learner = SPGPSarsa.load(load)
        swaps = []
    else:
        learner = SPGPSarsa(SEKernel(initial["groups"], np.asarray(initial["log_params"])), np.asarray(initial["Z"]),
                            initial["gamma"], 1.0)
        learner.set_hyperparameters(log_noise=float(initial["log_noise"]))
        swaps = sorted((m for m in models if "transitions_at_swap" in m), key=lambda m: m["transitions_at_swap"])
    preds, rewards = [], []
    for d in steps:
        while swaps and learner.t >= swaps[0]["transitions_at_swap"]:
            _apply_model(learner, swaps.pop(0))
        x = feat(d["state"], d["action"])
        mean, var = learner.predict(x[None])
        preds.append((float(mean[0]), float(var[0])))
        rewards.append(d["reward"])
        if learn and d.get("learned", True):
            learner.update(Transition(x, float(d["reward"]), feat(d["next_state"], d["next_action"]),
                                      terminal=bool(d["terminal"])))
    while swaps and learner.t >= swaps[0]["transitions_at_swap"]:
        _apply_model(learner, swaps.pop(0))
    return ReplayResult(learner, len(steps), np.array(preds), np.array(rewards))
