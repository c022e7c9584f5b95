"""`learn_spgp`: the ring-to-ring experiment of dissertation 5.5.4 on the vehicle, over MAVLink, at 1 Hz.

Every tick the learner's state is the filter's planar position, surge speed and heading (n, e, u, psi); the
actions are MANUAL_CONTROL pulses held for one tick in ALT_HOLD (forward, backward, yaw left, yaw right, hold).
The reward pays progress towards the goal ring (PROGRESS_GAIN per metre closed, minus a step cost) and a bonus on
entering it, which ends the episode (terminal: no bootstrap); an episode is also cut after `max_steps` ticks or
when the vehicle comes within `fence_margin` of the geofence (then the vehicle is brought back; only a hard breach
aborts the mission). Between episodes GUIDED brings the vehicle to a perturbed start near the start ring.

SPGP-Sarsa (learning/spgp_sarsa.py) takes every transition online (O(m^2)); `fit()` of its hyperparameters and
pseudo inputs runs in a separate process while the vehicle repositions, and is swapped in between ticks, so a
learner never causes a deadline miss. In lockstep the fit is waited for at the start of the next episode (a fixed
tick), so runs stay deterministic (the task's TaskContext.jobs decides when). A failed fit is logged with its
traceback and the task flies on with the old hyperparameters. Options (KIND below): learn (false: fly a loaded
learner greedily), load, save.
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from learning.gp_policies import epsilon_greedy
from learning.kernels import Featurizer, SEKernel
from learning.transition import Transition

from .api import NEUTRAL_STICKS, Command, Marker, Observation, Task
from .jobs import Job
from .perturbed_start import PerturbedStart
from .places import Target
from .registry import BOOL, INT, NUM, NUMBERS, STR, Option, TaskKind, depth, non_negative, positive, saved_path

ACTIONS = {0: (600, 0, 500, 0), 1: (-600, 0, 500, 0), 2: (0, 0, 500, -1000), 3: (0, 0, 500, 1000), 4: NEUTRAL_STICKS}
ACTION_NAMES = ("forward", "backward", "yaw_left", "yaw_right", "hold")
PROGRESS_GAIN = 1.0  # reward per metre closed towards the goal
STEP_COST = 0.1
GOAL_BONUS = 5.0
FIT_MAX_ITER = 60
KIND = TaskKind("learn_spgp", "autonomy.tasks.learn_spgp:LearnSPGP",
                "SPGP-Sarsa learns to drive from the start ring to the goal ring (dissertation 5.5.4)", options=(
    Option("start", NUMBERS, [0.0, 0.0], unit="m", length=2, doc="start ring centre [n, e]"),
    Option("goal", NUMBERS, [10.0, 0.0], unit="m", length=2, doc="goal ring centre [n, e]"),
    Option("ring_radius", NUM, 2.0, unit="m", check=positive),
    Option("depth", NUM, 2.0, unit="m", check=depth),
    Option("episodes", INT, 10, check=positive),
    Option("max_steps", INT, 30, check=positive, doc="ticks before an episode is cut"),
    Option("learn", BOOL, True, doc="false: fly a loaded learner greedily"),
    Option("load", STR, doc="a saved learner (.npz) to start from"),
    Option("save", STR, check=saved_path, doc="where to save the learner when the task finished (.npz), under the "
           "log directory"),
    Option("pseudo_inputs", INT, 30, check=positive, doc="m"),
    Option("epsilon", NUM, 0.1, check=non_negative, doc="exploration while learning"),
    Option("seed", INT, 0),
    Option("start_jitter", NUM, 1.0, unit="m", check=non_negative),
    Option("heading_jitter_deg", NUM, 25.0, unit="deg", check=non_negative),
    Option("fence_margin", NUM, 5.0, unit="m", check=non_negative, doc="episodes end this far inside the geofence"),
    Option("fit", BOOL, False, doc="refit hyperparameters and pseudo inputs after each episode (background)")),
    targets=lambda v, origin: [Target(*v["start"], v["depth"]), Target(*v["goal"], v["depth"])])


def fit_job(arrays: tuple[dict, dict[str, np.ndarray]]) -> dict[str, Any]:
    """Runs in the background process: rebuild the learner from its arrays, fit, return what fit() changed."""
    from learning.spgp_sarsa import SPGPSarsa  # here: validating a mission must not import scipy

    learner = SPGPSarsa.from_arrays(*arrays)
    res = learner.fit(max_iter=FIT_MAX_ITER)
    return {"hyperparameters": learner.hyperparameters(), "before": res.objective_before,
            "after": res.objective_after, "iterations": res.iterations}


class LearnSPGP(Task):
    kind = "learn_spgp"

    def __init__(self, options: dict[str, Any], ctx):
        from learning.spgp_sarsa import SPGPSarsa  # here: validating a mission must not import scipy

        super().__init__(options, ctx)
        o = options
        self.start_c = np.array(o["start"], dtype=float)
        self.goal = np.array(o["goal"], dtype=float)
        self.radius = float(o["ring_radius"])
        self.depth = float(o["depth"])
        self.episodes = int(o["episodes"])
        self.max_steps = int(o["max_steps"])
        self.learning = bool(o["learn"])
        self.epsilon = float(o["epsilon"]) if self.learning else 0.0
        self.jitter = float(o["start_jitter"])
        self.heading_jitter = math.radians(float(o["heading_jitter_deg"]))
        self.fence_margin = float(o["fence_margin"])
        self.rng = np.random.default_rng(int(o["seed"]))
        self.feat = Featurizer(state_dim=4, n_actions=len(ACTIONS), angle_dims=(3,))
        if o.get("load"):
            self.learner = SPGPSarsa.load(o["load"])
        else:
            m = int(o["pseudo_inputs"])
            kern = SEKernel.for_features(self.feat, length_scales=[4.0, 4.0, 0.5, 1.0, 0.7], signal_std=3.0)
            Z = np.stack([self.feat(self._random_state(), int(self.rng.integers(len(ACTIONS)))) for _ in range(m)])
            self.learner = SPGPSarsa(kern, Z, gamma=0.9, noise_std=0.5)
        self.do_fit = bool(o["fit"]) and self.learning
        self._fit_t = 0
        self.phase = "reposition"
        self.episode = 0
        self.step_in_episode = 0
        self.episode_started = 0.0
        self.start_pose: PerturbedStart | None = None
        self.prev: tuple[np.ndarray, int, float] | None = None  # (state, action, distance)
        self.results: list[dict[str, Any]] = []
        self._fit: Job | None = None
        self.fits = 0

    # ------------------------------------------------------------------ helpers
    def _random_state(self) -> np.ndarray:
        n, e = self.start_c + self.rng.uniform(-1, 1, 2) * 6.0 + (self.goal - self.start_c) * self.rng.random()
        return np.array([n, e, self.rng.uniform(-0.3, 0.8), self.rng.uniform(-math.pi, math.pi)])

    @staticmethod
    def state_of(obs: Observation) -> np.ndarray:
        return np.array([obs.position[0], obs.position[1], obs.velocity_body[0], obs.yaw])

    def _goal_distance(self, obs: Observation) -> float:
        return float(np.hypot(*(obs.position[:2] - self.goal)))

    def _emit(self, name: str, data: dict) -> None:
        self.ctx.emit(name, data)

    # ------------------------------------------------------------------ episodes
    def _begin_reposition(self) -> None:
        self.phase = "reposition"
        self.start_pose = PerturbedStart.draw(self.rng, self.start_c, self.goal, self.jitter, self.heading_jitter,
                                              self.depth)

    def start(self, obs: Observation) -> None:
        super().start(obs)
        self._emit("model", {"t": obs.t, "initial": True, **self.model_record()})
        self._begin_reposition()

    def model_record(self) -> dict[str, Any]:
        """Everything needed to rebuild this learner offline (`murk logs replay`)."""
        L = self.learner
        return {"log_params": L.kernel.log_params.tolist(), "log_noise": L.log_noise, "Z": L.Z.tolist(),
                "groups": list(L.kernel.groups), "gamma": L.gamma, "transitions": L.t,
                "featurizer": {"state_dim": self.feat.state_dim, "n_actions": self.feat.n_actions,
                               "angle_dims": list(self.feat.angle_dims)}, "learn": self.learning}

    def _end_episode(self, obs: Observation, reached: bool, why: str) -> None:
        self.results.append({"episode": self.episode, "reached": reached, "steps": self.step_in_episode,
                             "why": why, "t": obs.t, "t_start": self.episode_started})
        self._emit("episode", {"t": obs.t, **self.results[-1], "transitions": self.learner.t})
        self.episode += 1
        self.prev = None
        if self.do_fit and self.learner.t >= 10:
            self._submit_fit()
        if self.episode >= self.episodes:
            self.done = True
        else:
            self._begin_reposition()

    def _submit_fit(self) -> None:
        if self._fit is not None:
            return
        self._fit = self.ctx.jobs.submit("learn_spgp fit", fit_job, self.learner.to_arrays())
        self._fit_t = self.learner.t

    def _maybe_swap_fit(self, obs: Observation, fixed_tick: bool) -> None:
        """Take a finished fit between ticks; `fixed_tick`: the episode's start, where lockstep waits for it."""
        job = self._fit
        if job is None or not self.ctx.jobs.ready(job, fixed_tick):
            return
        self._fit = None
        res = self.ctx.jobs.result(job)
        if not res.ok:  # logged with its traceback; the old hyperparameters stay and the task goes on
            self._emit("model", {"t": obs.t, "error": res.error})
            return
        L = self.learner
        L.set_hyperparameters(**res.value["hyperparameters"])  # rebuilt: transitions since the fit count too
        self.fits += 1
        self._emit("model", {"t": obs.t, **self.model_record(), "objective_before": res.value["before"],
                             "objective_after": res.value["after"], "iterations": res.value["iterations"],
                             "transitions_at_fit": self._fit_t, "transitions_at_swap": L.t})

    # ------------------------------------------------------------------ the tick
    def tick(self, obs: Observation) -> Command:
        self._maybe_swap_fit(obs, fixed_tick=False)
        if self.phase == "reposition":
            return self._reposition_tick(obs)
        return self._learning_tick(obs)

    def _reposition_tick(self, obs: Observation) -> Command:
        if self.start_pose.settled(obs, tol_m=0.8):
            self._maybe_swap_fit(obs, fixed_tick=True)  # lockstep waits here: deterministic
            self.phase = "episode"
            self.episode_started = obs.t
            self.step_in_episode = 0
            self.prev = None
            return self._learning_tick(obs)
        return self.start_pose.command()

    def _learning_tick(self, obs: Observation) -> Command:
        s = self.state_of(obs)
        dist = self._goal_distance(obs)
        reached = dist <= self.radius
        near_fence = not self.fence_ok(obs)
        if self.prev is not None:
            s0, a0, d0 = self.prev
            r = PROGRESS_GAIN * (d0 - dist) - STEP_COST + (GOAL_BONUS if reached else 0.0)
            a_next = self._choose(s)
            if self.learning:
                self.learner.update(Transition(self.feat(s0, a0), r, self.feat(s, a_next), terminal=reached))
            mean, var = self.learner.predict(self.feat(s0, a0)[None])
            self._emit("step", {"t": obs.t, "episode": self.episode, "state": s0.tolist(), "action": a0,
                                "action_name": ACTION_NAMES[a0], "reward": r, "next_state": s.tolist(),
                                "next_action": a_next, "learned": self.learning,
                                "terminal": reached, "value_mean": float(mean[0]), "value_var": float(var[0])})
        else:
            a_next = self._choose(s)
        timeout = self.step_in_episode >= self.max_steps
        if reached or timeout or near_fence:
            self._end_episode(obs, reached, "reached" if reached else "time limit" if timeout else "geofence margin")
            return Command(mode="GUIDED", position=(float(obs.position[0]), float(obs.position[1]), self.depth),
                           manual=NEUTRAL_STICKS)
        self.prev = (s, a_next, dist)
        self.step_in_episode += 1
        return Command(mode="ALT_HOLD", manual=ACTIONS[a_next], info={"action": ACTION_NAMES[a_next],
                                                                      "goal_distance": dist})

    def _choose(self, s: np.ndarray) -> int:
        return epsilon_greedy(self.learner, self.feat, s, len(ACTIONS), self.epsilon, self.rng)

    def fence_ok(self, obs: Observation) -> bool:
        return self.ctx.geofence.contains(float(obs.position[0]), float(obs.position[1]), self.fence_margin)

    def markers(self) -> list[Marker]:
        return [Marker("circle", ((float(self.start_c[0]), float(self.start_c[1]), self.depth),), "start ring",
                       self.radius),
                Marker("circle", ((float(self.goal[0]), float(self.goal[1]), self.depth),), "goal ring", self.radius)]

    def summary(self) -> dict[str, Any]:
        reached = [r["reached"] for r in self.results]
        return {**super().summary(), "episodes": len(self.results), "reached": int(sum(reached)),
                "success_rate": float(np.mean(reached)) if reached else 0.0, "transitions": self.learner.t,
                "fits": self.fits, "learn": self.learning}

    def close(self) -> None:
        save = self.options.get("save")
        if save and self.learning and self.done:  # only what a finished task learned (`murk run` placed the path)
            os.makedirs(os.path.dirname(save) or ".", exist_ok=True)
            self.learner.save(save)
