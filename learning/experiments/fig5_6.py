"""Fig. 5.6: learning curves (mean +- one std over trials of the total reward per episode) of GP-Sarsa, SPGP-Sarsa
and low-rank GP-Sarsa on Mountain Car, the ASV and the AUV, as 5.5.3 prints the experiment: 100 episodes,
epsilon-greedy with epsilon = 0.1, the per-world m and nu of ERRATA, pseudo inputs drawn uniformly within each
world's declared state bounds. The trials, learners and set-up are ch5_control.py's; the tests and verdicts
ch5_stats.py's (Welch's t at 95% on per-trial means of the last tenth of the episodes).

Exact GP-Sarsa learns until its factor fills EXACT_MEMORY_CAP (8 GB: 44,700 Mountain Car transitions), or the
`--exact-cap` transitions a run names (its cost per step grows as t^2: see the row), and acts on its last posterior
from then on; the table says where it stopped. `--ablations N` adds N trials of three SPGP-Sarsa variants: the
first version's pseudo inputs (a reset state plus N(0, 10^2) noise, outside the data), refits of every
hyperparameter (Algorithm 7's Theta: kernel, noise and Z) instead of Z alone, and no refits.
"""

from __future__ import annotations

import sys

import numpy as np

from . import ch5_stats as S
from .ch5_control import ALGOS, EXACT_MEMORY_CAP, WORLDS, arm, run
from .common import Claim, finish, parse

DEFAULT_TRIALS, FULL_TRIALS = 5, 10
LABELS = {"gp_sarsa": "GP-Sarsa (exact)", "spgp_sarsa": "SPGP-Sarsa", "lowrank": "low-rank GP-Sarsa"}
ABLATIONS = {  # arm name: (what it changes, arm() keywords)
    "spgp_wide": ("pseudo inputs outside the data (the first version's draw)", {"pseudo": "wide"}),
    "spgp_refit_all": ("refits kernel, noise and Z (Alg. 7's Theta)", {"refit": "all"}),
    "spgp_no_refit": ("no refits (Z and kernel as drawn)", {"refit": "none"}),
}


def arm_name(r: dict) -> str:
    if r["algo"] != "spgp_sarsa":
        return r["algo"]
    if r["pseudo"] == "wide":
        return "spgp_wide"
    return {"z": "spgp_sarsa", "all": "spgp_refit_all", "none": "spgp_no_refit"}[r.get("refit", "z")]


def main(argv: list[str] | None = None) -> list[Claim]:
    import argparse

    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--episodes", type=int, default=None)
    pre.add_argument("--trials", type=int, default=None)
    pre.add_argument("--worlds", default=None, help="comma-separated subset of the worlds")
    pre.add_argument("--arms", default=None, help="comma-separated subset of the learners")
    pre.add_argument("--exact-cap", type=int, default=None)
    pre.add_argument("--ablations", type=int, default=0)
    extra, rest = pre.parse_known_args(argv)
    args = parse("fig5_6", rest, __doc__ + "\nAlso: --episodes N, --trials N (in any mode), --worlds W,W (a subset "
                                           "of mountain_car,asv,auv; default all), --arms A,A (a subset of "
                                           "gp_sarsa,spgp_sarsa,lowrank: only the rows of those), --exact-cap T (exact "
                                           "GP-Sarsa stops learning at T transitions; default: its 8 GB), "
                                           "--ablations N (N trials of each SPGP-Sarsa ablation; default 0).",
                 full=f"the dissertation's protocol: 100 episodes x {FULL_TRIALS} trials (the default runs "
                      f"{DEFAULT_TRIALS} trials)")
    if args.quick:
        worlds, episodes, trials, steps = ["mountain_car"], extra.episodes or 3, extra.trials or 1, 60
    else:
        worlds, episodes, steps = pick(extra.worlds, list(WORLDS), "--worlds"), extra.episodes or 100, None
        trials = extra.trials or (FULL_TRIALS if args.full else DEFAULT_TRIALS)
    seeds = [args.seed + k for k in range(trials)]
    algos = pick(extra.arms, ALGOS, "--arms")
    jobs = [arm(w, a, s, episodes, exact_cap=extra.exact_cap, max_steps=steps) for w in worlds for a in algos
            for s in seeds]
    n_abl = 0 if args.quick else extra.ablations
    jobs += [arm(w, "spgp_sarsa", args.seed + k, episodes, max_steps=steps, **kw) for w in worlds
             for _, kw in ABLATIONS.values() for k in range(n_abl)]
    res, report = run(args, jobs)
    cap = f"exact cap {extra.exact_cap} transitions" if extra.exact_cap else f"exact cap {EXACT_MEMORY_CAP / 1e9:g} GB"
    mode = (f"{'quick' if args.quick else 'full' if args.full else 'default'}, {episodes} episodes x {trials} "
            f"trials, {cap}" + (f", arms {', '.join(algos)} only" if extra.arms else ""))
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(worlds), figsize=(5 * len(worlds), 3.8), squeeze=False)
    rows, claims = [], []
    width = max(1, episodes // 10)
    for ax, w in zip(axes[0], worlds, strict=True):
        R, trials_of = {}, {}
        for name in (*ALGOS, *ABLATIONS):
            mine = [r for r in res if r["world"] == w and arm_name(r) == name]
            if mine:
                trials_of[name] = mine
                R[name] = np.array([r["returns"] for r in mine])
        for name, ret in R.items():
            mean, std = ret.mean(0), ret.std(0)
            ablation = name in ABLATIONS
            ax.plot(mean, ls="--" if ablation else "-", lw=0.8 if ablation else 1.5,
                    label=LABELS.get(name, name.replace("spgp_", "SPGP: ")))
            if not ablation:
                ax.fill_between(np.arange(len(mean)), mean - std, mean + std, alpha=0.2)
            rows += [[w, name, ep, float(mean[ep]), float(std[ep]), len(ret)] for ep in range(len(mean))]
        ax.set_title(w)
        ax.set_xlabel("episode")
        ax.legend(fontsize=7)
        if not all(a in R for a in algos):  # every trial of an arm failed (reported by the sweep)
            continue
        curves = np.array([R[a].mean(0) for a in algos])
        margin = S.EQUIVALENCE_FRACTION * float(curves.max() - curves.min())
        last = {a: S.window_means(R[a], episodes - width, episodes) for a in R}
        claims += world_claims(w, R, last, trials_of, margin, width, episodes, mode)
        if {"gp_sarsa", "spgp_sarsa"} <= set(R):
            capped = stopped_early(trials_of["gp_sarsa"], episodes - width)
            claims += [ablation_claim(w, name, last, trials_of, margin, capped) for name in ABLATIONS if name in R]
    axes[0][0].set_ylabel("total reward per episode")
    return finish("fig5_6", args.out, fig, ["world", "arm", "episode", "mean_return", "std_return", "trials"], rows,
                  claims, [report])


def pick(text: str | None, choices, option: str) -> list[str]:
    """The names an option such as --worlds W,W gives (all of `choices` without it), in the order of `choices`."""
    if text is None:
        return list(choices)
    names = [w.strip() for w in text.split(",") if w.strip()]
    unknown = [w for w in names if w not in choices]
    if unknown or not names:
        print(f"{option}: {', '.join(unknown) or 'none given'}; choose from {', '.join(choices)}", file=sys.stderr)
        raise SystemExit(2)  # a bad option, as argparse exits
    return [w for w in choices if w in names]


def stopped_early(trials: list[dict], episode: int) -> bool:
    """Did exact GP-Sarsa stop learning before `episode` in some trial?"""
    return any(r["stopped_episode"] is not None and r["stopped_episode"] < episode for r in trials)


def exact_stop_text(trials: list[dict]) -> str:
    stops = [r for r in trials if r["stopped_at"] is not None]
    if not stops:
        return f"exact learned throughout (at most {max(r['transitions'] for r in trials)} transitions)"
    eps = sorted(r["stopped_episode"] for r in stops)
    return (f"exact stopped learning at t={stops[0]['stopped_at']} in {len(stops)} of {len(trials)} trials (episode "
            f"{eps[0]}-{eps[-1]})")


def effective_m_text(trials: list[dict], m: int) -> str:
    med = {k: int(np.median([r[k] for r in trials])) for k in ("effective_m_start", "effective_m_end",
                                                              "effective_m_wide")}
    return (f"pseudo inputs within reach of the data (median, of {m}): {med['effective_m_start']} at the start, "
            f"{med['effective_m_end']} at the end; the first version's draw: {med['effective_m_wide']}")


def world_claims(w: str, R: dict, last: dict, trials_of: dict, margin: float, width: int, episodes: int,
                 mode: str) -> list[Claim]:
    """The three claims of Fig. 5.6 and its text for one world: those whose learners are among the arms run (the
    first needs exact and SPGP-Sarsa, the other two all three)."""
    window = f"per-trial mean of the last {width} episodes"
    out: list[Claim] = []
    if not {"gp_sarsa", "spgp_sarsa"} <= set(R):
        return out
    sp_ex = S.welch(last["spgp_sarsa"], last["gp_sarsa"])
    verdict = S.as_well_as(sp_ex, margin)
    lagging = [a for a in ("spgp_sarsa", "gp_sarsa") if S.higher(S.still_improving(R[a], width)) == S.HOLDS]
    capped = stopped_early(trials_of["gp_sarsa"], episodes - width)
    if verdict != S.DOES_NOT_HOLD and (lagging or capped):
        verdict = S.NOT_CONVERGED  # a learner short of its asymptote: still improving, or exact out of room
    means = ", ".join(f"{a} {last[a].mean():.1f} +- {last[a].std():.1f}" for a in ALGOS if a in R)
    out.append(Claim(f"{w}: \"In each case, SPGP-Sarsa performs as well as GP-Sarsa\" (Fig. 5.6; 5.5.3: \"the same "
                 f"asymptotic performance\")",
                 f"{window}: {means}; SPGP - exact {sp_ex.text()}; equivalence margin +-{margin:.1f} (TOST 5%); "
                 f"{exact_stop_text(trials_of['gp_sarsa'])}; {effective_m_text(trials_of['spgp_sarsa'], WORLDS[w].m)}"
                 + (f"; still improving over the last {width} episodes: {', '.join(lagging)}" if lagging else ""),
                 verdict == S.HOLDS, mode, verdict))
    if "lowrank" not in R:
        return out
    lr_sp, lr_ex = S.welch(last["lowrank"], last["spgp_sarsa"]), S.welch(last["lowrank"], last["gp_sarsa"])
    below = [S.higher(S.welch(last[a], last["lowrank"])) for a in ("spgp_sarsa", "gp_sarsa")]
    verdict = (S.HOLDS if below == [S.HOLDS, S.HOLDS] else S.DOES_NOT_HOLD if S.DOES_NOT_HOLD in below
               else S.NOT_SEPARATED)
    if capped and below[0] != S.DOES_NOT_HOLD and below[1] != S.HOLDS:
        verdict = S.NOT_CONVERGED  # what keeps it from holding is an exact learner that ran out of room
    dictionary = int(np.median([r["dictionary"] for r in trials_of["lowrank"]]))
    out.append(Claim(f"{w}: \"Low Rank Sarsa is the least optimal\" (Fig. 5.6; 5.5.3: SPGP-Sarsa \"outperforms the "
                     f"alternative sparse approximation\")",
                     f"{window}: low-rank - SPGP {lr_sp.text()}; low-rank - exact {lr_ex.text()}; low-rank "
                     f"dictionary (median) {dictionary}", verdict == S.HOLDS, mode, verdict))
    half = episodes // 2
    late = {a: S.welch(S.window_means(R[a], episodes - width, episodes), S.window_means(R[a], half - width, half))
            for a in ALGOS}
    improving = [a for a in ALGOS if S.higher(late[a]) == S.HOLDS]
    equivalent = all(S.as_well_as(late[a], margin) == S.HOLDS or late[a].separated for a in ALGOS)
    verdict = S.DOES_NOT_HOLD if improving else S.HOLDS if equivalent else S.NOT_SEPARATED
    out.append(Claim(f"{w}: \"All the algorithms converge ... in around fifty episodes\" (5.5.3, Fig. 5.6)",
                     f"episodes {episodes - width + 1}-{episodes} minus {half - width + 1}-{half}, per trial: "
                     + "; ".join(f"{a} {late[a].text()}" for a in ALGOS)
                     + f"; margin +-{margin:.1f}" + (f"; still improving: {', '.join(improving)}" if improving else ""),
                     verdict == S.HOLDS, mode, verdict))
    return out


def ablation_claim(w: str, name: str, last: dict, trials_of: dict, margin: float, capped: bool) -> Claim:
    what, _ = ABLATIONS[name]
    c, vs_protocol = S.welch(last[name], last["gp_sarsa"]), S.welch(last[name], last["spgp_sarsa"])
    verdict = S.as_well_as(c, margin)
    if capped and verdict != S.DOES_NOT_HOLD:
        verdict = S.NOT_CONVERGED
    n = len(trials_of[name])
    return Claim(f"{w}, ablation: SPGP-Sarsa with {what} performs as well as GP-Sarsa",
                 f"last episodes {last[name].mean():.1f} +- {last[name].std():.1f}; - exact {c.text()}; - SPGP-Sarsa "
                 f"as protocol {vs_protocol.text()}; {effective_m_text(trials_of[name], WORLDS[w].m)}",
                 verdict == S.HOLDS, f"ablation, {n} trials", verdict)


if __name__ == "__main__":
    main()
