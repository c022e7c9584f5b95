"""`murk logs plot`: PNG figures of a run. Each plot function draws on a matplotlib Axes and returns the data it
drew (so a test can compare it with an independent reading of the log).

top view (truth, estimate with 2-sigma covariance ellipses, USBL fixes, the autopilot's DVL dead reckoning),
depth over time, estimator error over time, a learning curve per task that logged `/learning/<task>/step`, and
for learn_spgp the value mean and std maps over the plane with the pseudo inputs (the learner rebuilt from the log).
"""

from __future__ import annotations

import math
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Circle, Ellipse  # noqa: E402

from ..geodesy import Origin  # noqa: E402
from .read import RunLog  # noqa: E402
from .summary import estimator_errors, learning_topics  # noqa: E402

ELLIPSE_EVERY_S = 10.0
FENCE_LABEL = "geofence"
LABEL_GAP = 0.04  # of the axes' width: task-start labels closer than this share one label ("2-4 goto, hold, ...")
LABEL_KINDS = 3  # kinds named in a shared label (the rest as "...")
FAINT = 0.2  # alpha of the episodes a learning run's top view does not highlight
HIGHLIGHT_COLOURS = ("tab:red", "darkviolet", "k")  # the first, a middle and the last episode (rings are green)


def _episodes(log: RunLog) -> list[dict]:
    """The episodes of the first task that logged them (t_start, t, episode, phase, reached), in order."""
    for task, topics in learning_topics(log).items():
        if f"/learning/{task}/episode" in topics:
            return [d for _, d in log.messages(f"/learning/{task}/episode") if "t_start" in d and "t" in d]
    return []


def _highlighted(episodes: list[dict]) -> list[dict]:
    """The first, a middle and the last learning episode (of every episode where none is a learning one; fewer
    when there are fewer): what learning changed."""
    learning = [e for e in episodes if e.get("phase", "learning") == "learning"] or episodes
    picks = sorted({0, len(learning) // 2, len(learning) - 1}) if learning else []
    return [learning[i] for i in picks]


def _shown(artist, ax) -> bool:
    """Whether a labelled artist has anything inside the axes' view (a legend lists only what is drawn)."""
    from matplotlib.collections import Collection
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    (x0, x1), (y0, y1) = sorted(ax.get_xlim()), sorted(ax.get_ylim())
    if isinstance(artist, Line2D):
        x, y = np.asarray(artist.get_xdata(), float), np.asarray(artist.get_ydata(), float)
        inside = (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)
        return bool(inside.any())
    if isinstance(artist, Patch):
        box = artist.get_window_extent()
        return bool(box.overlaps(ax.bbox)) and box.width > 0
    if isinstance(artist, Collection):
        return len(artist.get_offsets()) > 0
    return True


def drawn_legend(ax, **kw) -> None:
    """A legend of the labelled artists that show inside the view; none when nothing labelled does."""
    handles, labels = ax.get_legend_handles_labels()
    kept = [(h, lab) for h, lab in zip(handles, labels, strict=True) if _shown(h, ax)]
    if kept:
        ax.legend(*zip(*kept, strict=True), **kw)


def _origin(log: RunLog) -> Origin | None:
    for topic in log.topics:
        if topic.endswith("/GPS_GLOBAL_ORIGIN"):
            _, d = log.messages(topic)[0]
            return Origin(d["latitude"] / 1e7, d["longitude"] / 1e7, d["altitude"] / 1000.0)
    return None


def _ne(msgs) -> np.ndarray:
    """ENU Foxglove poses -> N, E columns."""
    return np.array([[d["pose"]["position"]["y"], d["pose"]["position"]["x"]] for _, d in msgs]).reshape(-1, 2)


def plan_markers(log: RunLog, ax) -> tuple[int, np.ndarray]:
    """The mission's plan (/mission/plan): the geofence, waypoints and legs, goal and start rings, labelled by
    task; returns how many markers were drawn and their points (n, e) (the fence's not among them)."""
    plans = log.messages("/mission/plan")
    if not plans:
        return 0, np.zeros((0, 2))
    plan = plans[0][1]
    drawn, points = 0, []
    if plan["geofence"]:
        fence = np.array(plan["geofence"])
        ax.plot(fence[:, 1], fence[:, 0], "-", color="tab:red", lw=1, alpha=0.7, label=FENCE_LABEL)
        drawn += 1
    labelled: set[str] = set()
    for task in plan["tasks"]:
        for m in task["markers"]:
            pts = np.array(m["points"], dtype=float).reshape(-1, 3)
            name = {"path": "planned legs", "circle": "rings", "point": "targets"}[m["shape"]]
            label = None if name in labelled else name
            labelled.add(name)
            if m["shape"] == "path":
                ax.plot(pts[:, 1], pts[:, 0], "o-", color="tab:purple", ms=4, lw=1, alpha=0.8, label=label)
            elif m["shape"] == "circle":
                ax.add_patch(Circle((pts[0, 1], pts[0, 0]), m["radius"], fill=False, color="tab:green", lw=1.5,
                                    label=label))
            else:
                ax.plot(pts[:, 1], pts[:, 0], "x", color="tab:purple", ms=9, mew=2, label=label)
            ax.annotate(f"{task['index'] + 1} {m['label']}", (pts[0, 1], pts[0, 0]), fontsize=7,
                        textcoords="offset points", xytext=(4, 4))
            drawn += 1
            points += [p[:2] for p in pts] + ([[pts[0, 0] + m["radius"], pts[0, 1] + m["radius"]],
                                               [pts[0, 0] - m["radius"], pts[0, 1] - m["radius"]]]
                                              if m["shape"] == "circle" else [])
    return drawn, np.array(points).reshape(-1, 2)


def _frame_view(ax, *tracks: np.ndarray, margin: float = 0.15, least_m: float = 10.0) -> None:
    """Axes limits around what was flown and planned (a fence far outside is clipped, not zoomed out to)."""
    pts = np.concatenate([t for t in tracks if len(t)]) if any(len(t) for t in tracks) else np.zeros((1, 2))
    lo, hi = pts.min(0), pts.max(0)
    half = max((hi - lo).max() * (0.5 + margin), least_m / 2)
    mid = (lo + hi) / 2
    ax.set_xlim(mid[1] - half, mid[1] + half)
    ax.set_ylim(mid[0] - half, mid[0] + half)


def task_boundaries(log: RunLog, ax) -> list[str]:
    """Each task's start as a vertical line on a plot against vehicle time, labelled with its number and kind;
    starts closer than LABEL_GAP of the axes' width share one label ("2-4 goto, hold, survey"). Returns the
    labels."""
    starts = [(d["t"], d["detail"].get("index", 0), d["detail"].get("kind", "")) for _, d in
              log.messages("/mission/events") if d["event"] == "task_start"]
    if not starts:
        return []
    x0, x1 = ax.get_xlim()
    gap = LABEL_GAP * (x1 - x0 if x1 > x0 else 1.0)
    groups: list[list[tuple]] = []
    for start in starts:
        ax.axvline(start[0], color="0.5", lw=0.8, ls=":")
        if groups and start[0] - groups[-1][0][0] < gap:
            groups[-1].append(start)
        else:
            groups.append([start])
    labels = []
    for group in groups:
        first, last = group[0][1] + 1, group[-1][1] + 1
        kinds = [k for _, _, k in group]
        named = ", ".join(kinds[:LABEL_KINDS]) + (", ..." if len(kinds) > LABEL_KINDS else "")
        labels.append(f"{first} {named}" if len(group) == 1 else f"{first}-{last} {named}")
        ax.annotate(labels[-1], (group[0][0], 1.0), xycoords=("data", "axes fraction"), fontsize=7, rotation=90,
                    va="top", ha="right")
    return labels


def top_view(log: RunLog, ax) -> dict[str, np.ndarray]:
    truth, est = _ne(log.messages("/nav/truth")), _ne(log.messages("/nav/estimate"))
    markers, planned = plan_markers(log, ax)
    origin = _origin(log)
    usbl = np.array([origin.to_ne(d["latitude"], d["longitude"]) for _, d in log.messages("/sensors/usbl")]
                    ).reshape(-1, 2) if origin else np.zeros((0, 2))
    dr = np.array([[d["x"], d["y"]] for _, d in log.messages("/mavlink/1/1/LOCAL_POSITION_NED")]).reshape(-1, 2)
    episodes = _episodes(log)
    shown = _highlighted(episodes)
    faint = FAINT if episodes else 1.0  # a learning run: every episode faint, three of them highlighted
    ax.plot(usbl[:, 1], usbl[:, 0], ".", ms=3, color="0.6", alpha=faint, label="USBL fixes")
    ax.plot(dr[:, 1], dr[:, 0], "-", color="tab:orange", lw=1, alpha=faint, label="DVL dead reckoning (autopilot)")
    ax.plot(truth[:, 1], truth[:, 0], "-", color="k", lw=1.5 if not episodes else 0.8, alpha=faint,
            label="truth" if not episodes else f"truth, all {len(episodes)} episodes")
    ax.plot(est[:, 1], est[:, 0], "--", color="tab:blue", lw=1.2, alpha=faint, label="estimate")
    tt = np.array([t for t, _ in log.messages("/nav/truth")])
    for ep, colour in zip(shown, HIGHLIGHT_COLOURS, strict=False):
        sel = (tt >= ep["t_start"]) & (tt <= ep["t"])
        ax.plot(truth[sel, 1], truth[sel, 0], "-", color=colour, lw=2.0,
                label=f"episode {ep['episode'] + 1} ({ep.get('phase', 'learning')}): "
                      f"{'reached' if ep.get('reached') else 'not reached'}")
    ellipses = []
    last = -math.inf
    for t, d in log.messages("/nav/estimate"):
        if t - last < ELLIPSE_EVERY_S:
            continue
        if episodes and not any(ep["t_start"] <= t <= ep["t"] for ep in shown):
            continue  # a learning run: the ellipses of the highlighted episodes only
        last = t
        P = np.array(d["murk"]["covariance"]).reshape(9, 9)[:2, :2]
        vals, vecs = np.linalg.eigh(P)
        angle = math.degrees(math.atan2(vecs[0, 1], vecs[1, 1]))  # in the (E, N) plane
        n, e = d["murk"]["state_ned"][:2]
        w, h = 4 * math.sqrt(max(vals[1], 0)), 4 * math.sqrt(max(vals[0], 0))
        ax.add_patch(Ellipse((e, n), w, h, angle=angle, fill=False, color="tab:blue", alpha=0.6))
        ellipses.append((n, e, *vals))
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_aspect("equal", adjustable="box")
    _frame_view(ax, truth, est, planned)
    drawn_legend(ax, loc="best", fontsize=8)
    off = markers and log.messages("/mission/plan")[0][1]["geofence"] and not _fence_shown(ax)
    if episodes:
        numbers = [str(ep["episode"] + 1) for ep in shown]
        title = (f"top view: episodes {', '.join(numbers[:-1])} and {numbers[-1]} of {len(episodes)} highlighted"
                 if len(numbers) > 1 else f"top view: episode {numbers[0]} of {len(episodes)} highlighted")
        title += f"\n2-sigma ellipses every {ELLIPSE_EVERY_S:g} s in them"
    else:
        title = f"top view: 2-sigma ellipses every {ELLIPSE_EVERY_S:g} s"
    ax.set_title(title + ("\n(the geofence lies beyond the axes)" if off else ""))
    return {"truth": truth, "estimate": est, "usbl": usbl, "dead_reckoning": dr, "ellipses": np.array(ellipses),
            "markers": np.array(markers)}


def _fence_shown(ax) -> bool:
    return any(_shown(line, ax) for line in ax.get_lines() if line.get_label() == FENCE_LABEL)


def depth_plot(log: RunLog, ax) -> dict[str, np.ndarray]:
    truth = np.array([[t, -d["pose"]["position"]["z"]] for t, d in log.messages("/nav/truth")
                      if d.get("depth_known", True)]).reshape(-1, 2)  # SITL's SIMSTATE has no depth
    est = np.array([[t, -d["pose"]["position"]["z"]] for t, d in log.messages("/nav/estimate")]).reshape(-1, 2)
    ax.plot(truth[:, 0], truth[:, 1], "k-", label="truth")
    ax.plot(est[:, 0], est[:, 1], "--", color="tab:blue", label="estimate")
    ax.invert_yaxis()
    task_boundaries(log, ax)
    ax.set_xlabel("vehicle time [s]")
    ax.set_ylabel("depth [m] (positive down)")
    ax.set_title("depth (dotted: each task's start, numbered from 1)")
    drawn_legend(ax, fontsize=8)
    return {"truth": truth, "estimate": est}


def error_plot(log: RunLog, ax) -> dict[str, np.ndarray]:
    t, err = estimator_errors(log)
    std = np.array([[tt, d["murk"]["position_std"]] for tt, d in log.messages("/nav/estimate")]).reshape(-1, 2)
    ax.plot(t, err, "-", color="tab:red", label="|estimate - truth| (horizontal)")
    ax.plot(std[:, 0], 2 * std[:, 1], ":", color="tab:blue", label="2-sigma (filter)")
    task_boundaries(log, ax)
    ax.set_xlabel("vehicle time [s]")
    ax.set_ylabel("horizontal error [m]")
    ax.set_title("estimator error against truth")
    drawn_legend(ax, fontsize=8)
    return {"t": t, "error": err, "std": std}


def learning_curve(log: RunLog, task: str, ax) -> dict[str, np.ndarray]:
    """Cumulative reward over the task's steps; for a trajectory learner (learn_hetero_pg), each trajectory's
    return on the fixes it saw."""
    steps = log.messages(f"/learning/{task}/step")
    if not steps and f"/learning/{task}/trajectory" in log.counts:
        tr = log.messages(f"/learning/{task}/trajectory")
        ret = np.array([[i, d["fix_return"], d["batch"]] for i, (_, d) in enumerate(tr)]).reshape(-1, 3)
        dots = ax.scatter(ret[:, 0], ret[:, 1], c=ret[:, 2], cmap="viridis")
        ax.figure.colorbar(dots, ax=ax, label="batch")
        ax.set_xlabel("trajectory")
        ax.set_ylabel("return on the fixes")
        ax.set_title(f"{task}: trajectory returns")
        return {"reward": ret}
    reward = np.array([[t, d.get("reward", float("nan"))] for t, d in steps]).reshape(-1, 2)
    ax.plot(reward[:, 0], np.cumsum(np.nan_to_num(reward[:, 1])), "-")
    ax.set_xlabel("vehicle time [s]")
    ax.set_ylabel("cumulative reward")
    ax.set_title(f"{task}: learning curve")
    return {"reward": reward}


def episode_curve(log: RunLog, task: str, ax) -> dict[str, np.ndarray]:
    """Per episode: its return (sum of rewards) and whether it ended at the goal, coloured by phase
    (demonstration, learning, evaluation), with the learning episodes' running success rate."""
    steps = log.messages(f"/learning/{task}/step")
    episodes = [d for _, d in log.messages(f"/learning/{task}/episode")]
    ret: dict[int, float] = {}
    for _, d in steps:
        ret[d["episode"]] = ret.get(d["episode"], 0.0) + float(d.get("reward") or 0.0)
    rows = np.array([[d["episode"], ret.get(d["episode"], 0.0), float(d["reached"])] for d in episodes]).reshape(-1, 3)
    phases = [d.get("phase", "learning") for d in episodes]
    for phase, colour in (("demonstration", "goldenrod"), ("learning", "tab:blue"), ("evaluation", "tab:green")):
        sel = np.array([p == phase for p in phases], dtype=bool)
        if sel.any():
            ax.plot(rows[sel, 0], rows[sel, 1], "o-", color=colour, ms=4,
                    label=f"{phase}: reached {int(rows[sel, 2].sum())} of {int(sel.sum())}")
    ax.set_xlabel("episode")
    ax.set_ylabel("return (sum of rewards)")
    ax.set_title(f"{task}: learning curve")
    drawn_legend(ax, fontsize=8)
    return {"episodes": rows}


def write_learning_curves(log: RunLog, out_dir: str, stem: str) -> list[str]:
    """For each task that logged episodes: OUT_DIR/STEM_learning_<task>.png (episode_curve); the paths."""
    paths = []
    for task, topics in learning_topics(log).items():
        if f"/learning/{task}/episode" not in topics:
            continue
        fig, ax = plt.subplots(figsize=(8, 3.5))
        episode_curve(log, task, ax)
        path = os.path.join(out_dir, f"{stem}_learning_{task}.png")
        fig.tight_layout()
        fig.savefig(path, dpi=100)
        plt.close(fig)
        paths.append(path)
    return paths


def hetero_noise_map(log: RunLog, ax) -> dict[str, np.ndarray]:
    """learn_hetero_pg: the last model's predicted std of one fix over the grid it logged, with the fixes."""
    maps = log.messages("/learning/learn_hetero_pg/noise_map")
    if not maps:
        return {"std": np.zeros(0)}
    _, m = maps[-1]
    std = np.array(m["std"])
    (cn, ce), span = m["center"], m["span_m"]
    im = ax.imshow(std, origin="lower", extent=(ce - span, ce + span, cn - span, cn + span), aspect="equal")
    plt.colorbar(im, ax=ax, label="learned std of one fix [m]")
    for _, d in log.messages("/learning/learn_hetero_pg/trajectory"):
        f = np.array(d["fixes"])
        ax.plot(f[:, 1], f[:, 0], ".", ms=2, color="w", alpha=0.5)
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_title(f"learn_hetero_pg: noise map after batch {m['batch']}")
    return {"std": std}


def spgp_value_maps(log: RunLog, ax_mean, ax_std, resolution: int = 40, speed: float = 0.3) -> dict[str, np.ndarray]:
    """learn_spgp: the replayed learner's value mean and std over the plane (heading towards the goal, surge
    `speed`), max over actions, with the pseudo inputs and the truth track."""
    from .replay import replay

    res = replay(log, "learn_spgp")
    learner = res.learner
    models = [d for _, d in log.messages("/learning/learn_spgp/model") if d.get("initial")]
    from learning.kernels import Featurizer

    f = models[0]["featurizer"]
    feat = Featurizer(f["state_dim"], n_actions=f["n_actions"], angle_dims=tuple(f["angle_dims"]))
    steps = [d for _, d in log.messages("/learning/learn_spgp/step")]
    pts = np.array([d["state"][:2] for d in steps] + [d["next_state"][:2] for d in steps])
    goal = _learn_spgp_goal(log)
    lo, hi = pts.min(0) - 3.0, pts.max(0) + 3.0
    ns, es = np.linspace(lo[0], hi[0], resolution), np.linspace(lo[1], hi[1], resolution)
    states = np.array([[n, e, speed, math.atan2(goal[1] - e, goal[0] - n)] for n in ns for e in es])
    X = np.stack([feat(s, a) for s in states for a in range(feat.n_actions)])
    mean, var = learner.predict(X)
    mean = mean.reshape(len(states), feat.n_actions)
    var = var.reshape(len(states), feat.n_actions)
    best = mean.argmax(1)
    vmean = mean[np.arange(len(states)), best].reshape(resolution, resolution)
    vstd = np.sqrt(np.maximum(var[np.arange(len(states)), best], 0.0)).reshape(resolution, resolution)
    extent = (es[0], es[-1], ns[0], ns[-1])
    for ax, img, title in ((ax_mean, vmean, "value mean"), (ax_std, vstd, "value std")):
        im = ax.imshow(img, origin="lower", extent=extent, aspect="equal")
        ax.figure.colorbar(im, ax=ax, label=f"{title} (max over actions)")
        ax.plot(learner.Z[:, 1], learner.Z[:, 0], "rx", label="pseudo inputs")
        ax.plot(goal[1], goal[0], "w*", ms=12, label="goal")
        ax.set_xlim(es[0], es[-1])
        ax.set_ylim(ns[0], ns[-1])
        ax.set_title(f"learn_spgp: {title} (heading to goal, u = {speed} m/s)")
        ax.set_xlabel("east [m]")
        ax.set_ylabel("north [m]")
    drawn_legend(ax_mean, fontsize=7, loc="lower right")
    return {"north": ns, "east": es, "value_mean": vmean, "value_std": vstd, "Z": learner.Z.copy()}


DEFAULT_RING_GOAL = (10.0, 0.0)  # m north, east: learn_spgp's default goal (autonomy/tasks/learn_spgp.py)


def _learn_spgp_goal(log: RunLog) -> np.ndarray:
    """The goal ring's centre from the mission attached to the log; the default, with one warning line on stderr
    naming the attachment, if it cannot be read."""
    import yaml

    for name, data in log.attachments.items():
        if name.endswith((".yaml", ".yml")):
            try:
                doc = yaml.safe_load(data.decode())
                for task in doc.get("tasks", []):
                    if task.get("kind") == "learn_spgp":
                        return np.array(task.get("goal", DEFAULT_RING_GOAL), dtype=float)
            except (yaml.YAMLError, AttributeError, UnicodeDecodeError, TypeError, ValueError) as exc:
                why = " ".join(str(exc).split())  # one line (YAML's errors span several)
                print(f"murk logs plot: the attached mission {name} cannot be read ({type(exc).__name__}: {why}); "
                      f"the goal ring is drawn at the default {DEFAULT_RING_GOAL}", file=sys.stderr)
    return np.array(DEFAULT_RING_GOAL)


def plot_all(log: RunLog, out_dir: str) -> dict[str, str]:
    """Write every figure that the log has data for; returns name -> PNG path."""
    os.makedirs(out_dir, exist_ok=True)
    written = {}
    figures = [("top_view", top_view, (7, 7)), ("depth", depth_plot, (8, 3.5)), ("error", error_plot, (8, 3.5))]
    for name, fn, size in figures:
        fig, ax = plt.subplots(figsize=size)
        data = fn(log, ax)
        if any(np.size(v) if np.ndim(v) else v for v in data.values()):  # arrays drawn, or a count (markers)
            path = os.path.join(out_dir, f"{name}.png")
            fig.tight_layout()
            fig.savefig(path, dpi=100)
            written[name] = path
        plt.close(fig)
    for task in learning_topics(log):
        fig, ax = plt.subplots(figsize=(8, 3.5))
        learning_curve(log, task, ax)
        path = os.path.join(out_dir, f"learning_{task}.png")
        fig.tight_layout()
        fig.savefig(path, dpi=100)
        plt.close(fig)
        written[f"learning_{task}"] = path
    if "/learning/learn_hetero_pg/noise_map" in log.counts:
        fig, ax = plt.subplots(figsize=(6, 5))
        hetero_noise_map(log, ax)
        path = os.path.join(out_dir, "learn_hetero_pg_noise.png")
        fig.tight_layout()
        fig.savefig(path, dpi=100)
        written["learn_hetero_pg_noise"] = path
        plt.close(fig)
    if "/learning/learn_spgp/step" in log.counts:
        from .replay import ReplayError

        fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 5))
        try:
            spgp_value_maps(log, a1, a2)
        except ReplayError:
            pass  # a log from before learners logged their initial model: no map to rebuild
        else:
            path = os.path.join(out_dir, "learn_spgp_value.png")
            fig.tight_layout()
            fig.savefig(path, dpi=100)
            written["learn_spgp_value"] = path
        plt.close(fig)
    return written
