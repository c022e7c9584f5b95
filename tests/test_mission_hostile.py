"""Hostile mission files and plans get one line, never a traceback: bounded reads (a directory, /dev/zero, a pipe,
a file too large), nesting limits, type checks on every field of a plan, non-scalar keys, numbers beyond what the
wire carries, long names shortened; a learner's save: lands under the log directory, and only when its task
finished. A test per kind of hostile file, then field-wise mutants by the hundred."""

import json
import os
import tempfile
from types import SimpleNamespace

import pytest
from fuzzmissions import try_mutants
from harness import MISSIONS, murk

from autonomy.geofence import Geofence
from autonomy.mission import MissionError, load_mission
from autonomy.run import log_path, place_saves
from autonomy.tasks import registry

LAKE = json.load(open(os.path.join(MISSIONS, "lake_survey.plan")))
HOLD = "  - {kind: hold, duration: 1}\n"
PLAN_MISSION = "name: x\nsafety: {geofence: {radius: 40}}\ntasks:\n  - {kind: survey, plan: p.plan}\n"


def _plan_text(mutate) -> str:
    p = json.loads(json.dumps(LAKE))
    mutate(p)
    return json.dumps(p, indent=4)


MISSION_CASES = {  # name: (mission text or bytes, the fragment its one line has)
    "20k_deep_flow": ("name: x\ntasks: " + "[" * 20000 + "]" * 20000 + "\n", "nesting depth"),
    "1400_deep_block": ("name: x\ntasks:\n" + "".join(" " * i + "- \n" for i in range(1, 1400)),
                        "nested deeper than 32 levels"),
    "non_scalar_key": ("name: x\n[1, 2]: 3\ntasks:\n" + HOLD, "a key must be plain text"),
    "non_scalar_param": ("name: x\nparams: {[1, 2]: 3}\ntasks:\n" + HOLD, "params: a key must be plain text"),
    "huge_number": ("name: x\ntasks:\n  - {kind: goto, n: 1.0e+300, e: 0, depth: 1}\n", "tasks[0].n: 1.0e+300 is out "
                    "of range"),
    "huge_param": ("name: x\nparams: {SIM_BUOYANCY: 1.0e+300}\ntasks:\n" + HOLD, "params.SIM_BUOYANCY: 1.0e+300"),
    "long_param_name": ("name: x\nparams: {" + "P" * 17 + ": 1}\ntasks:\n" + HOLD, "is not a parameter name"),
    "save_outside_logs": ("name: x\ntasks:\n  - {kind: learn_spgp, save: /tmp/evil.npz}\n", "tasks[0].save: must be "
                          "relative"),
    "save_climbs_out": ("name: x\ntasks:\n  - {kind: learn_spgp, save: a/../../evil.npz}\n", "no '..'"),
    "python_tag": ("name: x\ntasks:\n  - {kind: goto, n: !!python/object:os.system x, e: 0, depth: 1}\n",
                   "the tag !!python/object:os.system is not allowed"),
    "timestamp_tag": ("name: x\ntasks:\n  - {kind: hold, duration: !!timestamp x}\n", "the tag !!timestamp"),
    "5000_digits": ("name: x\ntasks:\n  - {kind: hold, duration: " + "9" * 5000 + "}\n", "not a plain value"),
    "nul_character": ("name: x\x00\ntasks:\n" + HOLD, "YAML syntax error"),
    "not_utf8": (b"name: \xff\xfe\ntasks:\n" + HOLD.encode(), "not UTF-8 text"),
    "control_chars_in_key": ('name: x\n"a\\nb\\u0007": 1\ntasks:\n' + HOLD, "unknown key 'a\\nb\\x07'"),
    "long_unknown_key": ("name: x\n" + "k" * 1000 + ": 1\ntasks:\n" + HOLD, "unknown key 'kkkk"),
    "longer_key": ("name: x\n" + "k" * 20000 + ": 1\ntasks:\n" + HOLD, "YAML syntax error"),
    "too_large": ("#" * (2 ** 20 + 1), "too large"),
}
PLAN_CASES = {  # name: (plan text, or a special file, and the fragment)
    "command_abc": (_plan_text(lambda p: p["mission"]["items"][0].__setitem__("command", "abc")),
                    "p.plan:20: mission.items[0].command: expected an integer, got 'abc'"),
    "items_zzz": (_plan_text(lambda p: p["mission"].__setitem__("items", "zzz")), "mission.items: expected a list"),
    "20k_deep": ('{"fileType": "Plan", "mission": {"items": ' + "[" * 20000 + "]" * 20000 + "}}",
                 "nested deeper than 32 levels"),
    "non_scalar_key": ('{"fileType": "Plan", "mission": {"items": [{[1, 2]: 3}]}}', "not a QGroundControl plan (JSON)"),
    "params_object": (_plan_text(lambda p: p["mission"]["items"][0].__setitem__("params", {"a": 1})),
                      "items[0].params: expected a list, got a mapping"),
    "frame_text": (_plan_text(lambda p: p["mission"]["items"][0].__setitem__("frame", "3")),
                   "items[0].frame: expected an integer"),
    "nan_altitude": (_plan_text(lambda p: p["mission"]["items"][0]["params"].__setitem__(6, float("nan"))),
                     "items[0].params[6]: expected a number, got 'NaN'"),
    "huge_latitude": (_plan_text(lambda p: p["mission"]["items"][0]["params"].__setitem__(4, 1e300)),
                      "items[0].params[4]: 1e+300 is out of range"),
    "home_text": (_plan_text(lambda p: p["mission"].__setitem__("plannedHomePosition", "home")),
                  "plannedHomePosition: expected a list"),
    "directory": ("dir", "p.plan: is a directory, not a plan file"),
    "dev_zero": ("devzero", "p.plan: is not a regular file"),
    "fifo": ("fifo", "p.plan: is not a regular file"),
    "symlink_loop": ("loop", "cannot read it"),
    "too_large": ("large", "too large"),
}


def _one_line(path: str, fragment: str, **kw) -> str:
    with pytest.raises(MissionError) as info:
        load_mission(path, **kw)
    msg = str(info.value)
    assert "\n" not in msg and "\r" not in msg and len(msg) < 1000 and "k" * 100 not in msg, msg
    assert fragment in msg, (fragment, msg)
    return msg


@pytest.mark.parametrize("name", sorted(MISSION_CASES))
def test_a_hostile_mission_is_one_line(tmp_path, name):
    text, fragment = MISSION_CASES[name]
    path = tmp_path / "m.yaml"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    assert _one_line(str(path), fragment).startswith(str(path))


@pytest.mark.parametrize("name", sorted(PLAN_CASES))
def test_a_hostile_plan_is_one_line(tmp_path, name):
    text, fragment = PLAN_CASES[name]
    plan = tmp_path / "p.plan"
    if text == "dir":
        plan.mkdir()
    elif text == "devzero":
        plan.symlink_to("/dev/zero")
    elif text == "fifo":
        os.mkfifo(plan)
    elif text == "loop":
        plan.symlink_to(plan)
    elif text == "large":
        plan.write_bytes(b" " * (4 * 2 ** 20 + 1))
    else:
        plan.write_text(text)
    (tmp_path / "m.yaml").write_text(PLAN_MISSION)
    assert _one_line(str(tmp_path / "m.yaml"), fragment).startswith(str(plan))


def test_a_plan_name_with_a_nul_byte_is_one_line(tmp_path):
    # the long reliability run's 10^5 mutants found it: os.open raised ValueError on the name (a traceback)
    path = tmp_path / "m.yaml"
    path.write_text(PLAN_MISSION.replace("p.plan", '"p\\0.plan"'))
    assert "p\\0.plan: a plan file name cannot hold a NUL byte" in _one_line(str(path), "NUL byte")


def test_a_mission_that_is_not_a_file_is_one_line(tmp_path):
    (tmp_path / "d.yaml").mkdir()
    _one_line(str(tmp_path / "d.yaml"), "is a directory, not a mission file")
    _one_line("/dev/zero", "is not a regular file")
    _one_line(str(tmp_path / ("n" * 300 + ".yaml")), "cannot read it: File name too long")
    _one_line(str(tmp_path / "nope.yaml"), "no such mission file")


@pytest.mark.slow
def test_murk_run_gives_hostile_files_one_line_and_exit_2(tmp_path):
    (tmp_path / "d.yaml").mkdir()
    (tmp_path / "deep.yaml").write_text(MISSION_CASES["20k_deep_flow"][0])
    (tmp_path / "p.plan").symlink_to("/dev/zero")
    (tmp_path / "m.yaml").write_text(PLAN_MISSION)
    for path in ("d.yaml", "deep.yaml", "m.yaml"):
        proc = murk("run", str(tmp_path / path), "--lockstep", "--log-dir", str(tmp_path / "logs"), timeout=60)
        lines = proc.stderr.strip().splitlines()
        assert proc.returncode == 2 and len(lines) == 1 and "Traceback" not in proc.stderr, (path, proc.stderr)
    assert not (tmp_path / "logs").exists()  # refused before anything was opened


def test_a_long_mission_name_is_cut_safely_in_the_log_name(tmp_path):
    a, b = log_path(str(tmp_path), "n" * 300), log_path(str(tmp_path), "n" * 299 + "m")
    assert a != b and len(os.path.basename(a)) < 100
    for p in (a, b, log_path(str(tmp_path), "../../x\n/y"), log_path(str(tmp_path), "...")):
        assert os.path.dirname(p) == str(tmp_path)
        open(p, "w").close()
    m = tmp_path / "long.yaml"
    m.write_text("name: " + "n" * 300 + "\ntasks:\n" + HOLD)
    assert load_mission(str(m)).name == "n" * 300


def test_save_goes_under_the_log_directory_unless_the_command_line_names_another(tmp_path):
    mission = load_mission(os.path.join(MISSIONS, "rings.yaml"))
    place_saves(mission, str(tmp_path / "logs"), None)
    assert mission.tasks[0].options["save"] == str(tmp_path / "logs" / "rings_spgp.npz")
    mission = load_mission(os.path.join(MISSIONS, "rings.yaml"))
    place_saves(mission, str(tmp_path / "logs"), str(tmp_path / "elsewhere.npz"))
    assert mission.tasks[0].options["save"] == str(tmp_path / "elsewhere.npz")
    two = tmp_path / "two.yaml"
    two.write_text("name: two\ntasks:\n  - {kind: learn_spgp, save: a.npz}\n  - {kind: learn_hetero_pg}\n")
    with pytest.raises(MissionError, match="--save names one learner's file, but the mission has 2 tasks that save"):
        place_saves(load_mission(str(two)), str(tmp_path / "logs"), str(tmp_path / "x.npz"))


def test_a_learner_saves_only_when_its_task_finished(tmp_path):
    kind = registry.get("learn_spgp")
    saved = tmp_path / "logs" / "sub" / "rings.npz"
    options = {**kind.defaults(), "save": str(saved), "pseudo_inputs": 5}
    ctx = SimpleNamespace(geofence=Geofence(radius=60), emit=lambda *a: None, log=lambda *a: None, jobs=None)
    task = kind.load()(options, ctx)
    task.close()  # aborted mid-way: nothing written
    assert not saved.exists()
    task.done = True
    task.close()
    assert saved.exists()


def test_three_hundred_field_wise_mutants_give_one_line_each():
    with tempfile.TemporaryDirectory() as folder:
        r = try_mutants(300, seed=21, folder=folder)
    assert r["tracebacks"] == 0 and r["not_one_line"] == 0, r["examples"]
    assert r["tried"] == 300 and 0 < r["accepted"] < 150
    assert r["reached"]["tasks"] > 100 and r["refused_at"]["plan"] > 30 and r["refused_at"]["syntax"] > 5
