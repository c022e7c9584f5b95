"""`murk logs` never lies about a damaged log: chunk CRCs are checked and a bad chunk is named and
left out, never used; `recover` salvages the chunks before and after mid-file damage and says what it kept and
dropped; CSV export handles nested records; every unreadable file is one line and exit 1, never a traceback.

The logs are written here by the real Recorder (a synthetic flight: poses with covariances, ticks, events, the
mission plan), then damaged byte by byte; what each chunk held is read independently with the plain mcap library.
"""

from __future__ import annotations

import io
import json
import os
import random
import struct

import logdamage
import pandas as pd
import pytest
from click.testing import CliRunner
from harness import murk
from mcap.reader import make_reader
from mcap.records import ChunkIndex, Message
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import MCAP0_MAGIC, CompressionType, Writer

import autonomy.logs.write as write
from autonomy.cli import main
from autonomy.geofence import Geofence
from autonomy.logs.plan import plan_record, scene_update
from autonomy.logs.write import Recorder, stamp
from autonomy.tasks.api import Marker

WALL_START = 1_700_000_000.0  # s: the synthetic flight's wall-clock start
TICKS = 600  # 1 Hz ticks: about 1.5 MB of JSON, so several of the Recorder's 256 kB chunks
GARBAGE_BYTES = 2048
COMMANDS = ("summary", "topics", "plot", "export", "recover", "replay", "compare")


def write_flight(path: str) -> None:
    """A finished run's log: the plan, then per tick truth, an estimate with its covariance, and a tick record.
    Seeded noise keeps the chunks from compressing to nothing (2 kB of damage then falls inside one or two)."""
    rng = random.Random(34)
    plan = plan_record(Geofence(radius=80.0), [
        ("goto", [Marker("point", ((6.0, 2.0, 2.0),), "goto")]),
        ("survey", [Marker("path", ((6.0, 8.0, 2.0), (0.0, 8.0, 2.0)), "legs")])], 0.0)
    rec = Recorder(path, {"mission_name": "integrity", "wall_start": str(WALL_START)},
                   {"integrity.yaml": b"name: integrity\n"}, wall_start=WALL_START)
    rec.record("/mission/events", "murk.MissionEvent", 0.0, {"t": 0.0, "event": "connect",
                                                             "detail": {"connection": "tcp:127.0.0.1:5760"}})
    rec.record("/mission/plan", "murk.MissionPlan", 0.0, plan)
    rec.foxglove("/mission/plan_scene", "foxglove.SceneUpdate", 0.0, scene_update(plan, stamp(0)))
    rec.record("/mission/events", "murk.MissionEvent", 1.0, {"t": 1.0, "event": "task_start",
                                                             "detail": {"index": 0, "kind": "goto"}})
    for k in range(TICKS):
        t, n, e = float(k), 0.01 * k, 0.02 * k
        rec.pose("/nav/truth", t, n, e, 2.0, 0.1)
        rec.pose("/nav/estimate", t, n + rng.gauss(0, 0.3), e + rng.gauss(0, 0.3), 2.0, 0.1, {"murk": {
            "state_ned": [n, e, 2.0, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0], "position_std": 0.3,
            "covariance": [round(rng.gauss(0, 0.05), 6) for _ in range(81)]}})
        rec.record("/executor/tick", "murk.Tick", t, {"t": t, "latency_ms": round(rng.uniform(1.0, 5.0), 3),
                                                      "task": "goto", "task_ms": 0.1})
    rec.record("/mission/events", "murk.MissionEvent", TICKS - 1.0, {"t": TICKS - 1.0, "event": "finished", "detail": {
        "outcome": "completed", "duration_s": TICKS - 1.0, "link_loss_percent": 0.0}})
    rec.close()


@pytest.fixture(scope="module")
def clean(tmp_path_factory) -> str:
    path = str(tmp_path_factory.mktemp("integrity") / "clean.mcap")
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(write, "FLUSH_WALL_S", 1e9)  # chunks cut by size alone, whatever the machine's speed
        write_flight(path)
    assert len(chunk_indexes(path)) >= 4
    return path


def invoke(*args: str):
    """`murk ARGS` in process; an exception other than the exit itself would be a traceback for a person."""
    res = CliRunner().invoke(main, list(args), prog_name="murk")
    assert res.exception is None or isinstance(res.exception, SystemExit), (args, res.output)
    return res


def err_lines(res) -> list[str]:
    return [ln for ln in res.stderr.splitlines() if ln.strip()]


# ------------------------------------------------------------------ independent reading (the plain mcap library)


def chunk_indexes(path: str) -> list[ChunkIndex]:
    with open(path, "rb") as fh:
        return sorted(make_reader(fh).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset)


def topics_by_channel(path: str) -> dict[int, str]:
    with open(path, "rb") as fh:
        return {cid: c.topic for cid, c in make_reader(fh).get_summary().channels.items()}


def chunk_messages(data: bytes, ci: ChunkIndex) -> list[Message]:
    raw = data[ci.chunk_start_offset:ci.chunk_start_offset + ci.chunk_length]
    chunk = next(iter(StreamReader(io.BytesIO(raw), skip_magic=True, emit_chunks=True).records))
    return [r for r in breakup_chunk(chunk, validate_crc=True) if isinstance(r, Message)]


def find_flip(data: bytes, ci: ChunkIndex, zstd_notices: bool) -> int:
    at = logdamage.find_flip(data, ci, zstd_notices)
    if at is None:
        pytest.fail(f"no byte of the chunk at {ci.chunk_start_offset} flips as wanted (zstd_notices={zstd_notices})")
    return at


def flipped(data: bytes, at: int) -> bytes:
    out = bytearray(data)
    out[at] ^= 0x01
    return bytes(out)


def tick_count(res) -> int:
    line = next(ln for ln in res.stdout.splitlines() if ln.startswith("ticks "))
    return int(line.split()[1].rstrip(","))


# ------------------------------------------------------------------ the tests


def test_export_csv_of_nested_records_flattens_objects_and_json_encodes_arrays(clean, tmp_path):
    res = invoke("logs", "export", clean, "--format", "csv", "--out", str(tmp_path))
    assert res.exit_code == 0 and not err_lines(res), res.output
    with open(clean, "rb") as fh:
        raw = {c.topic: json.loads(m.data) for _, c, m in make_reader(fh).iter_messages()
               if c.topic in ("/mission/plan", "/mission/plan_scene")}
    plan = pd.read_csv(tmp_path / "mission_plan.csv")
    assert len(plan) == 1
    assert json.loads(plan["tasks"][0]) == raw["/mission/plan"]["tasks"]  # an array of objects: one JSON cell
    assert json.loads(plan["geofence"][0]) == raw["/mission/plan"]["geofence"]
    scene = pd.read_csv(tmp_path / "mission_plan_scene.csv")
    assert json.loads(scene["entities"][0]) == raw["/mission/plan_scene"]["entities"]
    est = pd.read_csv(tmp_path / "nav_estimate.csv")
    assert len(est) == TICKS and "pose.position.x" in est.columns  # a nested object: dotted columns
    assert len(json.loads(est["murk.covariance"][0])) == 81
    assert "dotted columns" in invoke("logs", "export", "--help").stdout


@pytest.mark.parametrize("damage", ["crc", "zstd"])
def test_a_flipped_byte_in_chunk_1_is_named_and_left_out_of_the_summary(clean, tmp_path, damage):
    data = open(clean, "rb").read()
    ci = chunk_indexes(clean)[1]
    # "crc": the chunk still decompresses, so before the CRC check this summary was silently wrong
    at = find_flip(data, ci, zstd_notices=damage == "zstd")
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(flipped(data, at))
    held = chunk_messages(data, ci)
    tick_channel = next(cid for cid, t in topics_by_channel(clean).items() if t == "/executor/tick")
    ticks_in_chunk = sum(m.channel_id == tick_channel for m in held)
    assert ticks_in_chunk > 0

    res = invoke("logs", "summary", str(bad))
    assert res.exit_code == 0, res.output
    named = f"the chunk at byte {ci.chunk_start_offset} ({ci.chunk_length} bytes, {len(held)} messages)"
    [warning] = err_lines(res)
    assert named in warning and f"dropped {len(held)}" in warning
    damaged = [ln for ln in res.stdout.splitlines() if ln.startswith("damaged")]
    assert damaged and "the figures below are from what was read" in damaged[0]
    assert named in res.stdout and ("CRC mismatch" in res.stdout) == (damage == "crc")
    assert res.stdout.index("damaged") < res.stdout.index("ticks ")  # said before any figure
    assert tick_count(res) == TICKS - ticks_in_chunk  # the chunk's messages left out, not read wrong


def test_every_logs_command_names_the_skipped_chunk_in_one_line(clean, tmp_path):
    data = open(clean, "rb").read()
    ci = chunk_indexes(clean)[2]
    bad = str(tmp_path / "bad.mcap")
    open(bad, "wb").write(flipped(data, find_flip(data, ci, zstd_notices=False)))
    args = {"plot": ["--out", str(tmp_path / "plots")], "export": ["--out", str(tmp_path / "out")],
            "recover": ["-o", str(tmp_path / "r.mcap")], "replay": ["--task", "learn_spgp"], "compare": [clean]}
    for cmd in COMMANDS:
        res = invoke("logs", cmd, bad, *args.get(cmd, []))
        lines = err_lines(res)
        assert f"the chunk at byte {ci.chunk_start_offset}" in lines[0] and "CRC mismatch" in lines[0], cmd
        if cmd == "replay":  # the log has no learner to replay: that refusal is its own line
            assert res.exit_code == 1 and len(lines) == 2 and "no learn_spgp model" in lines[1]
        else:
            assert res.exit_code == 0 and len(lines) == 1, (cmd, res.output)


@pytest.mark.parametrize("how", ["overwritten", "inserted"])
def test_recover_keeps_the_chunks_before_and_after_2kB_of_mid_file_garbage(clean, tmp_path, how):
    data = open(clean, "rb").read()
    cis = chunk_indexes(clean)
    mid = cis[len(cis) // 2]
    at = mid.chunk_start_offset + mid.chunk_length // 2
    garbage = random.Random(2).randbytes(GARBAGE_BYTES)
    if how == "overwritten":
        broken, hit_end = data[:at] + garbage + data[at + GARBAGE_BYTES:], at + GARBAGE_BYTES
    else:  # every byte after it moves 2 kB on: the summary's offsets all point wrong
        broken, hit_end = data[:at] + garbage + data[at:], at + 1
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(broken)

    topic = topics_by_channel(clean)
    kept, lost = [], []
    for ci in cis:  # every chunk the garbage does not touch must come back, message for message
        hit = ci.chunk_start_offset < hit_end and at < ci.chunk_start_offset + ci.chunk_length
        (lost if hit else kept).extend((topic[m.channel_id], m.log_time, m.data) for m in chunk_messages(data, ci))
    assert lost and kept and cis[0].chunk_start_offset + cis[0].chunk_length < at < cis[-1].chunk_start_offset

    out = tmp_path / "recovered.mcap"
    proc = murk("logs", "recover", str(bad), "-o", str(out), timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert proc.stdout.strip() == f"{out}: kept {len(kept)} messages, dropped {len(lost)}"
    assert "murk logs recover" not in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "is damaged: skipped" in proc.stderr
    with open(out, "rb") as fh:
        got = [(c.topic, m.log_time, m.data) for _, c, m in make_reader(fh).iter_messages()]
    assert sorted(got) == sorted(kept)
    summary = invoke("logs", "summary", str(out))
    assert summary.exit_code == 0 and f"recovered from bad.mcap: kept {len(kept)} messages" in summary.stdout
    if how == "inserted":  # every offset in the summary is off by 2 kB: open_log refuses and points at recover
        res = invoke("logs", "summary", str(bad))
        [line] = err_lines(res)
        assert res.exit_code == 1 and "summary is damaged" in line and f"murk logs recover {bad}" in line


def header_with_text_that_is_not_utf8() -> bytes:
    """The magic, then a Header record whose profile is not UTF-8, then noise (a UnicodeDecodeError before)."""
    profile = b"\xff\xfe\xfd\xfc"
    body = struct.pack("<I", len(profile)) + profile + struct.pack("<I", 0)
    return MCAP0_MAGIC + struct.pack("<BQ", 0x01, len(body)) + body + random.Random(3).randbytes(GARBAGE_BYTES)


@pytest.mark.parametrize("case", ["garbage_after_magic", "directory", "empty"])
def test_an_unreadable_file_is_one_line_and_exit_1_in_every_logs_command(tmp_path, case):
    path = tmp_path / "x.mcap"
    if case == "garbage_after_magic":
        path.write_bytes(header_with_text_that_is_not_utf8())
    elif case == "directory":
        path.mkdir()
    else:
        path.write_bytes(b"")
    args = {"plot": ["--out", str(tmp_path / "plots")], "export": ["--out", str(tmp_path / "out")],
            "recover": ["-o", str(tmp_path / "r.mcap")], "replay": ["--task", "learn_spgp"], "compare": [str(path)]}
    for cmd in COMMANDS:
        res = invoke("logs", cmd, str(path), *args.get(cmd, []))
        lines = err_lines(res)
        assert res.exit_code == 1 and len(lines) == 1 and lines[0].startswith(f"murk logs: {path}"), (cmd, lines)
    assert not (tmp_path / "r.mcap").exists()


def test_a_header_only_log_given_to_plot_is_one_line(clean, tmp_path):
    data = open(clean, "rb").read()
    first = chunk_indexes(clean)[0].chunk_start_offset
    header_only = tmp_path / "h.mcap"
    header_only.write_bytes(data[:first])  # the magic, the header, metadata, the attachment: no message
    res = invoke("logs", "plot", str(header_only), "--out", str(tmp_path / "plots"))
    assert res.exit_code == 1 and err_lines(res) == [f"murk logs: {header_only} holds no messages (it ends after "
                                                     "its header): nothing to plot"]
    assert not (tmp_path / "plots").exists()


def test_a_message_that_is_not_json_in_a_chunk_without_crc_is_one_line_and_recover_drops_it(clean, tmp_path):
    """Another writer's log without chunk CRCs (0: none) whose finished event took a bad byte: nothing can see
    it before decoding, so decoding says it in one line (exit 1), and recover leaves the message out."""
    plain = tmp_path / "nocrc.mcap"
    with open(clean, "rb") as src, open(plain, "wb") as dst:
        reader = make_reader(src)
        w = Writer(dst, compression=CompressionType.NONE, enable_crcs=False)
        w.start(profile="murk", library="test")
        ids: dict[int, int] = {}
        for schema, channel, message in reader.iter_messages():
            if channel.id not in ids:
                sid = w.register_schema(schema.name, schema.encoding, schema.data)
                ids[channel.id] = w.register_channel(channel.topic, channel.message_encoding, sid, channel.metadata)
            w.add_message(ids[channel.id], message.log_time, message.data, message.publish_time)
        w.finish()
    data = plain.read_bytes()
    assert data.count(b'"finished"') == 1
    plain.write_bytes(data.replace(b'"finished"', b'"finishe\xff"'))  # same length: every record still frames
    args = {"plot": ["--out", str(tmp_path / "plots")], "export": ["--format", "jsonl", "--out", str(tmp_path / "o")],
            "compare": [clean]}
    for cmd in ("summary", "plot", "export", "compare"):
        res = invoke("logs", cmd, str(plain), *args.get(cmd, []))
        lines = err_lines(res)
        assert res.exit_code == 1 and len(lines) == 1, (cmd, res.output)
        assert "on /mission/events is not JSON" in lines[0] and f"{TICKS - 1:.3f} s" in lines[0], cmd
    out = tmp_path / "r.mcap"
    res = invoke("logs", "recover", str(plain), "-o", str(out))
    assert res.exit_code == 0 and "dropped 1 (1 of them not JSON" in res.stdout, res.output
    with open(out, "rb") as fh:
        events = [json.loads(m.data)["event"] for _, c, m in make_reader(fh).iter_messages(topics=["/mission/events"])]
    assert events == ["connect", "task_start"]
    assert os.path.getsize(out) > 0
