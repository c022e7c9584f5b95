"""QGroundControl plans read as QGroundControl and ArduSub mean them: frames 0 (AMSL against the plan's home or the
EKF origin) and 3 (relative), 10 refused; per-item depths (the task's depth an optional override); DO_CHANGE_SPEED and
NAV_LOITER_TIME kept; every other item refused at its line; every target checked against the geofence, the depth
limit and the wire at load."""

import copy
import json
import os

import pytest
from harness import MISSIONS

from autonomy.geodesy import Origin
from autonomy.mission import MissionError, check_targets, load_mission
from autonomy.tasks.api import Leg, auto_layout
from autonomy.tasks.places import legs

LAKE = json.load(open(os.path.join(MISSIONS, "lake_survey.plan")))
HOME = tuple(LAKE["mission"]["plannedHomePosition"])
MISSION = "name: x\nsafety: {geofence: {radius: 40}, max_depth: 10}\ntasks:\n  - {kind: survey, plan: p.plan%s}\n"


def _load(tmp_path, plan, extra="", origin=None, mission=MISSION):
    (tmp_path / "p.plan").write_text(json.dumps(plan, indent=4))
    (tmp_path / "m.yaml").write_text(mission % extra)
    return load_mission(str(tmp_path / "m.yaml"), origin=origin)


def _refused(tmp_path, plan, *fragments, extra="", origin=None):
    with pytest.raises(MissionError) as info:
        _load(tmp_path, plan, extra, origin)
    msg = str(info.value)
    assert "\n" not in msg
    for f in fragments:
        assert f in msg, (f, msg)
    return msg


def _plan(mutate):
    p = copy.deepcopy(LAKE)
    mutate(p)
    return p


def _items(p):
    return p["mission"]["items"]


def test_the_lake_plan_reads_as_planned():
    m = load_mission(os.path.join(MISSIONS, "lake_survey.yaml"))
    assert m.home == HOME and (m.origin.lat, m.origin.lon, m.origin.alt) == HOME
    got = legs(m.tasks[0].options["waypoints"], m.origin)
    assert [round(g.depth, 6) for g in got] == [4.0, 3.0, 5.0, 2.0, 0.0]  # frames 0, 3, 3, 0, 3
    assert [g.speed for g in got] == [None, 0.3, 0.3, 0.7, 0.7]
    assert [g.hold for g in got] == [0.0, 0.0, 15.0, 0.0, 0.0]
    assert [(round(g.n, 2), round(g.e, 2)) for g in got] == [(6, 0), (6, 10), (0, 10), (0, 0), (0, 0)]
    assert got[2].source == os.path.join(MISSIONS, "lake_survey.plan") + ":69"


def test_frame_0_without_a_home_is_against_the_origin_and_checked_when_it_is_known(tmp_path):
    plan = _plan(lambda p: p["mission"].pop("plannedHomePosition"))
    m = _load(tmp_path, plan)  # no home, no origin: the AMSL depths wait for one
    assert m.home is None and m.origin is None
    deep = Origin(HOME[0], HOME[1], 375.0)
    assert legs(m.tasks[0].options["waypoints"], deep)[0].depth == pytest.approx(7.0)  # 375 - 368
    check_targets(m, deep)
    with pytest.raises(MissionError) as info:
        check_targets(m, Origin(HOME[0], HOME[1], 0.0))  # the surface at 0 m AMSL: 368 m is far above it
    assert "p.plan:15: mission.items[0]: depth -368 m is above the surface" in str(info.value)
    assert "the EKF origin" in str(info.value)
    _refused(tmp_path, plan, "deeper than safety.max_depth (10 m)", origin=Origin(HOME[0], HOME[1], 390.0))


def test_the_task_depth_overrides_every_item(tmp_path):
    m = _load(tmp_path, LAKE, ", depth: 2.5")
    assert {g.depth for g in legs(m.tasks[0].options["waypoints"], m.origin)} == {2.5}


def test_lat_lon_zero_is_where_the_previous_item_left_off_and_a_waypoint_holds_its_param1(tmp_path):
    def mutate(p):
        _items(p)[3]["params"][4:6] = [0, 0]  # the loiter: where the previous item left off
        _items(p)[0]["params"][0] = 4.0  # hold 4 s at the first waypoint
    m = _load(tmp_path, _plan(mutate))
    got = legs(m.tasks[0].options["waypoints"], m.origin)
    assert (got[2].n, got[2].e) == (got[1].n, got[1].e) and got[2].depth == 5.0
    assert got[0].hold == 4.0


def test_speed_no_change_and_refused_speeds(tmp_path):
    m = _load(tmp_path, _plan(lambda p: _items(p)[4]["params"].__setitem__(1, -1)))
    assert [g.speed for g in legs(m.tasks[0].options["waypoints"], m.origin)][3:] == [0.3, 0.3]
    _refused(tmp_path, _plan(lambda p: _items(p)[1]["params"].__setitem__(0, 2)), "p.plan:", "items[1].params[0]",
             "speed type 2 is not supported")
    _refused(tmp_path, _plan(lambda p: _items(p)[1]["params"].__setitem__(1, 50)), "speed 50 m/s")


@pytest.mark.parametrize("command,fragment", [
    (20, "command 20 (NAV_RETURN_TO_LAUNCH) is not supported: ArduSub has no return to launch"),
    (21, "command 21 (NAV_LAND) is not supported"), (17, "never ends"), (22, "does not take off"),
    (177, "DO_JUMP"), (206, "command 206 (DO_SET_CAM_TRIGG_DIST) is not supported: murk flies only 16 NAV_WAYPOINT"),
    (31337, "command 31337 (unknown)")])
def test_every_other_item_is_refused_at_its_line(tmp_path, command, fragment):
    msg = _refused(tmp_path, _plan(lambda p: _items(p)[2].__setitem__("command", command)), fragment)
    assert msg.startswith(f"{tmp_path / 'p.plan'}:55: mission.items[2].command:"), msg  # the command's line


@pytest.mark.parametrize("mutate,fragments", [
    (lambda p: _items(p)[0].__setitem__("frame", 10), ["items[0].frame", "frame 10 (altitude above terrain)",
                                                       "no terrain model"]),
    (lambda p: _items(p)[0].__setitem__("frame", 2), ["frame 2 is not supported",
                                                      "allowed: 0 GLOBAL, 3 GLOBAL_RELATIVE_ALT"]),
    (lambda p: _items(p).append({"type": "ComplexItem", "complexItemType": "survey"}),
     ["items[7]", "ComplexItem (survey) is not supported"]),
    (lambda p: p["geoFence"]["circles"].append({"circle": {"center": [0, 0], "radius": 5}}),
     ["geoFence.circles", "safety.geofence"]),
    (lambda p: _items(p)[0]["params"].pop(), ["items[0].params", "7 numbers"]),
    (lambda p: _items(p)[0]["params"].__setitem__(4, None), ["items[0].params[4]", "needs a number"]),
    (lambda p: _items(p)[0]["params"].__setitem__(4, 95.0), ["latitude 95", "+-90"]),
    (lambda p: _items(p)[0]["params"].__setitem__(0, -3), ["hold time -3 s"]),
    (lambda p: _items(p)[0].__setitem__("autoContinue", "yes"), ["items[0].autoContinue", "true or false"]),
    (lambda p: p["mission"].__setitem__("plannedHomePosition", [1, 2]), ["plannedHomePosition",
                                                                         "a list of 3 numbers"]),
    (lambda p: _items(p).clear(), ["mission.items", "no NAV_WAYPOINT"]),
    (lambda p: p.__setitem__("fileType", "Mission"), ["not a QGroundControl plan"]),
])
def test_a_plan_field_a_person_got_wrong_is_one_line(tmp_path, mutate, fragments):
    _refused(tmp_path, _plan(mutate), "p.plan:", *fragments)


def test_an_out_of_fence_target_is_refused_at_load(tmp_path):
    far = _plan(lambda p: _items(p)[5]["params"].__setitem__(5, HOME[1] + 170.0))  # ~13,000 km east
    msg = _refused(tmp_path, far, "outside the geofence (safety.geofence radius 40 m)")
    assert msg.startswith(f"{tmp_path / 'p.plan'}:104: mission.items[5]:") and " km from the origin" in msg
    (tmp_path / "g.yaml").write_text("name: g\nsafety: {geofence: {radius: 5000}}\ntasks:\n"
                                     "  - {kind: goto, lat: -47.0, lon: 8.5, depth: 2}\n")
    with pytest.raises(MissionError) as info:  # with the origin named (murk run --origin), a goto's lat/lon too
        load_mission(str(tmp_path / "g.yaml"), origin=Origin(47.3769, 8.5417, 0.0))
    msg = str(info.value)
    assert msg.startswith(f"{tmp_path / 'g.yaml'}:4: tasks[0]:") and "outside the geofence" in msg
    (tmp_path / "n.yaml").write_text("name: n\nsafety: {geofence: {radius: 5000}}\ntasks:\n"
                                     "  - {kind: goto, n: 16000000, e: 0, depth: 2}\n")
    m = load_mission(str(tmp_path / "n.yaml"))  # no origin yet: the embedded simulator's or the vehicle's
    with pytest.raises(MissionError, match="16000.0 km from the origin .* outside the geofence"):
        check_targets(m, Origin(47.3769, 8.5417, 0.0))


def test_targets_beyond_the_wire_or_the_globe_are_refused(tmp_path):
    (tmp_path / "w.yaml").write_text("name: w\ntasks:\n  - {kind: goto, n: 3.0e+38, e: 0, depth: 2}\n")
    with pytest.raises(MissionError, match="tasks.0.: target .* is off the globe"):
        load_mission(str(tmp_path / "w.yaml"), origin=Origin(47.3769, 8.5417, 0.0))
    (tmp_path / "l.yaml").write_text("name: l\nsafety: {max_depth: 4}\ntasks:\n"
                                     "  - {kind: learn_spgp, start: [0, 0], goal: [8, 0], depth: 2}\n"
                                     "  - {kind: learn_spgp, start: [0, 0], goal: [900, 0], depth: 2}\n")
    m = load_mission(str(tmp_path / "l.yaml"))
    m.safety.geofence.radius = 60.0
    with pytest.raises(MissionError, match=r"l.yaml:5: tasks\[1\]: target \(900.0, 0.0\) m"):
        check_targets(m, Origin(47.3769, 8.5417, 0.0))


def test_a_survey_of_waypoints_needs_a_depth(tmp_path):
    (tmp_path / "s.yaml").write_text("name: s\ntasks:\n  - {kind: survey, waypoints: [[0, 1]]}\n")
    with pytest.raises(MissionError, match=r"s.yaml:3: tasks\[0\].depth: missing \(a survey of waypoints needs"):
        load_mission(str(tmp_path / "s.yaml"))


def test_auto_layout_puts_a_speed_change_before_each_leg_whose_speed_changes():
    got = auto_layout([Leg(0, 0, 1), Leg(1, 0, 1, speed=0.3), Leg(2, 0, 1, speed=0.3, hold=5), Leg(3, 0, 1, speed=1)])
    assert got == [("nav", 0), ("speed", 1), ("nav", 1), ("nav", 2), ("speed", 3), ("nav", 3)]
