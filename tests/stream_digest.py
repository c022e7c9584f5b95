"""Digests of a lockstep run's `/nav/estimate` and `/mavlink/*` streams, to show that a refactoring left behaviour
as it was (`python tests/stream_digest.py` flies the recorded missions and compares; `--write` records new digests).

Read with the plain `mcap` reader. What depends on the wall clock is left out: the log and publish times (vehicle
time is kept, to the millisecond), the Foxglove `timestamp` of an estimate, SYSTEM_TIME's `time_unix_usec`. A
request re-sent because an answer was slow under load (and the second answer) would add an exact repeat; repeats
of the same line in a row are counted once per topic, so load cannot change a digest.

The digests are recorded with the CPU model and the BLAS numpy uses: another CPU may round the filter's matrix
products differently in the last bit, so `tests/test_stream_digests.py` compares only on the recorded kind.
"""

from __future__ import annotations

import glob
import hashlib
import json
import os
import platform
import subprocess
import sys
from collections import defaultdict

from mcap.reader import make_reader

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DIGESTS = os.path.join(ROOT, "tests", "data", "stream_digests.json")
RUNS = {"demo": ("missions/demo.yaml", 3), "rings": ("missions/rings.yaml", 3)}
WALL_FIELDS = {"time_unix_usec", "timestamp"}


def _lines(path: str) -> dict[str, list[str]]:
    """group -> its lines in order: "/nav/estimate" and "/mavlink" (every /mavlink topic, sorted by name)."""
    per_topic: dict[str, list[str]] = defaultdict(list)
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        wall_start = float(meta["murk"]["wall_start"])
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        for _schema, channel, message in reader.iter_messages(log_time_order=True):
            topic = channel.topic
            if topic != "/nav/estimate" and not topic.startswith("/mavlink/"):
                continue
            data = {k: v for k, v in json.loads(message.data).items() if k not in WALL_FIELDS}
            t_ms = round((message.log_time / 1e9 - wall_start) * 1000.0)
            line = f"{t_ms}|{json.dumps(data, sort_keys=True)}"
            lines = per_topic[topic]
            if not lines or lines[-1] != line:
                lines.append(line)
    groups: dict[str, list[str]] = {"/nav/estimate": per_topic.get("/nav/estimate", []), "/mavlink": []}
    for topic in sorted(t for t in per_topic if t.startswith("/mavlink/")):
        groups["/mavlink"] += [f"{topic}|{x}" for x in per_topic[topic]]
    return groups


def digests(path: str) -> dict[str, str]:
    return {g: hashlib.sha256("\n".join(lines).encode()).hexdigest() for g, lines in _lines(path).items()}


def machine() -> dict[str, str]:
    import numpy as np

    model = platform.processor()
    try:
        with open("/proc/cpuinfo") as fh:
            model = next((ln.split(":", 1)[1].strip() for ln in fh if ln.startswith("model name")), model)
    except OSError:
        pass
    blas = np.show_config(mode="dicts")["Build Dependencies"]["blas"]
    return {"cpu": model, "blas": f"{blas.get('name')} {blas.get('version')}", "numpy": np.__version__}


def fly(name: str, out_dir: str) -> str:
    mission, seed = RUNS[name]
    murk = os.path.join(os.path.dirname(sys.executable), "murk")
    d = os.path.join(out_dir, name)
    proc = subprocess.run([murk, "run", os.path.join(ROOT, mission), "--lockstep", "--seed", str(seed), "--quiet",
                           "--log-dir", d], capture_output=True, text=True, timeout=900)
    if proc.returncode != 0:
        raise RuntimeError(f"{mission}: murk run failed: {proc.stdout}{proc.stderr}")
    return sorted(glob.glob(os.path.join(d, "*.mcap")))[-1]


def main(argv: list[str]) -> int:
    import tempfile

    write = "--write" in argv
    with tempfile.TemporaryDirectory() as tmp:
        got = {name: digests(fly(name, tmp)) for name in RUNS}
    if write:
        os.makedirs(os.path.dirname(DIGESTS), exist_ok=True)
        with open(DIGESTS, "w") as fh:
            json.dump({"machine": machine(), "runs": {n: {"mission": m, "seed": s} for n, (m, s) in RUNS.items()},
                       "digests": got}, fh, indent=2)
            fh.write("\n")
        print(f"wrote {DIGESTS}")
    with open(DIGESTS) as fh:
        want = json.load(fh)["digests"]
    same = got == want
    for name in RUNS:
        for group in got[name]:
            verdict = "same" if got[name][group] == want[name][group] else "DIFFERENT"
            print(f"{name:6s} {group:14s} {got[name][group][:16]} {verdict}")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
