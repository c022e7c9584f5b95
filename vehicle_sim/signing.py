"""MAVLink 2 signing as ArduPilot implements it (GCS_Signing.cpp), kept outside every parser.

The 32-byte key comes from SETUP_SIGNING or a key file (`--signing-key`); an all-zero key turns signing off. With a
key, every frame the vehicle sends is signed, and a signed frame is accepted only when its SHA-256 signature
(the first 6 bytes of sha256(key + frame without its signature)) is right and its 48-bit timestamp (10 us since
2015-01-01) is newer than the last accepted on its stream (link_id, sysid, compid); a new stream may start at most
a minute behind the vehicle's own timestamp. The stream table belongs to the vehicle, not to a link's parser (a
garbage frame resets a parser) nor to a UDP source address (a new one is a new Peer), so neither reopens replay.
Which links must be signed is the server's choice (ArduPilot accepts unsigned frames on SERIAL0, its USB / first
serial port, compiled in; murk's TCP server plays that port).
"""

from __future__ import annotations

import hashlib
import struct
import time
from dataclasses import dataclass, field

EPOCH_2015 = 1420070400  # unix s of 2015-01-01, MAVLink signing's epoch
TICKS_PER_S = 100_000  # timestamp units: 10 us
NEW_STREAM_LAG = 60 * TICKS_PER_S  # a new stream may start this far behind the vehicle's timestamp
KEY_BYTES = 32
SIGNATURE_BYTES = 13  # link_id (1), timestamp (6), signature (6)
INCOMPAT_SIGNED = 0x01
MAGIC_V2 = 0xFD

OK, UNSIGNED, BAD, OLD = "ok", "unsigned", "bad signature", "old timestamp"


def now_ticks() -> int:
    return int((time.time() - EPOCH_2015) * TICKS_PER_S)


def read_key(path: str) -> bytes:
    """A key file: 64 hex digits (what `murk keys new` writes) or 32 raw bytes."""
    with open(path, "rb") as fh:
        raw = fh.read(4096)
    text = raw.strip()
    try:
        key = bytes.fromhex(text.decode("ascii")) if len(text) == 2 * KEY_BYTES else raw
    except (UnicodeDecodeError, ValueError):
        key = raw
    if len(key) != KEY_BYTES:
        raise ValueError(f"{path}: a signing key is 32 bytes (64 hex digits), got {len(raw)} bytes")
    return key


@dataclass
class LinkCounts:
    """What one link's signing check refused (the Peer keeps these)."""

    accepted: int = 0
    unsigned: int = 0
    bad: int = 0
    old: int = 0


@dataclass
class Signing:
    key: bytes | None = None
    timestamp: int = 0  # the vehicle's: the next frame it signs carries timestamp + 1
    streams: dict[tuple[int, int, int], int] = field(default_factory=dict)

    @property
    def active(self) -> bool:
        return self.key is not None

    def set_key(self, key: bytes, initial_timestamp: int = 0) -> None:
        """SETUP_SIGNING: the key (all zeros: signing off) and a timestamp to start from (ArduPilot keeps the larger
        of it and its own)."""
        if len(key) != KEY_BYTES:
            raise ValueError("a signing key is 32 bytes")
        self.key = None if not any(key) else bytes(key)
        self.timestamp = max(self.timestamp, int(initial_timestamp), now_ticks())
        self.streams.clear()

    def check(self, frame: bytes) -> str:
        """OK, UNSIGNED, BAD or OLD for one received frame (bytes as they came)."""
        if len(frame) < 10 or frame[0] != MAGIC_V2 or not frame[2] & INCOMPAT_SIGNED:
            return UNSIGNED
        if len(frame) < 12 + SIGNATURE_BYTES or self.key is None:
            return BAD
        sig = hashlib.sha256(self.key + frame[:-6]).digest()[:6]
        if sig != frame[-6:]:
            return BAD  # checked before the timestamp: a forged frame cannot move a stream's clock
        link_id = frame[-13]
        lo, hi = struct.unpack("<IH", frame[-12:-6])
        ts = lo + (hi << 32)
        stream = (link_id, frame[5], frame[6])  # link_id, sysid, compid
        last = self.streams.get(stream)
        if (last is not None and ts <= last) or (last is None and ts + NEW_STREAM_LAG < self.timestamp):
            return OLD
        self.streams[stream] = ts
        self.timestamp = max(self.timestamp, ts)
        return OK
