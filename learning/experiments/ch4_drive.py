"""What fig4_4, fig4_5, fig4_7 and fig4_8 share: the settings fig4_4 picked, the trial counts, the one sweep
(`ch4_drive`, so a trial two figures need is computed once), and the readings of a trial (learning/experiments/
ch4_trials.py): the split's convergence against the goal-terminated return distribution, the true-positive rates,
the branch the target policy takes, the evaluation steps.

Convergence at the split (the seed's 117, our vertex 5), issue 18's test: the mean of each action's atoms within
5% of -2.9701; the left path's (the crosswalk) atom std within 25% of the std of the true distribution's tau_i
quantiles (0.289 for 4 atoms, 0.336 for 32); the forward path's atom std below a tenth of that. Branch-choice and
TPR rows count only the trials where both branches pass, and say "not converged" when fewer than half do.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from .ch4_trials import config, drive_trial

SWEEP = "ch4_drive"
MIN_STEPS = 8  # start -> split -> goal: 4 + 4 steps
CONVERGED_SHARE = 0.5  # rows built on the split's atoms need at least this share of converged trials
MEAN_TOL, STD_TOL, DIRAC_FRACTION = 0.05, 0.25, 0.1
FULL_SEEDS = 50  # 4.3.1: "averaged over fifty seeds"
DEFAULT_SEEDS = 3

# fig4_4's picks (docs/results/chapter4.md): (learner, atoms) -> (alpha, init, halving interval in steps); the
# linear picks from its cells at steps 0.25-32 (no linear cell converges: the forward branch's atoms never collapse)
SETTINGS = {("tabular", 4): (4.0, 0.0, 10_000), ("tabular", 32): (2.0, 0.0, 20_000),
            ("linear", 4): (4.0, 0.0, 10_000), ("linear", 32): (16.0, 0.0, 10_000)}


LEARNERS = ("linear", "tabular")


def add_learners(ap) -> None:
    """--learners: which learners' trials to run (the linear one on the lidar costs minutes a trial; the quick
    mode runs the tabular one only)."""
    ap.add_argument("--learners", choices=("both", "tabular", "linear"), default="both",
                    help="run the linear (lidar) trials, the tabular (oracle-state) ones, or both (default)")


def learners_for(args) -> tuple[str, ...]:
    if args.quick:
        return ("tabular",)
    return LEARNERS if args.learners == "both" else (args.learners,)


def not_run(args, learner: str) -> str:
    return f"not run in this mode (--learners {'tabular' if args.quick else args.learners}): no {learner} trials"


def chosen(learner: str, policy: str, atoms: int, seed: int, crosswalk: str = "base", steps: int = 100_000) -> dict:
    alpha, init, halve = SETTINGS[(learner, atoms)]
    return config(learner, policy, atoms, alpha, init, halve, seed, crosswalk, steps)


def run_configs(name: str, configs: list[dict], sweep_opts) -> tuple[list[dict], object]:
    from .sweep import Trial, run_trials

    res, report = run_trials(SWEEP, drive_trial, [Trial(c, seed=c["seed"]) for c in configs], sweep_opts)
    by_key = {_key(c): r for c, r in zip(_done(configs, res, report), res, strict=True)}
    return [dict(cfg=c, **by_key[_key(c)]) for c in configs if _key(c) in by_key], report


def _key(c: dict) -> tuple:
    return tuple(sorted(c.items()))


def _done(configs, res, report):
    failed = {(f.seed, _key(f.config)) for f in report.failures}
    return [c for c in configs if (c["seed"], _key(c)) not in failed]


@lru_cache(maxsize=1)
def _town():
    from ..worlds.road_network import RoadNetwork

    return RoadNetwork(0, observing=False)


@lru_cache(maxsize=1)
def truth_mean() -> float:
    """The split's goal-terminated expected return, both actions (value iteration): -2.9701."""
    net = _town()
    return float(net.value_iteration()[net.split, 0])


@lru_cache(maxsize=4)
def truth_std(atoms: int) -> float:
    net = _town()
    return float(net.true_quantiles(net.split, 0, atoms).std())


def split_reading(r: dict) -> dict:
    """The split's atoms against the truth: means, stds, and whether each branch passes."""
    Z = np.array(r["atoms"])
    n = Z.shape[1]
    v = truth_mean()
    ref = truth_std(n)
    mean, std = Z.mean(1), Z.std(1)
    means_ok = bool(np.all(np.abs(mean - v) <= MEAN_TOL * abs(v)))
    left_ok = means_ok and abs(std[0] - ref) <= STD_TOL * ref
    forward_ok = means_ok and std[1] < DIRAC_FRACTION * ref
    # how far from passing: the largest of each check's error over its tolerance (<= 1 passes every check)
    distance = float(max(np.abs(mean - v).max() / (MEAN_TOL * abs(v)), abs(std[0] - ref) / (STD_TOL * ref),
                         std[1] / (DIRAC_FRACTION * ref)))
    return {"mean": mean, "std": std, "ref": ref, "left_ok": left_ok, "forward_ok": forward_ok,
            "converged": left_ok and forward_ok, "distance": distance}


def final_eval(r: dict) -> tuple[float, int, bool, int]:
    step, ret, steps, goal, branch = r["evals"][-1]
    return ret, steps, goal, branch


def seeds_for(args) -> int:
    from .common import mode_name

    return {"quick": 1, "default": DEFAULT_SEEDS, "full": FULL_SEEDS}[mode_name(args)]


def steps_for(args) -> int:
    return 300 if args.quick else 100_000


def tpr_subsamples(tprs: np.ndarray, rng: np.random.Generator, samples: int = 20, k: int = 5) -> np.ndarray:
    """4.3.3: twenty samples, each the mean TPR per atom of five evaluations drawn without replacement from the
    population (here: the trials): (samples, atoms). With fewer than k trials, each sample is all of them."""
    k = min(k, len(tprs))
    return np.array([tprs[rng.choice(len(tprs), k, replace=False)].mean(0) for _ in range(samples)])


def mode_line(args, seeds: int, extra: str = "") -> str:
    from .common import mode_name

    return f"{mode_name(args)}, {seeds} seeds x {steps_for(args):,} steps{extra}"


def convergence_summary(rs: list[dict]) -> tuple[int, int, str]:
    readings = [split_reading(r) for r in rs]
    ok = sum(x["converged"] for x in readings)
    mean = np.mean([x["mean"] for x in readings], 0)
    std = np.mean([x["std"] for x in readings], 0)
    text = (f"split atoms (mean over trials): mean left {mean[0]:.3f} / forward {mean[1]:.3f} (truth -2.970), "
            f"std left {std[0]:.3f} (truth {readings[0]['ref']:.3f}) / forward {std[1]:.3f} (truth 0); "
            f"{ok} of {len(rs)} trials converged at both branches")
    return ok, len(rs), text


# ---------------------------------------------------------------------- verdicts
def equal_verdict(a: list[float], b: list[float]) -> tuple[str, str]:
    """An equality claim: holds when every value is the same; else not separated unless Mann-Whitney (two-sided)
    separates them at p < 0.05 (does not hold)."""
    from scipy.stats import mannwhitneyu

    if np.allclose(a, a[0]) and np.allclose(b, a[0]):
        return "holds", "every trial the same value"
    p = float(mannwhitneyu(a, b, alternative="two-sided").pvalue)
    return ("does not hold" if p < 0.05 else "not separated"), f"Mann-Whitney U two-sided p = {p:.3f}"


def share_verdict(k: int, n: int, below: bool, p0: float = 0.5) -> tuple[str, str]:
    """A claim that a share is below (or above) p0: binomial test."""
    from scipy.stats import binomtest

    if n == 0:
        return "not converged", "no trials"
    p = float(binomtest(k, n, p0, alternative="less" if below else "greater").pvalue)
    q = float(binomtest(k, n, p0, alternative="greater" if below else "less").pvalue)
    verdict = "holds" if p < 0.05 else "does not hold" if q < 0.05 else "not separated"
    return verdict, f"binomial test vs {p0}: {k}/{n}, one-sided p = {p:.3f}"


def less_verdict(a: list[float], b: list[float]) -> tuple[str, str]:
    """A claim that a is below b: Mann-Whitney U one-sided."""
    from scipy.stats import mannwhitneyu

    if len(a) == 0 or len(b) == 0:
        return "not converged", "no trials"
    if np.allclose(a, a[0]) and np.allclose(b, a[0]):
        return "not separated", "every trial the same value"
    p = float(mannwhitneyu(a, b, alternative="less").pvalue)
    q = float(mannwhitneyu(a, b, alternative="greater").pvalue)
    return ("holds" if p < 0.05 else "does not hold" if q < 0.05 else "not separated"), \
        f"Mann-Whitney U one-sided p = {p:.3f}"


def converged_only(rs: list[dict]) -> tuple[list[dict], bool]:
    """The trials converged at both branches, and whether they are enough for a row (CONVERGED_SHARE)."""
    ok = [r for r in rs if split_reading(r)["converged"]]
    return ok, bool(rs) and len(ok) >= CONVERGED_SHARE * len(rs)


# ---------------------------------------------------------------------- fig4_7 / fig4_8
def draw_tpr(name: str, atoms: int, by: dict, rng: np.random.Generator):
    """fig4_7 / fig4_8: box plots of the SSD true-positive rate per atom (twenty subsamples of five trials, 4.3.3),
    the linear learner left and the tabular one right; a learner without trials says so in its panel."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    number = name.removeprefix("fig").replace("_", ".")
    fig.suptitle(f"Fig. {number}: SSD true-positive rates at the split, {atoms} atoms", fontsize=10)
    for ax, lr in zip(axes, ("linear", "tabular"), strict=True):
        rs = by[(lr, "base")]
        ax.set_xlabel("atom index j")
        ax.set_ylabel("true-positive rate of (3.5) at j")
        ax.yaxis.set_tick_params(labelleft=True)
        if rs:
            ax.boxplot(tpr_subsamples(np.array([r["tpr"] for r in rs]), rng), positions=range(1, atoms + 1),
                       widths=0.6)
            ax.set_title(f"{lr}, {atoms} atoms ({len(rs)} trial{'s' * (len(rs) != 1)})", fontsize=9)
        else:
            ax.set_title(f"{lr}, {atoms} atoms: no trials in this mode", fontsize=9)
        ticks = range(1, atoms + 1, 1 if atoms <= 8 else 4)  # labelled again: boxplot's labels are by position
        ax.set_xlim(0.5, atoms + 0.5)
        ax.set_xticks(ticks, [str(j) for j in ticks])
    axes[0].set_ylim(-0.05, 1.05)
    return fig


def tpr_figure(name: str, atoms: int, argv, doc: str, reduced: bool):
    from .common import Claim, finish, parse

    args = parse(name, argv, doc, full=f"fifty seeds per learner as printed (the default: {DEFAULT_SEEDS})",
                 extra=add_learners)
    seeds, steps, learners = seeds_for(args), steps_for(args), learners_for(args)
    variants = ("base", "reduced") if reduced else ("base",)
    configs = [chosen(lr, "ssd", atoms, args.seed + s, cw, steps) for cw in variants for lr in learners
               for s in range(seeds)]
    res, report = run_configs(name, configs, args.sweep)
    rows, claims, mode = [], [], mode_line(args, seeds)
    by = {(lr, cw): [r for r in res if r["cfg"]["learner"] == lr and r["cfg"]["crosswalk"] == cw]
          for lr in ("linear", "tabular") for cw in variants}
    fig = draw_tpr(name, atoms, by, np.random.default_rng(args.seed))
    for lr in ("linear", "tabular"):
        if not by[(lr, "base")]:
            continue
        for cw in variants:
            Tc = np.array([r["tpr"] for r in by[(lr, cw)]])
            if len(Tc):
                rows += [[lr, cw, j + 1, float(v)] for j, v in enumerate(Tc.mean(0))]
    conv = {k: converged_only(v) for k, v in by.items()}
    summary = {k: convergence_summary(v)[2] for k, v in by.items() if v}
    lin_ok, tab_ok = conv[("linear", "base")][1], conv[("tabular", "base")][1]
    lin_T = np.array([r["tpr"] for r in conv[("linear", "base")][0]])
    tab_T = np.array([r["tpr"] for r in conv[("tabular", "base")][0]])
    if atoms == 4:
        said_lin = "Fig. 4.7: 'The function approximation learner (left) is unable to correctly classify SSD'"
        said_tab = ("Fig. 4.7: 'The tabular learner (right) has a nearly perfect classification rate, except for "
                    "its most positive sample, which correctly classifies SSD in only half of the trials'")
    else:
        said_lin = "4.3.3 / Fig. 4.8: 'the function approximation learner is never able to correctly classify SSD'"
        said_tab = ("Fig. 4.8: 'The tabular agent shows that accuracy is biased toward the support points (i.e. "
                    "atoms) that are sampled most often'")
    if "linear" not in learners:
        claims.append(Claim(said_lin, not_run(args, "linear"), False, mode, test="-", verdict="not run"))
    elif lin_ok:
        v, t = share_verdict(int(round(lin_T[:, :-1].mean() * len(lin_T))), len(lin_T), below=True)
        claims.append(Claim(said_lin, f"linear mean TPR over j < n {lin_T[:, :-1].mean():.2f}", v == "holds", mode,
                            test=t, verdict=v))
    else:
        claims.append(Claim(said_lin, "not counted: " + summary.get(("linear", "base"), "no trials"), False, mode,
                            test="the convergence test (ch4_drive)", verdict="not converged"))
    if tab_ok:
        inner, last = tab_T[:, :-1].mean(), tab_T[:, -1]
        if atoms == 4:
            k = int(last.sum())
            from scipy.stats import binomtest

            p_half = float(binomtest(k, len(last), 0.5).pvalue)
            holds = inner >= 0.9 and p_half >= 0.05
            claims.append(Claim(said_tab, f"tabular TPR j < n {inner:.2f}; at j = n (the mean) {last.mean():.2f} "
                                          f"({k}/{len(last)})", holds, mode,
                                test=f"TPR j<n >= 0.9 and binomial test of j = n vs 0.5: p = {p_half:.3f}",
                                verdict="holds" if holds else "does not hold"))
        else:
            per_j = tab_T.mean(0)
            claims.append(Claim(said_tab, "tabular TPR by j: " + ", ".join(f"{v:.2f}" for v in per_j[::4]) +
                                f" (every 4th j); mean {per_j.mean():.2f}", bool(per_j.min() < 0.9), mode,
                                test="descriptive: is accuracy uneven over j (min TPR < 0.9)?",
                                verdict="holds" if per_j.min() < 0.9 else "does not hold"))
    else:
        claims.append(Claim(said_tab, "not counted: " + summary.get(("tabular", "base"), "no trials"), False, mode,
                            test="the convergence test (ch4_drive)", verdict="not converged"))
    said_cmp = "4.3.3: the linear learner's true-positive rate is lower than the tabular baseline's"
    if len(learners) < 2:
        claims.append(Claim(said_cmp, not_run(args, "linear" if "linear" not in learners else "tabular"), False,
                            mode, test="-", verdict="not run"))
    elif lin_ok and tab_ok:
        v, t = less_verdict(lin_T.mean(1).tolist(), tab_T.mean(1).tolist())
        claims.append(Claim(said_cmp, f"mean TPR linear {lin_T.mean():.2f}, tabular {tab_T.mean():.2f}",
                            v == "holds", mode, test=t, verdict=v))
    else:
        claims.append(Claim(said_cmp, f"converged trials: linear {len(lin_T)}/{len(by[('linear', 'base')])}, "
                                      f"tabular {len(tab_T)}/{len(by[('tabular', 'base')])}", False, mode,
                            test="counted only when both learners' split atoms converge", verdict="not converged"))
    perf = {lr: [final_eval(r)[1] for r in by[(lr, "base")]] for lr in learners}
    if atoms == 32 or not reduced:
        ok = all(s == MIN_STEPS for v in perf.values() for s in v) and all(perf.values())
        claims.append(Claim("Fig. 4.8: 'both representations are learning a useful policy that achieves the minimum "
                            "number of time steps'" if atoms == 32 else
                            "4.3.3: each learner finds a useful policy (minimum steps)",
                            "final evaluation in 8 steps: " + ", ".join(
                                f"{lr} {sum(s == MIN_STEPS for s in v)}/{len(v)}" for lr, v in perf.items())
                            + ("" if len(learners) == 2 else f" (the {learners[0]} learner only: "
                               f"{not_run(args, 'linear' if 'linear' not in learners else 'tabular')})"),
                            ok, mode, test="every final evaluation reaches a goal in the minimum 8 steps",
                            verdict="holds" if ok else "does not hold"))
    if reduced:
        for lr in ("tabular", "linear"):
            if lr not in learners:
                claims.append(Claim("4.3.3: 'Even in this simplified setting, the function approximation learner "
                                    "was unable to make correct SSD classifications'", not_run(args, lr), False,
                                    mode, test="-", verdict="not run"))
                continue
            base_c, red_c = conv[(lr, "base")], conv[(lr, "reduced")]
            said = (f"4.3.3: with the crosswalk on one direction of traffic only, 'these results were unchanged "
                    f"from Figure 4.7' ({lr})") if lr == "tabular" else (
                "4.3.3: 'Even in this simplified setting, the function approximation learner was unable to make "
                "correct SSD classifications'")
            if base_c[1] and red_c[1]:
                a = [float(np.mean(r["tpr"])) for r in base_c[0]]
                b = [float(np.mean(r["tpr"])) for r in red_c[0]]
                if lr == "tabular":
                    v, t = equal_verdict(a, b)
                else:
                    v, t = share_verdict(int(round(np.mean(b) * len(b))), len(b), below=True)
                claims.append(Claim(said, f"mean TPR base {np.mean(a):.2f}, reduced {np.mean(b):.2f}",
                                    v == "holds", mode, test=t, verdict=v))
            else:
                claims.append(Claim(said, "not counted: " + summary.get((lr, "reduced"), "no trials"), False, mode,
                                    test="the convergence test (ch4_drive)", verdict="not converged"))
    for k, text in summary.items():
        rows.append([k[0], k[1], "summary", text])
    return finish(name, args.out, fig, ["learner", "crosswalk", "j", "tpr"], rows, claims, [report])
