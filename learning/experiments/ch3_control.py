"""Control in the presence of uncertainty on the modified CliffWalk (dissertation 3.8.3, Figs. 3.6, 3.7 and 8.3;
appendix 8.1.5): behaviour policies that read the return distributions differently gather the data for one
greedy target policy, learned by quantile regression (QR) or by WGF fitted Q-iteration (Algorithm 2).

Learners (16 atoms each, gamma = 1, episodes of at most 500 steps, rewards clipped to [-10, 10], atoms started
from a standard Gaussian as in 8.1.3):
- `qr`: learning/distributional/wgf.py TabularQR, one quantile step of size alpha per transition;
- `wgf`: TabularWGF, one proximal step (3.11) per transition with the appendix's loss settings (8.1.5 "the same
  loss settings used in the policy evaluation experiment", 8.1.3): the temperature annealed from beta^-1 = 1 to
  0.25 by halving, at most 50 gradient steps unless the loss changes by less than 1e-8, gradient step 0.5 (read
  per particle and divided by 1 + h: ERRATA proposal; a plain per-particle 0.5 sits on the stability limit of
  the h = 1 loss, whose curvature per particle is 2 (1 + h)). The JKO time step h is the step size.
Both bootstrap from a* greedy on the mean at s' (Alg. 2 line 4).

Step sizes (the seed gives none for QR): chosen on the stated grids QR_GRID (alpha) and WGF_GRID (h) by a tuning
sweep of TUNE_TRIALS (QR 5, WGF 3) epsilon-greedy trials per value (seeds apart from the main trials), read at the split
(2, 0) after the last episode: does the learner resolve the two paths' dispersion (the top path's return from
the split is deterministic, the bottom path's has std sqrt(10) x 1e-3 = 3.2e-3)? Resolved: the learned atoms'
std of `up` below half that, and of `right` within a factor 2 of it. Rule: the largest step on the grid that
resolves in most tuning trials; if none does, the step with the smallest value error at the start state (the
rows then say the dispersion was not resolved).

Behaviour policies: epsilon-greedy (0.1), SSD and CVaR_alpha for alpha in 0.05, 0.25, 0.45; SSD and CVaR also
explore with probability 0.1 (uniform action), as epsilon-greedy does. Per episode: steps, undiscounted return,
cliff falls, the route (the row of the last cell in columns 1-10 before the goal: top, middle or bottom), and
the multiple-solution events of Fig. 8.3 at each behaviour decision, read on the learned atoms of the state:
`ties` (two or more actions share the highest mean exactly: the only case where SSD departs from greedy, ERRATA
3.2), `ssd_breaks` (a tie that SSD resolves to a strict subset by dominance (3.5)) and `near_ties` (the two
highest means closer than the bottom path's dispersion, 3.2e-3).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..distributional import policies as P
from ..distributional.wgf import TabularQR, TabularWGF
from ..worlds.cliffwalk import BOTTOM_STD, COLS, GOAL, MAX_STEPS, CliffWalk, index

LEARNERS = ("qr", "wgf")
BEHAVIOURS = ("egreedy", "ssd", "cvar0.05", "cvar0.25", "cvar0.45")
EXPLORE = 0.1
ATOMS = 16
EPISODES, TRIALS = 100, 50  # 3.8.3: 50 trials (the episode count is not printed; Fig. 3.6 reads to ~100)
INIT_STD = 1.0  # atoms start from a standard Gaussian (8.1.3)
WGF_EPS, WGF_EPS_START, WGF_SCALING = 0.25, 1.0, 0.5  # beta^-1 annealed 1 -> 0.25 in halvings (8.1.3)
WGF_GRAD_STEP, WGF_MAX_STEPS, WGF_TOL = 0.5, 50, 1e-8  # 8.1.3 / 8.1.5
QR_GRID = (1.0, 0.1, 0.01, 0.001)  # alpha, return units per quantile step
WGF_GRID = (1.0, 0.3, 0.1)  # h; 1.0 is the appendix's
TUNE_TRIALS = {"qr": 5, "wgf": 3}  # WGF's fewer: the budget (its trials cost ~50x QR's)
TUNE_SEED = 100_000  # tuning seeds start here, apart from the main trials'
SPLIT = index(2, 0)  # up: the deterministic top path; right: the stochastic bottom path
UP, RIGHT = 0, 1
SPLIT_BOTTOM_STD = float(np.sqrt(10) * BOTTOM_STD)  # the bottom path's return std from the split
NEAR_TIE = SPLIT_BOTTOM_STD
ROUTES = ("top", "middle", "bottom")  # route codes 0, 1, 2; -1: the episode did not reach the goal
SWEEP, GRID_SWEEP = "ch3_control", "ch3_control_grid"  # the trial cache's names (figs. 3.6, 3.7, 8.3 share)


@dataclass(frozen=True)
class Protocol:
    episodes: int
    trials: int  # per learner and policy
    wgf_trials: int  # WGF's may be fewer (the budget: its proximal steps cost ~100x a quantile step)
    horizon: int
    tune_trials: dict[str, int]  # per learner
    qr_grid: tuple[float, ...]
    wgf_grid: tuple[float, ...]
    wgf_max_steps: int


FULL = Protocol(EPISODES, TRIALS, TRIALS, MAX_STEPS, TUNE_TRIALS, QR_GRID, WGF_GRID, WGF_MAX_STEPS)
QUICK = Protocol(2, 2, 2, 20, {"qr": 1, "wgf": 1}, (1.0,), (1.0,), 2)


def make_learner(learner: str, step: float, seed: int, n_states: int, n_actions: int, max_steps: int):
    if learner == "qr":
        return TabularQR(n_states, n_actions, ATOMS, gamma=1.0, alpha=step, spread=INIT_STD, seed=seed)
    if learner == "wgf":
        return TabularWGF(n_states, n_actions, ATOMS, gamma=1.0, h=step, eps=WGF_EPS, lr=WGF_GRAD_STEP / (1 + step),
                          max_steps=max_steps, tol=WGF_TOL, spread=INIT_STD, seed=seed, eps_start=WGF_EPS_START,
                          scaling=WGF_SCALING)
    raise ValueError(f"unknown learner {learner!r} (qr or wgf)")


def behave(name: str, Z: np.ndarray, rng: np.random.Generator) -> int:
    if rng.random() < EXPLORE:
        return int(rng.integers(len(Z)))
    if name == "egreedy":
        return P.greedy(Z, rng)
    if name == "ssd":
        return P.ssd(Z, rng)
    if name.startswith("cvar"):
        return P.cvar_policy(Z, rng, alpha=float(name[4:]))
    raise ValueError(f"unknown behaviour policy {name!r}")


def events(Z: np.ndarray) -> tuple[int, int, int]:
    """(tie, ssd_break, near_tie) at one decision: the multiple-solution events of Fig. 8.3 (module docstring)."""
    means = Z.mean(1)
    best = means.max()
    tied = np.flatnonzero(means == best)
    second = np.partition(means, -2)[-2]
    near = int(best - second < NEAR_TIE)
    if len(tied) < 2:
        return 0, 0, near
    dom = P.dominant_set(Z[tied])
    return 1, int(0 < len(dom) < len(tied)), near


def control_trial(job) -> dict:
    """One learner under one behaviour policy for `episodes` episodes: per-episode steps, returns, falls, routes
    and multiple-solution events, and the split's learned atoms at the end."""
    learner, step, policy, episodes, horizon, max_steps, seed = job
    env = CliffWalk("modified", horizon=horizon)
    q = make_learner(learner, step, seed, env.n_states, env.n_actions, max_steps)
    rng = np.random.default_rng([seed, 1])
    out = {k: [] for k in ("steps", "returns", "falls", "route", "ties", "ssd_breaks", "near_ties")}
    grad_steps = 0
    for ep in range(episodes):
        s, _ = env.reset(seed=seed * 1000 + ep)
        env.falls = 0
        total, n, ties, breaks, near, mid_row = 0.0, 0, 0, 0, 0, None
        while True:
            Z = q.atoms(s)
            t, b, nt = events(Z)
            ties, breaks, near = ties + t, breaks + b, near + nt
            a = behave(policy, Z, rng)
            s2, r, done, trunc, _ = env.step(a)
            res = q.update(s, a, r, s2, done)
            grad_steps += res.steps if res is not None else 0
            row, col = divmod(s2, COLS)
            if 1 <= col <= 10 and row < 3:
                mid_row = row
            total += r
            n += 1
            s = s2
            if done or trunc:
                break
        route = mid_row if env.pos == GOAL and mid_row is not None else -1
        for k, v in zip(out, (n, total, env.falls, route, ties, breaks, near), strict=True):
            out[k].append(v)
    Zs = q.atoms(SPLIT)
    return {"learner": learner, "step": step, "policy": policy, "seed": seed, **out,
            "split_up": Zs[UP].tolist(), "split_right": Zs[RIGHT].tolist(),
            "start_value": float(q.atoms(index(3, 0)).mean(1).max()), "grad_steps": grad_steps}


def resolved(r: dict) -> bool:
    """Does the learner resolve the paths' dispersion at the split (module docstring)?"""
    up, right = np.std(r["split_up"]), np.std(r["split_right"])
    return bool(up < 0.5 * SPLIT_BOTTOM_STD and 0.5 * SPLIT_BOTTOM_STD < right < 2.0 * SPLIT_BOTTOM_STD)


START_VALUE = -13.0  # both optimal paths from the start (worlds/cliffwalk.py)


@dataclass
class GridRow:
    learner: str
    step: float
    resolved: int  # tuning trials that resolved the dispersion
    trials: int
    value_error: float  # mean |learned start value - (-13)|
    std_up: float  # median learned std at the split, up (truth 0)
    std_right: float  # ... right (truth SPLIT_BOTTOM_STD)


def choose_step(rows: list[GridRow]) -> tuple[float, bool]:
    """The stated rule: the largest step that resolves in most tuning trials, else the smallest value error.
    Returns (step, resolved)."""
    ok = [g for g in rows if 2 * g.resolved > g.trials]
    if ok:
        return max(g.step for g in ok), True
    return min(rows, key=lambda g: g.value_error).step, False


def run(args, quick: bool, full: bool, trials: int | None = None, wgf_trials: int | None = None):
    """The control trials of Figs. 3.6, 3.7 and 8.3: (results, grid rows, chosen steps, mode, reports). All three
    figures draw the same trials (sweep SWEEP, and the tuning sweep GRID_SWEEP), so the second and third compute
    none."""
    from .sweep import Trial, run_trials

    pr = QUICK if quick else FULL
    n_trials = trials or pr.trials
    n_wgf = min(wgf_trials or (trials or pr.wgf_trials), n_trials)
    grids = {"qr": pr.qr_grid, "wgf": pr.wgf_grid}
    tune = [(lr, st, "egreedy", pr.episodes, pr.horizon, pr.wgf_max_steps, TUNE_SEED + k)
            for lr in LEARNERS for st in grids[lr] for k in range(pr.tune_trials[lr])]
    tres, treport = run_trials(GRID_SWEEP, control_trial, [Trial(j, seed=j[-1]) for j in tune], args.sweep)
    grid_rows, chosen = [], {}
    for lr in LEARNERS:
        rows = []
        for st in grids[lr]:
            rs = [r for r in tres if r["learner"] == lr and r["step"] == st]
            if not rs:
                continue
            rows.append(GridRow(lr, st, sum(resolved(r) for r in rs), len(rs),
                                float(np.mean([abs(r["start_value"] - START_VALUE) for r in rs])),
                                float(np.median([np.std(r["split_up"]) for r in rs])),
                                float(np.median([np.std(r["split_right"]) for r in rs]))))
        grid_rows += rows
        chosen[lr] = choose_step(rows) if rows else (grids[lr][0], False)
    jobs = [(lr, chosen[lr][0], b, pr.episodes, pr.horizon, pr.wgf_max_steps, args.seed + k)
            for lr in LEARNERS for b in BEHAVIOURS for k in range(n_wgf if lr == "wgf" else n_trials)]
    res, report = run_trials(SWEEP, control_trial, [Trial(j, seed=j[-1]) for j in jobs], args.sweep)
    kind = "quick" if quick else "full" if full else "default"
    steps = ", ".join(f"{lr} {chosen[lr][0]:g}" + ("" if chosen[lr][1] else " (dispersion not resolved)")
                      for lr in LEARNERS)
    mode = (f"{kind}, {pr.episodes} episodes, QR {n_trials} / WGF {n_wgf} trials per policy"
            + ("" if quick or n_wgf == TRIALS == n_trials else f" (the seed's {TRIALS})") + f"; steps {steps}")
    return res, grid_rows, chosen, mode, [treport, report]


def ci95(x) -> tuple[np.ndarray, np.ndarray]:
    """Mean and the half-width of the t-based 95% interval over trials (axis 0; 8.1.5: the t-distribution with
    M - 1 degrees of freedom)."""
    from scipy import stats

    x = np.asarray(x, float)
    if not len(x):  # every trial failed (reported by the sweep)
        return np.zeros(0), np.zeros(0)
    if len(x) < 2:
        return x.mean(0), np.zeros(x.shape[1:])
    return x.mean(0), stats.t.ppf(0.975, len(x) - 1) * x.std(0, ddof=1) / np.sqrt(len(x))


def select(res: list[dict], learner: str, policy: str) -> list[dict]:
    return [r for r in res if r["learner"] == learner and r["policy"] == policy]


def grid_table(grid_rows: list[GridRow], chosen: dict) -> str:
    lines = ["| learner | step | resolved (of trials) | start value error | std at split: up / right (truth 0 / "
             f"{SPLIT_BOTTOM_STD:.2g}) | chosen |", "|---|---|---|---|---|---|"]
    for g in grid_rows:
        mark = "yes" if chosen[g.learner][0] == g.step else ""
        lines.append(f"| {g.learner} | {g.step:g} | {g.resolved} / {g.trials} | {g.value_error:.3g} | "
                     f"{g.std_up:.2g} / {g.std_right:.2g} | {mark} |")
    return "\n".join(lines)


def route_fraction(r: dict, route: str, first: int, last: int) -> float:
    """The fraction of episodes first..last (1-based, inclusive) that reached the goal by `route`."""
    codes = np.asarray(r["route"][first - 1:last])
    return float(np.mean(codes == ROUTES.index(route))) if len(codes) else 0.0


def parse_control(name: str, argv: list[str] | None, doc: str):
    """The figure options plus --trials N and --wgf-trials N (the WGF trials per policy, at most --trials)."""
    import argparse

    from .common import parse

    pre = argparse.ArgumentParser(prog=f"murk reproduce {name}", add_help=False)
    pre.add_argument("--trials", type=int, default=None)
    pre.add_argument("--wgf-trials", type=int, default=None)
    extra, rest = pre.parse_known_args(argv)
    for flag, v in (("--trials", extra.trials), ("--wgf-trials", extra.wgf_trials)):
        if v is not None and v < 2:
            pre.error(f"{flag} must be at least 2 (the 95% intervals need two trials)")
    args = parse(name, rest, doc + f"\nAlso: --trials N (per learner and policy; default {TRIALS}), --wgf-trials N "
                 "(WGF's, at most --trials).")
    return args, extra.trials, extra.wgf_trials
