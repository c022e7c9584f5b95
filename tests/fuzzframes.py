"""A seeded MAVLink frame mutator for the fuzz tests and `benchmarks/reliability.py`: CRC-valid frames that a
parser accepts, with hostile contents.

Every frame it makes is a real MAVLink 2 frame (ardupilotmega dialect) with a correct checksum, so it reaches the
message handlers rather than dying in the parser: random messages of the dialect with fields at their type's edges
(0, min, max, NaN, +-inf, huge finite floats, random bytes in strings), bit-flipped payloads of valid messages (the
CRC recomputed after the flip), unknown message ids, and raw garbage between frames. Source system and component
are chosen by the caller (impersonating the vehicle or a ground station). One `random.Random(seed)` drives it all.
"""

from __future__ import annotations

import math
import os
import random
import struct

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402
from pymavlink.generator.mavcrc import x25crc  # noqa: E402

INT_RANGES = {"int8_t": (-128, 127), "uint8_t": (0, 255), "int16_t": (-32768, 32767), "uint16_t": (0, 65535),
              "int32_t": (-2 ** 31, 2 ** 31 - 1), "uint32_t": (0, 2 ** 32 - 1), "int64_t": (-2 ** 63, 2 ** 63 - 1),
              "uint64_t": (0, 2 ** 64 - 1), "uint8_t_mavlink_version": (0, 255)}
EDGE_FLOATS = (0.0, -0.0, 1.0, -1.0, math.nan, math.inf, -math.inf, 3.4e38, -3.4e38, 1e30, -1e30, 1e-40, 5e-324)
TIME_FIELDS = ("time_boot_ms", "time_usec", "time_unix_usec")


def frame(msgid: int, payload: bytes, sysid: int, compid: int, seq: int) -> bytes:
    """A MAVLink 2 frame for any id and payload, with the CRC a receiver that knows the id expects."""
    cls = mavlink.mavlink_map.get(msgid)
    crc_extra = cls.crc_extra if cls is not None else 0
    header = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0, 0, seq & 0xFF, sysid, compid, msgid & 0xFFFF,
                         msgid >> 16)
    crc = x25crc(header[1:] + payload)
    crc.accumulate(bytes([crc_extra]))
    return header + payload + struct.pack("<H", crc.crc)


class Mutator:
    """`Mutator(seed).frames(n, sysid, compid)` -> n hostile frames (bytes), reproducible from the seed."""

    def __init__(self, seed: int, msgids: list[int] | None = None):
        self.rng = random.Random(seed)
        self.msgids = sorted(msgids if msgids is not None else mavlink.mavlink_map)
        self.seq = 0

    # ------------------------------------------------------------------ field values
    def value(self, ftype: str, array_len: int):
        rng = self.rng
        if ftype == "char":
            n = array_len or 1
            return bytes(rng.randrange(256) for _ in range(rng.randrange(n + 1)))
        if array_len:
            return [self.value(ftype, 0) for _ in range(array_len)]
        if ftype in ("float", "double"):
            r = rng.random()
            if r < 0.4:
                return rng.choice(EDGE_FLOATS)
            if r < 0.7:
                return rng.uniform(-1e6, 1e6)
            return struct.unpack("<f", struct.pack("<I", rng.randrange(2 ** 32)))[0]  # any float32 bit pattern
        lo, hi = INT_RANGES.get(ftype, (0, 255))
        r = rng.random()
        if r < 0.5:
            return rng.choice((lo, hi, 0, 1, hi // 2))
        return rng.randint(lo, hi)

    def random_message(self) -> mavlink.MAVLink_message:
        cls = mavlink.mavlink_map[self.rng.choice(self.msgids)]
        args = [self.value(t, n) for t, n in zip(cls.fieldtypes, cls.array_lengths, strict=True)]
        return cls(*args)

    # ------------------------------------------------------------------ frames
    def _pack(self, msg: mavlink.MAVLink_message, sysid: int, compid: int) -> bytes:
        mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        mav.seq = self.seq
        self.seq = (self.seq + 1) % 256
        return bytes(msg.pack(mav))

    def one(self, sysid: int, compid: int, valid: list[mavlink.MAVLink_message] | None = None) -> bytes:
        """One hostile frame: a random message, a bit-flipped valid one, an unknown id, or garbage."""
        rng = self.rng
        r = rng.random()
        if r < 0.45:
            msg = self.random_message()
            try:
                return self._pack(msg, sysid, compid)
            except (struct.error, OverflowError, ValueError, TypeError):
                return self.one(sysid, compid, valid)
        if r < 0.80:
            base = rng.choice(valid) if valid else self.random_message()
            try:
                raw = bytearray(self._pack(base, sysid, compid))
            except (struct.error, OverflowError, ValueError, TypeError):
                return self.one(sysid, compid, valid)
            payload = raw[10:-2]
            for _ in range(rng.randint(1, 4)):
                if payload:
                    i = rng.randrange(len(payload))
                    payload[i] ^= 1 << rng.randrange(8)
            msgid = raw[7] | (raw[8] << 8) | (raw[9] << 16)
            return frame(msgid, bytes(payload), sysid, compid, raw[4])
        if r < 0.90:
            msgid = rng.choice((rng.randrange(2 ** 24), 42000, 60000, 11099))
            while msgid in mavlink.mavlink_map:
                msgid = rng.randrange(2 ** 24)
            payload = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 64)))
            self.seq = (self.seq + 1) % 256
            return frame(msgid, payload, sysid, compid, self.seq)
        return bytes(rng.randrange(256) for _ in range(rng.randrange(1, 300)))

    def frames(self, n: int, sysid: int, compid: int, valid=None) -> list[bytes]:
        return [self.one(sysid, compid, valid) for _ in range(n)]

    def bit_flip_times(self, msg: mavlink.MAVLink_message, sysid: int, compid: int) -> bytes:
        """A valid message with one bit of its time field flipped (valid CRC): the clock's plausibility test."""
        fields = [f for f in TIME_FIELDS if f in msg.get_fieldnames()]
        if not fields:
            return self._pack(msg, sysid, compid)
        name = self.rng.choice(fields)
        cls = type(msg)
        ftype = cls.fieldtypes[cls.fieldnames.index(name)]
        bits = 64 if "64" in ftype else 32
        setattr(msg, name, getattr(msg, name) ^ (1 << self.rng.randrange(bits)))
        return self._pack(msg, sysid, compid)
