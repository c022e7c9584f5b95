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

    def lines(self) -> list[str]:
        out = [f"mission   {self.mission}", f"outcome   {self.outcome}"]
        if self.damage:  # before any figure: they are computed from the rest
            out.append(f"damaged   {self.losses}; the figures below are from what was read")
            out += [f"  skipped {d}" for d in self.damage]
        if self.recovered:
            r = self.recovered
            out.append(f"recovered from {r.get('source', '?')}: {r.get('losses', '?')}"
                       + (f"; skipped {r['damage']}" if r.get("damage") else ""))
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
        if self.vehicle_warnings:
            out.append("vehicle warnings and failsafes:")
            out += [f"  {t:8.1f} s  {text}" for t, text in self.vehicle_warnings]
        for task in self.tasks:
            out.append(f"task {task.get('index')}: " + ", ".join(f"{k}={_short(v)}" for k, v in task.items()
                                                                   if k != "index"))
            if "evaluation_reached" in task:  # a learner's greedy evaluation from perturbed starts
                out.append(f"  evaluation: reached {task['evaluation_reached']} of {task['evaluation_episodes']} "
                           "from perturbed starts (greedy, judged on the filter's estimate)")
        return out


def _short(v) -> str:
    if isinstance(v, float):
        return f"{v:.3g}"
    if isinstance(v, list) and len(v) > 4:
        return f"[{len(v)} values]"
    return str(v)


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
        text = ", ".join(f"{k}={_short(v)}" for k, v in det.items() if k not in ("summary",))
        ev_lines.append((d.get("t", t), d["event"], text))
    warnings = [(t, d["message"]) for t, d in log.messages("/log") if d.get("name") == "vehicle" and d["level"] >= 3]
    ticks = log.messages("/executor/tick")
    lat = np.array([d["latency_ms"] for _, d in ticks]) if ticks else np.array([])
    _, errs = estimator_errors(log)
    times = [t for c in log.channels.values() for t in (c.log_times[:1] + c.log_times[-1:])]
    duration = detail.get("duration_s") or ((max(times) - min(times)) / 1e9 if times else 0.0)
    misses = sum(1 for _, d in events if d["event"] == "deadline_miss")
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
        recovered=log.metadata.get(RECOVERED_METADATA))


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
