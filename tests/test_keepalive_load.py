"""Issue 20: murk's keepalive holds under load. The demo at a speed-up of 20 (3 s of FS_PILOT_TIMEOUT are 150 ms
of wall time) while a bounded burner keeps both cores busy: the largest gap in vehicle time between our pilot inputs,
as the vehicle received them while armed, stays under half of FS_PILOT_TIMEOUT."""

import pytest
from loadrun import cpu_burner, fly_demo

FS_PILOT_TIMEOUT_S = 3.0  # ArduSub's default (vehicle_sim/params.py)
BURN_CORES = 2
BURN_S = 400.0  # wall s the burner runs at most (the run takes about a minute on a quiet machine)


@pytest.mark.slow
@pytest.mark.xfail(reason="open (issue 20): in 20 runs of the benchmark under the burner, 2026-12-16, the largest "
                   "gap at the vehicle was 0.44-0.62 s in 19 and 4.38 s in one (murk's own record 0.84 s: suspect the "
                   "starved simulator), murk's logged gap at most 1.1 s since it is stamped on the parent's clock, "
                   "and 8 demos of 20 aborted at 20x (the executor is interpreter-bound there); docs/benchmarks.md",
                   strict=False)
def test_pilot_input_gap_under_load_at_speedup_20(tmp_path):
    with cpu_burner(BURN_CORES, BURN_S):
        run = fly_demo(str(tmp_path), speedup=20.0, seed=0, timeout=BURN_S)
    print(f"outcome {run.outcome}; largest pilot-input gap at the vehicle {run.vehicle_gap_s} s, between logged "
          f"MANUAL_CONTROL {run.logged_gap_s} s; {run.wall_s:.0f} s wall")
    assert run.vehicle_gap_s is not None, run.outcome  # the simulator's own count, in its vehicle time
    assert run.vehicle_gap_s < FS_PILOT_TIMEOUT_S / 2, run.outcome
    assert run.logged_gap_s is not None and run.logged_gap_s < FS_PILOT_TIMEOUT_S / 2  # murk's own clock
