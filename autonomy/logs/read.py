"""Reading murk's MCAP runs: `open_log(path)` -> RunLog with the metadata, topics and counts, `frame(topic)` as a
pandas DataFrame (flattened fields plus `vehicle_time` and `wall_time` columns, seconds), iteration in time order.

A file without its footer (a killed run) is read up to its last whole record and `RunLog.truncated` says so.
JSON is decoded with orjson (the standard json module is the bottleneck on small messages).
"""

from __future__ import annotations

import gc
import io
import os
import struct
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np
import orjson
import pandas as pd
import pyarrow as pa
import pyarrow.json as pa_json
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader


class LogError(ValueError):
    """One line for a person: the file is missing, empty or not an MCAP log."""


@dataclass
class Record:
    topic: str
    schema: str
    log_time: int  # ns
    publish_time: int  # ns
    data: bytes
    channel_metadata: dict[str, str]
    schema_data: bytes = b""


@dataclass
class Channel:
    """One channel's messages, kept as parallel lists (no per-message objects: the fast path)."""

    topic: str
    schema: str
    schema_data: bytes
    metadata: dict[str, str]
    log_times: list[int] = field(default_factory=list)
    publish_times: list[int] = field(default_factory=list)
    datas: list[bytes] = field(default_factory=list)


@dataclass
class RunLog:
    path: str
    metadata: dict[str, dict[str, str]]
    attachments: dict[str, bytes]
    channels: dict[int, Channel]
    truncated: bool = False
    _frames: dict[str, pd.DataFrame] = field(default_factory=dict, repr=False)
    _records: list[Record] | None = field(default=None, repr=False)

    @property
    def records(self) -> list[Record]:
        """Every message as a Record, in log-time order (materialised on first use)."""
        if self._records is None:
            self._records = sorted((Record(c.topic, c.schema, lt, pt, d, c.metadata, c.schema_data)
                                    for c in self.channels.values()
                                    for lt, pt, d in zip(c.log_times, c.publish_times, c.datas, strict=True)),
                                   key=lambda r: r.log_time)
        return self._records

    def _of(self, topic: str) -> list[Channel]:
        return [c for c in self.channels.values() if c.topic == topic and c.datas]

    @property
    def wall_start(self) -> float:
        m = self.metadata.get("murk", {})
        if "wall_start" in m:
            return float(m["wall_start"])
        firsts = [c.log_times[0] for c in self.channels.values() if c.log_times]
        return min(firsts) / 1e9 if firsts else 0.0

    @property
    def topics(self) -> list[str]:
        return sorted({c.topic for c in self.channels.values() if c.datas})

    @property
    def counts(self) -> dict[str, int]:
        out: Counter = Counter()
        for c in self.channels.values():
            if c.datas:
                out[c.topic] += len(c.datas)
        return dict(out)

    def __iter__(self) -> Iterator[tuple[str, float, dict]]:
        """(topic, vehicle_time, decoded message) in log-time order."""
        t0 = self.wall_start
        for r in self.records:
            yield r.topic, r.log_time / 1e9 - t0, orjson.loads(r.data)

    def _columns(self, topic: str) -> tuple[list[int], list[int], list[bytes]]:
        chans = self._of(topic)
        if len(chans) == 1:
            c = chans[0]
            return c.log_times, c.publish_times, c.datas
        merged = sorted((lt, pt, d) for c in chans for lt, pt, d in zip(c.log_times, c.publish_times, c.datas,
                                                                        strict=True))
        return [m[0] for m in merged], [m[1] for m in merged], [m[2] for m in merged]

    def messages(self, topic: str) -> list[tuple[float, dict]]:
        t0 = self.wall_start
        lts, _, datas = self._columns(topic)
        order = sorted(range(len(lts)), key=lts.__getitem__)
        return [(lts[i] / 1e9 - t0, orjson.loads(datas[i])) for i in order]

    def frame(self, topic: str) -> pd.DataFrame:
        """Every message on `topic`, one row each, flattened; columns vehicle_time and wall_time in seconds."""
        if topic in self._frames:
            return self._frames[topic]
        gc_was = gc.isenabled()
        gc.disable()  # tens of thousands of fresh dicts would trigger collections that find nothing to free
        try:
            df = self._build_frame(*self._columns(topic), self.wall_start)
        finally:
            if gc_was:
                gc.enable()
        self._frames[topic] = df
        return df

    @staticmethod
    def _build_frame(lts: list[int], pts: list[int], datas: list[bytes], t0: float) -> pd.DataFrame:
        try:
            df = _arrow_frame(datas)
        except (pa.ArrowInvalid, pa.ArrowNotImplementedError, pa.ArrowTypeError):
            rows = orjson.loads(b"[" + b",".join(datas) + b"]")  # heterogeneous rows: one C call, then pandas
            df = _columns_frame([flatten(row) for row in rows])
        df.insert(0, "wall_time", np.asarray(pts, dtype=float) / 1e9)
        df.insert(0, "vehicle_time", np.asarray(lts, dtype=float) / 1e9 - t0)
        if not df["vehicle_time"].is_monotonic_increasing:
            df = df.sort_values("vehicle_time", kind="stable").reset_index(drop=True)
        return df


def _arrow_frame(datas: list[bytes]) -> pd.DataFrame:
    """Newline-delimited JSON through pyarrow's C++ reader (several times faster than any per-message Python
    decoding); nested objects become dotted columns, arrays stay one column of arrays."""
    if not datas:
        return pd.DataFrame()
    table = pa_json.read_json(io.BytesIO(b"\n".join(datas)), read_options=pa_json.ReadOptions(block_size=1 << 24))
    while any(pa.types.is_struct(f.type) for f in table.schema):
        table = table.flatten()
    return table.to_pandas()


def _columns_frame(rows: list[dict]) -> pd.DataFrame:
    """Rows that share one set of keys (every MAVLink type does) go in column by column: pandas' per-dict path is
    several times slower."""
    if not rows:
        return pd.DataFrame()
    keys = list(rows[0])
    try:
        if all(len(r) == len(keys) for r in rows):
            return pd.DataFrame({k: [r[k] for r in rows] for k in keys})
    except KeyError:
        pass
    return pd.DataFrame(rows)


def flatten(d: dict, prefix: str = "", out: dict | None = None) -> dict:
    """Nested objects -> dotted keys ("pose.position.x"); arrays stay one value, as in the arrow path."""
    out = {} if out is None else out
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            flatten(v, key + ".", out)
        else:
            out[key] = v
    return out


def open_log(path: str) -> RunLog:
    if not os.path.exists(path):
        raise LogError(f"{path}: no such file")
    if os.path.getsize(path) == 0:
        raise LogError(f"{path}: the file is empty")
    with open(path, "rb") as fh:
        if fh.read(8) != b"\x89MCAP0\r\n":
            raise LogError(f"{path}: not an MCAP file (no MCAP magic at the start)")
    # the strategy comes from the file, as the mcap reader chooses its own: a finished log ends with a footer that
    # points at a summary (indexed reading), a killed run's does not (read record by record to the damage)
    if not _has_summary(path):
        return _read_stream(path)
    import zstandard

    try:
        return _read_indexed(path)
    except (McapError, ValueError, struct.error, KeyError, OSError, zstandard.ZstdError) as exc:  # damage: loud
        raise LogError(f"{path}: the log has a summary but it cannot be read ({type(exc).__name__}: {exc}); "
                       "`murk logs recover` reads what comes before the damage") from None


MAGIC = b"\x89MCAP0\r\n"
_FOOTER = struct.Struct("<BQQQI")  # opcode 0x02, record length 20, summary start, summary offset start, crc


def _has_summary(path: str) -> bool:
    """Whether the file ends with MCAP's footer record and magic, and the footer points at a summary section."""
    size = os.path.getsize(path)
    if size < len(MAGIC) * 2 + _FOOTER.size:
        return False
    with open(path, "rb") as fh:
        fh.seek(size - len(MAGIC) - _FOOTER.size)
        tail = fh.read()
    if tail[-len(MAGIC):] != MAGIC:
        return False
    opcode, length, summary_start, _, _ = _FOOTER.unpack_from(tail)
    return opcode == 0x02 and length == 20 and 0 < summary_start < size


_MSG = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_OP_MESSAGE = 0x05


def _read_indexed(path: str) -> RunLog:
    """A complete file: the summary gives schemas, channels and chunk offsets; each chunk is decompressed once and
    its message records are cut out with struct (the mcap library's per-record parsing is the slow part)."""
    import zstandard

    with open(path, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        if summary is None:
            raise ValueError("no summary")
        channels: dict[int, Channel] = {}
        for cid, ch in summary.channels.items():
            sc = summary.schemas.get(ch.schema_id)
            channels[cid] = Channel(ch.topic, sc.name if sc else "", sc.data if sc else b"", dict(ch.metadata))
        zstd = zstandard.ZstdDecompressor()
        unpack, q = _MSG.unpack_from, struct.Struct("<Q").unpack_from
        for ci in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
            fh.seek(ci.chunk_start_offset)
            buf = _chunk_records(fh.read(ci.chunk_length), zstd)
            i, end = 0, len(buf)
            while i < end:
                (ln,) = q(buf, i + 1)
                if buf[i] == _OP_MESSAGE:
                    cid, _seq, lt, pt = unpack(buf, i + 9)
                    c = channels[cid]
                    c.log_times.append(lt)
                    c.publish_times.append(pt)
                    c.datas.append(bytes(buf[i + 31:i + 9 + ln]))
                i += 9 + ln
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        attachments = {a.name: a.data for a in reader.iter_attachments()}
    return RunLog(path, metadata, attachments, channels, truncated=False)


def _chunk_records(raw: bytes, zstd) -> memoryview:
    """A Chunk record (opcode, length, start, end, uncompressed size, crc, compression, records) -> its records."""
    if raw[0] != 0x06:
        raise ValueError("not a chunk")
    pos = 9 + 8 + 8
    (usize,) = struct.unpack_from("<Q", raw, pos)
    pos += 8 + 4
    (clen,) = struct.unpack_from("<I", raw, pos)
    compression = raw[pos + 4:pos + 4 + clen].decode()
    pos += 4 + clen
    (rlen,) = struct.unpack_from("<Q", raw, pos)
    data = raw[pos + 8:pos + 8 + rlen]
    if compression == "":
        return memoryview(data)
    if compression == "zstd":
        return memoryview(zstd.decompress(data, max_output_size=usize))
    if compression == "lz4":
        import lz4.frame

        return memoryview(lz4.frame.decompress(data))
    raise ValueError(f"unknown chunk compression {compression!r}")


def _read_stream(path: str) -> RunLog:
    """Read record by record up to the first damage: a killed run has no footer and maybe half a chunk. The
    damage is what the mcap stream reader raises at a cut (EndOfFile, a short struct); anything else is a bug."""
    schemas: dict[int, tuple[str, bytes]] = {}
    channels: dict[int, Channel] = {}
    metadata: dict[str, dict[str, str]] = {}
    attachments: dict[str, bytes] = {}
    complete = False
    with open(path, "rb") as fh:
        try:
            for rec in StreamReader(fh, skip_magic=False, emit_chunks=False).records:
                kind = type(rec).__name__
                if kind == "Schema":
                    schemas[rec.id] = (rec.name, rec.data)
                elif kind == "Channel" and rec.id not in channels:
                    name, sdata = schemas.get(rec.schema_id, ("", b""))
                    channels[rec.id] = Channel(rec.topic, name, sdata, dict(rec.metadata))
                elif kind == "Message" and rec.channel_id in channels:
                    c = channels[rec.channel_id]
                    c.log_times.append(rec.log_time)
                    c.publish_times.append(rec.publish_time)
                    c.datas.append(rec.data)
                elif kind == "Metadata":
                    metadata[rec.name] = dict(rec.metadata)
                elif kind == "Attachment":
                    attachments[rec.name] = rec.data
                elif kind == "Footer":
                    complete = True
        except (McapError, struct.error):
            complete = False  # the file ends mid-record: everything before the cut has been read
    return RunLog(path, metadata, attachments, channels, truncated=not complete)
