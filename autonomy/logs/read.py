"""Reading murk's MCAP runs: `open_log(path)` -> RunLog with the metadata, topics and counts, `frame(topic)` as a
pandas DataFrame (flattened fields plus `vehicle_time` and `wall_time` columns, seconds), iteration in time order.

Nothing damaged is used silently. Every chunk's CRC is checked where the file has one (MCAP's uncompressed_crc; 0
means none); a chunk that fails it, or will not decompress or parse, is skipped and named in `RunLog.damage` (its
byte offset, how many messages it held when the file says). A finished file is read through its summary (whose own
CRC is checked); a file without one (a killed run) is scanned record by record, and past a damaged stretch the scan
goes on at the next chunk whose CRC checks. `salvage_log` scans any file that way, summary or not (`murk logs
recover`). JSON is decoded with orjson (the standard json module is the bottleneck on small messages).
"""

from __future__ import annotations

import gc
import io
import mmap
import os
import struct
import zlib
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import numpy as np
import orjson
import pandas as pd
import pyarrow as pa
import pyarrow.json as pa_json
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import (
    Attachment,
    Chunk,
    DataEnd,
    Footer,
    Header,
    McapRecord,
    Message,
    MessageIndex,
    Metadata,
    Schema,
    Statistics,
)
from mcap.records import Channel as McapChannel
from mcap.stream_reader import MAGIC_SIZE, breakup_chunk, get_chunk_data_stream
from mcap.writer import MCAP0_MAGIC as MAGIC

MAX_CHUNK_BYTES = 1 << 30  # B: a chunk that claims to decompress to more than this is damage, not a log
MAX_COMPRESSION_NAME = 16  # B: the longest compression name a plausible chunk header carries ("zstd", "lz4", "")
COMPRESSIONS = ("", "zstd", "lz4")
RECOVERED_METADATA = "murk_recovered"  # the metadata record `murk logs recover` adds: the source, what it lost
_FRAME = struct.Struct("<BQ")  # every MCAP record: opcode, then the length of what follows (bytes)
_CHUNK_HEAD = struct.Struct("<QQQII")  # start time, end time, uncompressed size, uncompressed crc, name length
_FOOTER_SIZE = _FRAME.size + 20  # the footer record: frame + summary start, summary offset start, summary crc
_MSG = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_MSG_HEAD = _FRAME.size + _MSG.size  # B from a message record's start to its data
_Q = struct.Struct("<Q")
_OPCODES = frozenset(int(op) for op in Opcode)


class LogError(ValueError):
    """One line for a person: the file is missing, empty, not an MCAP log, or damaged beyond reading."""


class _Unusable(Exception):
    """A record (or a stretch of bytes) that cannot be used, and why; `cut` when it runs past the end of the
    file (a killed run's last record), rather than being damaged in place."""

    def __init__(self, reason: str, cut: bool = False):
        super().__init__(reason)
        self.reason = reason
        self.cut = cut


@dataclass(frozen=True)
class Damage:
    """A stretch of the file that was skipped: where (byte offset), how long (bytes), why, whether it was a chunk,
    and how many messages it held where the file says (its message index records), else None."""

    offset: int
    length: int
    reason: str
    chunk: bool
    messages: int | None = None

    def describe(self) -> str:
        held = "" if self.messages is None else f", {self.messages} messages"
        what = "the chunk" if self.chunk else "damaged bytes"
        return f"{what} at byte {self.offset} ({self.length} bytes{held}): {self.reason}"


@dataclass(frozen=True)
class Losses:
    """What reading kept and lost: messages read, messages known lost, and whether that loss is the whole of it
    (False: some damage or a cut-off tail held an unknown number more)."""

    kept: int
    dropped: int
    exact: bool

    def describe(self) -> str:
        if self.exact:
            return f"kept {self.kept} messages, dropped {self.dropped}"
        if self.dropped == 0:
            return f"kept {self.kept} messages, dropped an unknown number (what the damaged or cut-off part held)"
        return (f"kept {self.kept} messages, dropped at least {self.dropped} (and what the damaged or cut-off part "
                "held)")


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
    damage: list[Damage] = field(default_factory=list)  # what was skipped, in file order
    expected_messages: int | None = None  # the file's own message count (its Statistics record), when read
    orphans: int = 0  # messages whose channel's definition was lost to damage (not in `channels`)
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

    def losses(self) -> Losses:
        """Messages kept and lost: exact where the file counted its own messages, else what the damage says."""
        kept = sum(len(c.datas) for c in self.channels.values())
        if self.expected_messages is not None:
            return Losses(kept, max(self.expected_messages - kept, 0), exact=True)
        known = sum(d.messages or 0 for d in self.damage) + self.orphans
        exact = not self.truncated and all(d.messages is not None for d in self.damage)
        return Losses(kept, known, exact)

    def __iter__(self) -> Iterator[tuple[str, float, dict]]:
        """(topic, vehicle_time, decoded message) in log-time order."""
        t0 = self.wall_start
        for r in self.records:
            try:
                data = orjson.loads(r.data)
            except orjson.JSONDecodeError:
                raise self._not_json(r.topic, [r.log_time], [r.data]) from None
            yield r.topic, r.log_time / 1e9 - t0, data

    def _not_json(self, topic: str, lts: list[int], datas: list[bytes]) -> LogError:
        """The error for a message that is not JSON: damage inside a chunk that carries no CRC to show it."""
        bad = next((i for i, d in enumerate(datas) if not is_json(d)), 0)
        return LogError(f"{self.path}: the message at {lts[bad] / 1e9 - self.wall_start:.3f} s on {topic} is not "
                        "JSON: the log is damaged where it has no CRC to show it")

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
        try:
            return [(lts[i] / 1e9 - t0, orjson.loads(datas[i])) for i in order]
        except orjson.JSONDecodeError:
            raise self._not_json(topic, lts, datas) from None

    def frame(self, topic: str) -> pd.DataFrame:
        """Every message on `topic`, one row each, flattened; columns vehicle_time and wall_time in seconds."""
        if topic in self._frames:
            return self._frames[topic]
        gc_was = gc.isenabled()
        gc.disable()  # tens of thousands of fresh dicts would trigger collections that find nothing to free
        lts, pts, datas = self._columns(topic)
        try:
            df = self._build_frame(lts, pts, datas, self.wall_start)
        except orjson.JSONDecodeError:
            raise self._not_json(topic, lts, datas) from None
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


def is_json(data: bytes) -> bool:
    """Whether a message's bytes decode as JSON (orjson: valid UTF-8 too)."""
    try:
        orjson.loads(data)
    except orjson.JSONDecodeError:
        return False
    return True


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


# ---------------------------------------------------------------------------------------------------- opening


def _check_file(path: str) -> None:
    """Refuse, in one line, what is not a file beginning with the MCAP magic."""
    if not os.path.exists(path):
        raise LogError(f"{path}: no such file")
    if os.path.isdir(path):
        raise LogError(f"{path}: a directory, not a log file")
    try:
        with open(path, "rb") as fh:
            head = fh.read(MAGIC_SIZE)
    except OSError as exc:
        raise LogError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    if not head:
        raise LogError(f"{path}: the file is empty")
    if head != MAGIC:
        raise LogError(f"{path}: not an MCAP file (no MCAP magic at the start)")


def open_log(path: str) -> RunLog:
    """The log at `path`, read as its file allows: through the summary when it has one (a damaged summary is a
    LogError), else record by record. Chunks that fail their CRC are skipped and listed in `damage`."""
    _check_file(path)
    # the strategy comes from the file, as the mcap reader chooses its own: a finished log ends with a footer that
    # points at a summary (indexed reading), a killed run's does not (scanned record by record)
    footer = _footer(path)
    if footer is None or footer.summary_start == 0:
        return _scan(path)
    try:
        return _read_indexed(path, footer)
    except (McapError, ValueError, struct.error, KeyError, OSError, zstandard.ZstdError) as exc:  # damage: loud
        raise LogError(f"{path}: the log has a summary but it cannot be read ({type(exc).__name__}: {exc}); "
                       f"`murk logs recover {path}` salvages the chunks that check") from None


def salvage_log(path: str) -> RunLog:
    """The log at `path` scanned record by record whatever its summary says: every chunk whose CRC checks, the
    damaged stretches skipped and listed in `damage` (what `murk logs recover` writes out whole)."""
    _check_file(path)
    return _scan(path)


def _footer(path: str) -> Footer | None:
    """The file's footer record, if it ends with one and the magic."""
    size = os.path.getsize(path)
    if size < MAGIC_SIZE * 2 + _FOOTER_SIZE:
        return None
    with open(path, "rb") as fh:
        fh.seek(size - MAGIC_SIZE - _FOOTER_SIZE)
        tail = fh.read()
    opcode, length = _FRAME.unpack_from(tail)
    if tail[-MAGIC_SIZE:] != MAGIC or opcode != Opcode.FOOTER or length != _FOOTER_SIZE - _FRAME.size:
        return None
    footer = Footer.read(ReadDataStream(io.BytesIO(tail[_FRAME.size:_FOOTER_SIZE])))
    return footer if footer.summary_start < size else None


def _check_summary_crc(fh, footer: Footer, size: int) -> None:
    """The summary section and the footer's first fields against the footer's CRC (0: none written)."""
    if footer.summary_crc == 0:
        return
    footer_at = size - MAGIC_SIZE - _FOOTER_SIZE
    fh.seek(footer.summary_start)
    crc = zlib.crc32(fh.read(footer_at - footer.summary_start))
    fh.seek(footer_at)
    crc = zlib.crc32(fh.read(_FOOTER_SIZE - 4), crc)
    if crc != footer.summary_crc:
        raise ValueError("the summary's CRC does not match: the summary is damaged")


# ---------------------------------------------------------------------------------------------------- indexed


def _read_indexed(path: str, footer: Footer) -> RunLog:
    """A complete file: the summary gives schemas, channels and chunk offsets; each chunk is decompressed once, its
    CRC checked, and its message records cut out with struct (the mcap library's per-record parsing is the slow
    part). A chunk that fails is skipped whole and named."""
    zstd = zstandard.ZstdDecompressor()
    damage: list[Damage] = []
    with open(path, "rb") as fh:
        _check_summary_crc(fh, footer, os.path.getsize(path))
        fh.seek(0)
        reader = make_reader(fh)
        summary = reader.get_summary()
        if summary is None:
            raise ValueError("no summary")
        channels: dict[int, Channel] = {}
        for cid, ch in summary.channels.items():
            sc = summary.schemas.get(ch.schema_id)
            channels[cid] = Channel(ch.topic, sc.name if sc else "", sc.data if sc else b"", dict(ch.metadata))
        for ci in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
            fh.seek(ci.chunk_start_offset)
            raw = fh.read(ci.chunk_length)
            try:
                _cut_messages(_chunk_records(raw, zstd), channels)
            except _Unusable as why:
                fh.seek(ci.chunk_start_offset + ci.chunk_length)
                damage.append(Damage(ci.chunk_start_offset, ci.chunk_length, why.reason, chunk=True,
                                     messages=_indexed_count(fh.read(ci.message_index_length))))
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        attachments = {a.name: a.data for a in reader.iter_attachments()}
    expected = summary.statistics.message_count if summary.statistics else None
    return RunLog(path, metadata, attachments, channels, truncated=False, damage=damage, expected_messages=expected)


def _chunk_records(raw: bytes, zstd) -> memoryview:
    """A Chunk record (frame, then mcap's Chunk fields) -> its records, decompressed and checked against the
    chunk's CRC. Damage raises _Unusable; anything else is a bug and propagates."""
    if len(raw) < _FRAME.size or raw[0] != Opcode.CHUNK:
        raise _Unusable("no chunk record at the offset the summary gives")
    (length,) = _Q.unpack_from(raw, 1)
    if _FRAME.size + length != len(raw):
        raise _Unusable("the chunk's length disagrees with the summary's")
    chunk = _parse(Opcode.CHUNK, raw[_FRAME.size:], length)
    return memoryview(_chunk_data(chunk, zstd))


def _chunk_data(chunk: Chunk, zstd) -> bytes:
    """A chunk's records, decompressed; its CRC checked where it has one (0: none)."""
    if chunk.uncompressed_size > MAX_CHUNK_BYTES:
        raise _Unusable(f"the chunk claims {chunk.uncompressed_size} bytes uncompressed")
    try:
        if chunk.compression == "zstd":
            data = zstd.decompress(chunk.data, max_output_size=chunk.uncompressed_size)
        elif chunk.compression == "":
            data = chunk.data
        else:  # lz4 and anything newer: mcap's own decompression (and its error for what it cannot)
            stream, n = get_chunk_data_stream(chunk, validate_crc=False)
            data = stream.read(n)
    except zstandard.ZstdError as exc:
        raise _Unusable(f"it does not decompress ({exc})") from None
    except McapError as exc:
        raise _Unusable(f"it cannot be decompressed here ({exc})") from None
    if len(data) != chunk.uncompressed_size:
        raise _Unusable(f"it decompresses to {len(data)} bytes, not the {chunk.uncompressed_size} it claims")
    if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        raise _Unusable("CRC mismatch")
    return data


def _cut_messages(buf: memoryview, channels: dict[int, Channel]) -> None:
    """Append the chunk's message records to their channels, all or none: a record that overruns the chunk or
    names a channel the summary lacks undoes the chunk's appends and raises _Unusable (possible only where the
    chunk has no CRC)."""
    marks = {cid: len(c.datas) for cid, c in channels.items()}
    unpack, q = _MSG.unpack_from, _Q.unpack_from
    frame, head, message = _FRAME.size, _MSG_HEAD, int(Opcode.MESSAGE)  # locals: this loop is the read's hot path
    i, end = 0, len(buf)
    reason = ""
    try:
        while i < end:
            (ln,) = q(buf, i + 1)
            if buf[i] == message:
                cid, _seq, lt, pt = unpack(buf, i + frame)
                c = channels[cid]
                c.log_times.append(lt)
                c.publish_times.append(pt)
                c.datas.append(bytes(buf[i + head:i + frame + ln]))
            i += frame + ln
        if i != end:
            reason = "its last record runs past the chunk's end"
    except struct.error:
        reason = "a record cut short inside it"
    except KeyError as exc:
        reason = f"a message on channel {exc.args[0]}, which the summary lacks"
    if reason:
        for cid, n in marks.items():
            c = channels[cid]
            del c.log_times[n:], c.publish_times[n:], c.datas[n:]
        raise _Unusable(reason)


def _indexed_count(raw: bytes) -> int | None:
    """How many messages a chunk held, from the message index records after it (None: they do not parse)."""
    total, i = 0, 0
    while i < len(raw):
        if len(raw) - i < _FRAME.size:
            return None
        opcode, length = _FRAME.unpack_from(raw, i)
        if opcode != Opcode.MESSAGE_INDEX or i + _FRAME.size + length > len(raw):
            return None
        try:
            index = _parse(Opcode.MESSAGE_INDEX, raw[i + _FRAME.size:i + _FRAME.size + length], length)
        except _Unusable:
            return None
        total += len(index.records)
        i += _FRAME.size + length
    return total


# ---------------------------------------------------------------------------------------------------- scanning

# the records a scan reads, by mcap's own parsers (the rest are index and summary records it skips by length)
_PARSERS: dict[int, Callable[[ReadDataStream, int], McapRecord]] = {
    Opcode.HEADER: lambda s, n: Header.read(s), Opcode.FOOTER: lambda s, n: Footer.read(s),
    Opcode.SCHEMA: lambda s, n: Schema.read(s), Opcode.CHANNEL: lambda s, n: McapChannel.read(s),
    Opcode.MESSAGE: Message.read, Opcode.CHUNK: lambda s, n: Chunk.read(s),
    Opcode.MESSAGE_INDEX: lambda s, n: MessageIndex.read(s), Opcode.METADATA: lambda s, n: Metadata.read(s),
    Opcode.ATTACHMENT: lambda s, n: Attachment.read(s), Opcode.STATISTICS: lambda s, n: Statistics.read(s),
    Opcode.DATA_END: lambda s, n: DataEnd.read(s),
}


def _parse(opcode: int, body: bytes, length: int) -> McapRecord:
    """One record's body through mcap's parser for its opcode; a body that does not parse raises _Unusable."""
    try:
        return _PARSERS[opcode](ReadDataStream(io.BytesIO(body)), length)
    except (McapError, struct.error, UnicodeDecodeError) as exc:  # EndOfFile, short fields, text that is not UTF-8
        raise _Unusable(f"a {Opcode(opcode).name} record that does not parse ({type(exc).__name__})") from None


def _record_at(mm, pos: int, size: int) -> tuple[int, McapRecord | None, int]:
    """(opcode, the record or None for one a scan skips, the offset after it) of the record framed at `pos`."""
    if size - pos < _FRAME.size:
        raise _Unusable("a record frame cut short", cut=True)
    opcode, length = _FRAME.unpack_from(mm, pos)
    if opcode not in _OPCODES:  # murk's writer writes no private or future records: a stray opcode is damage
        raise _Unusable(f"no MCAP record there (opcode 0x{opcode:02x})")
    end = pos + _FRAME.size + length
    if end > size:
        raise _Unusable(f"a {Opcode(opcode).name} record that runs past the end of the file", cut=True)
    if opcode not in _PARSERS:
        return opcode, None, end
    return opcode, _parse(opcode, mm[pos + _FRAME.size:end], length), end


def _is_chunk_at(mm, pos: int, size: int, zstd) -> bool:
    """Whether a whole chunk with a CRC that checks starts at `pos`: where a scan picks up after damage (a chunk
    without a CRC cannot be told from noise, so it is never a place to pick up at)."""
    head_end = pos + _FRAME.size + _CHUNK_HEAD.size
    if head_end > size:
        return False
    _, length = _FRAME.unpack_from(mm, pos)
    _, _, usize, crc, name_len = _CHUNK_HEAD.unpack_from(mm, pos + _FRAME.size)
    if crc == 0 or usize > MAX_CHUNK_BYTES or name_len > MAX_COMPRESSION_NAME or head_end + name_len + _Q.size > size:
        return False
    if bytes(mm[head_end:head_end + name_len]) not in (c.encode() for c in COMPRESSIONS):
        return False
    (data_len,) = _Q.unpack_from(mm, head_end + name_len)
    if _CHUNK_HEAD.size + name_len + _Q.size + data_len != length or pos + _FRAME.size + length > size:
        return False
    try:
        _chunk_data(_parse(Opcode.CHUNK, mm[pos + _FRAME.size:pos + _FRAME.size + length], length), zstd)
    except _Unusable:
        return False
    return True


def _next_chunk(mm, start: int, size: int, zstd) -> int | None:
    """The offset of the first checked chunk at or after `start` (a chunk opcode 0x06, a length that fits, a
    header that is consistent, a CRC that matches), or None."""
    marker = bytes([Opcode.CHUNK])
    i = mm.find(marker, start)
    while i != -1:
        if _is_chunk_at(mm, i, size, zstd):
            return i
        i = mm.find(marker, i + 1)
    return None


@dataclass
class _ScanState:
    """What a scan has gathered. Messages wait by channel id: a channel's record may come after them (the summary
    section repeats every channel), or never (lost to damage: those messages are orphans)."""

    schemas: dict[int, tuple[str, bytes]] = field(default_factory=dict)
    channel_records: dict[int, McapChannel] = field(default_factory=dict)
    messages: dict[int, tuple[list[int], list[int], list[bytes]]] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    attachments: dict[str, bytes] = field(default_factory=dict)
    damage: list[Damage] = field(default_factory=list)
    expected: int | None = None
    complete: bool = False
    bad_chunk_messages: int | None = None  # message index records after a damaged chunk count what it held

    def take(self, rec: McapRecord) -> None:
        if isinstance(rec, Schema):
            self.schemas.setdefault(rec.id, (rec.name, rec.data))
        elif isinstance(rec, McapChannel):
            self.channel_records.setdefault(rec.id, rec)
        elif isinstance(rec, Message):
            lts, pts, datas = self.messages.setdefault(rec.channel_id, ([], [], []))
            lts.append(rec.log_time)
            pts.append(rec.publish_time)
            datas.append(rec.data)
        elif isinstance(rec, Metadata):
            self.metadata[rec.name] = dict(rec.metadata)
        elif isinstance(rec, Attachment):
            self.attachments[rec.name] = rec.data
        elif isinstance(rec, Statistics):
            self.expected = rec.message_count

    def damaged(self, offset: int, length: int, reason: str, chunk: bool) -> None:
        self._close_bad_chunk()
        self.damage.append(Damage(offset, length, reason, chunk))
        if chunk:
            self.bad_chunk_messages = 0

    def indexed(self, rec: McapRecord | None) -> None:
        """After a damaged chunk, its message index records say how many messages it held."""
        if isinstance(rec, MessageIndex) and self.bad_chunk_messages is not None:
            self.bad_chunk_messages += len(rec.records)
        else:
            self._close_bad_chunk()

    def _close_bad_chunk(self) -> None:
        if self.bad_chunk_messages is not None and self.damage:
            last = self.damage[-1]
            self.damage[-1] = Damage(last.offset, last.length, last.reason, last.chunk,
                                     self.bad_chunk_messages or None)
        self.bad_chunk_messages = None

    def run_log(self, path: str) -> RunLog:
        self._close_bad_chunk()
        channels: dict[int, Channel] = {}
        orphans = 0
        for cid, (lts, pts, datas) in self.messages.items():
            ch = self.channel_records.get(cid)
            if ch is None:
                orphans += len(datas)
                continue
            name, sdata = self.schemas.get(ch.schema_id, ("", b""))
            channels[cid] = Channel(ch.topic, name, sdata, dict(ch.metadata), lts, pts, datas)
        for cid, ch in self.channel_records.items():  # channels that kept no message still name their topic
            if cid not in channels:
                name, sdata = self.schemas.get(ch.schema_id, ("", b""))
                channels[cid] = Channel(ch.topic, name, sdata, dict(ch.metadata))
        return RunLog(path, self.metadata, self.attachments, channels, truncated=not self.complete,
                      damage=self.damage, expected_messages=self.expected, orphans=orphans)


def _scan(path: str) -> RunLog:
    """Read record by record from the magic. A chunk that fails its CRC (or will not decompress or parse) inside
    an intact record is skipped; bytes that are no record are skipped to the next chunk that checks; a last record
    cut short is a truncated file. Raises LogError when nothing after the magic is an MCAP record."""
    state = _ScanState()
    zstd = zstandard.ZstdDecompressor()
    read_any = False
    with open(path, "rb") as fh, mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as mm:
        size, pos = len(mm), MAGIC_SIZE
        while pos < size:
            try:
                opcode, rec, end = _record_at(mm, pos, size)
                if not read_any and opcode != Opcode.HEADER:
                    raise _Unusable("no Header record after the magic")
            except _Unusable as why:
                resume = _next_chunk(mm, pos + 1, size, zstd)
                if resume is None:
                    if not why.cut:
                        state.damaged(pos, size - pos, f"{why.reason}, and no chunk that checks after it", False)
                    break
                state.damaged(pos, resume - pos, why.reason, False)
                pos, read_any = resume, True
                continue
            read_any = True
            if isinstance(rec, Chunk):
                try:
                    data = _chunk_data(rec, zstd)
                    plain = Chunk(compression="", data=data, message_end_time=rec.message_end_time,
                                  message_start_time=rec.message_start_time, uncompressed_crc=0,
                                  uncompressed_size=len(data))  # checked above: mcap only parses it
                    inner = breakup_chunk(plain) if data else []
                except _Unusable as why:
                    state.damaged(pos, end - pos, why.reason, True)
                    pos = end
                    continue
                except (McapError, struct.error, UnicodeDecodeError):  # checked bytes that mcap cannot parse
                    state.damaged(pos, end - pos, "its records do not parse", True)
                    pos = end
                    continue
                state.indexed(rec)
                for r in inner:
                    state.take(r)
            else:
                state.indexed(rec)
                if rec is not None:
                    state.take(rec)
            if isinstance(rec, Footer):
                state.complete = True
                break
            pos = end
    if not read_any:
        raise LogError(f"{path}: not a readable MCAP log: nothing after the MCAP magic is an MCAP record "
                       f"({state.damage[0].reason if state.damage else 'no Header record'})")
    return state.run_log(path)


__all__ = ["Damage", "LogError", "Losses", "RunLog", "open_log", "salvage_log"]
