"""`learn_spgp`: the ring-to-ring experiment of dissertation 5.5.4 on the vehicle, over MAVLink, at 1 Hz.

Every tick the learner's state is the filter's planar position, surge speed and heading (n, e, u, psi); the
actions are MANUAL_CONTROL pulses held for one tick in ALT_HOLD (forward, backward, yaw left, yaw right, hold).
The reward pays progress towards the goal ring (PROGRESS_GAIN per metre closed, minus a step cost) and a bonus on
entering it, which ends the episode (terminal: no bootstrap); an episode is also cut after `max_steps` ticks or
when the vehicle comes within `fence_margin` of the geofence (then the vehicle is brought back; only a hard breach
aborts the mission). Between episodes GUIDED brings the vehicle to a perturbed start near the start ring.

An episode is one of three phases, in this order: `demonstrate` transitions flown by the demonstrator (from
starts facing the goal; it turns towards the goal until within DEMO_HEADING_DEG of it, else drives forward;
SPGP-Sarsa learns from them, as from the seed's demonstration of Fig. 5.7), then `episodes` learning episodes
(epsilon-greedy), then `evaluate` greedy episodes (no exploration, no learning) from perturbed starts drawn from
`evaluation_seed`, which the summary reports as "reached k of n" (judged on the filter's estimate; the tests and
fig5_7 judge them on truth). The perturbed starts come from their own random stream (START_STREAM), so the same
seed gives the same starts whatever the learner does: a `learn: false` mission with `seed: S` flies the starts of
`evaluation_seed: S`. `policy: demonstrator` flies the demonstrator in every phase (the reference fig5_7
measures the learner against).

SPGP-Sarsa (learning/spgp_sarsa.py) takes every transition online (O(m^2)); `fit()` of its hyperparameters and
pseudo inputs runs in a separate process while the vehicle repositions, and is swapped in between ticks, so a
learner never causes a deadline miss. In lockstep the fit is waited for at the start of the next episode (a fixed
tick), so runs stay deterministic (the task's TaskContext.jobs decides when). A failed fit is logged with its
traceback and the task flies on with the old hyperparameters. Options (KIND below): learn (false: fly a loaded
learner greedily), load, save.
"""

from __future__ import annotations

import itertools
import math
import os
import time
from typing import Any

import numpy as np

from learning.angles import wrap
from learning.gp_policies import epsilon_greedy
from learning.kernels import Featurizer, SEKernel
from learning.transition import Transition

from .api import NEUTRAL_STICKS, Command, Marker, Observation, Task
from .jobs import Job
from .perturbed_start import PerturbedStart
from .places import Target
from .registry import BOOL, INT, NUM, NUMBERS, STR, Option, TaskKind, depth, non_negative, positive, saved_path

STICKS = {"forward": (600, 0, 500, 0), "backward": (-600, 0, 500, 0), "yaw_left": (0, 0, 500, -1000),
          "yaw_right": (0, 0, 500, 1000), "hold": NEUTRAL_STICKS}  # MANUAL_CONTROL x, y, z, r for one tick
ACTION_NAMES = tuple(STICKS)
LAYOUTS = ("random", "corridor", "demonstration")
CORRIDOR_HEADINGS_DEG = (-30.0, 0.0, 30.0)  # the corridor layout's headings about the bearing to the goal
CORRIDOR_SPEED = 0.5  # m/s, the corridor layout's surge speed
PROGRESS_GAIN = 1.0  # reward per metre closed towards the goal
STEP_COST = 0.1
GOAL_BONUS = 5.0
FIT_MAX_ITER = 60
MAX_Z_SUBSETS = 500  # the demonstration layout scores every m-subset of the demonstrated inputs up to this many
LENGTH_SCALES = (4.0, 4.0, 0.5, 1.0, 0.7)  # the kernel's first guess before the action-scale prior (spgp_prior)
DEMO_HEADING_DEG = 10.0  # the demonstrator yaws towards the goal until its heading is this close
START_STREAM = 1  # the perturbed starts' random stream: numpy default_rng([seed, START_STREAM])
PHASES = ("demonstration", "learning", "evaluation")
POLICIES = ("learner", "demonstrator")
REWARDS = ("progress", "goal")


def _bad_actions(v: str) -> str | None:
    names = [a.strip() for a in v.split(",")]
    bad = [a for a in names if a not in STICKS]
    if bad or len(set(names)) != len(names) or "forward" not in names:
        return f"'{v}': a comma-separated set of {', '.join(ACTION_NAMES)} with forward among them"
    return None
KIND = TaskKind("learn_spgp", "autonomy.tasks.learn_spgp:LearnSPGP",
                "SPGP-Sarsa learns to drive from the start ring to the goal ring (dissertation 5.5.4)", options=(
    Option("start", NUMBERS, [0.0, 0.0], unit="m", length=2, doc="start ring centre [n, e]"),
    Option("goal", NUMBERS, [10.0, 0.0], unit="m", length=2, doc="goal ring centre [n, e]"),
    Option("ring_radius", NUM, 2.0, unit="m", check=positive),
    Option("depth", NUM, 2.0, unit="m", check=depth),
    Option("episodes", INT, 10, check=non_negative, doc="learning episodes (epsilon-greedy)"),
    Option("max_steps", INT, 30, check=positive, doc="ticks before an episode is cut"),
    Option("learn", BOOL, True, doc="false: fly a loaded learner greedily"),
    Option("load", STR, doc="a saved learner (.npz) to start from"),
    Option("save", STR, check=saved_path, doc="where to save the learner when the task finished (.npz), under the "
           "log directory"),
    Option("pseudo_inputs", INT, 30, check=positive, doc="m"),
    Option("length_scales", NUMBERS, list(LENGTH_SCALES), length=5, check=lambda v, env: None if min(v) > 0 else
           "every length scale must be > 0",
           doc="the kernel's initial guess: north, east (m), surge (m/s), heading (cos/sin), action (one-hot)"),
    Option("pseudo_input_layout", STR, "random", check=lambda v, env: None if v in LAYOUTS else
           f"'{v}' is not a layout (allowed: {', '.join(LAYOUTS)})",
           doc="random: anywhere near the rings; corridor: per action, along the start-goal line at headings "
               "about the goal's bearing; demonstration: on the m demonstrated inputs of highest evidence (5.12), "
               "once it is flown"),
    Option("actions", STR, ",".join(ACTION_NAMES), check=lambda v, env: _bad_actions(v),
           doc=f"the action set, comma-separated, of {', '.join(ACTION_NAMES)}"),
    Option("epsilon", NUM, 0.1, check=non_negative, doc="exploration while learning"),
    Option("seed", INT, 0),
    Option("start_jitter", NUM, 1.0, unit="m", check=non_negative),
    Option("heading_jitter_deg", NUM, 25.0, unit="deg", check=non_negative),
    Option("fence_margin", NUM, 5.0, unit="m", check=non_negative, doc="episodes end this far inside the geofence"),
    Option("fit", BOOL, False, doc="refit hyperparameters and pseudo inputs after each episode (background)"),
    Option("fit_prior_weight", NUM, 1.0, check=non_negative,
           doc="the fit's Gaussian prior on the log-hyperparameters, centred on the initial guess (0: the "
               "learner's own L2 penalty about 0)"),
    Option("demonstrate", INT, 0, check=non_negative,
           doc="transitions flown by the demonstrator (turn to the goal, then forward) before learning"),
    Option("evaluate", INT, 0, check=non_negative,
           doc="greedy episodes from perturbed starts after learning: the summary's reached k of n"),
    Option("evaluation_seed", INT, 123, doc="the evaluation episodes' perturbed starts"),
    Option("reward", STR, "progress", check=lambda v, env: None if v in REWARDS else
           f"'{v}' is not a reward (allowed: {', '.join(REWARDS)})",
           doc="progress: PROGRESS_GAIN per metre closed - STEP_COST per tick + GOAL_BONUS on entering the goal "
               "ring; goal: the same without the progress term (the value then peaks at the goal ring)"),
    Option("policy", STR, "learner", check=lambda v, env: None if v in POLICIES else
           f"'{v}' is not a policy (allowed: {', '.join(POLICIES)})",
           doc="learner, or demonstrator: fly the demonstrator throughout (a reference)")),
    targets=lambda v, origin: [Target(*v["start"], v["depth"]), Target(*v["goal"], v["depth"])])


def fit_job(payload: dict[str, Any]) -> dict[str, Any]:
    """Runs in the background process: rebuild the learner from its arrays, fit, return what fit() changed.
    payload: {"arrays": learner.to_arrays(), "prior_centre": [...] or None, "prior_weight": w}."""
    from learning.spgp_prior import fit_with_prior  # here: validating a mission must not import scipy
    from learning.spgp_sarsa import SPGPSarsa

    if payload["prior_centre"] is not None and payload["prior_weight"] > 0:
        hyper, res = fit_with_prior(payload["arrays"], payload["prior_centre"], payload["prior_weight"], FIT_MAX_ITER)
    else:  # the learner's own L2 penalty about 0 (section 5.3.2)
        learner = SPGPSarsa.from_arrays(*payload["arrays"])
        res = learner.fit(max_iter=FIT_MAX_ITER)
        hyper = learner.hyperparameters()
    return {"hyperparameters": hyper, "before": res.objective_before, "after": res.objective_after,
            "iterations": res.iterations}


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
        self.max_steps = int(o["max_steps"])
        self.learning = bool(o["learn"])
        self.epsilon = float(o["epsilon"]) if self.learning else 0.0
        self.jitter = float(o["start_jitter"])
        self.heading_jitter = math.radians(float(o["heading_jitter_deg"]))
        self.fence_margin = float(o["fence_margin"])
        self.demonstrator = o["policy"] == "demonstrator"
        self.rng = np.random.default_rng(int(o["seed"]))
        self.start_rng = np.random.default_rng([int(o["seed"]), START_STREAM])
        self.eval_rng = np.random.default_rng([int(o["evaluation_seed"]), START_STREAM])
        self.actions = [a.strip() for a in o["actions"].split(",")]
        self.feat = Featurizer(state_dim=4, n_actions=len(self.actions), angle_dims=(3,))
        self.layout = o["pseudo_input_layout"]
        m = int(o["pseudo_inputs"])
        if o.get("load"):
            self.learner = SPGPSarsa.load(o["load"])
            if self.learner.dim != self.feat.dim:
                raise ValueError(f"{o['load']}: a learner of {self.learner.dim} features, not the "
                                 f"{self.feat.dim} of the actions {o['actions']}")
        else:
            kern = SEKernel.for_features(self.feat, length_scales=list(o["length_scales"]), signal_std=3.0)
            if self.layout == "corridor":
                Z = self._corridor(m)
            else:  # random, and the demonstration layout's placeholder until the demonstration is flown
                Z = np.stack([self.feat(self._random_state(), int(self.rng.integers(len(self.actions))))
                              for _ in range(m)])
            self.learner = SPGPSarsa(kern, Z, gamma=0.9, noise_std=0.5)
        self.do_fit = bool(o["fit"]) and self.learning
        self.prior_centre = [*self.learner.kernel.log_params.tolist(), self.learner.log_noise]  # the initial guess
        self.prior_weight = float(o["fit_prior_weight"])
        # the phases in order: (name, how many; transitions for the demonstration, episodes for the others)
        self.plan = [(name, n) for name, n in zip(PHASES, (int(o["demonstrate"]) if self.learning else 0,
                                                          int(o["episodes"]), int(o["evaluate"])), strict=True)
                     if n > 0]
        self.phase_index = 0
        self.phase_count = 0  # transitions (demonstration) or episodes (the others) of the current phase so far
        self._fit_t = 0
        self.mode = "reposition"
        self.episode = 0
        self.step_in_episode = 0
        self.episode_started = 0.0
        self.start_pose: PerturbedStart | None = None
        self.prev: tuple[np.ndarray, int, float] | None = None  # (state, action, distance)
        self.results: list[dict[str, Any]] = []
        self._fit: Job | None = None
        self.fits = 0
        self.update_s: list[float] = []  # wall s of each learner update + next greedy choice (the policy update)

    # ------------------------------------------------------------------ helpers
    def _random_state(self) -> np.ndarray:
        n, e = self.start_c + self.rng.uniform(-1, 1, 2) * 6.0 + (self.goal - self.start_c) * self.rng.random()
        return np.array([n, e, self.rng.uniform(-0.3, 0.8), self.rng.uniform(-math.pi, math.pi)])

    def _corridor(self, m: int) -> np.ndarray:
        """The corridor layout: m // n_actions inputs per action (the rest to the first actions), at
        CORRIDOR_HEADINGS_DEG about the goal's bearing and evenly along the start-goal line, surge CORRIDOR_SPEED."""
        n_act = len(self.actions)
        bearing = math.atan2(*(self.goal - self.start_c)[::-1])
        rows = []
        for a in range(n_act):
            k = m // n_act + (1 if a < m % n_act else 0)
            n_pos = max(1, math.ceil(k / len(CORRIDOR_HEADINGS_DEG)))
            for j in range(k):
                frac = (j // len(CORRIDOR_HEADINGS_DEG) + 0.5) / n_pos
                n, e = self.start_c + frac * (self.goal - self.start_c)
                psi = bearing + math.radians(CORRIDOR_HEADINGS_DEG[j % len(CORRIDOR_HEADINGS_DEG)])
                rows.append(self.feat([n, e, CORRIDOR_SPEED, psi], a))
        return np.stack(rows)

    def _seat_on_demonstration(self) -> None:
        """The demonstration layout: Z on m of the demonstration's inputs, the m-subset with the highest evidence
        (5.12) at the current hyperparameters (the dissertation learns Z by maximising (5.12); here over the
        demonstrated inputs only, every subset when there are at most MAX_Z_SUBSETS, else the first m); the
        statistics are then rebuilt from the history."""
        L = self.learner
        if L.t == 0:
            return
        X = L.X[:L.t].copy()
        if len(X) < L.m or math.comb(len(X), L.m) > MAX_Z_SUBSETS:  # counted, not listed: C(60, 30) is ~1.2e17
            Z = X[:L.m]
        else:
            theta = L._pack()
            n_hyp = L.kernel.n_params + 1

            def evidence(idx: tuple[int, ...]) -> float:
                th = theta.copy()
                th[n_hyp:] = X[list(idx)].ravel()
                try:
                    return L.log_marginal_likelihood(th)
                except RuntimeError:  # a subset whose Kmm is not PD (repeated inputs): never chosen
                    return -math.inf

            Z = X[list(max(itertools.combinations(range(len(X)), L.m), key=evidence))]
        if len(Z) < L.m:  # fewer demonstrated inputs than m: the rest stay where they were
            Z = np.concatenate([Z, L.Z[len(Z):]])
        L.set_hyperparameters(Z=Z)
        self._emit("model", {"t": self.ctx.clock.now(), **self.model_record(), "seated_on_demonstration": True,
                             "transitions_at_swap": L.t})

    @staticmethod
    def state_of(obs: Observation) -> np.ndarray:
        return np.array([obs.position[0], obs.position[1], obs.velocity_body[0], obs.yaw])

    def _goal_distance(self, obs: Observation) -> float:
        return float(np.hypot(*(obs.position[:2] - self.goal)))

    def _emit(self, name: str, data: dict) -> None:
        self.ctx.emit(name, data)

    @property
    def phase(self) -> str:
        return self.plan[self.phase_index][0]

    @property
    def learns_now(self) -> bool:
        return self.learning and self.phase != "evaluation"

    # ------------------------------------------------------------------ episodes
    def _begin_reposition(self) -> None:
        self.mode = "reposition"
        rng = self.eval_rng if self.phase == "evaluation" else self.start_rng
        heading_jitter = 0.0 if self.phase == "demonstration" else self.heading_jitter  # it starts facing the goal
        self.start_pose = PerturbedStart.draw(rng, self.start_c, self.goal, self.jitter, heading_jitter, self.depth)

    def start(self, obs: Observation) -> None:
        super().start(obs)
        self._emit("model", {"t": obs.t, "initial": True, **self.model_record()})
        if not self.plan:
            self.done = True
            return
        self._begin_reposition()

    def model_record(self) -> dict[str, Any]:
        """Everything needed to rebuild this learner offline (`murk logs replay`)."""
        L = self.learner
        return {"log_params": L.kernel.log_params.tolist(), "log_noise": L.log_noise, "Z": L.Z.tolist(),
                "groups": list(L.kernel.groups), "gamma": L.gamma, "transitions": L.t,
                "featurizer": {"state_dim": self.feat.state_dim, "n_actions": self.feat.n_actions,
                               "angle_dims": list(self.feat.angle_dims)}, "learn": self.learning}

    def _end_episode(self, obs: Observation, reached: bool, why: str) -> None:
        phase = self.phase
        sp = self.start_pose
        self.results.append({"episode": self.episode, "phase": phase, "reached": reached,
                             "steps": self.step_in_episode, "why": why, "t": obs.t, "t_start": self.episode_started,
                             "start": [sp.target[0], sp.target[1], sp.yaw]})
        self._emit("episode", {"t": obs.t, **self.results[-1], "transitions": self.learner.t})
        self.episode += 1
        self.prev = None
        if phase != "demonstration":
            self.phase_count += 1
        if self.do_fit and phase != "evaluation" and self.learner.t >= 10:
            self._submit_fit()
        if self.phase_count >= self.plan[self.phase_index][1]:
            if phase == "demonstration" and self.layout == "demonstration" and not self.options.get("load"):
                self._seat_on_demonstration()
            self.phase_index += 1
            self.phase_count = 0
        if self.phase_index >= len(self.plan):
            self.done = True
        else:
            self._begin_reposition()

    def _submit_fit(self) -> None:
        if self._fit is not None:
            return
        self._fit = self.ctx.jobs.submit("learn_spgp fit", fit_job, {
            "arrays": self.learner.to_arrays(), "prior_centre": self.prior_centre, "prior_weight": self.prior_weight})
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
        if self.mode == "reposition":
            return self._reposition_tick(obs)
        return self._learning_tick(obs)

    def _reposition_tick(self, obs: Observation) -> Command:
        if self.start_pose.settled(obs, tol_m=0.8):
            self._maybe_swap_fit(obs, fixed_tick=True)  # lockstep waits here: deterministic
            self.mode = "episode"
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
        demo_done = False
        if self.prev is not None:
            s0, a0, d0 = self.prev
            progress = PROGRESS_GAIN * (d0 - dist) if self.options["reward"] == "progress" else 0.0
            r = progress - STEP_COST + (GOAL_BONUS if reached else 0.0)
            learned = self.learns_now
            t_update = time.perf_counter()
            if learned:
                a_next = self._choose(s)
                self.learner.update(Transition(self.feat(s0, a0), r, self.feat(s, a_next), terminal=reached))
            else:
                a_next = self._choose(s)
            update_s = time.perf_counter() - t_update
            if learned:
                self.update_s.append(update_s)
            mean, var = self.learner.predict(self.feat(s0, a0)[None])
            self._emit("step", {"t": obs.t, "episode": self.episode, "phase": self.phase, "state": s0.tolist(),
                                "action": a0, "action_name": self.actions[a0], "reward": r,
                                "next_state": s.tolist(), "next_action": a_next, "learned": learned,
                                "terminal": reached, "value_mean": float(mean[0]), "value_var": float(var[0]),
                                "update_s": update_s})
            if self.phase == "demonstration":
                self.phase_count += 1
                demo_done = self.phase_count >= self.plan[self.phase_index][1]
        else:
            a_next = self._choose(s)
        timeout = self.step_in_episode >= self.max_steps
        if reached or timeout or near_fence or demo_done:
            why = "reached" if reached else "time limit" if timeout else "geofence margin" if near_fence else \
                "demonstration done"
            self._end_episode(obs, reached, why)
            return Command(mode="GUIDED", position=(float(obs.position[0]), float(obs.position[1]), self.depth),
                           manual=NEUTRAL_STICKS)
        self.prev = (s, a_next, dist)
        self.step_in_episode += 1
        return Command(mode="ALT_HOLD", manual=STICKS[self.actions[a_next]],
                       info={"action": self.actions[a_next], "goal_distance": dist})

    def _choose(self, s: np.ndarray) -> int:
        if self.demonstrator or self.phase == "demonstration":
            name = demonstrator_action(s, self.goal)
            return self.actions.index(name if name in self.actions else "forward")
        eps = self.epsilon if self.phase == "learning" else 0.0
        return epsilon_greedy(self.learner, self.feat, s, len(self.actions), eps, self.rng)

    def fence_ok(self, obs: Observation) -> bool:
        return self.ctx.geofence.contains(float(obs.position[0]), float(obs.position[1]), self.fence_margin)

    def markers(self) -> list[Marker]:
        return [Marker("circle", ((float(self.start_c[0]), float(self.start_c[1]), self.depth),), "start ring",
                       self.radius),
                Marker("circle", ((float(self.goal[0]), float(self.goal[1]), self.depth),), "goal ring", self.radius)]

    def summary(self) -> dict[str, Any]:
        learned = [r["reached"] for r in self.results if r["phase"] == "learning"]
        out = {**super().summary(), "episodes": len(learned), "reached": int(sum(learned)),
               "success_rate": float(np.mean(learned)) if learned else 0.0, "transitions": self.learner.t,
               "fits": self.fits, "learn": self.learning}
        demo = [r for r in self.results if r["phase"] == "demonstration"]
        if demo:
            out["demonstration_episodes"] = len(demo)
        evaluated = [r["reached"] for r in self.results if r["phase"] == "evaluation"]
        if evaluated:
            out["evaluation_episodes"] = len(evaluated)
            out["evaluation_reached"] = int(sum(evaluated))
        if self.update_s:
            out["update_ms_mean"] = 1000.0 * float(np.mean(self.update_s))
        return out

    def headline(self) -> str | None:
        """What `murk run` prints at the end: how the greedy policy did from the evaluation's perturbed starts."""
        evaluated = [r["reached"] for r in self.results if r["phase"] == "evaluation"]
        if not evaluated:
            return None
        learned = [r["reached"] for r in self.results if r["phase"] == "learning"]
        after = f" after {len(learned)} learning episodes ({self.learner.t} transitions)" if self.learning else ""
        who = "the demonstrator" if self.demonstrator else "greedy policy"
        return (f"{who}{after}: reached {int(sum(evaluated))} of {len(evaluated)} from perturbed starts "
                f"(evaluation seed {self.options['evaluation_seed']}, judged on the filter's estimate)")

    def close(self) -> None:
        save = self.options.get("save")
        if save and self.learning and self.done:  # only what a finished task learned (`murk run` placed the path)
            os.makedirs(os.path.dirname(save) or ".", exist_ok=True)
            self.learner.save(save)


def demonstrator_action(s: np.ndarray, goal: np.ndarray) -> str:
    """The demonstrator: yaw towards the goal until within DEMO_HEADING_DEG of its bearing, else forward."""
    err = wrap(math.atan2(goal[1] - s[1], goal[0] - s[0]) - s[3])
    if abs(err) <= math.radians(DEMO_HEADING_DEG):
        return "forward"
    return "yaw_right" if err > 0 else "yaw_left"  # NED yaw grows clockwise: a goal to the right needs yaw_right
