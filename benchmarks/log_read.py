"""How fast `frame()` reads a log: a synthetic run of ~100 MB decoded JSON payload written by the Recorder (real
MAVLink messages of the default streams, estimates and ticks in their real proportions), then `frame(topic)` for
every topic. mb_per_s counts decoded payload. Prints one JSON line.

The same-run reference: the plain way to read it, `json.loads` of every message's payload one by one in Python
(`json_loads_mb_per_s`, over the same payloads); `over_json_loads` = mb_per_s / that. `cpu` names the machine's CPU.

    python benchmarks/log_read.py [--payload-mb 100] [--smoke]

`--smoke`: 1 MB of payload.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402
from reference import cpu_model  # noqa: E402

from autonomy.logs.read import open_log  # noqa: E402
from autonomy.logs.write import Recorder  # noqa: E402


def write_log(path: str, payload_mb: float) -> int:
    rec = Recorder(path, {"wall_start": "0.0", "mission_name": "bench"}, wall_start=0.0)
    enc = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    t = 0.0
    while True:
        t += 0.1
        ms = int(t * 1000)
        batch = [mavlink.MAVLink_attitude_message(ms, 0.01, 0.02, t % 6, 0.0, 0.0, 0.1),
                 mavlink.MAVLink_vfr_hud_message(0.0, 0.5, 90, 20, -3.0, 0.0),
                 mavlink.MAVLink_sim_state_message(1, 0, 0, 0, 0, 0, t % 6, 0, 0, -9.8, 0, 0, 0.1, 47.3, 8.5, -3, 0, 0,
                                                   0.5, 0.1, 0, 473769000 + ms % 1000, 85417000, )]
        if int(t * 10) % 3 == 0:
            batch += [mavlink.MAVLink_local_position_ned_message(ms, 1.0, 2.0, 3.0, 0.5, 0.1, 0.0),
                      mavlink.MAVLink_global_position_int_message(ms, 473769000, 85417000, -3000, -3000, 50, 10, 0,
                                                                  9000)]
        for m in batch:
            m.pack(enc)
            rec.mavlink(m, "in", t, t)
        if int(t * 10) % 10 == 0:
            rec.pose("/nav/estimate", t, 1.0, 2.0, 3.0, 0.5, {"murk": {"state_ned": [0.1] * 9,
                                                                        "covariance": [0.01] * 81}})
            rec.record("/executor/tick", "murk.Tick", t, {"t": t, "latency_ms": 4.2, "task": "goto"})
        if rec.payload_bytes >= payload_mb * 1e6:
            break
    rec.close()
    return rec.messages


PAYLOAD_MB, SMOKE_PAYLOAD_MB = 100.0, 1.0


def json_loads_s(datas: list[bytes]) -> float:
    """Wall s of json.loads over every payload, one by one (the reference)."""
    t0 = time.perf_counter()
    for d in datas:
        json.loads(d)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--payload-mb", type=float, default=None, help=f"default {PAYLOAD_MB:g}")
    ap.add_argument("--smoke", action="store_true", help=f"{SMOKE_PAYLOAD_MB:g} MB of payload")
    args = ap.parse_args()
    payload_mb = args.payload_mb or (SMOKE_PAYLOAD_MB if args.smoke else PAYLOAD_MB)
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "bench.mcap")
        write_log(path, payload_mb)
        file_mb = os.path.getsize(path) / 1e6
        t0 = time.perf_counter()
        log = open_log(path)
        n = 0
        for topic in log.topics:
            n += len(log.frame(topic))
        dt = time.perf_counter() - t0
        datas = [d for c in log.channels.values() for d in c.datas]
        payload = sum(len(d) for d in datas)
        ref = payload / 1e6 / json_loads_s(datas)
    mb_per_s = payload / 1e6 / dt
    print(json.dumps({"benchmark": "log_read", "file_mb": round(file_mb, 1), "payload_mb": round(payload / 1e6, 1),
                      "mb_per_s": round(mb_per_s, 1), "messages_per_s": round(n / dt),
                      "json_loads_mb_per_s": round(ref, 1), "over_json_loads": round(mb_per_s / ref, 2),
                      "cpu": cpu_model()}))


if __name__ == "__main__":
    main()
