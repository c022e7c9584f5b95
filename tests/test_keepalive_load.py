"""Issue 20: murk's keepalive holds under load. The demo at a speed-up of 20 (3 s of FS_PILOT_TIMEOUT are 150 ms
of wall time) while a bounded burner keeps both cores busy: the largest gap in vehicle time between our pilot inputs,
as the vehicle received them while armed, stays under half of FS_PILOT_TIMEOUT."""

import pytest
from loadrun import cpu_burner, fly_demo

FS_PILOT_TIMEOUT_S = 3.0  # ArduSub's default (vehicle_sim/params.py)
BURN_CORES = 2
BURN_S = 400.0  # wall s the burner runs at most (the run takes about a minute on a quiet machine)


@pytest.mark.slow
@pytest.mark.xfail(reason="open since the 2026-12-16 merges: the executor's tick regressed 7x (executor_tick p50 32 ms "
                   "vs 4.4 ms), so at 20x under a 2-core burner the demo can run out of max_duration and murk's logged "
                   "gap grows (vehicle gap 0.56 s, logged 2.47 s); the closing note of 2026-12-16", strict=False)
def test_pilot_input_gap_under_load_at_speedup_20(tmp_path):
    with cpu_burner(BURN_CORES, BURN_S):
        run = fly_demo(str(tmp_path), speedup=20.0, seed=0, timeout=BURN_S)
    print(f"outcome {run.outcome}; largest pilot-input gap at the vehicle {run.vehicle_gap_s} s, between logged "
          f"MANUAL_CONTROL {run.logged_gap_s} s; {run.wall_s:.0f} s wall")
    assert run.vehicle_gap_s is not None, run.outcome  # the simulator's own count, in its vehicle time
    assert run.vehicle_gap_s < FS_PILOT_TIMEOUT_S / 2, run.outcome
    assert run.logged_gap_s is not None and run.logged_gap_s < FS_PILOT_TIMEOUT_S / 2  # murk's own clock
