"""The recorder's fast MAVLink path (autonomy/logs/mavlink_json.py, Recorder.mavlink, the MCAP message adder) writes
exactly the bytes the plain path wrote: the payload of every message is `json.dumps(mavlink_dict(msg),
separators=(",", ":"), allow_nan=False)` to the byte (or raises what that raises), and a whole log recorded through
Recorder.mavlink is the same file, byte for byte, as one recorded the way murk did before (REFERENCE_MAVLINK below:
the topic, schema, channel metadata, log time and sequence of every message come from the same place).

Messages: every type of the dialect with seeded random values (edge values, NaN, infinities, -0.0, char arrays with
NUL and non-ASCII bytes) through the wire in MAVLink 2 and, where the id fits, MAVLink 1 (the extension fields
zero-filled by the parser); a lockstep simulator's stream; messages as murk's own code builds them to send (ints in
float fields, bytes for a uint8 array); and values only Python can put in (bools, numpy scalars, huge ints, tuples,
a deleted field, a replaced field list, UNKNOWN_ and BAD_DATA messages).
"""

from __future__ import annotations

import json
import math
import os
import random
import struct

import numpy as np
import pytest
from mcap.reader import make_reader
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autonomy.logs import mavlink_json
from autonomy.logs import write as write_mod
from autonomy.logs.mavlink_json import mavlink_dict, payload, reference_payload
from autonomy.logs.write import UNKNOWN_SCHEMA, Recorder

ROUNDS_PER_TYPE = 12  # random messages of each dialect type, per wire version
SPECIAL_FLOATS = (math.nan, -math.nan, math.inf, -math.inf, -0.0, 0.0, 3.4028234663852886e38, -1.401298464324817e-45,
                  1e-7, 123456789.0, 0.1)
TEXT_BYTES = b"\x00\x01\x1f \"'\\/%azAZ09{}:,\x7f\x80\xc3\xa9\xe2\x82\xac\xff"  # NUL, controls, JSON's own, UTF-8
INT_BITS = {"int8_t": 8, "uint8_t": 8, "int16_t": 16, "uint16_t": 16, "int32_t": 32, "uint32_t": 32, "int64_t": 64,
            "uint64_t": 64}
MAVLINK1_MAX_ID = 255
STREAM_PASSES = 8  # the mixed stream (~120 kB of payload) this many times: several 256 KiB chunks, closed by size


def field_layout(cls) -> list[tuple[str, str, int]]:
    """(name, type, array length) in constructor order; the lengths are listed in wire order."""
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
    return [(name, ftype, lengths[name]) for name, ftype in zip(cls.fieldnames, cls.fieldtypes, strict=True)]


def random_scalar(rng: random.Random, ftype: str):
    if ftype in ("float", "double"):
        if rng.random() < 0.25:
            return rng.choice(SPECIAL_FLOATS)
        x = rng.choice((rng.uniform(-1, 1), rng.uniform(-1e6, 1e6), rng.gauss(0, 1) * 10 ** rng.randint(-30, 30)))
        return x if ftype == "double" else struct.unpack("<f", struct.pack("<f", x))[0]
    bits = INT_BITS[ftype]
    lo, hi = (-(2 ** (bits - 1)), 2 ** (bits - 1) - 1) if ftype[0] == "i" else (0, 2 ** bits - 1)
    return rng.choice((lo, hi, 0, 1)) if rng.random() < 0.3 else rng.randint(lo, hi)


def random_message(rng: random.Random, cls):
    args = []
    for _name, ftype, length in field_layout(cls):
        if ftype == "char":
            args.append(bytes(rng.choice(TEXT_BYTES) for _ in range(rng.randint(0, length))))
        elif length:
            args.append([random_scalar(rng, ftype) for _ in range(length)])
        else:
            args.append(random_scalar(rng, ftype))
    return cls(*args)


def through_the_wire(msg, force_mavlink1: bool = False):
    """The message packed and parsed back, as the receive thread gets it."""
    sender = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    frame = msg.pack(sender, force_mavlink1=force_mavlink1)
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    got = [m for m in parser.parse_buffer(frame) or [] if m.get_type() != "BAD_DATA"]
    assert len(got) == 1, (msg.get_type(), got)
    return got[0]


def outcome(fn, msg):
    """What fn(msg) gives: ("ok", bytes) or (exception type, its text)."""
    try:
        return "ok", fn(msg)
    except (ValueError, TypeError, AttributeError) as exc:
        return type(exc).__name__, str(exc)


def assert_same(msg) -> None:
    want = outcome(lambda m: json.dumps(mavlink_dict(m), separators=(",", ":"), allow_nan=False).encode(), msg)
    assert outcome(reference_payload, msg) == want, msg.get_type()
    assert outcome(payload, msg) == want, f"{msg.get_type()}: {vars(msg)}"


def test_every_dialect_type_with_random_values_through_the_wire():
    rng = random.Random(37)
    fast = 0
    for cls in mavlink.mavlink_map.values():
        for _ in range(ROUNDS_PER_TYPE):
            built = random_message(rng, cls)
            assert_same(built)  # as murk's own code would hand it to the recorder (direction "out")
            received = through_the_wire(built)
            assert_same(received)
            fast += mavlink_json._encoder(cls).encode(received) is not None
            if cls.id <= MAVLINK1_MAX_ID:  # a MAVLink 1 frame has no extension fields: the parser zero-fills them
                assert_same(through_the_wire(built, force_mavlink1=True))
    # everything off the wire takes the fast path (a test of the speed as much as of the bytes)
    assert fast == len(mavlink.mavlink_map) * ROUNDS_PER_TYPE


def test_non_finite_values_are_null_in_scalars_and_arrays():
    att = mavlink.MAVLink_attitude_message(1, math.nan, math.inf, -math.inf, -0.0, 0.0, 1e-45)
    assert payload(att) == (b'{"time_boot_ms":1,"roll":null,"pitch":null,"yaw":null,"rollspeed":-0.0,'
                            b'"pitchspeed":0.0,"yawspeed":1e-45}')
    vpd = mavlink.MAVLink_vision_position_delta_message(5, 6, [math.nan, 1.5, -0.0], [math.inf, 2, 3], math.nan)
    assert payload(vpd) == (b'{"time_usec":5,"time_delta_usec":6,"angle_delta":[null,1.5,-0.0],'
                            b'"position_delta":[null,2,3],"confidence":null}')
    for msg in (att, vpd, through_the_wire(att), through_the_wire(vpd)):
        assert_same(msg)


def test_text_fields_as_the_reference_prints_them():
    nvf = mavlink.MAVLink_named_value_float_message(7, b"ab\x00cd", 2.5)
    assert nvf.name == "ab" and payload(nvf) == b'{"time_boot_ms":7,"name":"ab","value":2.5}'  # cut at the NUL
    for text in ("", "a\x00b", 'quote " and \\ backslash', "é€\U0001f600", "\x7f\x01", "%s %a %%"):
        nvf.name = text
        assert_same(nvf)
    for raw in (b"ab\x00cd", b"\xff\xfe", b"\xc3\xa9", b""):  # bytes: decoded as UTF-8, replacing
        nvf.name = raw
        assert_same(nvf)
    st = through_the_wire(mavlink.MAVLink_statustext_message(2, b"\xc3\xa9t\xe9 \x00x", 0, 0))
    assert_same(st)


def test_integers_of_every_width_and_beyond():
    big = mavlink.MAVLink_system_time_message(2 ** 64 - 1, 2 ** 32 - 1)
    assert payload(big) == b'{"time_unix_usec":18446744073709551615,"time_boot_ms":4294967295}'
    assert_same(through_the_wire(big))
    # only Python can hold these: as the reference prints them (beyond 4300 digits, its ValueError)
    for value in (10 ** 400, -(10 ** 400), 2 ** 1023 * 3, 10 ** 5000):
        big.time_unix_usec = value
        assert_same(big)
    ctl = mavlink.MAVLink_manual_control_message(1, 2 ** 70, -5, 500, 0, 0)
    ctl.z = 10 ** 400
    assert_same(ctl)


def test_messages_as_murk_builds_them_to_send():
    key = bytes(range(32))
    for msg in (mavlink.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0),  # ints in float fields
                mavlink.MAVLink_command_long_message(1, 1, 31010, 0, 20.0, 7, 0, 0, 0, 0, 0),
                mavlink.MAVLink_param_set_message(1, 1, b"SYSID_THISMAV", 1.0, mavlink.MAV_PARAM_TYPE_REAL32),
                mavlink.MAVLink_param_request_read_message(1, 1, b"WPNAV_SPEED", -1),
                mavlink.MAVLink_manual_control_message(1, 0, 0, 500, 0, 0),
                mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3),
                mavlink.MAVLink_set_position_target_local_ned_message(0, 1, 1, 1, 3576, 1.5, -2.0, 3.0, 0, 0, 0, 0,
                                                                      0, 0, 0.5, 0),
                mavlink.MAVLink_setup_signing_message(1, 1, list(key), 123456),
                mavlink.MAVLink_setup_signing_message(1, 1, key, 123456),  # bytes for a uint8 array: text, as before
                mavlink.MAVLink_mission_item_int_message(1, 1, 0, 3, 16, 0, 1, 0, 0, 0, math.nan, 473769000,
                                                         85417000, -2.0, 0)):
        assert_same(msg)
        assert_same(through_the_wire(msg))


@pytest.mark.parametrize("value", [True, np.float64(1.5), np.float32(0.25), np.int64(3), np.float64("nan"),
                                   (1, 2), "text", None, [1], b"\x00", 1.5 + 2j, float("nan")])
def test_values_only_python_puts_in_are_what_the_reference_makes_of_them(value):
    """In a scalar field, an array field and a text field: the same bytes, or the same error (the recorder turns a
    ValueError or TypeError into its `unwritable` record either way)."""
    att = mavlink.MAVLink_attitude_message(1, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6)
    att.roll = value
    assert_same(att)
    vpd = mavlink.MAVLink_vision_position_delta_message(5, 6, [0.1, 0.2, 0.3], [1.0, 2.0, 3.0], 0.5)
    vpd.angle_delta = value
    assert_same(vpd)
    vpd.angle_delta = [0.1, value, 0.3]
    assert_same(vpd)
    vpd.angle_delta = (0.1, math.nan, value)
    assert_same(vpd)
    nvf = mavlink.MAVLink_named_value_float_message(7, b"depth", 2.5)
    nvf.name = value
    assert_same(nvf)


def test_a_field_not_the_instances_own_or_a_replaced_field_list():
    bs = through_the_wire(mavlink.MAVLink_battery_status_message(3, 1, 1, 2000, [15000] * 10, 100, 5, 6, 90, 0, 1,
                                                                 [0] * 4, 0, 0))
    del bs.id  # getattr now finds the class's message id: the reference writes that
    assert_same(bs)
    att = through_the_wire(mavlink.MAVLink_attitude_message(1, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6))
    att._fieldnames = ["yaw", "roll"]
    assert payload(att) == b'{"yaw":0.30000001192092896,"roll":0.10000000149011612}'
    assert_same(att)
    del att.yaw
    assert_same(att)  # AttributeError from both


def test_unknown_and_bad_data_messages():
    sender = mavlink.MAVLink(None, srcSystem=3, srcComponent=4)
    frame = bytearray(mavlink.MAVLink_heartbeat_message(1, 2, 3, 4, 5, 3).pack(sender))
    frame[7:10] = (4242).to_bytes(3, "little")  # an id outside the dialect (no CRC can be checked for it)
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    unknown, = parser.parse_buffer(bytes(frame))
    assert unknown.get_type() == "UNKNOWN_4242"
    assert_same(unknown)  # the payload function on it: the reference's TypeError (its data is a bytearray)
    bad = mavlink.MAVLink_bad_data(b"\xfd\x01", "Bad prefix")
    assert_same(bad)


def lockstep_stream(client) -> list:
    """A few vehicle seconds of the simulator's default streams, a parameter read, a mode change and an arming."""
    client.heartbeat()
    client.run(4.0)
    client.get_param("SYSID_THISMAV")
    client.set_mode("MANUAL")
    client.arm()
    client.run(2.0, manual=(0, 0, 500, 0))
    return [s.msg for s in client.log]


def test_a_simulators_stream(client):
    msgs = lockstep_stream(client)
    kinds = {m.get_type() for m in msgs}
    assert {"HEARTBEAT", "ATTITUDE", "PARAM_VALUE", "COMMAND_ACK", "NAMED_VALUE_FLOAT", "BATTERY_STATUS"} <= kinds
    for m in msgs:
        assert_same(m)
        assert mavlink_json._encoder(type(m)).encode(m) is not None, m.get_type()  # all on the fast path


# ---------------------------------------------------------------------------------------------- whole logs
def REFERENCE_MAVLINK(rec: Recorder, msg, direction: str, vehicle_time: float, wall_time: float) -> None:  # noqa: N802
    """Recorder.mavlink as it was before the fast path: every field from the dict, through Recorder.write."""
    kind = msg.get_type()
    if kind == "BAD_DATA":
        return
    if kind.startswith("UNKNOWN"):
        frame, msgid = bytes(msg.get_msgbuf()), kind[len("UNKNOWN_"):]
        rec.write("/mavlink/unknown", "murk.MavlinkUnknown", UNKNOWN_SCHEMA,
                  {"msgid": int(msgid) if msgid.isdigit() else -1, "length": len(frame), "frame_hex": frame.hex()},
                  vehicle_time, wall_time, {"direction": direction})
        return
    topic = f"/mavlink/{msg.get_srcSystem()}/{msg.get_srcComponent()}/{kind}"
    rec.write(topic, f"mavlink.{kind}", write_mod._cached_schema(kind), mavlink_dict(msg), vehicle_time, wall_time,
              {"direction": direction})


def mixed_stream(client) -> list[tuple]:
    """(message, direction, vehicle s, wall s): the simulator's stream, messages murk sends, a few odd ones."""
    rng = random.Random(5)
    items = [(m, "in", i * 0.0125, 1000.0 + i * 0.0125) for i, m in enumerate(lockstep_stream(client))]
    sender = mavlink.MAVLink(None, srcSystem=255, srcComponent=191)
    extra = [random_message(rng, cls) for cls in list(mavlink.mavlink_map.values())[::7]]
    odd = [mavlink.MAVLink_attitude_message(1, np.float64(0.5), True, math.nan, 0, 0, 0),  # JSON takes these
           mavlink.MAVLink_attitude_message(1, np.int64(3), 0.0, 0.0, 0, 0, 0)]  # ... not this: unwritable
    frame = bytearray(mavlink.MAVLink_heartbeat_message(1, 2, 3, 4, 5, 3).pack(sender))
    frame[7:10] = (4242).to_bytes(3, "little")
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    extra += [*odd, *parser.parse_buffer(bytes(frame)), mavlink.MAVLink_bad_data(b"\xfd", "Bad prefix")]
    for j, m in enumerate(extra):
        if not isinstance(m, mavlink.MAVLink_unknown | mavlink.MAVLink_bad_data):
            m.pack(sender)  # a header with murk's ids, as link.send makes it
        t = len(items) * 0.0125 + j * 0.01
        items.append((m, "out" if j % 2 else "in", t, 1000.0 + t))
    items.append((items[0][0], "out", math.nan, 1000.0))  # the same message the other way, at an impossible time
    return items


def record(path: str, items, how) -> Recorder:
    rec = Recorder(path, {"mission_name": "encoding"}, wall_start=1000.0)
    for msg, direction, t, wall in items:
        how(rec, msg, direction, t, wall)
    rec.close()
    return rec


def test_a_whole_log_is_the_same_file_byte_for_byte(client, tmp_path, monkeypatch):
    base = mixed_stream(client)
    span = base[-2][2] + 1.0  # vehicle s of one pass (the last item's time is a NaN)
    items = [(m, d, t + k * span, wall + k * span) for k in range(STREAM_PASSES) for m, d, t, wall in base]
    monkeypatch.setattr(write_mod, "FLUSH_WALL_S", math.inf)  # chunks closed by size alone, not by the wall clock
    fast = record(str(tmp_path / "fast.mcap"), items, Recorder.mavlink)
    ref = record(str(tmp_path / "ref.mcap"), items, REFERENCE_MAVLINK)
    data = {name: (tmp_path / f"{name}.mcap").read_bytes() for name in ("fast", "ref")}
    assert data["fast"] == data["ref"]  # the payload encoder, the routes, the one clock reading
    for a, b in ((fast, ref),):
        assert (a.messages, a.payload_bytes, a.unwritable, a.bad_times) == \
               (b.messages, b.payload_bytes, b.unwritable, b.bad_times)
        assert a.topics == b.topics
    assert fast.unwritable == STREAM_PASSES and fast.bad_times == STREAM_PASSES  # the numpy int; the NaN time
    with open(tmp_path / "fast.mcap", "rb") as fh:
        assert len(make_reader(fh).get_summary().chunk_indexes) > 2


def test_mavlink_messages_on_a_failing_file_never_raise(tmp_path, monkeypatch, capsys):
    """The mavlink path shares the failure handling of Recorder.write: the first OSError said once, later
    messages counted as dropped, nothing raised."""
    class Failing:
        def __init__(self, path, mode):
            self._fh = open(path, mode)  # noqa: SIM115 - closed by close(), as the Recorder's own file is
            self.room = 4096

        def write(self, data):
            if len(data) > self.room:
                raise OSError(28, os.strerror(28))
            self.room -= len(data)
            return self._fh.write(data)

        def __getattr__(self, name):
            return getattr(self._fh, name)

    monkeypatch.setattr(write_mod, "open", Failing, raising=False)
    monkeypatch.setattr(write_mod, "FLUSH_WALL_S", 0.0)
    rec = Recorder(str(tmp_path / "f.mcap"), wall_start=0.0)
    att = through_the_wire(mavlink.MAVLink_attitude_message(1, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6))
    for i in range(300):
        rec.mavlink(att, "in", i * 0.1, 1000.0 + i * 0.1)
    rec.close()
    rec.mavlink(att, "in", 99.0, 1099.0)  # after close: nothing, no error
    assert rec.write_failures == 1 and rec.messages_dropped > 0 and rec.messages == 300
    assert "the log's disk is full (ENOSPC)" in rec.problem
    assert len([x for x in capsys.readouterr().err.splitlines() if x]) == 1


def test_every_schema_says_which_fields_are_arrays():
    """pymavlink lists array_lengths in wire order and fieldtypes in the definition's: the schema of every
    message type marks as arrays exactly its array fields (BATTERY_STATUS's voltages, not its temperature)."""
    for cls in mavlink.mavlink_map.values():
        kind = cls.msgname
        wire = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
        props = write_mod.mavlink_schema(kind)["properties"]
        for name, ftype in zip(cls.fieldnames, cls.fieldtypes, strict=True):
            want = "string" if ftype == "char" else "array" if wire[name] else None
            if want is not None:
                assert props[name]["type"] == want, (kind, name)
            else:
                assert props[name]["type"] in ("integer", "number"), (kind, name)
    voltages = write_mod.mavlink_schema("BATTERY_STATUS")["properties"]
    assert voltages["voltages"]["type"] == "array" and voltages["temperature"]["type"] == "integer"
