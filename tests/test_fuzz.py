"""Bounded fuzzing of both sides of the wire, seeded (fuzzframes.Mutator) and with hypothesis (derandomize=True):
CRC-valid frames with hostile contents into the simulator over TCP and into the executor's link, and MAVLink field
values from hypothesis into the simulator's handlers, the navigation feed, the filter, the clock and the
recorder. Nothing may raise, no thread may die, and every state stays finite."""

from __future__ import annotations

import math
import os
import socket
import threading
import time

import numpy as np
import pytest
from fuzzframes import Mutator
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from simclient import Client, SimProcess

from autonomy.estimator import Estimator
from autonomy.link import Link
from autonomy.logs.write import Recorder
from autonomy.nav_feed import NavFeed
from autonomy.vehicle_time import FORWARD_SLACK_S, RATE_SLACK, FreeTime

FUZZ = settings(derandomize=True, max_examples=250, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
SIM_MESSAGES = ["HEARTBEAT", "MANUAL_CONTROL", "RC_CHANNELS_OVERRIDE", "COMMAND_LONG", "COMMAND_INT", "SET_MODE",
                "SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT", "PARAM_REQUEST_LIST",
                "PARAM_REQUEST_READ", "PARAM_SET", "MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM",
                "MISSION_REQUEST_LIST", "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_CLEAR_ALL",
                "MISSION_SET_CURRENT", "SET_GPS_GLOBAL_ORIGIN", "REQUEST_DATA_STREAM"]
VEHICLE_MESSAGES = ["HEARTBEAT", "SYSTEM_TIME", "ATTITUDE", "SCALED_PRESSURE2", "VISION_POSITION_DELTA", "GPS_INPUT",
                    "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "GPS_GLOBAL_ORIGIN", "HOME_POSITION", "SYS_STATUS",
                    "STATUSTEXT", "COMMAND_ACK", "PARAM_VALUE", "MISSION_REQUEST", "MISSION_ACK", "SIM_STATE",
                    "MISSION_ITEM_REACHED"]
INT_BOUNDS = {"int8_t": (-128, 127), "uint8_t": (0, 255), "int16_t": (-32768, 32767), "uint16_t": (0, 65535),
              "int32_t": (-2 ** 31, 2 ** 31 - 1), "uint32_t": (0, 2 ** 32 - 1), "int64_t": (-2 ** 63, 2 ** 63 - 1),
              "uint64_t": (0, 2 ** 64 - 1), "uint8_t_mavlink_version": (0, 255)}


def field_strategy(ftype: str, length: int):
    if ftype == "char":
        return st.binary(max_size=length or 1)
    if ftype in ("float", "double"):
        one = st.floats(width=32 if ftype == "float" else 64, allow_nan=True, allow_infinity=True)
    else:
        lo, hi = INT_BOUNDS[ftype]
        one = st.one_of(st.sampled_from([lo, hi, 0, 1]), st.integers(lo, hi))
    return st.lists(one, min_size=length, max_size=length) if length else one


def message_strategy(names: list[str]):
    def build(name: str):
        cls = mavlink.mavlink_map[getattr(mavlink, f"MAVLINK_MSG_ID_{name}")]
        fields = [field_strategy(t, n) for t, n in zip(cls.fieldtypes, cls.array_lengths, strict=True)]
        return st.tuples(*fields).map(lambda args: cls(*args))

    return st.sampled_from(names).flatmap(build)


def decoded(msg, sysid: int = 255, compid: int = 191):
    """msg packed and parsed back, as a receiver sees it (source ids set); None where it cannot be packed."""
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    try:
        buf = msg.pack(mav)
    except Exception:  # noqa: BLE001 - a value hypothesis drew that MAVLink cannot carry: not a frame at all
        return None
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    out = [m for m in parser.parse_buffer(buf) or [] if m.get_type() != "BAD_DATA"]
    return out[0] if out else None


# ---------------------------------------------------------------------- the simulator, in process
@FUZZ
@given(msgs=st.lists(message_strategy(SIM_MESSAGES), min_size=1, max_size=6))
def test_sim_handlers_survive_any_field_values(msgs):
    from vehicle_sim.geodesy import Origin
    from vehicle_sim.mavlink_server import SimServer
    from vehicle_sim.params import Params
    from vehicle_sim.vehicle import Vehicle

    server = SimServer(Vehicle(Params(), seed=1, origin=Origin()), tcp=None, udp_outs=[], lockstep=True)
    try:
        for msg in msgs:
            m = decoded(msg)
            if m is not None:
                server._dispatch(m)
            for _ in range(5):
                server.physics_step()
        s = server.v.body.state
        assert all(math.isfinite(x) for x in (s.n, s.e, s.d, s.psi, s.u, s.v, s.w, s.r))
        assert server.stats.unpackable == 0
    finally:
        server.close()


# ---------------------------------------------------------------------- the executor's side, in process
@FUZZ
@given(msgs=st.lists(message_strategy(VEHICLE_MESSAGES), min_size=1, max_size=12))
def test_feed_filter_and_recorder_survive_any_vehicle_message(tmp_path, msgs):
    est = Estimator()
    feed = NavFeed(est)
    rec = Recorder(str(tmp_path / "f.mcap"))
    t = 0.0
    for msg in msgs:
        m = decoded(msg, 1, 1)
        if m is None:
            continue
        t += 0.1
        rec.mavlink(m, "in", getattr(m, "time_boot_ms", 0) / 1000.0, time.time())
        try:
            feed.feed(m, t)
        except ValueError:
            pass  # a non-finite measurement: refused by the filter, as the executor expects
        assert np.all(np.isfinite(est.ekf.x)) and np.all(np.isfinite(est.ekf.P))
        assert np.all(np.isfinite(est.estimate(t + 1.0).x))
    rec.close()


@FUZZ
@given(stamps=st.lists(st.tuples(st.integers(0, 2 ** 32 - 1), st.sampled_from(["ATTITUDE", "SYSTEM_TIME"])),
                       min_size=2, max_size=40))
def test_the_clock_never_runs_back_nor_jumps_on_unconfirmed_stamps(stamps):
    clock = FreeTime()
    wall0, last = time.monotonic(), clock.now()
    for ms, kind in stamps:
        clock.observe(ms / 1000.0, kind)
        now = clock.now()
        assert now >= last
        last = now
    elapsed = time.monotonic() - wall0
    # the first stamp anchors; beyond it only CONFIRM_STAMPS-backed jumps move the clock
    assert clock.corrections or clock.reboots or \
        clock.now() <= stamps[0][0] / 1000.0 + len(stamps) * FORWARD_SLACK_S + elapsed * RATE_SLACK + 1.0


# ---------------------------------------------------------------------- frames over loopback
def test_twenty_thousand_hostile_frames_into_the_sim():
    with SimProcess(seed=4) as sim:
        c = Client(sim.port)
        c.run(1.0)
        enc = mavlink.MAVLink(None, srcSystem=255, srcComponent=191)
        valid = [mavlink.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0),
                 mavlink.MAVLink_set_position_target_local_ned_message(0, 1, 1, 1, 0b110111111000, 5, 0, 2, 0, 0, 0,
                                                                       0, 0, 0, 0, 0),
                 mavlink.MAVLink_param_set_message(1, 1, b"SIM_BUOYANCY", 1.0, 9),
                 mavlink.MAVLink_mission_item_int_message(1, 1, 1, 3, 16, 0, 1, 0, 0, 0, 0, -353632610, 1491652300, -2,
                                                          0)]
        for m in valid:
            m.pack(enc)
        raw = socket.create_connection(("127.0.0.1", sim.port))
        mut = Mutator(21)
        for _burst in range(20):
            for sysid, compid in ((255, 191), (255, 190), (42, 1), (1, 1)):
                raw.sendall(b"".join(mut.frames(250, sysid, compid, valid)))
            c.drain(quiet=0.001)
            c.step(100)
        raw.close()
        c.drain()
        assert sim.proc.poll() is None
        c.set_param("SIM_BUOYANCY", 1.5)
        assert any(m.get_type() == "HEARTBEAT" for m in c.step(1000))
        assert c.get_param("SIM_BUOYANCY") == 1.5
        c.close()


class FloodingVehicle:
    """A TCP 'vehicle' that heartbeats like ArduSub and then sends the test's frames."""

    def __init__(self):
        self.ls = socket.socket()
        self.ls.bind(("127.0.0.1", 0))
        self.ls.listen(1)
        self.port = self.ls.getsockname()[1]
        self.conn = None
        self.ready = threading.Event()
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self):
        self.conn, _ = self.ls.accept()
        self.ready.set()
        while True:
            try:
                if not self.conn.recv(65536):
                    return
            except OSError:
                return

    def send(self, data: bytes):
        self.ready.wait(5)
        self.conn.sendall(data)


@pytest.mark.slow
def test_twenty_thousand_hostile_frames_into_the_link(tmp_path):
    from autonomy.executor import Executor
    from autonomy.mission import load_mission

    v = FloodingVehicle()
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    hb = mavlink.MAVLink_heartbeat_message(12, 3, 81, 19, 3, 3)
    link = Link(f"tcp:127.0.0.1:{v.port}")
    threading.Thread(target=lambda: [v.send(hb.pack(mav)) or time.sleep(0.1) for _ in range(30)],
                     daemon=True).start()
    mission = tmp_path / "m.yaml"
    mission.write_text("name: fuzz\ntasks:\n  - {kind: hold, duration: 1}\n")
    rec = Recorder(str(tmp_path / "fuzz.mcap"))
    ex = Executor(load_mission(str(mission)), link, rec)
    link.start(heartbeat_timeout=10)
    try:
        mut = Mutator(31)
        good = [mavlink.MAVLink_attitude_message(1000, 0, 0, 0.3, 0, 0, 0),
                mavlink.MAVLink_vision_position_delta_message(1000, 200000, [0, 0, 0], [0.1, 0, 0], 100),
                mavlink.MAVLink_gps_input_message(0, 0, 56, 0, 0, 3, -353632610, 1491652300, -2.0, 1, 1, 0, 0, 0, 0,
                                                  1.2, 1.2, 10, 0)]
        for i in range(40):
            v.send(b"".join(mut.frames(500, 1, 1 if i % 2 else 197, good)))
            time.sleep(0.02)
            ex.drain()
        time.sleep(1.0)
        ex.drain()
        assert not link.dead_threads()
        s = link.stats
        assert s.handler_errors == 0, [t.traceback for t in ex.link.troubles] or rec.path
        assert s.received + s.bad_data + s.unknown + s.hostile + s.duplicates > 5000
        assert np.all(np.isfinite(ex.estimator.ekf.x))
    finally:
        link.close()
        rec.close()
        os.remove(rec.path)
