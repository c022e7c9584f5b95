"""One code-hash folder's finished trials on disk: the compact file, the journal and the per-trial JSON files of the
layout before them, read as one; appending a trial to the journal; folding the journal (and the old files) into
the compact file.

- COMPACT_FILE (trials.jsonl.xz): every trial of the folder, one JSON line each ({"key": KEY, "format": ...,
  "result": ...}), in the order of their identities (function, config, seed, CPUs: a sweep's new seeds of one
  setting land together), compressed as a run of xz streams of about STREAM_TEXT_BYTES of text each, a stream
  ending after each trial whose key (a hash: uniform) is a multiple of a power of two sized to that. The ends
  depend on the trials' own keys, not on their places, so added trials change the streams they land in and no
  other (git stores the rest as they were), and each stream carries its own CRC64, so a damaged one loses its own
  trials only. No timestamps: the same trials give the same bytes. `xzcat` reads it.
- JOURNAL_FILE (trials.jsonl): the trials finished since the last compaction, one line appended as each finishes
  (under the folder's lock), so a killed sweep loses at most the trials in flight. A last line cut short is
  dropped (its trial is computed again) and cut off before the next append.
- <KEY>.json: the layout before the compact file, one file per trial; read until `murk trials compact` folds it in.

Where a key is in several: the journal (its last line) wins over the compact file, which wins over a <KEY>.json.
"""

from __future__ import annotations

import errno
import fcntl
import functools
import hashlib
import json
import logging
import lzma
import math
import os
import re
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field

COMPACT_FILE = "trials.jsonl.xz"
JOURNAL_FILE = "trials.jsonl"
CODE_FILE = "code.json"  # in each folder: the hash of every module that went into its code hash
LEGACY_SUFFIX = ".json"  # <KEY>.json: one trial per file, the layout before the compact file
IDENTITY_FIELDS = ("function", "config", "seed", "cpus")  # what a trial key is the hash of (cache.Identity)
KEY_RE = re.compile(r"[0-9a-f]{16}")  # a trial key: 16 hex digits (cache.KEY_HEX)
STREAM_TEXT_BYTES = 1024 * 1024  # bytes of JSON text in an xz stream, on average: what an added trial rewrites
XZ_PRESET = 6  # liblzma's default: an 8 MiB dictionary (more than a stream), ~94 MiB to compress, ~9 MiB to read
XZ_MAGIC = b"\xfd7zXZ\x00"  # the first bytes of every xz stream: where reading resumes after a damaged one


UNLOCKABLE = (errno.EBADF, errno.ENOLCK, errno.EINVAL, errno.EOPNOTSUPP)  # flock's "no locks on this file system"
log = logging.getLogger(__name__)


@functools.cache
def _say_unlocked(folder: str, why: str) -> None:
    log.warning("%s: no file lock here (%s): run one sweep at a time on this cache", folder, why)


class CompactError(RuntimeError):
    """The compact file just written does not read back as what was written: nothing was removed."""


@dataclass
class Contents:
    """What a folder holds. `lines`: key -> its JSON line (no newline) from the compact file and the journal
    (the journal's last line of a key wins); `legacy`: key -> path of a <KEY>.json file (read on demand)."""

    lines: dict[str, str] = field(default_factory=dict)
    legacy: dict[str, str] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)  # one line per damaged file: what was lost
    compact: int = 0  # of `lines`, how many the compact file holds
    journal: int = 0  # how many lines the journal holds (repeats included)
    streams: dict[str, bytes] = field(default_factory=dict)  # sha256 of a whole stream's text -> its bytes


@dataclass(frozen=True)
class Compacted:
    trials: int  # in the compact file now
    from_journal: int  # journal lines folded in (repeats of a key included)
    from_json: int  # <KEY>.json files folded in (and removed)
    shadowed: int  # <KEY>.json files removed because the compact file or the journal holds their key
    unreadable: tuple[str, ...]  # <KEY>.json files left in place: "path: why"
    bytes_before: int  # the compact file, the journal and the folded JSON files, before
    bytes_after: int  # the compact file, after


def line_key(line: str) -> str:
    """The key of a JSON line, checked: a JSON object whose "key" is 16 hex digits (ValueError otherwise)."""
    record = json.loads(line)
    if not isinstance(record, dict) or not isinstance(record.get("key"), str) or not KEY_RE.fullmatch(record["key"]):
        raise ValueError("not a trial line (a JSON object with a 16-hex-digit key)")
    return record["key"]


def line_of(key: str, record: dict) -> str:
    """The JSON line of a record (the dict a <KEY>.json file holds): the key first, then the record as it is."""
    return json.dumps({"key": key, **record}, allow_nan=True)


def record_of(line: str) -> dict:
    """The record of a JSON line: what a <KEY>.json file held (the key left out)."""
    record = json.loads(line)
    record.pop("key")
    return record


def canonical(value) -> str:
    """One JSON text per value: sorted keys, no spaces (floats as repr, which round-trips exactly)."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=True)


def canonical_identity(record: dict) -> str:
    """A record's identity as one JSON text: the order of the compact file."""
    return canonical([record.get(k) for k in IDENTITY_FIELDS])


def stream_texts(lines: dict[str, str]) -> list[bytes]:
    """The text of each xz stream of the compact file of these lines (module docstring): in identity order (then
    key order, for a record of another trial), a stream ending after each line whose key is a multiple of
    `every`: the power of two nearest to the number of lines of the mean length in STREAM_TEXT_BYTES."""
    if not lines:
        return []
    ordered = sorted(lines.items(), key=lambda item: (canonical_identity(json.loads(item[1])), item[0]))
    encoded = [(key, (line + "\n").encode("utf-8")) for key, line in ordered]
    mean = sum(len(t) for _, t in encoded) / len(encoded)
    every = 2 ** max(0, round(math.log2(STREAM_TEXT_BYTES / mean)))
    streams, current = [], []
    for key, text in encoded:
        current.append(text)
        if int(key, 16) % every == 0:
            streams.append(b"".join(current))
            current = []
    if current:
        streams.append(b"".join(current))
    return streams


def _digest(text: bytes) -> str:
    return hashlib.sha256(text).hexdigest()


def compress(lines: dict[str, str], known: dict[str, bytes] | None = None) -> bytes:
    """The compact file's bytes. A stream whose text a `known` stream has (sha256 -> bytes) is reused as it is, so
    unchanged streams keep their bytes (whatever the xz library's version) and cost no compression."""
    known = known or {}
    out = []
    for text in stream_texts(lines):
        reused = known.get(_digest(text))
        out.append(reused if reused is not None else
                   lzma.compress(text, format=lzma.FORMAT_XZ, check=lzma.CHECK_CRC64, preset=XZ_PRESET))
    return b"".join(out)


def _parse_into(text: bytes, into: dict[str, str]) -> int:
    """Add each line of `text` to `into` (key -> line); the number of lines that were no trial line."""
    bad = 0
    for raw in text.split(b"\n"):
        if not raw.strip():
            continue
        try:
            line = raw.decode("utf-8")
            into[line_key(line)] = line
        except ValueError:  # UnicodeDecodeError and json.JSONDecodeError are ValueErrors
            bad += 1
    return bad


def read_compact(data: bytes, into: dict[str, str], streams: dict[str, bytes]) -> str | None:
    """Add the trials of a compact file's bytes to `into`, each whole stream's bytes to `streams`; a line saying
    what was damaged (None when nothing). A damaged stream loses its own trials; a file cut short keeps the whole
    lines of its last stream; garbage between streams is skipped to the next stream."""
    pos, lost, bad, short = 0, [], 0, False
    while pos < len(data):
        dec = lzma.LZMADecompressor(format=lzma.FORMAT_XZ)
        try:
            text = dec.decompress(data[pos:])
        except lzma.LZMAError as exc:
            lost.append(f"byte {pos}: {exc}")
            nxt = data.find(XZ_MAGIC, pos + 1)
            pos = nxt if nxt >= 0 else len(data)
            continue
        if not dec.eof:  # the file ends inside this stream: its whole lines are kept, the last partial one not
            short = True
            bad += _parse_into(text[:text.rfind(b"\n") + 1], into)
            break
        end = len(data) - len(dec.unused_data)
        streams[_digest(text)] = data[pos:end]
        bad += _parse_into(text, into)
        pos = end
    parts = []
    if lost:
        parts.append(f"{len(lost)} damaged xz stream{'s' if len(lost) > 1 else ''} ({'; '.join(lost)})")
    if short:
        parts.append("cut short (its last stream unfinished)")
    if bad:
        parts.append(f"{bad} line{'s' if bad > 1 else ''} that are no trial")
    return ", ".join(parts) or None


def read_journal(data: bytes, into: dict[str, str]) -> tuple[int, str | None]:
    """Add the journal's lines to `into` (a later line of a key wins); (lines read, a line saying what was
    damaged or None). A last line without its newline was cut short by a killed writer: dropped."""
    whole = data[:data.rfind(b"\n") + 1]
    parts = []
    if len(whole) < len(data):
        parts.append(f"its last line cut short ({len(data) - len(whole)} bytes, dropped)")
    bad = _parse_into(whole, into)
    lines = sum(1 for raw in whole.split(b"\n") if raw.strip()) - bad
    if bad:
        parts.append(f"{bad} line{'s' if bad > 1 else ''} that are no trial")
    return lines, ", ".join(parts) or None


def write_bytes_whole(path: str, data: bytes) -> None:
    """Write a file whole: a temporary file, renamed (a killed writer leaves the old file or the new, never half)."""
    tmp = f"{path}.{os.getpid()}.tmp"
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


class TrialStore:
    """The trials of one code-hash folder, in whichever forms it holds them (module docstring)."""

    def __init__(self, folder: str):
        self.folder = folder
        self.compact_path = os.path.join(folder, COMPACT_FILE)
        self.journal_path = os.path.join(folder, JOURNAL_FILE)

    @contextmanager
    def _locked(self) -> Iterator[None]:
        """The folder's lock (flock on the folder itself): appenders and a compaction take turns. Where the file
        system has no such lock (some NFS mounts), said once and gone without: one sweep per cache there."""
        fd = os.open(self.folder, os.O_RDONLY)
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX)
            except OSError as exc:
                if exc.errno not in UNLOCKABLE:
                    raise
                _say_unlocked(self.folder, exc.strerror or str(exc))
            yield
        finally:
            os.close(fd)  # closing releases the lock

    def _legacy(self) -> dict[str, str]:
        """key -> path of each <KEY>.json file (code.json and any other name are no trial's)."""
        names = (n[:-len(LEGACY_SUFFIX)] for n in sorted(os.listdir(self.folder)) if n.endswith(LEGACY_SUFFIX))
        return {key: os.path.join(self.folder, key + LEGACY_SUFFIX) for key in names if KEY_RE.fullmatch(key)}

    def _load(self) -> Contents:
        out = Contents()
        if not os.path.isdir(self.folder):
            return out
        out.legacy = self._legacy()
        for path, reader in ((self.compact_path, "compact"), (self.journal_path, "journal")):
            try:
                with open(path, "rb") as fh:
                    data = fh.read()
            except FileNotFoundError:
                continue
            if reader == "compact":
                problem = read_compact(data, out.lines, out.streams)
                out.compact = len(out.lines)
            else:
                out.journal, problem = read_journal(data, out.lines)
            if problem:
                out.problems.append(f"{path}: {problem}; {len(out.lines)} trials read, the lost ones are "
                                    "computed again")
        return out

    def load(self) -> Contents:
        """Everything the folder holds (nothing, for a folder that does not exist)."""
        if not os.path.isdir(self.folder):
            return Contents()
        with self._locked():
            return self._load()

    def journal_exists(self) -> bool:
        return os.path.exists(self.journal_path)

    def append(self, line: str) -> None:
        """Add one finished trial's line to the journal, at once. A last line a killed writer left unfinished is
        cut off first, so that this line starts on a line of its own."""
        data = (line + "\n").encode("utf-8")
        with self._locked():
            fd = os.open(self.journal_path, os.O_RDWR | os.O_APPEND | os.O_CREAT, 0o644)
            try:
                size = os.fstat(fd).st_size
                if size and os.pread(fd, 1, size - 1) != b"\n":
                    os.ftruncate(fd, os.pread(fd, size, 0).rfind(b"\n") + 1)
                view = memoryview(data)
                while view:
                    view = view[os.write(fd, view):]
            finally:
                os.close(fd)

    def compact(self, legacy: bool = False, add: dict[str, str] | None = None,
                drop: Iterable[str] = ()) -> Compacted:
        """Fold the journal into the compact file (and, with `legacy`, the <KEY>.json files: each one whose key the
        compact file or the journal holds is removed as shadowed; an unreadable one is left in place and named).
        `add` (key -> line) is written over what the folder holds; `drop` keys are removed from every form. The new
        file is read back and compared before the journal and the folded files are removed (CompactError if it
        differs). A folder left with no trial loses its compact file."""
        drop = set(drop)
        with self._locked():
            c = self._load()
            lines = dict(c.lines)
            before = sum(os.path.getsize(p) for p in (self.compact_path, self.journal_path) if os.path.exists(p))
            folded, shadowed, unreadable = [], [], []
            for key, path in c.legacy.items():
                if key in drop:
                    shadowed.append(path)
                elif key in lines or (add and key in add):
                    if legacy:
                        shadowed.append(path)
                elif legacy:
                    try:
                        with open(path) as fh:
                            record = json.load(fh)
                        if not isinstance(record, dict) or "result" not in record:
                            raise ValueError("no trial record (a JSON object with a result)")
                    except (OSError, ValueError) as exc:
                        unreadable.append(f"{path}: {exc}")
                        continue
                    lines[key] = line_of(key, record)
                    folded.append(path)
            before += sum(os.path.getsize(p) for p in folded + shadowed)
            lines.update(add or {})
            for key in drop:
                lines.pop(key, None)
            if lines:
                data = compress(lines, c.streams)
                check: dict[str, str] = {}
                if read_compact(data, check, {}) is not None or check != lines:
                    raise CompactError(f"{self.compact_path}: the compact file does not read back as written; "
                                       "nothing removed")
                if not os.path.exists(self.compact_path) or _file_bytes(self.compact_path) != data:
                    write_bytes_whole(self.compact_path, data)
            elif os.path.exists(self.compact_path):
                os.remove(self.compact_path)
            if os.path.exists(self.journal_path):
                os.remove(self.journal_path)
            for path in folded + shadowed:
                os.remove(path)
            after = os.path.getsize(self.compact_path) if lines else 0
        return Compacted(len(lines), c.journal, len(folded), len(shadowed), tuple(unreadable), before, after)


def _file_bytes(path: str) -> bytes:
    with open(path, "rb") as fh:
        return fh.read()
