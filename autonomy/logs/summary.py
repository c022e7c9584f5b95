"""The figures `murk logs summary` prints, from a RunLog: mission, outcome, events, estimator error against truth,
tick latency, link figures, per-task summaries. A damaged log (or one recovered from damage) says so first: its
figures are from what could be read, and the `damaged` lines say what was not."""

from __future__ import annotations

import math
import os
from collections import defaultdict
from dataclasses import dataclass

import numpy as np

from .read import RECOVERED_METADATA, RunLog

DRIVE_KIND = "murk drive"  # the `kind` of a murk drive log's metadata (autonomy/drive.py)
SIGNIFICANT = 3  # digits a figure is shown with
LIST_SHOWN = 4  # a longer list is shown as its length
ZERO_NAMES_SHOWN = 4  # counts that are 0, named on their line up to this many (else counted)
# The finished event's counts (docs/logs.md, "The finished event"), as labelled lines; `outcome` and `duration_s`
# have their own lines above, and a count no group names goes on the `other` line, so none is left out.
FINISHED_LINES = (
    ("ticks", ("ticks", "deadline_misses", "tick_p50_ms", "tick_p99_ms", "unread_bytes_max")),
    ("estimator", ("usbl_used", "usbl_gated", "estimator_late_replays", "measurements_refused",
                   "time_fields_refused", "origins_refused")),
    ("link", ("link_loss_percent", "link_hostile", "link_unknown_values", "link_duplicates", "clock_implausible")),
    ("frames", ("link",)),  # the link's own counts (LinkStats), a mapping
    ("recorder", ("recorder_bad_times", "recorder_write_failures", "recorder_dropped", "recorder_problem")),
)
FINISHED_OWN_LINES = ("outcome", "duration_s")


@dataclass
class Summary:
    mission: str
    outcome: str
    duration_s: float
    events: list[tuple[float, str, str]]  # (vehicle time, event, detail)
    vehicle_warnings: list[tuple[float, str]]
    estimator_rmse_m: float | None
    estimator_max_m: float | None
    ticks: int
    tick_p50_ms: float
    tick_p99_ms: float
    deadline_misses: int
    link_loss_percent: float | None
    tasks: list[dict]
    truncated: bool
    damage: list[str]  # each skipped stretch, described (read.Damage.describe)
    losses: str  # what reading kept and dropped (read.Losses.describe), or "" for a whole log
    recovered: dict[str, str] | None = None  # a recovered log's note on its source (export.recovered_note)
    finished: dict | None = None  # the finished event's detail
    drive: dict | None = None  # a murk drive log's figures (drive_figures)

    def lines(self) -> list[str]:
        out = [f"mission   {self.mission}" + (f" ({DRIVE_KIND}: continual distributional learning on the road "
                                                "network)" if self.drive is not None else ""),
               f"outcome   {self.outcome}"]
        if self.damage:  # before any figure: they are computed from the rest
            out.append(f"damaged   {self.losses}; the figures below are from what was read")
            out += [f"  skipped {d}" for d in self.damage]
        if self.recovered:
            r = self.recovered
            out.append(f"recovered from {r.get('source', '?')}: {r.get('losses', '?')}"
                       + (f"; skipped {r['damage']}" if r.get("damage") else ""))
        if self.drive is not None:
            return out + self._drive_lines()
        out.append(f"duration  {self.duration_s:.1f} s of vehicle time"
                   + ("  (log truncated)" if self.truncated else ""))
        if self.estimator_rmse_m is not None:
            out.append(f"estimator horizontal error vs truth: RMSE {self.estimator_rmse_m:.2f} m, "
                       f"max {self.estimator_max_m:.2f} m")
        out.append(f"ticks     {self.ticks}, latency p50 {self.tick_p50_ms:.1f} ms, p99 {self.tick_p99_ms:.1f} ms, "
                   f"deadline misses {self.deadline_misses}")
        if self.link_loss_percent is not None:
            out.append(f"link      {self.link_loss_percent:.2f}% of vehicle messages lost")
        out.append("events:")
        out += [f"  {t:8.1f} s  {ev}{'  ' + detail if detail else ''}" for t, ev, detail in self.events]
        if self.finished:
            out.append("counts at the finish (each explained in docs/logs.md, \"The finished event\"):")
            out += finished_lines(self.finished)
        if self.vehicle_warnings:
            out.append("vehicle warnings and failsafes:")
            out += [f"  {t:8.1f} s  {text}" for t, text in self.vehicle_warnings]
        for task in self.tasks:
            out.append(f"task {task_number(task.get('index'))}: "
                       + ", ".join(f"{k}={_short(v)}" for k, v in task.items() if k != "index"))
            if "evaluation_reached" in task:  # a learner's greedy evaluation from perturbed starts
                out.append(f"  evaluation: reached {task['evaluation_reached']} of {task['evaluation_episodes']} "
                           "from perturbed starts (greedy, judged on the filter's estimate)")
        return out


    def _drive_lines(self) -> list[str]:
        d = self.drive
        rate = f", {d['steps_per_s']:.0f} steps/s" if d.get("steps_per_s") else ""
        out = [f"steps     {d['steps']} (atoms {d.get('atoms', '?')}, seed {d.get('seed', '?')}){rate}"
               + ("  (log truncated)" if self.truncated else "")]
        if d["evaluations"]:
            out.append("evaluations (the target policy from the start, in a separate world):")
            out += [f"  step {e['step']:>7}: return {_short(e['return'])} in {e['steps']} steps"
                    f"{'' if e.get('reached_goal') else ' (no goal reached)'}; optimal {_short(e['optimal_return'])}"
                    for e in d["evaluations"]]
        out.append(f"split vertex {d['split_visits']} visits; taxi rides {d['taxi_rides']}")
        return out


def task_number(index) -> str:
    """A task as people count it, from 1 (the progress line, the plots' labels, `murk run`'s summary)."""
    return str(index + 1) if isinstance(index, int) else "?"


def _short(v) -> str:
    """A value as a person reads it: SIGNIFICANT digits, long lists as their length, nested values alike."""
    if isinstance(v, bool) or v is None:
        return str(v)
    if isinstance(v, float):
        return f"{v:.{SIGNIFICANT}g}"
    if isinstance(v, list | tuple):
        return f"[{len(v)} values]" if len(v) > LIST_SHOWN else "[" + ", ".join(_short(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k}: {_short(x)}" for k, x in v.items()) + "}"
    return str(v)


def _is_zero(v) -> bool:
    return not isinstance(v, bool) and isinstance(v, int | float) and v == 0


def _counts_line(label: str, counts: dict) -> str:
    """One labelled line: the counts that are not 0 by name and value, then those that are 0 (named, or counted
    when there are many)."""
    shown = ", ".join(f"{k} {_short(v)}" for k, v in counts.items() if not _is_zero(v))
    zeros = [k for k, v in counts.items() if _is_zero(v)]
    if not zeros:
        return f"  {label:10s} {shown}"
    what = f"0: {', '.join(zeros)}" if len(zeros) <= ZERO_NAMES_SHOWN else \
        f"the other {len(zeros)} 0" if shown else f"all {len(zeros)} 0"
    return f"  {label:10s} {shown + '; ' if shown else ''}{what}"


def finished_lines(detail: dict) -> list[str]:
    """The finished event's counts as FINISHED_LINES' labelled lines (and `other` for any they do not name)."""
    out, named = [], set(FINISHED_OWN_LINES)
    for label, keys in FINISHED_LINES:
        named.update(keys)
        present = [k for k in keys if k in detail]
        if not present:
            continue
        if present == ["link"] and isinstance(detail["link"], dict):
            out.append(_counts_line(label, detail["link"]))
        else:
            out.append(_counts_line(label, {k: detail[k] for k in present}))
    rest = {k: v for k, v in detail.items() if k not in named}
    if rest:
        out.append(_counts_line("other", rest))
    return out


def estimator_errors(log: RunLog) -> tuple[np.ndarray, np.ndarray]:
    """(vehicle times, horizontal error m) of /nav/estimate against the nearest /nav/truth sample."""
    est, truth = log.messages("/nav/estimate"), log.messages("/nav/truth")
    if not est or not truth:
        return np.array([]), np.array([])
    tt = np.array([t for t, _ in truth])
    tp = np.array([[d["pose"]["position"]["x"], d["pose"]["position"]["y"]] for _, d in truth])
    times, errs = [], []
    for t, d in est:
        i = int(np.searchsorted(tt, t))
        cands = [j for j in (i - 1, i) if 0 <= j < len(tt)]
        j = min(cands, key=lambda j: abs(tt[j] - t))
        if abs(tt[j] - t) > 0.15:
            continue
        p = d["pose"]["position"]
        times.append(t)
        errs.append(math.hypot(p["x"] - tp[j, 0], p["y"] - tp[j, 1]))
    return np.array(times), np.array(errs)


def summarize(log: RunLog) -> Summary:
    events = log.messages("/mission/events")
    finished = next((d for _, d in events if d["event"] == "finished"), None)
    detail = finished["detail"] if finished else {}
    ev_lines = []
    tasks = []
    for t, d in events:
        det = d.get("detail") or {}
        if d["event"] == "task_done":
            tasks.append({"index": det.get("index"), **(det.get("summary") or {})})
        if d["event"] == "finished":  # its counts get lines of their own (finished_lines)
            det = {k: v for k, v in det.items() if k == "outcome"}
        elif d["event"].startswith("task_") and "index" in det:  # numbered as the task lines below
            det = {"task": f"{task_number(det['index'])} ({det.get('kind', '?')})",
                   **{k: v for k, v in det.items() if k not in ("index", "kind")}}
        text = ", ".join(f"{k}={_short(v)}" for k, v in det.items() if k not in ("summary",))
        ev_lines.append((d.get("t", t), d["event"], text))
    warnings = [(t, d["message"]) for t, d in log.messages("/log") if d.get("name") == "vehicle" and d["level"] >= 3]
    ticks = log.messages("/executor/tick")
    lat = np.array([d["latency_ms"] for _, d in ticks]) if ticks else np.array([])
    _, errs = estimator_errors(log)
    times = [t for c in log.channels.values() for t in (c.log_times[:1] + c.log_times[-1:])]
    duration = detail.get("duration_s") or ((max(times) - min(times)) / 1e9 if times else 0.0)
    misses = sum(1 for _, d in events if d["event"] == "deadline_miss")
    meta = log.metadata.get("murk", {})
    return Summary(
        mission=log.metadata.get("murk", {}).get("mission_name", os.path.basename(log.path)),
        outcome=detail.get("outcome") or _unfinished(events),
        duration_s=float(duration), events=ev_lines, vehicle_warnings=warnings,
        estimator_rmse_m=float(np.sqrt(np.mean(errs ** 2))) if len(errs) else None,
        estimator_max_m=float(errs.max()) if len(errs) else None,
        ticks=len(ticks), tick_p50_ms=float(np.percentile(lat, 50)) if len(lat) else 0.0,
        tick_p99_ms=float(np.percentile(lat, 99)) if len(lat) else 0.0, deadline_misses=misses,
        link_loss_percent=detail.get("link_loss_percent"), tasks=tasks, truncated=log.truncated,
        damage=[d.describe() for d in log.damage], losses=log.losses().describe() if log.damage else "",
        recovered=log.metadata.get(RECOVERED_METADATA), finished=detail or None,
        drive=drive_figures(log, detail) if meta.get("kind") == DRIVE_KIND else None)


def drive_figures(log: RunLog, finished: dict) -> dict:
    """What a murk drive log says: its steps, evaluations, split-vertex visits, taxi rides and throughput."""
    meta = log.metadata.get("murk", {})
    progress = log.messages("/drive/progress")
    steps = meta.get("steps") or int(finished.get("duration_s") or 0)
    return {"steps": steps, "atoms": meta.get("atoms"), "seed": meta.get("seed"),
            "evaluations": [d for _, d in log.messages("/drive/evaluation")],
            "split_visits": finished.get("split_visits", log.counts.get("/drive/split", 0)),
            "taxi_rides": log.counts.get("/drive/taxi", 0),
            "steps_per_s": progress[-1][1].get("steps_per_s") if progress else None}


def _unfinished(events: list[tuple[float, dict]]) -> str:
    """The outcome of a log without its finished event."""
    said = {d["event"] for _, d in events}
    if "connect" in said and "connected" not in said:
        return "never connected (and no finished event: killed while it waited for the vehicle?)"
    return "unknown (no finished event: the run was killed?)"


def learning_topics(log: RunLog) -> dict[str, list[str]]:
    """task -> its /learning/<task>/... topics."""
    out: dict[str, list[str]] = defaultdict(list)
    for t in log.topics:
        parts = t.split("/")
        if len(parts) >= 4 and parts[1] == "learning":
            out[parts[2]].append(t)
    return dict(out)
