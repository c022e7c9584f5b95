"""`murk run` end to end on the embedded simulator: free-running timing, lockstep determinism, failsafes, faults."""

import glob
import math
import os
import signal
import subprocess
import time

import psutil
import pytest
from harness import MURK, murk_run, time_zero, truth_track
from logread import channel_metadata, events, read_all

from autonomy.geodesy import Origin
from vehicle_sim.geodesy import CMAC

ROOT = os.path.dirname(os.path.dirname(__file__))
DEMO = os.path.join(ROOT, "missions", "demo.yaml")
RATES = {"SYS_STATUS": 2, "GPS_RAW_INT": 2, "RC_CHANNELS": 2, "SERVO_OUTPUT_RAW": 2, "SCALED_PRESSURE2": 2,
         "GLOBAL_POSITION_INT": 3, "LOCAL_POSITION_NED": 3, "ATTITUDE": 10, "VFR_HUD": 10, "SYSTEM_TIME": 3,
         "BATTERY_STATUS": 3, "SIM_STATE": 10, "SIMSTATE": 10, "HEARTBEAT": 1}


@pytest.mark.serial
def test_demo_free_running_at_speedup_10(tmp_path):
    # 10x, not 20x: at 20x the executor's navigation feed takes 38-53 ms of each 50 ms tick even on a quiet 2-core
    # machine (profiled), so the flight's outcome measured the machine; the 20x tick timing is a benchmark's goal
    # (benchmarks/executor_tick.py), not this test's
    proc, log = murk_run(DEMO, tmp_path, "--speedup", "10")
    assert proc.returncode == 0, proc.stderr
    assert "completed" in proc.stdout and log in proc.stdout
    topics = read_all(log)
    meta = channel_metadata(log)
    t_first = time_zero(topics)
    t_last = max(t for msgs in topics.values() for t, _ in msgs[-1:])
    duration = t_last - t_first
    for name, hz in RATES.items():
        n = len(topics.get(f"/mavlink/1/1/{name}", []))
        assert n >= 0.9 * hz * duration - 1, (name, n, hz * duration)
    assert meta["/mavlink/1/1/HEARTBEAT"]["direction"] == "in"
    assert meta["/mavlink/255/191/MANUAL_CONTROL"]["direction"] == "out"
    ticks = topics["/executor/tick"]
    assert len(topics["/nav/estimate"]) >= len(ticks)
    ev = events(topics)
    order = [e for e in ev if e in ("connect", "connected", "preflight_ok", "armed", "task_start", "task_done",
                                   "finish", "disarmed", "finished")]
    assert order[:4] == ["connect", "connected", "preflight_ok", "armed"] and order[-3:] == ["finish", "disarmed",
                                                                                                 "finished"]
    assert ev.count("task_start") == ev.count("task_done") == 5
    track = truth_track(topics)
    gotos = [(0, 0, 3), (15, 5, 3), (10, -10, 4)]
    for g in gotos:
        assert min(math.dist(g, p[1:]) for p in track) < 3.0, g
    last_wp = (10, 10)
    assert math.dist(last_wp, track[-1][1:3]) < 3.0
    finished = [d for _, d in topics["/mission/events"] if d["event"] == "finished"][0]["detail"]
    assert finished["deadline_misses"] <= 0.01 * finished["ticks"]
    lat = [d["latency_ms"] for _, d in ticks]
    assert len(lat) == finished["ticks"] and 0 < finished["tick_p50_ms"] <= finished["tick_p99_ms"]


def _lockstep(tmp_path, seed, name):
    d = tmp_path / name
    proc, log = murk_run(DEMO, d, "--lockstep", "--seed", str(seed))
    assert proc.returncode == 0, proc.stderr
    topics = read_all(log)
    truth = [(round(t, 3), tuple(round(v, 6) for v in p[1:])) for t, *p in [(x[0], *x) for x in truth_track(topics)]]
    est = [tuple(round(v, 9) for v in d["murk"]["state_ned"]) for _, d in topics["/nav/estimate"]]
    rel_truth = [p for _, p in truth]
    return rel_truth, est


@pytest.mark.slow
def test_lockstep_runs_are_reproducible(tmp_path):
    a_truth, a_est = _lockstep(tmp_path, 5, "a")
    b_truth, b_est = _lockstep(tmp_path, 5, "b")
    c_truth, _ = _lockstep(tmp_path, 6, "c")
    assert a_truth == b_truth and a_est == b_est and len(a_truth) > 500
    assert a_truth != c_truth


MISSION_PILOT = """
name: pilot_fs
params: {FS_PILOT_INPUT: 2}
safety: {geofence: {radius: 100}}
tasks:
  - {kind: goto, n: 5, e: 0, depth: 2, tolerance: 1.0}
  - {kind: survey, waypoints: [[5, 5], [10, 5]], depth: 2, via: guided}
  - {kind: survey, waypoints: [[10, 0], [5, 0]], depth: 2, via: auto}
  - {kind: hold, duration: 5}
"""


@pytest.mark.slow
def test_pilot_input_failsafe_never_trips_in_guided_or_auto(tmp_path):
    m = tmp_path / "pilot.yaml"
    m.write_text(MISSION_PILOT)
    proc, log = murk_run(m, tmp_path, "--lockstep")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    topics = read_all(log)
    hbs = [d for _, d in topics["/mavlink/1/1/HEARTBEAT"]]
    armed_from = next(i for i, h in enumerate(hbs) if h["base_mode"] & 128)
    flying = hbs[armed_from:]
    disarm_at = next((i for i, h in enumerate(flying) if not h["base_mode"] & 128), len(flying))
    assert all(h["system_status"] != 5 for h in flying[:disarm_at])
    done = [d["detail"]["summary"] for _, d in topics["/mission/events"] if d["event"] == "task_done"]
    auto = [s for s in done if s.get("via") == "auto"][0]
    assert auto["legs_done"] == 2 and "auto_residual_m" in auto
    assert "Pilot input failsafe" not in str(topics.get("/log"))


# the cut silences murk's sticks too: FS_PILOT_INPUT 1 (warn) so that the GCS failsafe's depth hold is what acts
# (ArduSub's default 2 would disarm the vehicle 3 s into the cut)
MISSION_LINK = """
name: link_cut
params: {FS_GCS_ENABLE: 3, FS_PILOT_INPUT: 1}
safety: {geofence: {radius: 100}, link_loss: {action: ACTION, timeout: 30}}
tasks:
  - {kind: goto, n: 0, e: 0, depth: 2, tolerance: 1.0}
  - {kind: hold, duration: 25}
  - {kind: goto, n: 8, e: 0, depth: 2, tolerance: 1.0}
"""


@pytest.mark.slow
@pytest.mark.parametrize("action", ["continue", "abort"])
def test_link_cut_mid_mission(tmp_path, action):
    m = tmp_path / "link.yaml"
    m.write_text(MISSION_LINK.replace("ACTION", action))
    proc, log = murk_run(m, tmp_path, "--lockstep", "--sim-param", "SIM_PAUSE_T=25", "--sim-param", "SIM_PAUSE_S=10")
    topics = read_all(log)
    ev = [d for _, d in topics["/mission/events"]]
    lost = next(d for d in ev if d["event"] == "link_lost")
    assert 25.0 < lost["t"] <= 25.0 + 3.0 + 1.0  # noticed within 3 s of vehicle time (+ one tick)
    t0 = topics["/mission/events"][0][0] - ev[0]["t"]  # log time of vehicle time 0
    sent = [t - t0 for t, _ in topics["/mavlink/255/191/HEARTBEAT"]]
    assert sum(1 for t in sent if 26 <= t <= 34) >= 7  # heartbeats kept going at 1 Hz through the silence
    assert any(d["event"] == "link_restored" for d in ev)
    finished = next(d for d in ev if d["event"] == "finished")["detail"]
    if action == "continue":
        assert proc.returncode == 0, proc.stdout + proc.stderr
        assert finished["outcome"] == "completed"
    else:
        assert proc.returncode == 1
        assert finished["outcome"].startswith("aborted: link lost")
        assert "disarmed" in [d["event"] for d in ev]


@pytest.mark.serial
def test_kill_9_leaves_a_readable_log_and_no_simulator(tmp_path):
    from autonomy.logs.read import open_log

    proc = subprocess.Popen([MURK, "run", DEMO, "--speedup", "10", "--log-dir", str(tmp_path), "--quiet"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not glob.glob(str(tmp_path / "*.mcap")):
        time.sleep(0.2)
    time.sleep(6.0)
    children = psutil.Process(proc.pid).children(recursive=True)
    assert children  # the embedded simulator
    proc.send_signal(signal.SIGKILL)
    killed_at = time.time()
    proc.wait(10)
    psutil.wait_procs(children, timeout=10)
    assert not any(c.is_running() and c.status() != psutil.STATUS_ZOMBIE for c in children)
    log = glob.glob(str(tmp_path / "*.mcap"))[0]
    run = open_log(log)
    assert run.truncated and sum(run.counts.values()) > 100
    last_wall = max(r.publish_time for r in run.records) / 1e9
    assert killed_at - last_wall < 2.5


@pytest.mark.slow
def test_estimator_beats_dead_reckoning_and_raw_usbl_over_ten_minutes(tmp_path):
    wps = [[30, 0], [30, 30], [0, 30], [0, 0]] * 3
    m = tmp_path / "long.yaml"
    m.write_text(f"""
name: long
safety: {{geofence: {{radius: 150}}, max_duration: 2000}}
params: {{WPNAV_SPEED: 50}}
tasks:
  - {{kind: survey, waypoints: {wps}, depth: 3, tolerance: 1.5}}
  - {{kind: hold, duration: 600}}
""".replace("hold, duration: 600", "hold, duration: 1"))
    proc, log = murk_run(m, tmp_path, "--lockstep", "--seed", "11", timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    topics = read_all(log)
    truth = {round(t, 1): (d["pose"]["position"]["y"], d["pose"]["position"]["x"], -d["pose"]["position"]["z"])
             for t, d in topics["/nav/truth"]}
    t0 = topics["/mavlink/1/1/HEARTBEAT"][0][0]
    est_err, nees, dr_err, usbl_err = [], [], [], []
    import numpy as np

    for t, d in topics["/nav/estimate"]:
        tr = truth.get(round(t, 1))
        if tr is None or t - t0 < 30:
            continue
        x = np.array(d["murk"]["state_ned"][:3])
        P = np.array(d["murk"]["covariance"]).reshape(9, 9)[:3, :3]
        err = x - np.array(tr)
        est_err.append(err[0] ** 2 + err[1] ** 2)
        nees.append(float(err @ np.linalg.solve(P, err)))
    for t, d in topics["/mavlink/1/1/LOCAL_POSITION_NED"]:
        tr = truth.get(round(t, 1))
        if tr is not None and t - t0 >= 30:
            dr_err.append((d["x"] - tr[0]) ** 2 + (d["y"] - tr[1]) ** 2)
    origin = Origin(*CMAC)  # the embedded simulator's default origin
    for t, d in topics["/mavlink/1/220/GPS_INPUT"]:
        tr = truth.get(round(t, 1))
        if tr is not None and t - t0 >= 30:
            n, e = origin.to_ne(d["lat"] / 1e7, d["lon"] / 1e7)
            usbl_err.append((n - tr[0]) ** 2 + (e - tr[1]) ** 2)
    duration = topics["/nav/estimate"][-1][0] - t0
    rmse = [math.sqrt(sum(x) / len(x)) for x in (est_err, dr_err, usbl_err)]
    print(f"{duration:.0f} s: horizontal RMSE estimator {rmse[0]:.2f} m, DVL dead reckoning {rmse[1]:.2f} m, "
          f"raw USBL {rmse[2]:.2f} m; mean NEES (3-D position) {sum(nees) / len(nees):.2f}")
    assert duration >= 600
    assert rmse[0] < rmse[1] and rmse[0] < rmse[2]
    assert 0.5 * 3 <= sum(nees) / len(nees) <= 2.0 * 3
