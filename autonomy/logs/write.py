"""MCAP recording of a run (docs/logs.md): JSON messages with jsonschema schemas, one file per run.

Channels: `/mavlink/{sysid}/{compid}/{MSG}` for every MAVLink message received and sent (schema `mavlink.{MSG}`
generated from the dialect, channel metadata `direction`), Foxglove well-known schemas in ENU for `/nav/estimate`
(foxglove.PoseInFrame, plus the NED state and covariance; every tick), `/nav/pose` (the filter's pose after its
measurements, ~10 Hz) and `/tf` (foxglove.FrameTransform, with it), `/nav/truth`, `/sensors/usbl`
(foxglove.LocationFix), `/log` (foxglove.Log); `/sensors/dvl`, `/mission/events`, `/executor/tick`,
`/learning/<task>/...` in murk's own schemas. log_time is vehicle time on the Unix epoch (wall time at the start +
vehicle seconds since), publish_time the wall-clock receive time. The writer flushes a chunk at least every
FLUSH_WALL_S of wall time, so a killed run reads back to about its last second (`logs.open_log`).

The recorder is the last thing that may stop a safe stop, so it never raises on an OSError (a full disk, EIO, a
file or directory removed underneath it): the first failure is said on stderr in one line, failures are counted
(`write_failures`), and `problem` says what went wrong in a sentence the executor aborts on. About once a wall
second it also checks the free space of the log's filesystem (below LOG_FREE_FLOOR_BYTES is a `problem`, so the
mission ends while the safe stop can still be written) and that the open file is still the one at its path.

Every MAVLink message murk receives or sends comes through `Recorder.mavlink`, so that path is kept cheap with the
bytes unchanged: the payload from a per-type template (logs/mavlink_json.py; its reference is
`json.dumps(mavlink_dict(msg), separators=(",", ":"), allow_nan=False)`), the topic, schema and metadata made once
per (sysid, compid, type, direction), one clock reading per message for the flush and the watch. mcap's own
`add_message` writes the record (a private fast path would save ~2 us a message: not worth reading its internals).
tests/test_recorder_encoding.py holds a whole log to the bytes of the plain path.
"""

from __future__ import annotations

import errno
import json
import math
import os
import shutil
import sys
import threading
import time
from typing import Any

os.environ.setdefault("MAVLINK20", "1")
from mcap.writer import CompressionType, Writer  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from . import mavlink_json  # noqa: E402
from .channels import FOXGLOVE_SCHEMAS  # noqa: E402

FLUSH_WALL_S = 1.0
MAX_VEHICLE_S = 1e9  # about 31 years: a vehicle time beyond this (or before -this) is a corrupt stamp
MAX_TIME_NS = 2 ** 63 - 1  # MCAP times are uint64; keep clear of the top bit
UNKNOWN_SCHEMA = {"type": "object", "title": "murk.MavlinkUnknown", "properties": {
    "msgid": {"type": "integer"}, "length": {"type": "integer"}, "frame_hex": {"type": "string"}}}
LOG_LEVELS = {"debug": 1, "info": 2, "warning": 3, "error": 4, "fatal": 5}
LOG_BYTES_PER_VEHICLE_HOUR = 28_000_000  # B per vehicle hour (measured: 27.9 MB for an hour of a lockstep survey)
LOG_SPACE_MARGIN_BYTES = 50_000_000  # B free beyond the run's own log that a run needs before it arms
LOG_FREE_FLOOR_BYTES = 20_000_000  # B: less free than this during a run is a `problem` (the mission ends)
WATCH_WALL_S = 1.0  # wall s between the checks of free space and of the file (statvfs, stat, fstat)
_REAL_TYPES = (int, float)  # what a vehicle time may be (by isinstance, as `int | float` said)
# json.dumps(data, separators=(",", ":"), allow_nan=False) makes this encoder anew on every call; one does
_JSON = json.JSONEncoder(separators=(",", ":"), allow_nan=False)


def required_log_bytes(max_duration_s: float) -> int:
    """Free bytes a run of at most `max_duration_s` vehicle seconds needs on its log's filesystem before it arms."""
    return int(max_duration_s / 3600.0 * LOG_BYTES_PER_VEHICLE_HOUR) + LOG_SPACE_MARGIN_BYTES


def free_bytes(directory: str) -> int:
    """Bytes an unprivileged writer may still use on the filesystem holding `directory` (statvfs f_bavail)."""
    return shutil.disk_usage(directory).free


def errno_text(exc: OSError) -> str:
    """'No space left on device (ENOSPC)': the error's own text and its errno name."""
    name = errno.errorcode.get(exc.errno, str(exc.errno)) if exc.errno is not None else type(exc).__name__
    return f"{exc.strerror or exc} ({name})"


def mavlink_schema(msg_type: str) -> dict:
    cls = mavlink.mavlink_map[getattr(mavlink, f"MAVLINK_MSG_ID_{msg_type}")]
    props = {}
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))  # pymavlink's are in wire order
    for name, ftype in zip(cls.fieldnames, cls.fieldtypes, strict=True):  # ... its types in the definition's
        length = lengths[name]
        if ftype == "char":
            props[name] = {"type": "string"}
            continue
        item = {"type": "number" if ftype in ("float", "double") else "integer"}
        props[name] = {"type": "array", "items": item} if length else item
    return {"type": "object", "title": f"mavlink.{msg_type}", "properties": props}


def stamp(t_ns: int) -> dict:
    return {"sec": t_ns // 1_000_000_000, "nsec": t_ns % 1_000_000_000}


def ned_to_enu_quat(yaw: float) -> dict:
    """Heading psi (NED, clockwise from north) -> ENU orientation quaternion (counter-clockwise from east)."""
    a = math.pi / 2 - yaw
    return {"x": 0.0, "y": 0.0, "z": math.sin(a / 2), "w": math.cos(a / 2)}


class Recorder:
    def __init__(self, path: str, metadata: dict[str, str] | None = None, attachments: dict[str, bytes] | None = None,
                 wall_start: float | None = None, live=None):
        """live: a LiveView (autonomy/logs/live.py) that gets every message too, or None."""
        self.path = path
        self._dir = os.path.dirname(path) or "."
        self._fh = open(path, "wb")  # an OSError here is the caller's: there is no log to keep
        opened = os.fstat(self._fh.fileno())
        self._ino = (opened.st_ino, opened.st_dev)  # the file at `path` must stay this one
        self._w = Writer(self._fh, chunk_size=256 * 1024, compression=CompressionType.ZSTD)
        self._add_message = self._w.add_message
        self._lock = threading.Lock()
        self.write_failures = 0  # OSErrors from the file (a full disk, EIO): the log is damaged from the first
        self.messages_dropped = 0  # messages not written because the file had failed
        self._failure: str | None = None  # what the first write failure was, as a sentence
        self._gone: str | None = None  # the file or its directory was removed (or replaced) underneath us
        self._low: str | None = None  # the free space went below the floor
        self._last_watch = time.monotonic()
        self._schemas: dict[str, int] = {}
        self._channels: dict[tuple[str, str], int] = {}
        self._seq: dict[int, int] = {}
        # (sysid, compid, type, direction) -> (topic, schema name, schema, channel metadata) of a MAVLink message
        self._mavlink_routes: dict[tuple[int, int, str, str], tuple[str, str, dict, dict[str, str]]] = {}
        self.wall_start = time.time() if wall_start is None else wall_start
        self._last_flush = time.monotonic()
        self.messages = 0
        self.payload_bytes = 0
        self.bad_times = 0  # times replaced because they could not be true (counted, see log_time_ns)
        self.unwritable = 0  # messages whose contents could not be encoded (counted, logged once)
        self.closed = False
        self._last_good_t = 0.0
        self.live = live
        self._attempt("starting", self._start, metadata or {}, attachments or {})

    def _start(self, metadata: dict[str, str], attachments: dict[str, bytes]) -> None:
        self._w.start(profile="murk", library="murk recorder")
        if metadata:
            self._w.add_metadata("murk", {k: str(v) for k, v in metadata.items()})
        for name, data in attachments.items():
            now = time.time_ns()
            self._w.add_attachment(now, now, name, "text/yaml", data)

    # ------------------------------------------------------------------ failures
    @property
    def problem(self) -> str | None:
        """What is wrong with the log, as a sentence (a write failure, the file removed, the disk nearly full), or
        None. The executor aborts the mission on it; `murk run` says it and exits 1."""
        return self._failure or self._gone or self._low

    @property
    def damaged(self) -> bool:
        """The file lacks what was recorded after a write failure (its end, its footer)."""
        return self.write_failures > 0

    @property
    def gone(self) -> str | None:
        """Why the file at `path` is no longer the log (removed, its directory removed, replaced), or None."""
        return self._gone

    def _say(self, text: str) -> None:
        print(f"murk: {text}", file=sys.stderr, flush=True)

    def _attempt(self, what: str, step, *args) -> bool:
        """Run one step of writing the file; an OSError is counted, the first one said and kept as the problem.
        After a failure the writer is not used again (its chunk may be half written)."""
        try:
            step(*args)
            return True
        except OSError as exc:
            self._failed(what, exc)
            return False

    def _failed(self, what: str, exc: OSError) -> None:
        """An OSError while `what`: counted; the first one said and kept as the problem."""
        self.write_failures += 1
        if self._failure is None:
            self._failure = (f"the log's disk is full (ENOSPC) at {self.path}" if exc.errno == errno.ENOSPC
                             else f"the log could not be written at {self.path}: {errno_text(exc)}")
            self._say(f"log {self.path}: writing failed while {what}: {errno_text(exc)}; messages from here "
                      "on are not recorded (the log stays as far as it was flushed)")

    def _check(self) -> None:
        """Check now that the file at `path` is still ours and the free space is above LOG_FREE_FLOOR_BYTES."""
        if self._gone is None:
            gone = None
            try:
                here = os.stat(self.path)
                if (here.st_ino, here.st_dev) != self._ino or os.fstat(self._fh.fileno()).st_nlink == 0:
                    gone = f"the log file was replaced or removed ({self.path})"
            except FileNotFoundError:
                gone = (f"the log file was removed ({self.path})" if os.path.isdir(self._dir)
                        else f"the log directory was removed ({self._dir})")
            except (OSError, ValueError) as exc:  # ValueError: the file object is already closed
                gone = f"the log file cannot be checked ({self.path}): {exc}"
            if gone is not None:
                self._gone = gone
                self._say(f"{gone}: the run ends, and its log is lost")
        if self._low is None and self._gone is None:
            try:
                free = free_bytes(self._dir)
            except OSError:
                return  # the directory went between the two checks: the next check says so
            if free < LOG_FREE_FLOOR_BYTES:
                self._low = (f"the log's disk has {free / 1e6:.1f} MB free ({self._dir}), below the "
                             f"{LOG_FREE_FLOOR_BYTES / 1e6:g} MB floor")
                self._say(f"{self._low}: the run ends while the safe stop can still be recorded")

    @property
    def topics(self) -> frozenset[str]:
        """The topics written so far."""
        return frozenset(topic for topic, _ in self._channels)

    def log_time_ns(self, vehicle_time: float) -> int:
        """Vehicle time -> MCAP log time. An impossible time (non-finite, beyond MAX_VEHICLE_S) never reaches the
        writer: the last good one stands in, and it is counted."""
        if not (isinstance(vehicle_time, _REAL_TYPES) and math.isfinite(vehicle_time)
                and -MAX_VEHICLE_S < vehicle_time < MAX_VEHICLE_S):
            self.bad_times += 1
            vehicle_time = self._last_good_t
        else:
            self._last_good_t = vehicle_time
        return min(max(int((self.wall_start + vehicle_time) * 1e9), 0), MAX_TIME_NS)

    def _channel(self, topic: str, schema_name: str, schema: dict, metadata: dict[str, str] | None = None) -> int:
        key = (topic, schema_name)
        cid = self._channels.get(key)
        if cid is None:
            sid = self._schemas.get(schema_name)
            if sid is None:
                sid = self._w.register_schema(schema_name, "jsonschema", json.dumps(schema).encode())
                self._schemas[schema_name] = sid
            cid = self._w.register_channel(topic, "json", sid, metadata or {})
            self._channels[key] = cid
        return cid

    def write(self, topic: str, schema_name: str, schema: dict, data: dict, vehicle_time: float,
              wall_time: float | None = None, metadata: dict[str, str] | None = None) -> None:
        try:
            payload = _JSON.encode(data).encode()
        except (ValueError, TypeError) as exc:  # NaN or a non-JSON value: keep a record that says so
            payload = self._unwritable(exc)
        self._put(topic, schema_name, schema, metadata, payload, vehicle_time, wall_time)

    def _unwritable(self, exc: ValueError | TypeError) -> bytes:
        """The record that stands in for a message whose contents JSON cannot hold (counted)."""
        self.unwritable += 1
        return json.dumps({"unwritable": f"{type(exc).__name__}: {exc}"}).encode()

    def _put(self, topic: str, schema_name: str, schema: dict, metadata: dict[str, str] | None, payload: bytes,
             vehicle_time: float, wall_time: float | None) -> None:
        """One encoded message into the file (unless it has failed) and the live view."""
        with self._lock:
            if self.closed:
                return
            wall = wall_time if wall_time is not None else time.time()
            pub = min(max(int(wall * 1e9), 0), MAX_TIME_NS) if math.isfinite(wall) else 0
            log_ns = self.log_time_ns(vehicle_time)
            now = time.monotonic()  # one clock reading for the flush and the watch
            if self._failure is None:
                try:
                    cid = self._channels.get((topic, schema_name))
                    if cid is None:
                        cid = self._channel(topic, schema_name, schema, metadata)
                    seq = self._seq.get(cid, 0)
                    self._seq[cid] = seq + 1
                    self._add_message(cid, log_ns, payload, pub, seq)
                    if now - self._last_flush >= FLUSH_WALL_S:
                        self._w.flush()
                        self._last_flush = time.monotonic()
                except OSError as exc:
                    self._failed("adding a message", exc)
            else:
                self.messages_dropped += 1
            if self.live is not None:  # the live view goes on whatever became of the file
                self.live.publish(topic, schema_name, schema, payload, log_ns)
            self.messages += 1
            self.payload_bytes += len(payload)
            if now - self._last_watch >= WATCH_WALL_S:  # about once a wall second: the file and the free space
                self._last_watch = now
                self._check()

    # ------------------------------------------------------------------ typed helpers
    def mavlink(self, msg, direction: str, vehicle_time: float, wall_time: float) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            return
        if kind.startswith("UNKNOWN"):  # pymavlink's UNKNOWN_<id>: a message outside the dialect, kept raw
            frame, msgid = bytes(msg.get_msgbuf()), kind[len("UNKNOWN_"):]
            self.write("/mavlink/unknown", "murk.MavlinkUnknown", UNKNOWN_SCHEMA,
                       {"msgid": int(msgid) if msgid.isdigit() else -1, "length": len(frame), "frame_hex": frame.hex()},
                       vehicle_time, wall_time, {"direction": direction})
            return
        header = msg.get_header()
        key = (header.srcSystem, header.srcComponent, kind, direction)
        route = self._mavlink_routes.get(key)
        if route is None:
            route = (f"/mavlink/{header.srcSystem}/{header.srcComponent}/{kind}", f"mavlink.{kind}",
                     _cached_schema(kind), {"direction": direction})
            self._mavlink_routes[key] = route
        try:
            payload = mavlink_json.payload(msg)  # json.dumps(mavlink_dict(msg), ...) to the byte, without the dict
        except (ValueError, TypeError) as exc:  # a value JSON cannot hold (one murk's own code put in)
            payload = self._unwritable(exc)
        topic, schema_name, schema, metadata = route
        self._put(topic, schema_name, schema, metadata, payload, vehicle_time, wall_time)

    def pose(self, topic: str, t: float, n: float, e: float, d: float, yaw: float, extra: dict | None = None) -> None:
        ns = self.log_time_ns(t)
        data = {"timestamp": stamp(ns), "frame_id": "world",
                "pose": {"position": {"x": e, "y": n, "z": -d}, "orientation": ned_to_enu_quat(yaw)}}
        if extra:
            data.update(extra)
        self.write(topic, "foxglove.PoseInFrame", FOXGLOVE_SCHEMAS["foxglove.PoseInFrame"], data, t)

    def transform(self, t: float, n: float, e: float, d: float, yaw: float) -> None:
        ns = self.log_time_ns(t)
        self.write("/tf", "foxglove.FrameTransform", FOXGLOVE_SCHEMAS["foxglove.FrameTransform"],
                   {"timestamp": stamp(ns), "parent_frame_id": "world", "child_frame_id": "base_link",
                    "translation": {"x": e, "y": n, "z": -d}, "rotation": ned_to_enu_quat(yaw)}, t)

    def location_fix(self, t: float, lat: float, lon: float, alt: float, sigma: float, topic: str = "/sensors/usbl",
                     frame_id: str = "usbl") -> None:
        """A position for Foxglove's Map panel; sigma (m) per axis gives a diagonal covariance ("diagonal known")."""
        ns = self.log_time_ns(t)
        var = sigma * sigma
        self.write(topic, "foxglove.LocationFix", FOXGLOVE_SCHEMAS["foxglove.LocationFix"],
                   {"timestamp": stamp(ns), "frame_id": frame_id, "latitude": lat, "longitude": lon, "altitude": alt,
                    "position_covariance": [var, 0, 0, 0, var, 0, 0, 0, var], "position_covariance_type": 2}, t)

    def foxglove(self, topic: str, schema_name: str, t: float, data: dict) -> None:
        """A message of one of the Foxglove schemas in channels.py (SceneUpdate, GeoJSON, ...)."""
        self.write(topic, schema_name, FOXGLOVE_SCHEMAS[schema_name], data, t)

    def log(self, t: float, level: str, text: str, name: str = "murk") -> None:
        ns = self.log_time_ns(t)
        self.write("/log", "foxglove.Log", FOXGLOVE_SCHEMAS["foxglove.Log"],
                   {"timestamp": stamp(ns), "level": LOG_LEVELS.get(level, 2), "message": text, "name": name,
                    "file": "", "line": 0}, t)

    def record(self, topic: str, schema_name: str, t: float, data: dict[str, Any]) -> None:
        """A murk-specific record; its schema is inferred from the first message on the topic."""
        self.write(topic, schema_name, _infer_schema(data, schema_name), data, t)

    def close(self) -> None:
        """Finish the file (summary, footer) as far as it can be, and close it; never raises on an OSError. The
        file is checked once more first, so that `gone` and `problem` hold for what `murk run` says."""
        with self._lock:
            if self.closed:
                return
            self.closed = True
            self._check()
            if self._failure is None:
                self._attempt("finishing", self._w.finish)
            self._attempt("closing", self._fh.close)  # a failed flush in close() still closes the descriptor


_SCHEMA_CACHE: dict[str, dict] = {}


def _cached_schema(kind: str) -> dict:
    s = _SCHEMA_CACHE.get(kind)
    if s is None:
        s = _SCHEMA_CACHE[kind] = mavlink_schema(kind)
    return s


def _infer_schema(data: Any, title: str | None = None) -> dict:
    if isinstance(data, bool):
        return {"type": "boolean"}
    if isinstance(data, int):
        return {"type": "integer"}
    if isinstance(data, float):
        return {"type": "number"}
    if isinstance(data, str):
        return {"type": "string"}
    if data is None:
        return {}
    if isinstance(data, list):
        return {"type": "array", "items": _infer_schema(data[0]) if data else {}}
    out = {"type": "object", "properties": {k: _infer_schema(v) for k, v in data.items()}}
    if title:
        out["title"] = title
    return out
