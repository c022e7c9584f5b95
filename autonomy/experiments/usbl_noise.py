"""The learned USBL noise in the navigation filter, measured: one lockstep survey on the simulator whose
USBL is the linear vendor model (`SIM_USBL_MODEL 1`: sigma = sqrt(0.1^2 + (0.01 r)^2) m), flown three times with the
filter assuming (a) eq. 6.11 with its default constants (mis-configured: 1.0 m at the beacon, 1.4 m at 60 m), (b)
the true linear model, (c) `usbl_model: learned` (autonomy/usbl_noise.py: the heteroscedastic GP on fix
residuals, constant_sigma until its first fit). Per run: the filter's horizontal RMSE against truth and its mean
NEES (2 degrees of freedom: 2 is consistent, below is under-confident, above over-confident), over the survey
(after the first task starts), and the learned model's last curve. The survey is flown at SURVEY_SPEED_M_S.

    python -m autonomy.experiments.usbl_noise [--out DIR] [--seed S] [--quick]

Writes DIR/usbl_noise.csv and prints the markdown table docs/results/vehicle.md quotes.
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
import time

import numpy as np

SURVEY = [[60, 0], [60, 15], [5, 15], [5, 30], [60, 30]]  # n, e (m); the beacon is at the origin
QUICK_SURVEY = [[25, 0], [25, 10]]
SURVEY_SPEED_M_S = 0.5  # WP_SPD: a USBL survey's pace (the simulator's default is ArduSub's WPNAV_SPEED, 5 m/s,
# which flies this survey in 90 s: ~90 fix pairs, one fit, nothing to learn the far ranges from)
MODELS = {"mis-configured (eq. 6.11 defaults)": "{usbl_model: eq6_11}",
          "true (linear, the simulator's constants)": "{usbl_model: linear, floor: 0.1, k: 0.01}",
          "learned (heteroscedastic GP)": "{usbl_model: learned, experimental_learned: true}"}
MISSION = """name: usbl_{tag}
safety: {{geofence: {{radius: 150}}, max_depth: 20, max_duration: 3000}}
params: {{SIM_USBL_MODEL: 1, WP_SPD: {speed}}}
estimator: {estimator}
finish: hold
tasks:
  - {{kind: goto, n: 3, e: 0, depth: 3, tolerance: 1.5, timeout: 120}}
  - {{kind: survey, waypoints: {waypoints}, depth: 3, tolerance: 2.0, via: guided, timeout: 2500}}
"""


def horizontal_errors(log) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(error (n, 2) estimate - truth, covariance (n, 2, 2), vehicle time (n,)) over the tasks, at estimate times
    with truth."""
    events = log.messages("/mission/events")
    t_task = next(t for t, d in events if d["event"] == "task_start")
    truth = log.messages("/nav/truth")
    tt = np.array([t for t, _ in truth])
    tp = np.array([[d["pose"]["position"]["y"], d["pose"]["position"]["x"]] for _, d in truth])  # ENU -> n, e
    errs, covs, times = [], [], []
    for t, d in log.messages("/nav/estimate"):
        if t < t_task:
            continue
        j = int(np.clip(np.searchsorted(tt, t), 1, len(tt) - 1))
        j = j if abs(tt[j] - t) < abs(tt[j - 1] - t) else j - 1
        if abs(tt[j] - t) > 0.15:
            continue
        x = d["murk"]["state_ned"]
        P = np.array(d["murk"]["covariance"]).reshape(9, 9)
        errs.append([x[0] - tp[j, 0], x[1] - tp[j, 1]])
        covs.append(P[:2, :2])
        times.append(t)
    return np.array(errs), np.array(covs), np.array(times)


def fly(tag: str, estimator: str, waypoints, seed: int, folder: str) -> dict:
    from autonomy.logs.read import open_log
    from autonomy.run import RunOptions, run_mission

    path = os.path.join(folder, f"usbl_{tag}.yaml")
    with open(path, "w") as fh:
        fh.write(MISSION.format(tag=tag, estimator=estimator, waypoints=waypoints, speed=SURVEY_SPEED_M_S))
    t0 = time.perf_counter()
    res = run_mission(RunOptions(mission=path, lockstep=True, log_dir=os.path.join(folder, tag), seed=seed,
                                 quiet=True), out=lambda s: None)
    wall = time.perf_counter() - t0
    if res.code != 0:
        raise RuntimeError(f"usbl_{tag}: {res.outcome}")
    log = open_log(res.log)
    e, P, t = horizontal_errors(log)
    nees = np.array([ei @ np.linalg.solve(Pi, ei) for ei, Pi in zip(e, P, strict=True)])
    curves = log.messages("/estimator/usbl_noise")
    return {"rmse_m": float(math.sqrt(np.mean((e ** 2).sum(1)))), "nees": float(nees.mean()),
            "samples": len(e), "wall_s": wall, "fits": len(curves),
            "curve": curves[-1][1] if curves else None, "first_fit_t": curves[0][0] if curves else None,
            "t": t, "sq_err": (e ** 2).sum(1), "nees_each": nees, "log": res.log}


def after(r: dict, t0: float) -> tuple[float, float, int]:
    """(RMSE, mean NEES, samples) of one run over its estimates at vehicle time >= t0."""
    keep = r["t"] >= t0
    return float(math.sqrt(r["sq_err"][keep].mean())), float(r["nees_each"][keep].mean()), int(keep.sum())


def main(argv: list[str] | None = None) -> list[dict]:
    ap = argparse.ArgumentParser(prog="python -m autonomy.experiments.usbl_noise", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=".")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true", help="a short survey (25 m out)")
    args = ap.parse_args(argv)
    waypoints = QUICK_SURVEY if args.quick else SURVEY
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        for k, (name, estimator) in enumerate(MODELS.items()):
            r = fly(f"m{k}", estimator, waypoints, args.seed, folder)
            rows.append({"model": name, **r})
            print(f"{name}: RMSE {r['rmse_m']:.3f} m, NEES {r['nees']:.2f} ({r['samples']} samples, "
                  f"{r['fits']} fits, {r['wall_s']:.0f} s wall)", flush=True)
    os.makedirs(args.out, exist_ok=True)
    from learning.experiments.common import write_csv

    # the learned model's first fit: before it the filter runs on constant_sigma, the same for every model after
    t_fit = rows[-1]["first_fit_t"]
    late = [after(r, t_fit) if t_fit is not None else (math.nan, math.nan, 0) for r in rows]
    write_csv(os.path.join(args.out, "usbl_noise.csv"),
              ["model", "rmse_m", "nees", "samples", "fits", "rmse_after_first_fit_m", "nees_after_first_fit",
               "samples_after_first_fit"],
              [[r["model"], f"{r['rmse_m']:.4f}", f"{r['nees']:.3f}", r["samples"], r["fits"], f"{a:.4f}",
                f"{b:.3f}", c] for r, (a, b, c) in zip(rows, late, strict=True)])
    since = f"{t_fit:.0f}" if t_fit is not None else "-"
    print(f"| filter's USBL model | horizontal RMSE (m) | mean NEES (2 = consistent) | RMSE from t = {since} s (the "
          "learned model's first fit) | NEES from then | samples (from then) | fits |")
    print("|---|---|---|---|---|---|---|")
    for r, (a, b, c) in zip(rows, late, strict=True):
        print(f"| {r['model']} | {r['rmse_m']:.3f} | {r['nees']:.2f} | {a:.3f} | {b:.2f} | {r['samples']} ({c}) "
              f"| {r['fits']} |")
    learned = rows[-1]["curve"]
    if learned:
        truth = [math.sqrt(0.01 + (0.01 * r) ** 2) for r in learned["ranges_m"]]
        pts = zip(learned["ranges_m"], learned["sigma_m"], truth, strict=True)
        print("learned sigma (m) at slant range: " + ", ".join(f"{r:g} m: {s:.2f} (true {t:.2f})" for r, s, t in pts)
              + f"; last fit on {learned['pairs']} pairs")
    return rows


if __name__ == "__main__":
    main()
