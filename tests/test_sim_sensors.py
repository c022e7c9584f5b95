"""Sensor error models, measured over the wire in lockstep with seeded runs (statistics and tolerances stated)."""

import math
import statistics

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from simclient import Client, SimProcess, truth_depth, truth_ne

from vehicle_sim.geodesy import Origin
from vehicle_sim.sensors.usbl import SOUND_SPEED, usbl_sigma

QUIET = {"SR0_EXT_STAT": 0, "SR0_RC_CHAN": 0, "SR0_RAW_SENS": 0, "SR0_EXTRA2": 0, "SR0_EXTRA3": 0,
         "SIM_CURR_VAR": 0.0, "FS_PILOT_INPUT": 0}  # the clients stream no MANUAL_CONTROL before they arm
DRIFT_BAND = (1.0, 2.0)  # m after 120 s: "about 1 m of drift every 1-2 minutes" (dissertation 5.5.4)
RUNS = 24


def dead_reckoning_error(seed: int) -> float:
    """Horizontal error (m) of the autopilot's DVL dead reckoning after 120 s at a constant ~0.5 m/s."""
    with SimProcess(seed=seed, params={**QUIET, "SR0_EXTRA1": 0}, extra=["--start", "0,0,5"]) as sim:
        c = Client(sim.port)
        c.run(3.0, step_ms=500)
        c.arm()
        c.set_mode("ALT_HOLD")
        lp0, ss0 = c.latest("LOCAL_POSITION_NED"), c.latest("SIM_STATE")
        c.run(120.0, step_ms=500, manual=(350, 0, 500, 0))
        lp1, ss1 = c.latest("LOCAL_POSITION_NED"), c.latest("SIM_STATE")
        (n0, e0), (n1, e1) = truth_ne(ss0), truth_ne(ss1)
        c.close()
    assert math.hypot(n1 - n0, e1 - e0) > 40.0  # it did travel at constant speed
    return math.hypot((lp1.x - lp0.x) - (n1 - n0), (lp1.y - lp0.y) - (e1 - e0))


@pytest.mark.slow
def test_dvl_dead_reckoning_drift_median_in_band():
    errors = [dead_reckoning_error(seed) for seed in range(100, 100 + RUNS)]
    median = statistics.median(errors)
    print(f"DVL dead-reckoning error after 120 s over {RUNS} runs: median {median:.2f} m, "
          f"p10 {np.percentile(errors, 10):.2f}, p90 {np.percentile(errors, 90):.2f}")
    assert DRIFT_BAND[0] <= median <= DRIFT_BAND[1]


def test_dvl_bottom_lock_lost_above_max_altitude():
    with SimProcess(seed=5, params={**QUIET, "SIM_WATER_DEPTH": 80, "SIM_DVL_MAXALT": 50}) as sim:
        c = Client(sim.port)
        start = len(c.log)
        c.run(3.0)
        deltas = [s.msg for s in c.of_type("VISION_POSITION_DELTA", start)]
        assert len(deltas) >= 14 and all(m.confidence == 0 for m in deltas)
        ranges = [s.msg for s in c.of_type("DISTANCE_SENSOR", start)]
        assert all(m.current_distance > m.max_distance for m in ranges)
        assert c.set_mode("GUIDED").result == mavlink.MAV_RESULT_FAILED  # no bottom lock, no position
        c.set_param("SIM_WATER_DEPTH", 30)
        start = len(c.log)
        c.run(3.0)
        deltas = [s.msg for s in c.of_type("VISION_POSITION_DELTA", start)]
        assert all(m.confidence == 100 for m in deltas[1:])
        assert c.latest("DISTANCE_SENSOR").current_distance == pytest.approx(3000, abs=5)
        assert c.set_mode("GUIDED").result == mavlink.MAV_RESULT_ACCEPTED


def usbl_errors(start_ned, params, seed, seconds=210.0):
    """Per-axis errors of each GPS_INPUT fix divided by the model std at the vehicle's true range."""
    o = Origin()
    with SimProcess(seed=seed, params={**QUIET, "SIM_USBL_RATE": 10, **params},
                    extra=["--start", ",".join(str(x) for x in start_ned)]) as sim:
        c = Client(sim.port)
        c.run(seconds, step_ms=1000)
        ss = c.latest("SIM_STATE")  # disarmed, calm: the vehicle floats where it started
        n, e = truth_ne(ss)
        d = truth_depth(ss)
        fixes = [s.msg for s in c.of_type("GPS_INPUT")]
        c.close()
    rel = (n, e, d)
    sigma = usbl_sigma(int(params.get("SIM_USBL_MODEL", 0)), rel, 1.0, 1e-4, params.get("SIM_USBL_FLOOR", 0.1),
                       params.get("SIM_USBL_K", 0.01))
    out = []
    for f in fixes:
        fn, fe = o.to_ne(f.lat / 1e7, f.lon / 1e7)
        out.append(((fn - n) / sigma, (fe - e) / sigma, ((o.alt - f.alt) - d) / sigma))
        assert f.horiz_accuracy == pytest.approx(sigma, rel=1e-3)  # honest reported accuracy
    return np.array(out), sigma


@pytest.mark.slow
@pytest.mark.parametrize("model", [0, 1])
def test_usbl_noise_normalised_by_the_model_std_is_unit(model):
    table = []
    for r in (10.0, 100.0, 150.0):
        start = (r * 0.8, r * 0.6, 0.0)
        errs, sigma = usbl_errors(start, {"SIM_USBL_MODEL": model}, seed=int(r) + 7 * model)
        assert len(errs) >= 2000
        stds = errs.std(axis=0)
        table.append((r, sigma, *stds))
        assert np.all(np.abs(stds - 1.0) < 0.10), (r, stds)
        assert np.all(np.abs(errs.mean(axis=0)) < 0.1)
    print(f"USBL model {model}: range, sigma, normalised std n/e/d:", table)


def test_no_usbl_fix_beyond_max_range():
    with SimProcess(seed=9, params={**QUIET, "SIM_USBL_RATE": 4}, extra=["--start", "150,150,0"]) as sim:
        c = Client(sim.port)
        c.run(20.0, step_ms=1000)
        assert not c.of_type("GPS_INPUT")  # 212 m > SIM_USBL_MAXR = 200 m
        c.set_param("SIM_USBL_MAXR", 250)
        c.run(5.0, step_ms=1000)
        assert len(c.of_type("GPS_INPUT")) >= 15


def test_usbl_latency_is_range_over_sound_speed_plus_processing():
    delay = 0.25
    start = (120.0, 50.0, 10.0)
    with SimProcess(seed=9, params={**QUIET, "SIM_USBL_DELAY": delay}, extra=["--start", "120,50,10"]) as sim:
        c = Client(sim.port)
        c.run(12.0, step_ms=20)
        fixes = c.of_type("GPS_INPUT")
    expected = math.dist(start, (0, 0, 0)) / SOUND_SPEED + delay
    assert len(fixes) >= 10
    for s in fixes:
        latency = s.t - s.msg.time_usec / 1e6
        assert latency == pytest.approx(expected, abs=0.021)  # one lockstep step of 20 ms


def test_usbl_reported_accuracy_modes_and_zero_time():
    with SimProcess(seed=9, params={**QUIET, "SIM_USBL_ACC": 1, "SIM_USBL_ACC_C": 3.5, "SIM_USBL_TZERO": 1},
                    extra=["--start", "50,0,0"]) as sim:
        c = Client(sim.port)
        c.run(5.0, step_ms=500)
        fixes = [s.msg for s in c.of_type("GPS_INPUT")]
    assert fixes and all(f.horiz_accuracy == 3.5 and f.time_usec == 0 for f in fixes)
    assert all(f.get_srcComponent() == 220 and f.fix_type == 3 for f in fixes)
