"""The check murk makes on a signed frame it receives: the signature first, then the stream's timestamp.

pymavlink's `MAVLink.check_signature` (2.4.50) records a frame's timestamp as its stream's newest *before* it
checks the signature, so one forged frame with a far-future timestamp (a wrong signature costs the forger nothing)
makes every genuine frame of that stream (link_id, sysid, compid) an "old timestamp" from then on: murk would go
deaf to its vehicle. ArduPilot (GCS_Signing.cpp) and murk's simulator (vehicle_sim/signing.py) check the signature
first. `install` puts this check in place of pymavlink's on one parser; the table of stream timestamps stays the
parser's own `signing.stream_timestamps` (it outlives a garbage frame and a TCP reconnect: the MAVLink object is
kept), and the rules are pymavlink's: newer than the stream's last, and a new stream at most a minute behind our
own timestamp.
"""

from __future__ import annotations

import hashlib
import struct
import types

from pymavlink.dialects.v20 import ardupilotmega as mavlink

NEW_STREAM_LAG = 6000 * 1000  # timestamp units (10 us): a new stream may start one minute behind ours
SIGNATURE_BYTES = 6
_TIMESTAMP = struct.Struct("<IH")


def check_signature(mav: mavlink.MAVLink, msgbuf: bytearray, src_system: int, src_component: int) -> bool:
    """Whether a received signed frame is genuine and fresh; only a genuine one moves its stream's clock."""
    signing = mav.signing
    digest = hashlib.sha256(signing.secret_key + bytes(msgbuf[:-SIGNATURE_BYTES])).digest()[:SIGNATURE_BYTES]
    if digest != bytes(msgbuf[-SIGNATURE_BYTES:]):
        return False  # a forgery, before its timestamp is looked at
    low, high = _TIMESTAMP.unpack(bytes(msgbuf[-12:-6]))
    timestamp = low + (high << 32)
    stream = (msgbuf[-13], src_system, src_component)  # link_id, sysid, compid
    last = signing.stream_timestamps.get(stream)
    if last is not None and timestamp <= last:
        return False  # a replay, or a frame that came late
    if last is None and timestamp + NEW_STREAM_LAG < signing.timestamp:
        return False  # a new stream from the past
    signing.stream_timestamps[stream] = timestamp
    signing.timestamp = max(signing.timestamp, timestamp)
    return True


def install(mav: mavlink.MAVLink) -> None:
    """Use check_signature on this parser (its decode calls `self.check_signature`)."""
    mav.check_signature = types.MethodType(check_signature, mav)
