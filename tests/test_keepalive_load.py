"""Issue 20: murk's keepalive holds under load. The demo at a speed-up of 20 (3 s of FS_PILOT_TIMEOUT are 150 ms
of wall time) while a bounded burner keeps both cores busy: the largest gap in vehicle time between our pilot inputs,
as the vehicle received them while armed, stays under half of FS_PILOT_TIMEOUT.

The keepalive process can promise that only where the OS runs it under real-time scheduling (root, or CAP_SYS_NICE /
RLIMIT_RTPRIO: autonomy/keepalive_process.py); elsewhere a full machine may leave it unscheduled for 100-200 ms,
2-4 vehicle s at 20x, and the test says so and skips. Whether the demo itself completes is not asserted: at 20x under
the burner murk's receive thread falls behind the streams (docs/benchmarks.md), which this test does not measure."""

import pytest
from loadrun import cpu_burner, fly_demo

pytestmark = pytest.mark.serial

FS_PILOT_TIMEOUT_S = 3.0  # ArduSub's default (vehicle_sim/params.py)
BURN_CORES = 2
BURN_S = 400.0  # wall s the burner runs at most (the run takes about a minute on a quiet machine)


@pytest.mark.slow
def test_pilot_input_gap_under_load_at_speedup_20(tmp_path):
    with cpu_burner(BURN_CORES, BURN_S):
        run = fly_demo(str(tmp_path), speedup=20.0, seed=0, timeout=BURN_S)
    print(f"outcome {run.outcome}; largest pilot-input gap at the vehicle {run.vehicle_gap_s} s, between logged "
          f"MANUAL_CONTROL {run.logged_gap_s} s (murk's clock); keepalive real-time {run.keepalive_realtime}; "
          f"{run.wall_s:.0f} s wall")
    if run.keepalive_realtime is False:
        pytest.skip("the keepalive process runs without real-time scheduling here (no CAP_SYS_NICE or "
                    "RLIMIT_RTPRIO): the OS may delay it under a full load, so the bound cannot be shown")
    assert run.vehicle_gap_s is not None, run.outcome  # the simulator's own count, in its vehicle time
    assert run.vehicle_gap_s < FS_PILOT_TIMEOUT_S / 2, run.outcome
