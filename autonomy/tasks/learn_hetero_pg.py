"""`learn_hetero_pg`: dissertation chapter 6 on the vehicle, over MAVLink, at 1 Hz: a policy on the raw USBL fix
improved by model-based policy gradient (Algorithm 9) with a heteroscedastic GP transition model (Algorithm 8).

Observation o = (fix n, fix e, depth, heading, stale): the latest raw USBL fix in the filter frame (its noise grows
with range from the beacon, eq. 6.11 in the simulator), pressure depth, heading, and 1 when no new fix came this
tick (the policy then sees the last fix). Policy (theta = forward gain, yaw gain), on the fix:
    forward = clip(k_f min(d, D_SAT) / D_SAT max(cos e, 0), 0, 1),   yaw = clip(k_y e, -1, 1)
with d the fix's distance to the goal and e the heading error to it; held in ALT_HOLD as MANUAL_CONTROL
(x = 1000 forward, r = 1000 yaw). A batch is N trajectories of T ticks from perturbed starts (GUIDED repositions
between them; a trajectory nearing the geofence is cut, only a hard breach aborts); each trajectory flies theta
plus an exploration perturbation, so the model sees the commands around theta that the gradient will ask about.
Between batches, in a separate process, the model update (Algorithm 8, warm-started, on the batch's transitions,
as the change o' - o: learning/model_based_pg.DeltaModel; a transition spans `stride` ticks, default 5, because
one second of motion, 0.1-1.4 m, is buried in two fixes' noise of 3-7 m, while five seconds of it is not) and one
policy step (Algorithm 10: central finite differences from model rollouts of ticks / stride steps with common
random numbers, a fixed step along the normalised gradient). In lockstep the update is waited for at a fixed tick
(the next batch's first start; TaskContext.jobs decides), so runs are deterministic. A failed update is logged with
its traceback and the next batch flies the policy it had.
The MCAP gets each trajectory, each model's noise map (predicted std of one fix over a grid) and the policy.
Options: learn (false: fly the loaded or initial policy without exploration or updates), load, save.
"""

from __future__ import annotations

import math
import os
import time
from typing import Any

import numpy as np

from learning.angles import wrap
from learning.model_based_pg import DeltaModel, crn_returns
from learning.policy_gradient import PolicyGradient, load_policy, save_policy

from .api import NEUTRAL_STICKS, Command, Marker, Observation, Task
from .jobs import Job
from .perturbed_start import PerturbedStart
from .places import Target
from .registry import BOOL, INT, NUM, NUMBERS, STR, Option, TaskKind, depth, non_negative, one_of, positive, saved_path

D_SAT = 10.0  # m: the forward command saturates this far from the goal
LAST_UPDATE_WAIT_S = 120.0  # wall s the end of the mission waits for the last batch's update
KIND = TaskKind("learn_hetero_pg", "autonomy.tasks.learn_hetero_pg:LearnHeteroPG",
                "a fix-driven policy improved by model-based policy gradient with a heteroscedastic GP model "
                "(dissertation chapter 6)", options=(
    Option("start", NUMBERS, [60.0, 58.0], unit="m", length=2, doc="start centre [n, e]"),
    Option("goal", NUMBERS, [82.0, 78.0], unit="m", length=2, doc="goal [n, e]"),
    Option("depth", NUM, 5.0, unit="m", check=depth),
    Option("batches", INT, 3, check=positive, doc="policy updates + 1"),
    Option("trajectories", INT, 4, check=positive, doc="N per batch"),
    Option("ticks", INT, 60, check=positive, doc="T per trajectory"),
    Option("learn", BOOL, True, doc="false: fly the loaded or initial policy, no exploration or updates"),
    Option("load", STR, doc="a saved policy"),
    Option("save", STR, check=saved_path, doc="where to save the policy when the task finished, under the log "
           "directory"),
    Option("seed", INT, 0),
    Option("start_jitter", NUM, 4.0, unit="m", check=non_negative),
    Option("heading_jitter_deg", NUM, 25.0, unit="deg", check=non_negative),
    Option("fence_margin", NUM, 5.0, unit="m", check=non_negative),
    Option("theta", NUMBERS, [0.15, 0.5], length=2, doc="initial gains (forward, yaw)"),
    Option("explore", NUM, 0.15, check=non_negative, doc="std of each trajectory's gain perturbation"),
    Option("step", NUM, 0.25, check=positive, doc="policy step along the normalised gradient"),
    Option("delta", NUM, 0.1, check=positive, doc="finite-difference half width"),
    Option("samples", INT, 8, check=positive, doc="rollout pairs per gradient"),
    Option("em_iter", INT, 3, check=positive, doc="EM iterations per update"),
    Option("max_fit", INT, 300, check=positive, doc="transitions the model fits at most"),
    Option("model", STR, "hetero", check=one_of("hetero", "homo")),
    Option("stride", INT, 5, check=positive, doc="ticks one model transition spans")),
    targets=lambda v, origin: [Target(*v["start"], v["depth"]), Target(*v["goal"], v["depth"])])


def make_policy(goal: np.ndarray):
    """action(theta, o) -> (forward, yaw) in [-1, 1], from the fix in o (see the module docstring)."""
    gn, ge = float(goal[0]), float(goal[1])

    def action(theta: np.ndarray, o: np.ndarray) -> np.ndarray:
        dn, de = gn - o[0], ge - o[1]
        d = math.hypot(dn, de)
        e = wrap(math.atan2(de, dn) - o[3])
        fwd = min(max(theta[0] * min(d, D_SAT) / D_SAT * max(math.cos(e), 0.0), 0.0), 1.0)
        yaw = min(max(theta[1] * e, -1.0), 1.0)
        return np.array([fwd, yaw])

    return action


def new_model(kind: str, em_iter: int):
    from learning.hetero_gp import EMRule, HeteroscedasticGP, HomoscedasticGP  # here: validating must not import scipy

    # inputs (fix n, fix e, depth, heading, stale, forward, yaw): fix n/e share a length scale. The commands'
    # length scales are held above 0.5 (of their [-1, 1] range): each trajectory flies its own explored gains, and
    # a shorter one let the GP memorise each trajectory's noise by its command and predict nothing between them
    common = {"init_length": 10.0, "init_signal": 2.0, "init_noise": 3.0,
              "min_length": [None, None, None, None, 0.5, 0.5]}
    if kind == "hetero":
        inner = HeteroscedasticGP([0, 0, 1, 2, 3, 4, 5], 5, em=EMRule(tol=0.05, max_iter=em_iter), **common)
    elif kind == "homo":
        inner = HomoscedasticGP([0, 0, 1, 2, 3, 4, 5], 5, **common)
    else:
        raise ValueError("model must be hetero or homo")
    return DeltaModel(inner, 5, (3,))


def update_job(payload: dict[str, Any]) -> dict[str, Any]:
    """Runs in the update process: Algorithm 8 on the batch, then one Algorithm 10 step from model rollouts."""
    t0 = time.perf_counter()
    model, X, Y = payload["model"], payload["X"], payload["Y"]
    rng = np.random.default_rng(payload["seed"])
    if len(X) > payload["max_fit"]:
        keep = np.sort(rng.choice(len(X), payload["max_fit"], replace=False))
        X, Y = X[keep], Y[keep]
    diagnostics = model.fit(X, Y)
    fit_s = time.perf_counter() - t0
    goal = np.asarray(payload["goal"], float)
    action = make_policy(goal)
    starts = payload["starts"]
    pg = PolicyGradient(payload["theta"], step=payload["step"], delta=payload["delta"], samples=payload["samples"],
                        normalize=True)
    pg.updates = payload["updates"]

    def returns(thetas, r):
        idx = r.integers(len(starts), size=len(thetas) // 2)
        o0 = starts[np.concatenate([idx, idx])]
        return crn_returns(model, action, thetas, o0, payload["ticks"], goal, [0, 1], r, latent=True)

    est = pg.update(returns, rng)
    gn, ge = np.meshgrid(payload["grid_n"], payload["grid_e"], indexing="ij")
    q = np.zeros((gn.size, 7))
    q[:, 0], q[:, 1], q[:, 2] = gn.ravel(), ge.ravel(), payload["depth"]
    # the model's transition noise holds two fixes' noise: one fix has half its variance
    std = model.noise_std(q)[:, :2].mean(1) / math.sqrt(2.0)
    return {"model": model, "theta": pg.theta, "updates": pg.updates, "grad": est.grad, "stderr": est.stderr,
            "fit_s": fit_s, "total_s": time.perf_counter() - t0, "noise_std": std.reshape(gn.shape),
            "em_iterations": diagnostics.em_iterations, "clamps": diagnostics.clamps}


class LearnHeteroPG(Task):
    kind = "learn_hetero_pg"

    def __init__(self, options: dict[str, Any], ctx):
        super().__init__(options, ctx)
        o = options
        self.start_c = np.array(o["start"], dtype=float)
        self.goal = np.array(o["goal"], dtype=float)
        self.depth = float(o["depth"])
        self.batches = int(o["batches"])
        self.n_traj = int(o["trajectories"])
        self.ticks = int(o["ticks"])
        self.learning = bool(o["learn"])
        self.jitter = float(o["start_jitter"])
        self.heading_jitter = math.radians(float(o["heading_jitter_deg"]))
        self.fence_margin = float(o["fence_margin"])
        self.explore = float(o["explore"]) if self.learning else 0.0
        self.cfg = {"step": float(o["step"]), "delta": float(o["delta"]), "samples": int(o["samples"]),
                    "em_iter": int(o["em_iter"]), "max_fit": int(o["max_fit"])}
        self.rng = np.random.default_rng(int(o["seed"]))
        self.action = make_policy(self.goal)
        if o.get("load"):
            self.pg = load_policy(o["load"])
        else:
            self.pg = PolicyGradient(np.array(o["theta"], dtype=float), step=self.cfg["step"],
                                     delta=self.cfg["delta"], samples=self.cfg["samples"], normalize=True)
        if len(self.pg.theta) != 2 or not np.all(np.isfinite(self.pg.theta)):
            raise ValueError("theta must be two finite gains (forward, yaw)")
        self.model = new_model(str(o["model"]), int(o["em_iter"]))
        self.batch = 0
        self.traj = 0  # within the batch
        self.phase = "reposition"
        self.start_pose: PerturbedStart | None = None
        self.theta_k = self.pg.theta.copy()
        self.seq_o: list[np.ndarray] = []  # this trajectory's observations and actions, tick by tick
        self.seq_a: list[np.ndarray] = []
        self.stride = int(o["stride"])
        if not 1 <= self.stride <= self.ticks:
            raise ValueError("stride must be between 1 and ticks")
        self.X: list[np.ndarray] = []
        self.Y: list[np.ndarray] = []
        self.starts: list[np.ndarray] = []
        self.traj_fixes: list[list[float]] = []
        self.step_in_traj = 0
        self.traj_started = 0.0
        self.results: list[dict[str, Any]] = []
        self.updates: list[dict[str, Any]] = []
        self._update: Job | None = None
        self._last_fix: tuple[float, float] | None = None

    # ------------------------------------------------------------------ observation and policy
    def observe(self, obs: Observation) -> np.ndarray:
        """o = (fix n, fix e, depth, heading, stale); before any fix, the filter's position, stale."""
        if obs.usbl is not None:
            self._last_fix = (float(obs.usbl.ned[0]), float(obs.usbl.ned[1]))
        stale = obs.usbl is None or obs.usbl.stale
        n, e = self._last_fix if self._last_fix is not None else (float(obs.position[0]), float(obs.position[1]))
        depth = float(obs.depth) if obs.depth is not None else float(obs.position[2])
        return np.array([n, e, depth, wrap(float(obs.yaw)), 1.0 if stale else 0.0])

    def _emit(self, name: str, data: dict) -> None:
        self.ctx.emit(name, data)

    def start(self, obs: Observation) -> None:
        super().start(obs)
        self._emit("policy", {"t": obs.t, "batch": 0, "theta": self.pg.theta.tolist(), "initial": True,
                              "learn": self.learning})
        self._begin_reposition()

    # ------------------------------------------------------------------ trajectories
    def _begin_reposition(self) -> None:
        self.phase = "reposition"
        self.start_pose = PerturbedStart.draw(self.rng, self.start_c, self.goal, self.jitter, self.heading_jitter,
                                              self.depth)
        self.theta_k = self.pg.theta + (self.rng.normal(0.0, self.explore, 2) if self.explore > 0 else 0.0)

    def tick(self, obs: Observation) -> Command:
        if self.phase == "reposition":
            return self._reposition_tick(obs)
        return self._trajectory_tick(obs)

    def _reposition_tick(self, obs: Observation) -> Command:
        hold = self.start_pose.command()
        if self.traj == 0 and self._update is not None:  # a batch starts only with its policy
            if not self.ctx.jobs.ready(self._update, fixed_tick=True):  # lockstep: waited for here
                return hold
            self._swap(obs, self.ctx.jobs.result(self._update))
        if not self.start_pose.settled(obs, tol_m=1.0):
            return hold
        self.phase = "trajectory"
        self.traj_started = obs.t
        self.step_in_traj = 0
        self.seq_o, self.seq_a = [], []
        self.traj_fixes = []
        return self._trajectory_tick(obs)

    def _trajectory_tick(self, obs: Observation) -> Command:
        o = self.observe(obs)
        if not self.seq_o:
            self.starts.append(o)
        self.seq_o.append(o)
        self.traj_fixes.append([float(o[0]), float(o[1]), float(o[4])])
        near_fence = not self.ctx.geofence.contains(float(obs.position[0]), float(obs.position[1]),
                                                    self.fence_margin)
        if self.step_in_traj >= self.ticks or near_fence:
            self._end_trajectory(obs, "geofence margin" if near_fence else "ticks")
            return Command(mode="GUIDED", position=(float(obs.position[0]), float(obs.position[1]), self.depth),
                           manual=NEUTRAL_STICKS)
        a = self.action(self.theta_k, o)
        self.seq_a.append(a)
        self.step_in_traj += 1
        return Command(mode="ALT_HOLD", manual=(int(round(1000 * a[0])), 0, 500, int(round(1000 * a[1]))),
                       info={"forward": float(a[0]), "yaw": float(a[1]), "stale": bool(o[4])})

    def _end_trajectory(self, obs: Observation, why: str) -> None:
        fixes = np.array(self.traj_fixes)
        d = np.hypot(fixes[:, 0] - self.goal[0], fixes[:, 1] - self.goal[1])
        rec = {"t": obs.t, "t_start": self.traj_started, "batch": self.batch, "trajectory": self.traj,
               "theta": self.theta_k.tolist(), "ticks": self.step_in_traj, "why": why,
               "fix_return": float(-0.1 * (d[1:] ** 2).sum()), "fixes": fixes.tolist()}
        self.results.append(rec)
        self._emit("trajectory", rec)
        k = self.stride  # the model's transition: (o_t, a_t) -> o_{t+k}
        for t in range(len(self.seq_o) - k):
            self.X.append(np.concatenate([self.seq_o[t], self.seq_a[t]]))
            self.Y.append(self.seq_o[t + k])
        self.traj += 1
        if self.traj >= self.n_traj:
            self.traj = 0
            self.batch += 1
            if self.learning and self.X:
                self._submit()
            if self.batch >= self.batches:
                self.done = True
                return
        self._begin_reposition()

    # ------------------------------------------------------------------ the update process
    def _submit(self) -> None:
        span = np.linspace(-30.0, 30.0, 13)
        c = (self.start_c + self.goal) / 2
        payload = {"model": self.model, "X": np.array(self.X), "Y": np.array(self.Y), "starts": np.array(self.starts),
                   "theta": self.pg.theta.copy(), "updates": self.pg.updates, "goal": self.goal.tolist(),
                   "ticks": self.ticks // self.stride, "seed": int(self.rng.integers(1 << 31)), "depth": self.depth,
                   "grid_n": c[0] + span, "grid_e": c[1] + span, **self.cfg}
        self.X, self.Y, self.starts = [], [], []  # Algorithm 9 (ERRATA): each update fits its own batch
        self._update = self.ctx.jobs.submit(f"learn_hetero_pg update {self.batch}", update_job, payload)

    def _swap(self, obs: Observation, result) -> None:
        """Take a batch's update; a failed one (logged with its traceback) leaves policy and model as they were."""
        self._update = None
        if not result.ok:
            self._emit("policy", {"t": obs.t, "batch": self.batch, "error": result.error})
            return
        res = result.value
        before = self.pg.theta.copy()
        self.model = res["model"]
        self.pg.theta, self.pg.updates = np.asarray(res["theta"], float), int(res["updates"])
        rec = {"t": obs.t, "batch": self.batch, "theta_before": before.tolist(), "theta": self.pg.theta.tolist(),
               "grad": np.asarray(res["grad"]).tolist(), "stderr": np.asarray(res["stderr"]).tolist(),
               "fit_s": res["fit_s"], "update_s": res["total_s"], "em_iterations": res["em_iterations"],
               "clamps": res["clamps"]}
        self.updates.append(rec)
        self._emit("policy", rec)
        self._emit("noise_map", {"t": obs.t, "batch": self.batch, "std": np.asarray(res["noise_std"]).tolist(),
                                 "center": ((self.start_c + self.goal) / 2).tolist(), "span_m": 30.0})

    # ------------------------------------------------------------------ the end
    def markers(self) -> list[Marker]:
        return [Marker("circle", ((float(self.start_c[0]), float(self.start_c[1]), self.depth),), "perturbed starts",
                       self.jitter),
                Marker("point", ((float(self.goal[0]), float(self.goal[1]), self.depth),), "goal")]

    def summary(self) -> dict[str, Any]:
        return {**super().summary(), "trajectories": len(self.results), "updates": len(self.updates),
                "theta": self.pg.theta.tolist(), "learn": self.learning}

    def close(self) -> None:
        if self._update is not None and self.learning:  # the last batch's update: keep what it learned
            res = self.ctx.jobs.result(self._update, timeout=LAST_UPDATE_WAIT_S)
            if res.ok:
                self.pg.theta, self.pg.updates = np.asarray(res.value["theta"], float), int(res.value["updates"])
            else:  # logged with its traceback; the previous policy is kept
                self._emit("policy", {"error": res.error})
            self._update = None
        save = self.options.get("save")
        if save and self.learning and self.done:  # only what a finished task learned (`murk run` placed the path)
            os.makedirs(os.path.dirname(save) or ".", exist_ok=True)
            save_policy(save, self.pg)
