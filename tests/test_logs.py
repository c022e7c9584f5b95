"""`murk logs` and autonomy.logs on logs made by real runs of the simulator in this test (never committed binaries).
Figures are checked against an independent reading through the plain mcap reader (tests/logread.py)."""

import glob
import json
import math
import os
import struct
import subprocess

import numpy as np
import pandas as pd
import pytest
from harness import MURK
from logread import read_all

from autonomy.logs.export import export, recover
from autonomy.logs.plots import depth_plot, error_plot, plot_all, top_view
from autonomy.logs.read import LogError, open_log
from autonomy.logs.summary import summarize

# survey speed, as missions/demo.yaml: at ArduSub's default WPNAV_SPEED (500 cm/s) the flight lasts 17 s of vehicle
# time, a few wall seconds in lockstep: two 10 s ellipses, and the first chunk (flushed each wall second) ends past
# 30% of the file
MISSION = """
name: logtest
params: {WPNAV_SPEED: 50}
safety: {geofence: {radius: 80}}
tasks:
  - {kind: goto, n: 6, e: 2, depth: 2, tolerance: 1.0}
  - {kind: survey, waypoints: [[6, 8], [0, 8]], depth: 2, tolerance: 1.0}
"""


@pytest.fixture(scope="module")
def run_log(tmp_path_factory):
    d = tmp_path_factory.mktemp("logs")
    (d / "m.yaml").write_text(MISSION)
    proc = subprocess.run([MURK, "run", str(d / "m.yaml"), "--lockstep", "--log-dir", str(d), "--quiet"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return glob.glob(str(d / "*.mcap"))[0]


def test_open_log_metadata_topics_counts_and_frames(run_log):
    raw = read_all(run_log)
    log = open_log(run_log)
    assert not log.truncated
    assert log.metadata["murk"]["mission_name"] == "logtest" and "m.yaml" in log.attachments
    assert log.counts == {t: len(v) for t, v in raw.items()}
    df = log.frame("/mavlink/1/1/ATTITUDE")
    assert len(df) == len(raw["/mavlink/1/1/ATTITUDE"])
    assert np.allclose(df["yaw"], [d["yaw"] for _, d in raw["/mavlink/1/1/ATTITUDE"]])
    assert {"vehicle_time", "wall_time"} <= set(df.columns) and df["vehicle_time"].is_monotonic_increasing
    est = log.frame("/nav/estimate")
    assert "pose.position.x" in est.columns
    times = [t for _, t, _ in log]
    assert times == sorted(times)


def test_summary_agrees_with_an_independent_reading(run_log):
    raw = read_all(run_log)
    s = summarize(open_log(run_log))
    events = [d for _, d in raw["/mission/events"]]
    finished = [e for e in events if e["event"] == "finished"][0]["detail"]
    assert s.outcome == finished["outcome"] == "completed"
    assert [e for _, e, _ in s.events] == [e["event"] for e in events]
    lat = np.array([d["latency_ms"] for _, d in raw["/executor/tick"]])
    assert s.ticks == len(lat) and s.tick_p50_ms == pytest.approx(np.percentile(lat, 50))
    assert s.tick_p99_ms == pytest.approx(np.percentile(lat, 99)) and s.tick_p50_ms > 0
    truth = raw["/nav/truth"]
    tt = np.array([t for t, _ in truth])
    errs = []
    for t, d in raw["/nav/estimate"]:
        j = int(np.argmin(np.abs(tt - t)))
        if abs(tt[j] - t) <= 0.15:
            p, q = d["pose"]["position"], truth[j][1]["pose"]["position"]
            errs.append(math.hypot(p["x"] - q["x"], p["y"] - q["y"]))
    assert s.estimator_rmse_m == pytest.approx(math.sqrt(np.mean(np.square(errs))), rel=1e-9)
    assert s.link_loss_percent == finished["link_loss_percent"]
    assert len(s.tasks) == 2 and s.tasks[1]["kind"] == "survey"
    out = subprocess.run([MURK, "logs", "summary", run_log], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and "outcome   completed" in out.stdout and "RMSE" in out.stdout


def test_plots_are_written_and_draw_the_logged_values(run_log, tmp_path):
    import matplotlib.pyplot as plt

    raw = read_all(run_log)
    log = open_log(run_log)
    fig, ax = plt.subplots()
    tv = top_view(log, ax)
    truth = np.array([[d["pose"]["position"]["y"], d["pose"]["position"]["x"]] for _, d in raw["/nav/truth"]])
    assert np.allclose(tv["truth"], truth)
    dr = np.array([[d["x"], d["y"]] for _, d in raw["/mavlink/1/1/LOCAL_POSITION_NED"]])
    assert np.allclose(tv["dead_reckoning"], dr)
    assert len(tv["usbl"]) == len(raw["/sensors/usbl"]) and len(tv["ellipses"]) > 2
    dp = depth_plot(log, ax)
    assert np.allclose(dp["estimate"][:, 1], [-d["pose"]["position"]["z"] for _, d in raw["/nav/estimate"]])
    ep = error_plot(log, ax)
    assert len(ep["error"]) > 10
    plt.close(fig)
    written = plot_all(log, str(tmp_path))
    assert set(written) >= {"top_view", "depth", "error"}
    assert all(os.path.getsize(p) > 5000 for p in written.values())


@pytest.mark.parametrize("fmt", ["csv", "parquet", "jsonl"])
def test_export_round_trips(run_log, tmp_path, fmt):
    raw = read_all(run_log)
    log = open_log(run_log)
    [path] = export(log, ["/mavlink/1/1/LOCAL_POSITION_NED"], fmt, str(tmp_path))
    msgs = [d for _, d in raw["/mavlink/1/1/LOCAL_POSITION_NED"]]
    if fmt == "jsonl":
        rows = [json.loads(line) for line in open(path)]
    else:
        df = pd.read_csv(path) if fmt == "csv" else pd.read_parquet(path)
        rows = df.to_dict("records")
    assert len(rows) == len(msgs)
    for row, m in zip(rows, msgs, strict=True):
        assert row["x"] == pytest.approx(m["x"]) and row["time_boot_ms"] == m["time_boot_ms"]


def test_truncated_logs_read_to_the_last_chunk_and_recover(run_log, tmp_path):
    data = open(run_log, "rb").read()
    full = open_log(run_log)
    _, _, summary_start, _, _ = struct.unpack_from("<BQQQI", data, len(data) - 8 - 29)
    for frac in (0.3, 0.6, 0.9):  # of the data section: a cut in the summary alone would lose no message
        cut = tmp_path / f"cut{frac}.mcap"
        cut.write_bytes(data[: int(summary_start * frac)])
        log = open_log(str(cut))
        assert log.truncated and 0 < len(log.records) < len(full.records)
        fixed = tmp_path / f"fixed{frac}.mcap"
        n = recover(log, str(fixed))
        again = open_log(str(fixed))
        assert not again.truncated and len(again.records) == n == len(log.records)
        assert again.counts == log.counts
    out = subprocess.run([MURK, "logs", "recover", str(tmp_path / "cut0.6.mcap"), "-o", str(tmp_path / "r.mcap")],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and "truncated" in out.stderr and os.path.exists(tmp_path / "r.mcap")


def test_a_bug_in_the_chunk_parser_is_an_error_not_a_truncated_log(run_log, monkeypatch):
    import autonomy.logs.read as logs

    def broken(raw, zstd):
        raise ValueError("injected: chunk parser bug")

    monkeypatch.setattr(logs, "_chunk_records", broken)
    with pytest.raises(LogError, match="has a summary but it cannot be read.*injected"):
        open_log(run_log)


def test_compare_two_runs(run_log):
    out = subprocess.run([MURK, "logs", "compare", run_log, run_log], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and "estimator RMSE [m]" in out.stdout and out.stdout.count("completed") == 2


def test_bad_files_give_one_clear_line_exit_1(tmp_path):
    (tmp_path / "empty.mcap").write_bytes(b"")
    (tmp_path / "text.mcap").write_text("hello, not a log\n")
    cases = {"empty.mcap": "empty", "text.mcap": "not an MCAP file", "missing.mcap": "no such file"}
    for name, fragment in cases.items():
        with pytest.raises(LogError):
            open_log(str(tmp_path / name))
        out = subprocess.run([MURK, "logs", "summary", str(tmp_path / name)], capture_output=True, text=True,
                             timeout=60)
        assert out.returncode == 1 and fragment in out.stderr
        assert len(out.stderr.strip().splitlines()) == 1 and "Traceback" not in out.stderr
