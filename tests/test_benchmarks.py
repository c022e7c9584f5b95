"""The benchmarks cannot rot: each file in benchmarks/ runs in its `--smoke` mode (seconds: its smallest
configuration, through the real code path) in a subprocess, and its one JSON line must parse and hold the keys of
its full run (docs/benchmarks.md), the machine's CPU among them. A benchmark added without an entry in KEYS fails
test_every_benchmark_has_a_smoke_test."""

from __future__ import annotations

import glob
import importlib.util
import json
import os
import re
import secrets
import subprocess
import sys
import tempfile

import pytest
from harness import ROOT

BENCHMARKS = os.path.join(ROOT, "benchmarks")
SMOKE_TIMEOUT_S = 240  # wall s one smoke run may take before it counts as hung (they take 1-15 s)

# benchmark -> the top-level keys of its JSON line (a full run's, which the smoke line must hold too)
KEYS: dict[str, set[str]] = {
    "reference": {"cpu", "cpus", "load_avg_1m", "bare_loop_ms", "bare_loop_iterations"},
    "executor_tick": {"tick_p50_ms", "tick_p99_ms", "reference_ms", "p50_over_reference", "p99_over_reference",
                      "deadline_misses", "speedup", "ticks", "exit_code", "cpu"},
    "gp_sarsa_step": {"m", "spgp_us", "exact_us", "lowrank_us", "fit_iterations", "lowrank_dictionary", "cpu"},
    "hetero_update": {"model_update_s", "policy_step_s", "world", "N", "T", "model_update_cold_s", "em_iterations",
                      "gradient_samples", "heldout_position_nlpd", "reference_ms", "model_update_over_reference",
                      "policy_step_over_reference", "cpu"},
    "keepalive_load": {"runs", "speedup", "burner_cores", "completed", "aborted", "max_vehicle_gap_s",
                       "max_murk_gap_s", "gap_limit_s", "runs_over_limit", "gap_over_limit",
                       "vehicle_over_murk_gap", "keepalive_realtime", "max_unread_bytes", "wall_s", "cpu"},
    "log_read": {"file_mb", "payload_mb", "mb_per_s", "messages_per_s", "json_loads_mb_per_s", "over_json_loads",
                 "cpu"},
    "qtd_throughput": {"obs_dim", "active_features", "atoms", "steps_per_s", "plain_steps_per_s", "speedup",
                       "end_to_end_steps_per_s", "obs_gen_us", "cpu_steps_per_s", "cpu_plain_steps_per_s",
                       "cpu_speedup", "cpu_end_to_end_steps_per_s", "cpu_obs_gen_us", "warmup_s", "cpu"},
    # its smoke mode is the hostile files and one defence probe: those parts' keys
    "reliability": {"mode", "tracebacks", "missions_tried", "missions_accepted", "missions_tracebacks",
                    "missions_not_one_line", "missions_refused_at", "missions_reached", "missions_load_ms",
                    "vanished_probes", "vanished_logs_lost", "vanished_left_armed", "vanished_outcome",
                    "defence_murk_killed", "defence_probe_failures", "defence_wall_s", "parse_frames_per_s",
                    "cpu_model", "cpus", "load_avg_start", "wall_s"},
    "sim_realtime": {"realtime_factor", "physics_step_us", "messages_per_s", "physics_bound_x", "over_physics_bound",
                     "cpu"},
    "sweep_scaling": {"figure", "trial", "trials_per_config", "trial_s", "cpus", "local_1_trials_per_s",
                      "local_2_trials_per_s", "ray_1_trials_per_s", "ray_2_trials_per_s", "efficiency_local_2",
                      "efficiency_ray_2", "ray_vs_local_1", "ray_overhead_ms", "local_overhead_ms", "bare_call_ms",
                      "ray_start_s", "cpu"},
    "wgf_update": {"atoms", "eps0.25", "eps0.01", "cpu"},
    "vehicle_path": {"mission", "lockstep_demo_x", "sim_free_x", "lockstep_over_sim", "goal_lockstep_over_sim",
                     "lockstep_vehicle_s", "lockstep_wall_s", "receive_us_per_msg", "parse_us_per_msg",
                     "receive_over_parse", "goal_receive_over_parse", "executor_cpu_share_20x", "free_speedup",
                     "messages_in", "link_received", "link_unknown", "messages_parsed", "murk_cpu_s",
                     "murk_startup_cpu_s", "free_wall_s", "lockstep_exit_codes", "free_exit_codes", "cpu", "cpus",
                     "load_avg_start", "wall_s"},
}
RAY_KEYS = ("ray_1_trials_per_s", "ray_2_trials_per_s", "efficiency_ray_2", "ray_vs_local_1", "ray_overhead_ms",
            "ray_start_s")
WGF_KEYS = {"update_ms", "gradient_steps", "autograd_ms", "autograd_steps", "speedup", "max_particle_gap"}
HAVE_RAY = importlib.util.find_spec("ray") is not None


def smoke(name: str, *extra: str, env: dict | None = None) -> dict:
    """`python benchmarks/NAME.py --smoke EXTRA...`: its one stdout line, parsed, checked for KEYS[name]."""
    proc = subprocess.run([sys.executable, os.path.join(BENCHMARKS, f"{name}.py"), "--smoke", *extra],
                          capture_output=True, text=True, timeout=SMOKE_TIMEOUT_S, cwd=ROOT, env=env,
                          stdin=subprocess.DEVNULL)
    assert proc.returncode == 0, proc.stderr[-3000:]
    lines = proc.stdout.strip().splitlines()
    assert len(lines) == 1, proc.stdout[-3000:]
    line = json.loads(lines[0])
    assert line["benchmark"] == name
    missing = KEYS[name] - line.keys()
    assert not missing, f"{name}: no {sorted(missing)} in {lines[0]}"
    cpu = line.get("cpu", line.get("cpu_model"))
    assert isinstance(cpu, str) and cpu, lines[0]
    return line


def test_every_benchmark_has_a_smoke_test():
    names = sorted(os.path.basename(p)[:-3] for p in glob.glob(os.path.join(BENCHMARKS, "*.py")))
    assert names == sorted(KEYS)


@pytest.mark.parametrize("name", ["reference", "sim_realtime", "log_read", "hetero_update", "gp_sarsa_step"])
def test_a_benchmark_runs(name):
    line = smoke(name)
    if name == "gp_sarsa_step":  # the keys named by the sizes measured
        t_ref = max(int(t) for t in line["exact_us"])
        for key in (f"solve_us_t{t_ref}", f"exact_over_spgp_t{t_ref}", f"exact_over_solve_t{t_ref}"):
            assert key in line, line
        assert any(re.fullmatch(rf"fit_s_t\d+_m{line['m']}", k) for k in line), line


def test_wgf_update_in_python():
    """The compiled solver's Python (NUMBA_DISABLE_JIT): its first compile on a clean checkout takes ~40 s, and the
    compiled kernels are tests/test_wgf_control.py's; this checks the benchmark's own code."""
    line = smoke("wgf_update", env={**os.environ, "NUMBA_DISABLE_JIT": "1"})
    for eps in ("eps0.25", "eps0.01"):
        assert WGF_KEYS <= line[eps].keys(), line


def test_executor_tick_flies_the_smoke_mission():
    line = smoke("executor_tick")
    assert line["ticks"] >= 1, line  # free-running at 20x: whether it completes is the benchmark's to report


@pytest.mark.serial  # a burner on every core: alone, as the other load tests
def test_keepalive_load_flies_beside_a_burner():
    line = smoke("keepalive_load")
    assert line["runs"] == 1 and line["max_vehicle_gap_s"] is not None, line


@pytest.mark.slow
def test_qtd_throughput():
    line = smoke("qtd_throughput")
    assert line["speedup"] > 0, line


@pytest.mark.slow
def test_reliability_runs_its_files_and_one_probe():
    line = smoke("reliability")
    assert line["mode"] == "smoke" and line["defence_probe_failures"] == [] and line["tracebacks"] == 0, line


@pytest.mark.serial  # a Ray cluster, and both cores timed
def test_sweep_scaling_on_both_backends():
    """Ray's half where Ray is installed (`make test` installs it), with Ray's files in a folder of this test's and a
    token of its own (so that it writes nothing under ~/.ray); without Ray, --no-ray and null Ray figures."""
    if not HAVE_RAY:
        line = smoke("sweep_scaling", "--no-ray")
        assert all(line[k] is None for k in RAY_KEYS), line
        return
    with tempfile.TemporaryDirectory(prefix="murkray", dir="/tmp") as ray_tmp:  # Ray's socket paths must be short
        env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
        env.update(RAY_USAGE_STATS_ENABLED="0", RAY_TMPDIR=ray_tmp, RAY_AUTH_TOKEN=secrets.token_hex(32))
        line = smoke("sweep_scaling", env=env)
    assert all(line[k] is not None for k in RAY_KEYS), line


@pytest.mark.slow
def test_vehicle_path_flies_both_ways():
    line = smoke("vehicle_path")
    assert line["lockstep_exit_codes"] == [0], line  # the free-running run's exit code is reported, not asserted
    assert line["messages_in"][0] >= line["link_received"][0] > 0, line  # every message received was logged
    assert line["lockstep_over_sim"] > 0 and line["receive_over_parse"] > 0, line
