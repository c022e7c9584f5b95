"""murk against what a real ArduSub does (docs/ardusub.md), on vehicle_sim, which now behaves so by default: modes by
MAV_CMD_DO_SET_MODE confirmed by the heartbeat (no SET_MODE ACK), SURFACE's own hand-over to ALT_HOLD at the surface
ending a completed mission, a vehicle without a position waited for in preflight and then refused with what is
missing, a refused mode read from the ACK and the STATUSTEXT, NaN "unknown" fields counted apart from hostile
frames, the streams murk needs asked for, SIMSTATE as truth, and the pilot gain compensated. Each run ends with
the safe stop and a finished log."""

from __future__ import annotations

import glob

import pytest
from harness import murk, murk_run
from logread import events, read_all
from observer import act_when_armed
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from simclient import SimProcess
from wireproxy import WireProxy

from autonomy.link import Link, LinkError
from autonomy.run import RunOptions, run_mission
from autonomy.vehicle_time import LockstepTime

HOLD = """
name: {name}
safety: {{geofence: {{radius: 60}}, max_depth: 10, max_duration: 400}}
tasks:
  - {{kind: hold, depth: 2, duration: {duration}}}
  - {{kind: surface}}
"""


def _fly(tmp_path, text: str, *sim_params: str):
    (tmp_path / "m.yaml").write_text(text)
    said: list[str] = []
    res = run_mission(RunOptions(mission=str(tmp_path / "m.yaml"), lockstep=True, log_dir=str(tmp_path / "logs"),
                                 quiet=True, sim_params=sim_params), out=said.append, err=said.append)
    log = res.log or glob.glob(str(tmp_path / "logs" / "*.mcap"))[0]
    return res, read_all(log), said


def _finished(topics) -> dict:
    return [d for _, d in topics["/mission/events"] if d["event"] == "finished"][0]["detail"]


def test_a_mission_changes_modes_by_do_set_mode_and_surface_complete_ends_it(tmp_path):
    res, topics, _ = _fly(tmp_path, HOLD.format(name="modes", duration=10))
    assert res.code == 0, res.outcome
    sent = topics["/mavlink/255/191/COMMAND_LONG"]
    assert any(d["command"] == mavlink.MAV_CMD_DO_SET_MODE and d["param1"] == mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
               for _, d in sent)
    assert "/mavlink/255/191/SET_MODE" not in topics  # the command, never the message, on a vehicle that knows it
    ev = events(topics)
    assert "surface_complete" in ev  # SURFACE handed over to ALT_HOLD at the surface: the end, not an abort
    assert ev[-3:] == ["finish", "disarmed", "finished"]
    fin = _finished(topics)
    assert fin["link_hostile"] == 0 and fin["link_unknown_values"] > 0  # HOME_POSITION.q: NaN, "unknown"
    streams = [d["detail"] for _, d in topics["/mission/events"] if d["event"] == "streams"][0]
    assert streams["SCALED_PRESSURE2"] == {"hz": 2.0, "result": "MAV_RESULT_ACCEPTED"}
    ref = [d["detail"] for _, d in topics["/mission/events"] if d["event"] == "depth_reference"][0]
    assert ref["surface_hpa"] == 1013.25  # the ground pressure the vehicle calibrated (BARO2_GND_PRESS)


def test_a_vehicle_that_never_gets_a_position_is_waited_for_then_refused_with_what_is_missing(tmp_path):
    res, topics, said = _fly(tmp_path, HOLD.format(name="nopos", duration=10), "SIM_POS_DELAY=100000")
    assert res.code == 1
    assert "preflight: after 120 s still" in res.outcome and "an EKF origin" in res.outcome, res.outcome
    assert any(line.startswith("preflight: waiting") and "EKF_STATUS_REPORT" in line for line in said), said
    ev = events(topics)
    assert "armed" not in ev and ev[-1] == "finished"


def test_a_refused_mode_says_the_vehicles_reason():
    """GUIDED asked of a vehicle whose EKF has no position yet: the DO_SET_MODE ACK says FAILED and the link's
    error carries ArduSub's STATUSTEXT that follows it."""
    with SimProcess(seed=2, params={"SIM_POS_DELAY": 100000, "FS_PILOT_INPUT": 0}) as sim:
        link = Link(f"tcp:127.0.0.1:{sim.port}", clock=LockstepTime(), connect_timeout=10)
        try:
            link.start(heartbeat_timeout=10)
            with pytest.raises(LinkError) as refused:
                link.set_mode("GUIDED")
            link.set_mode("ALT_HOLD")  # a mode that needs no position is changed as asked
            assert link.mode == "ALT_HOLD"
        finally:
            link.close()
    assert str(refused.value) == ("mode change to GUIDED refused (MAV_RESULT_FAILED): Mode change failed: GUIDED "
                                  "requires position")


def test_simstate_is_the_truth_where_the_vehicle_sends_no_sim_state(tmp_path):
    (tmp_path / "m.yaml").write_text(HOLD.format(name="simstate", duration=10))
    with SimProcess(seed=2) as sim:
        proxy = WireProxy(sim.port, to_murk=lambda frame, msg: [] if msg.get_type() == "SIM_STATE" else [frame])
        proc, log = murk_run(tmp_path / "m.yaml", tmp_path / "logs", "--connect", f"tcp:127.0.0.1:{proxy.port}",
                             "--lockstep", "--yes", timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    truth = read_all(log)["/nav/truth"]
    assert truth and all(d["source"] == "SIMSTATE" and d["depth_known"] is False for _, d in truth)
    assert "estimator horizontal error vs truth" in murk("logs", "summary", log).stdout


def test_a_pilots_gain_change_is_compensated_in_murks_sticks(tmp_path):
    """The pilot halves ArduSub's joystick gain mid-pattern (a second station sets JS_GAIN_DEFAULT: vehicle_sim's
    live gain follows it, as ArduSub's follows its gain buttons): murk doubles its sticks, so the task's forward
    push keeps its size."""
    text = ("name: gain\nsafety: {geofence: {radius: 200}, max_depth: 10, max_duration: 400}\ntasks:\n"
            "  - kind: pattern\n    mode: ALT_HOLD\n    steps: [{duration: 40, x: 300}]\n")
    (tmp_path / "m.yaml").write_text(text)
    with SimProcess(seed=2) as sim:
        def halve_later(c) -> None:  # 10 vehicle s into the pattern (the vehicle's heartbeats are 1 Hz)
            for _ in range(10):
                c.wait_for(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1, timeout=30)
            c.send(mavlink.MAVLink_param_set_message(1, 1, b"JS_GAIN_DEFAULT", 0.25, mavlink.MAV_PARAM_TYPE_REAL32))

        pilot = act_when_armed(sim.port, halve_later)
        proc, log = murk_run(tmp_path / "m.yaml", tmp_path / "logs", "--connect", f"tcp:127.0.0.1:{sim.port}",
                             "--lockstep", "--yes", timeout=300)
        pilot.join(10)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    topics = read_all(log)
    gains = [d["detail"] for _, d in topics["/mission/events"] if d["event"] == "pilot_gain"]
    assert gains[0]["gain"] == 0.5 and any(g.get("compensation") == 2.0 for g in gains), gains
    xs = [d["x"] for _, d in topics["/mavlink/255/191/MANUAL_CONTROL"]]
    assert 300 in xs and 600 in xs  # the task's 300 at gain 0.5, then 600 at gain 0.25


def test_depth_is_taken_against_the_surface_pressure_measured_before_the_dive():
    """ArduSub SITL homed at 372 m reads -36,276 hPa at its surface: the first readings are the surface, no depth
    reaches the filter before them, and a reading 98.07 hPa higher is 1 m down (BARO_SPEC_GRAV 1)."""
    from autonomy.estimator import Estimator, EstimatorConfig
    from autonomy.nav_feed import SURFACE_SAMPLES, NavFeed

    feed = NavFeed(Estimator(EstimatorConfig()))
    surface = -36276.4
    fed = [feed.feed(mavlink.MAVLink_scaled_pressure2_message(100 * i, surface, 0.0, 1600), 0.1 * i)
           for i in range(SURFACE_SAMPLES + 1)]
    assert fed[:SURFACE_SAMPLES - 1] == [None] * (SURFACE_SAMPLES - 1) and fed[-1] == "depth"
    assert feed.calibrate_surface(1.0) == surface and not feed.surface_plausible
    assert feed.feed(mavlink.MAVLink_scaled_pressure2_message(5000, surface + 98.0665, 0.0, 1600), 5.0) == "depth"
    for k in range(20):
        feed.feed(mavlink.MAVLink_scaled_pressure2_message(5100 + 100 * k, surface + 98.0665, 0.0, 1600), 5.1 + 0.1 * k)
    assert abs(feed.est.estimate(7.1).x[2] - 1.0) < 0.05


def test_a_stream_another_station_slowed_is_an_event_and_asked_for_again(tmp_path):
    """A second station asks the vehicle for ATTITUDE at 1 Hz mid-flight (QGroundControl's stream requests at
    connect do so on BlueOS's shared channel): murk's watch sees it below half its 10 Hz and asks again. The station
    acts in wall time while murk steps the lockstep vehicle: the hold is long enough (150 vehicle s, ~3 wall s) that
    a station thread starved on a loaded machine still acts mid-flight (a 40 s hold once missed it)."""
    (tmp_path / "m.yaml").write_text(HOLD.format(name="streams", duration=150))
    with SimProcess(seed=2) as sim:
        qgc = act_when_armed(sim.port, lambda c: c.send(mavlink.MAVLink_command_long_message(
            1, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, mavlink.MAVLINK_MSG_ID_ATTITUDE, 1e6, 0, 0, 0, 0, 0)))
        proc, log = murk_run(tmp_path / "m.yaml", tmp_path / "logs", "--connect", f"tcp:127.0.0.1:{sim.port}",
                             "--lockstep", "--yes", timeout=300)
        qgc.join(10)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    topics = read_all(log)
    changed = [d["detail"] for _, d in topics["/mission/events"] if d["event"] == "stream_rate_changed"]
    assert changed and changed[0]["stream"] == "ATTITUDE" and changed[0]["measured_hz"] < 5.0, changed
    asked = [d for _, d in topics["/mavlink/255/191/COMMAND_LONG"]
             if d["command"] == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL and d["param1"] == mavlink.MAVLINK_MSG_ID_ATTITUDE]
    assert len(asked) >= 2  # at preflight, and again after the change
