"""A QGroundControl plan flown over loopback as QGroundControl and ArduSub mean it (missions/lake_survey.plan):
frames 0 (AMSL against the plan's home) and 3 (relative), each waypoint at its own depth, DO_CHANGE_SPEED legs at
the commanded speed, a NAV_LOITER_TIME held; by GUIDED legs and as one AUTO mission. The embedded simulator starts
at the plan's home (or at --origin); a plan homed far from a connected vehicle is refused at preflight."""

import json
import math
import os
import statistics

import pytest
from harness import MISSIONS, murk_run, truth_track
from logread import events, read_all
from simclient import SimProcess

from autonomy.mission import load_mission
from autonomy.tasks.places import legs
from vehicle_sim.params import SPECS

pytestmark = pytest.mark.slow

WP_SPD, WP_RADIUS = SPECS["WP_SPD"].default, SPECS["WP_RADIUS_M"].default  # ArduSub's 500 cm/s and 200 cm

PLAN = os.path.join(MISSIONS, "lake_survey.plan")
MISSION = os.path.join(MISSIONS, "lake_survey.yaml")
LOITER_LEG, SLOW_LEG, FAST_LEG = 2, 1, 3  # the plan's loiter, its 0.3 m/s leg and its 0.7 m/s leg


def _planned():
    m = load_mission(MISSION)
    return m, legs(m.tasks[0].options["waypoints"], m.origin)


def _truth_at(track, t):
    return min(track, key=lambda p: abs(p[0] - t))


def _speed(track, a, b) -> float:
    """Median horizontal ground speed of the truth over [a, b] (log seconds), from 1 s differences."""
    pts = [p for p in track if a <= p[0] <= b]
    step = max(1, len(pts) // max(1, int(b - a)))
    pts = pts[::step]
    speeds = [math.hypot(q[1] - p[1], q[2] - p[2]) / (q[0] - p[0]) for p, q in zip(pts, pts[1:], strict=False)]
    return statistics.median(speeds)


def _spread(track, a, b) -> tuple[float, float, float]:
    """Over [a, b]: the largest horizontal distance from the mean position, the mean (n, e) and the mean depth."""
    pts = [p for p in track if a <= p[0] <= b]
    mn, me = statistics.fmean(p[1] for p in pts), statistics.fmean(p[2] for p in pts)
    return max(math.hypot(p[1] - mn, p[2] - me) for p in pts), (mn, me), statistics.fmean(p[3] for p in pts)


@pytest.mark.parametrize("via", ["guided", "auto"])
def test_the_lake_plan_flies_as_planned(tmp_path, via):
    mission, planned = _planned()
    m = tmp_path / "lake.yaml"
    m.write_text(open(MISSION).read().replace("lake_survey.plan", PLAN).replace("via: guided", f"via: {via}"))
    proc, log = murk_run(m, tmp_path / "logs", "--lockstep")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    topics = read_all(log)
    track = truth_track(topics)
    # the embedded simulator started at the plan's home (46.5002, 6.6301, 372 m), not at its own default origin
    origin = topics["/mavlink/1/1/GPS_GLOBAL_ORIGIN"][0][1]
    assert (origin["latitude"], origin["longitude"], origin["altitude"]) == (465002000, 66301000, 372000)
    if via == "guided":
        steps = [(t, d["info"]) for t, d in topics["/tasks/survey/step"]]
        done = next(t for t, d in topics["/mission/events"] if d["event"] == "task_done")
        change = {k: next((t for t, i in steps if i.get("leg", len(planned)) > k), done) for k in range(len(planned))}
        arrived = {k: next((t for t, i in steps if i.get("leg") == k and "holding_s" in i), change[k])
                   for k in range(len(planned))}
        start = {k: change[k - 1] if k else steps[0][0] for k in range(len(planned))}
        hold = (arrived[LOITER_LEG], change[LOITER_LEG])
        speeds = [d["detail"] for _, d in topics["/mission/events"] if d["event"] == "speed"]
        assert [s["speed"] for s in speeds] == [0.3, 0.7, WP_SPD] and speeds[-1]["restored"]  # WPNAV_SPEED again
    else:
        reached = {d["seq"]: t for t, d in topics["/mavlink/1/1/MISSION_ITEM_REACHED"]}
        seq = [1, 3, 4, 6, 7]  # auto_layout: home 0, wp, speed, wp, loiter, speed, wp, wp
        arrived = {k: reached[s] for k, s in enumerate(seq)}
        start = {k: arrived[k - 1] if k else arrived[0] - 10 for k in range(len(planned))}
        hold = (arrived[LOITER_LEG] - 15.0, arrived[LOITER_LEG])
        assert "restored" in str([d for _, d in topics["/mission/events"] if d["event"] == "speed"])
    for k, leg in enumerate(planned):  # each waypoint reached at its own depth (frames 0 and 3 alike)
        depth = _truth_at(track, arrived[k])[3]
        assert abs(depth - leg.depth) <= 1.0, (k, depth, leg)
    # held: within the acceptance radius and a little: murk's tolerance (1 m) by GUIDED, the vehicle's WPNAV_RADIUS
    # (ArduSub's 2 m) in AUTO, where the 15 s start on entering it and the simulator (no s-curve target) still closes
    radius = 1.0 if via == "guided" else WP_RADIUS
    spread, centre, depth = _spread(track, *hold)
    assert hold[1] - hold[0] >= 14.0 and spread <= radius + 0.5 and abs(depth - 5.0) <= 1.0, (hold, spread, depth)
    if via == "guided":  # GUIDED closes on our estimate: the loiter is where the plan put it
        assert math.hypot(centre[0] - planned[LOITER_LEG].n, centre[1] - planned[LOITER_LEG].e) <= 1.5, centre
    slow = _speed(track, start[SLOW_LEG] + 5, arrived[SLOW_LEG] - 5)
    fast = _speed(track, start[FAST_LEG] + 4, arrived[FAST_LEG] - 4)
    assert abs(slow - 0.3) <= 0.06 and abs(fast - 0.7) <= 0.12, (slow, fast)


def test_the_embedded_simulator_starts_at_origin(tmp_path):
    m = tmp_path / "hold.yaml"
    m.write_text("name: hold\nsafety: {geofence: {radius: 30}}\ntasks:\n  - {kind: hold, duration: 2}\n")
    proc, log = murk_run(m, tmp_path / "logs", "--lockstep", "--origin", "-33.85,151.25,2.5")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    origin = read_all(log)["/mavlink/1/1/GPS_GLOBAL_ORIGIN"][0][1]
    assert (origin["latitude"], origin["longitude"], origin["altitude"]) == (-338500000, 1512500000, 2500)


def test_a_plan_far_from_a_connected_vehicle_is_refused_at_preflight(tmp_path):
    """The plan is homed 900 km from the vehicle: its targets pass at load (about the plan's home), and the
    preflight check about the vehicle's own origin refuses them in one line, before arming."""
    plan = json.load(open(PLAN))
    plan["mission"]["plannedHomePosition"][0] -= 8.1  # 900 km south
    for item in plan["mission"]["items"]:
        if item["command"] != 178:
            item["params"][4] -= 8.1
    (tmp_path / "far.plan").write_text(json.dumps(plan, indent=4))
    m = tmp_path / "far.yaml"
    m.write_text(open(MISSION).read().replace("lake_survey.plan", "far.plan"))
    with SimProcess(seed=3) as sim:
        proc, log = murk_run(m, tmp_path / "logs", "--connect", f"tcp:127.0.0.1:{sim.port}", "--lockstep")
    assert proc.returncode == 1
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert "far.plan:15: mission.items[0]" in lines[0] and "outside the geofence" in lines[0], lines[0]
    ev = events(read_all(log))
    assert "armed" not in ev and "preflight_ok" not in ev
