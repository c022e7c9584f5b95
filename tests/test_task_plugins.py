"""Task plug-ins: the orbit of docs/writing-a-task.md (docs/examples/orbit_task.py) flies through `murk run` from a
mission's `module:` field, the same kind comes from an installed package's `murk.tasks` entry point, and a plug-in
that cannot load, or would replace a built-in kind, is one line at the mission's line."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import pytest
from harness import ROOT, murk_run, truth_track
from logread import read_all

from autonomy.mission import MissionError, load_mission

EXAMPLE = os.path.join(ROOT, "docs", "examples", "orbit_task.py")
RADIUS, CENTRE = 6.0, (2.0, -1.0)
ORBIT = f"""
name: orbit
safety: {{geofence: {{radius: 60}}, max_depth: 10, max_duration: 600}}
tasks:
  - {{kind: goto, n: {CENTRE[0] + RADIUS}, e: {CENTRE[1]}, depth: 3, tolerance: 1.0, timeout: 90}}
  - {{kind: orbit, module: {EXAMPLE}, n: {CENTRE[0]}, e: {CENTRE[1]}, radius: {RADIUS}, depth: 3}}
"""


@pytest.mark.slow
def test_the_orbit_plugin_flies_through_murk_run(tmp_path):
    (tmp_path / "orbit.yaml").write_text(ORBIT)
    proc, log = murk_run(tmp_path / "orbit.yaml", tmp_path / "logs", "--lockstep")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert proc.stdout.strip().splitlines()[-1] == f"next: murk logs summary {log}"
    topics = read_all(log)
    done = [d["detail"] for _, d in topics["/mission/events"] if d["event"] == "task_done"]
    orbit = done[1]["summary"]
    assert orbit["kind"] == "orbit" and orbit["done"] and 360 <= orbit["swept_deg"] < 400
    assert orbit["radius_rms_error_m"] < 1.5
    start = next(t for t, d in topics["/mission/events"] if d["event"] == "task_start" and d["detail"]["index"] == 1)
    end = next(t for t, d in topics["/mission/events"] if d["event"] == "task_done" and d["detail"]["index"] == 1)
    track = [(n - CENTRE[0], e - CENTRE[1]) for t, n, e, _ in truth_track(topics) if start <= t <= end]
    bearings = [math.atan2(e, n) for n, e in track]
    swept = sum(math.remainder(b - a, 2 * math.pi) for a, b in zip(bearings, bearings[1:], strict=False))
    radii = [math.hypot(n, e) for n, e in track]
    assert swept > math.radians(330), math.degrees(swept)  # the vehicle itself went round, clockwise
    assert abs(sum(radii) / len(radii) - RADIUS) < 1.5 and min(radii) > RADIUS / 2


CHECK = """
import json, sys
from autonomy.mission import MissionError, load_mission
from autonomy.tasks import registry
out = {"names": registry.names()}
for path in sys.argv[1:]:
    try:
        out[path] = load_mission(path).tasks[0].options
    except MissionError as exc:
        out[path] = str(exc)
print(json.dumps(out))
"""


def test_a_kind_from_an_installed_packages_entry_point(tmp_path):
    site = tmp_path / "site"
    info = site / "orbit_plugin-0.1.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: orbit-plugin\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[murk.tasks]\norbit = orbit_task:KIND\nbroken = no_such_module_xyz:KIND\n"
                                           "notakind = orbit_task:Orbit\n")
    paths = []
    for kind in ("orbit", "broken", "notakind"):
        p = tmp_path / f"{kind}.yaml"
        p.write_text(f"name: ep\ntasks:\n  - {{kind: {kind}, radius: 4, depth: 2}}\n")
        paths.append(str(p))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), os.path.dirname(EXAMPLE), ROOT])}
    proc = subprocess.run([sys.executable, "-c", CHECK, *paths], capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert {"orbit", "broken", "notakind", "goto"} <= set(out["names"])
    assert out[paths[0]] == {"n": 0.0, "e": 0.0, "radius": 4, "depth": 2, "turns": 1.0, "timeout": 600.0}
    assert out[paths[1]] == (f"{paths[1]}:3: tasks[0].kind: the task plug-in 'broken' (murk.tasks entry point "
                             "'no_such_module_xyz:KIND' of orbit-plugin) failed to load: ModuleNotFoundError: No "
                             "module named 'no_such_module_xyz'")
    assert out[paths[2]].endswith("names a type, not a TaskKind")


def mission(tmp_path, module: str, kind: str = "orbit") -> str:
    p = tmp_path / "m.yaml"
    p.write_text(f"name: m\ntasks:\n  - {{kind: goto, n: 1, e: 1, depth: 1}}\n"
                 f"  - {{kind: {kind}, module: {module}, radius: 4, depth: 2}}\n")
    return str(p)


@pytest.mark.parametrize("module, source, problem", [
    ("missing.py", None, "no such file"),
    ("nokind.py", "X = 1\n", "has no KIND (a TaskKind) or KINDS (a tuple of them)"),
    ("badimport.py", "import no_such_module_xyz\n", "failed to load: ModuleNotFoundError"),
    ("goto_again.py", "from autonomy.tasks.registry import TaskKind\nKIND = TaskKind('goto', 'x:Y', 'mine')\n",
     "declares 'goto', a built-in kind (a plug-in adds kinds, it replaces none)"),
])
def test_a_module_that_cannot_give_a_kind_is_one_line(tmp_path, module, source, problem):
    if source is not None:
        (tmp_path / module).write_text(source)
    path = mission(tmp_path, module)
    with pytest.raises(MissionError) as err:
        load_mission(path)
    text = str(err.value)
    assert text.startswith(f"{path}:4: tasks[1].module: the task module '{module}'") and problem in text, text
    assert "\n" not in text
