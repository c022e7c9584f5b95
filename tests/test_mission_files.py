"""Malformed mission files: exit 2 and one line naming the file, the line, the field and what is allowed."""

import json
import os
import subprocess

import pytest
from harness import MURK

from autonomy.mission import MissionError, load_mission

GOOD_TASK = "  - {kind: goto, n: 1, e: 2, depth: 3}\n"

CASES = [
    # (file text, expected line, expected fragments)
    ("name: x\ntasks:\n  - {kind: goto, n: 1, e: 2, depth: 3\n", 4, ["YAML syntax error"]),
    ("name: x\ntasks:\n  - {kind: goto, n: 1, e: 2, depth: 3, tolerence: 1}\n", 3,
     ["tasks[0].tolerence", "unknown key 'tolerence'", "did you mean 'tolerance'"]),
    ("name: x\ntasks:\n  - {kind: goto, n: one, e: 2, depth: 3}\n", 3, ["tasks[0].n", "expected a number", "'one'"]),
    ("name: x\ntasks:\n  - {kind: goto, n: 1, e: 2}\n", 3, ["tasks[0].depth", "missing", "needs depth"]),
    ("name: x\ntasks:\n  - {kind: goto, n: 1, e: 2, depth: -2}\n", 3, ["tasks[0].depth", "above the surface", ">= 0"]),
    ("name: x\ntasks:\n  - {kind: teleport, n: 1}\n", 3, ["tasks[0].kind", "unknown task kind 'teleport'",
                                                         "allowed:"]),
    ("name: x\ntasks:\n  - {kind: gotoo, n: 1}\n", 3, ["tasks[0].kind", "did you mean 'goto'"]),
    ("name: x\nsafety:\n  max_depht: 10\ntasks:\n" + GOOD_TASK, 3, ["safety.max_depht", "did you mean 'max_depth'"]),
    ("name: x\nsafety:\n  link_loss: {action: panic}\ntasks:\n" + GOOD_TASK, 3,
     ["safety.link_loss.action", "'panic'", "allowed: continue, abort"]),
    ("name: x\nsafety:\n  geofence: {radius: 10, polygon: [[0, 0], [1, 0], [0, 1]]}\ntasks:\n" + GOOD_TASK, 3,
     ["safety.geofence", "exactly one of radius or polygon"]),
    ("name: x\ntasks: []\n", 2, ["tasks", "empty"]),
    ("tasks:\n" + GOOD_TASK, 1, ["name", "missing"]),
    ("name: x\nestimator: {usbl_model: magic}\ntasks:\n" + GOOD_TASK, 2,
     ["estimator.usbl_model", "'magic'", "allowed: eq6_11"]),
    ("name: x\ntasks:\n  - {kind: survey, waypoints: [[0, 0], [1]], depth: 2}\n", 3,
     ["tasks[0].waypoints[1]", "expected a list of 2 numbers"]),
    ("name: x\ntasks:\n  - {kind: pattern, steps: [{duration: 2, x: 5000}]}\n", 3,
     ["tasks[0].steps[0].x", "-1000..1000"]),
    ("name: x\nsafety: {max_depth: 10}\ntasks:\n  - {kind: hold, duration: 3, depth: 12}\n", 4,
     ["tasks[0].depth", "deeper than safety.max_depth"]),
]


@pytest.mark.parametrize("text,line,fragments", CASES)
def test_malformed_mission_is_one_clear_line(tmp_path, text, line, fragments):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(MissionError) as info:
        load_mission(str(path))
    msg = str(info.value)
    assert msg.startswith(f"{path}:{line}:"), msg
    for f in fragments:
        assert f in msg, (f, msg)


def _plan(frame=3, alt=-3.0):
    items = [{"type": "SimpleItem", "command": 16, "frame": frame, "doJumpId": i + 1,
              "params": [0, 0, 0, None, -35.363261 + 1e-4 * i, 149.165230, alt]} for i in range(3)]
    return json.dumps({"fileType": "Plan", "version": 1, "mission": {"items": items}}, indent=2)


def test_plan_with_unsupported_frame(tmp_path):
    (tmp_path / "s.plan").write_text(_plan(frame=2))
    m = tmp_path / "m.yaml"
    m.write_text("name: x\ntasks:\n  - {kind: survey, plan: s.plan, depth: 3}\n")
    with pytest.raises(MissionError) as info:
        load_mission(str(m))
    msg = str(info.value)
    assert "s.plan:" in msg and "mission.items[0].frame" in msg and "frame 2 is not supported" in msg
    assert "allowed: 0 GLOBAL, 3 GLOBAL_RELATIVE_ALT" in msg


def test_plan_waypoints_are_read(tmp_path):
    (tmp_path / "s.plan").write_text(_plan())
    m = tmp_path / "m.yaml"
    m.write_text("name: x\ntasks:\n  - {kind: survey, plan: s.plan, depth: 3}\n")
    mission = load_mission(str(m))
    wps = mission.tasks[0].options["waypoints"]
    assert len(wps) == 3 and wps[1].lat == pytest.approx(-35.363161)


def test_murk_run_exits_2_with_one_line_and_no_traceback(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text(CASES[1][0])
    proc = subprocess.run([MURK, "run", str(path), "--lockstep"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "did you mean 'tolerance'" in lines[0] and "Traceback" not in proc.stderr
    missing = subprocess.run([MURK, "run", str(tmp_path / "nope.yaml")], capture_output=True, text=True, timeout=60)
    assert missing.returncode == 2 and "no such mission file" in missing.stderr


def test_the_shipped_missions_validate():
    root = os.path.join(os.path.dirname(os.path.dirname(__file__)), "missions")
    for f in os.listdir(root):
        if f.endswith(".yaml"):
            load_mission(os.path.join(root, f))


def _auto_survey(tmp_path, points: int) -> str:
    m = tmp_path / "big.yaml"
    m.write_text("name: big\nsafety: {geofence: {radius: 100}, max_depth: 10}\ntasks:\n"
                 "  - {kind: survey, via: auto, depth: 2, waypoints: ["
                 + ",".join(f"[{i % 7}, 0]" for i in range(points)) + "]}\n")
    return str(m)


def test_an_auto_survey_beyond_mission_count_is_refused_at_load(tmp_path):
    """MISSION_COUNT is a uint16: 70,000 points (70,001 items with home) cannot be one AUTO mission."""
    with pytest.raises(MissionError) as info:
        load_mission(_auto_survey(tmp_path, 70_000))
    msg = str(info.value)
    assert "big.yaml:4: tasks[0].waypoints" in msg and "70001 items" in msg and "65535" in msg, msg


def test_the_auto_item_count_is_the_executors_layout():
    """Home, a DO_CHANGE_SPEED where the speed changes, an item per leg: what MISSION_COUNT will carry."""
    from autonomy.tasks.api import MISSION_COUNT_MAX, Leg, auto_item_count, auto_layout

    legs = [Leg(0, 0, 1, speed=s) for s in (None, 1.0, 1.0, 2.0, None, 2.0)]
    assert auto_item_count(legs) == 1 + len(auto_layout(legs)) == 1 + 6 + 2
    assert MISSION_COUNT_MAX == 65535
