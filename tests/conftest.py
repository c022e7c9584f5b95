"""Fixtures for the tests. Helpers live in harness.py (murk CLI, flying a mission, truth), simclient.py (a
pymavlink ground station on a simulator process) and logread.py (the plain mcap reader).

Markers: `slow` (more than ~10 s; `make test-fast` leaves them out) and `serial` (free-running timing, load or a
Ray cluster: `make test` runs these after the rest, alone, since the parallel workers would disturb them)."""

import os
import sys

os.environ.setdefault("MAVLINK20", "1")
sys.path.insert(0, os.path.dirname(__file__))

import pytest  # noqa: E402


def pytest_addoption(parser):
    parser.addoption("--connect", default=None, metavar="CONN",
                     help="tests/test_ardusub_conformance.py: the ArduSub endpoint to test (a pymavlink connection "
                          "string: ArduSub SITL, a bench vehicle); default: a murk simulator the suite starts")


@pytest.fixture
def client():
    """A ground station (255/191) on a fresh lockstep simulator, seed 1. It streams no MANUAL_CONTROL, so the
    pilot-input failsafe (ArduSub's default FS_PILOT_INPUT 2 disarms) is set off explicitly."""
    from simclient import Client, SimProcess

    with SimProcess(seed=1, params={"FS_PILOT_INPUT": 0}) as sim:
        c = Client(sim.port)
        yield c
        c.close()


@pytest.fixture
def sim_client():
    """A factory: sim_client(seed=..., params={...}, extra=[...], lockstep=True) -> a Client connected to a fresh
    simulator process (`.sim` is the process), all stopped when the test ends."""
    from simclient import Client, SimProcess

    started = []

    def make(seed: int = 1, **kw):
        sim = SimProcess(seed=seed, **kw).__enter__()
        c = Client(sim.port)
        c.sim = sim
        started.append((sim, c))
        return c

    yield make
    for sim, c in started:
        c.close()
        sim.__exit__(None, None, None)


# Tests that run alone after the rest in `make test` (the parallel workers would disturb them): free-running
# timing, wall-clock counts, load, a Ray cluster. A test can also say so itself with @pytest.mark.serial.
SERIAL = (
    "test_executor_e2e.py::test_demo_free_running_at_speedup_10",
    "test_executor_e2e.py::test_kill_9_leaves_a_readable_log_and_no_simulator",
    "test_link_estimator.py::test_vehicle_clock_extrapolates_and_detects_a_reboot",
    "test_link_estimator.py::test_heartbeats_and_manual_control_keep_going_and_a_pilot_pauses_ours",
    "test_sim_robustness.py::test_free_running_speedup_10",
    "test_sim_robustness.py::test_garbage_and_hostile_frames_on_tcp_and_udp",
    "test_learn_hetero_pg_task.py::test_free_running_at_10x_one_update_misses_no_deadlines",
    "test_learn_spgp_task.py::test_free_running_rings_with_fits_has_at_most_one_percent_deadline_misses",
    "test_runtime_seams.py::test_sigint_mid_mission_stops_safely_at_the_tick_rate",
    "test_runtime_seams.py::test_a_failing_keepalive_is_logged_and_the_mission_goes_on",
    "test_safe_stop.py::test_a_dead_receive_thread_is_noticed_and_the_vehicle_is_disarmed",
    "test_sweep_ray.py::",
    "test_keepalive_load.py::",  # the demo at 20x under a 2-core burner: load is what it measures
    "test_kill_external.py::",  # free-running at 5x: the vehicle's failsafe timing after a kill -9
    "test_udp_flight.py::",  # free-running at 5x over UDP (lockstep cannot start over UDP)
)
# The genuinely slow tests (measured: more than ~10 s of wall time each on the 2-core development machine; the
# numbers are in docs/benchmarks.md). `make test-fast` leaves them out; a test can also mark itself.
SLOW = (
    "test_learn_hetero_pg_task.py::", "test_learn_spgp_task.py::test_trained_learner",
    "test_learn_spgp_task.py::test_replay_of_a_logged_run", "test_drive.py::test_drive_20000_steps",
    "test_learn_spgp_task.py::test_the_run_ends_with_the_greedy_evaluation",
    "test_drive.py::test_an_untrained_learner", "test_executor_e2e.py::test_estimator_beats_dead_reckoning",
    "test_executor_e2e.py::test_lockstep_runs_are_reproducible", "test_distributional.py::test_tabular_qtd_two_state",
    "test_reproduce.py::test_quick_reproduction", "test_reproduce.py::test_figures_3_6", "test_stream_digests.py::",
    "test_hardening.py::test_every_parameter",
    "test_fuzz.py::test_twenty_thousand_hostile_frames_into_the_link", "test_sweep.py::test_a_killed_sweep",
    "test_executor_e2e.py::test_pilot_input_failsafe", "test_executor_e2e.py::test_link_cut_mid_mission",
    "test_packaging.py::", "test_task_plugins.py::test_the_orbit_plugin_flies",
    "test_plan_flight.py::", "test_mission_hostile.py::test_murk_run_gives_hostile_files",
    "test_pilot_override.py::",  # two lockstep flights whose steps wait for the pilot's thread (12-16 s each, loaded)
    # ArduSub's autotest replayed with its own timings: each flies 60-400 s of vehicle time (the rest of
    # test_ardusub_conformance.py stays in the fast set)
    "test_ardusub_conformance.py::test_dive_mission", "test_ardusub_conformance.py::test_motor_thrust_hover",
    "test_ardusub_conformance.py::test_altitude_hold", "test_ardusub_conformance.py::test_dive_manual",
    "test_ardusub_conformance.py::test_guided_wp_relative_alt", "test_ardusub_conformance.py::test_guided_pos_vel",
    "test_ardusub_conformance.py::test_do_reposition",
    "test_ch4_convergence.py::test_tabular_split",  # two 100k-step continual runs (the printed budget)
)


def pytest_collection_modifyitems(config, items):
    for item in items:
        node = item.nodeid.split("/")[-1]
        if any(node.startswith(s) for s in SERIAL):
            item.add_marker(pytest.mark.serial)
        if any(node.startswith(s) for s in SLOW) or item.get_closest_marker("serial"):
            item.add_marker(pytest.mark.slow)
