"""Nothing kills murk: hostile and faulty frames on the wire, exceptions in every step of the safe stop, a dead
link thread. Each test ends by checking that the vehicle is disarmed (asked of the simulator itself, or read from
the log's last vehicle HEARTBEAT) and that the log is whole (the plain mcap reader finds its summary)."""

from __future__ import annotations

import glob
import random
import subprocess
import sys

import pytest
from fuzzframes import Mutator, frame
from harness import MURK
from logread import events, read_all
from mcap.reader import make_reader
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from simclient import Client, SimProcess
from wireproxy import WireProxy

from vehicle_sim.geodesy import CMAC

MISSION = """
name: hostile
safety: {geofence: {radius: 60}, max_depth: 10, max_duration: 400, link_loss: {action: abort, timeout: 20}}
tasks:
  - {kind: goto, n: 5, e: 0, depth: 2, tolerance: 1.5, timeout: 150}
  - {kind: hold, duration: 10}
"""


def whole(log: str) -> bool:
    with open(log, "rb") as fh:
        return make_reader(fh).get_summary() is not None


def vehicle_disarmed(port: int) -> bool:
    """Ask the (lockstep) simulator itself: step it and read its HEARTBEAT."""
    c = Client(port)
    try:
        hbs = [m for m in c.step(1100) if m.get_type() == "HEARTBEAT"]
        return bool(hbs) and not hbs[-1].base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    finally:
        c.close()


def repack(msg, **fields) -> bytes:
    """The same message with some fields changed, from the same source and sequence number, with a valid CRC."""
    for k, v in fields.items():
        setattr(msg, k, v)
    mav = mavlink.MAVLink(None, srcSystem=msg.get_srcSystem(), srcComponent=msg.get_srcComponent())
    mav.seq = msg.get_seq()
    return bytes(msg.pack(mav))


def fly_through(tmp_path, to_murk, mission: str = MISSION) -> tuple[subprocess.CompletedProcess, str, bool]:
    """`murk run` against a lockstep simulator through the proxy; returns the run, its log, disarmed?"""
    m = tmp_path / "m.yaml"
    m.write_text(mission)
    with SimProcess(seed=2) as sim:
        proxy = WireProxy(sim.port, to_murk=to_murk)
        try:
            proc = subprocess.run([MURK, "run", str(m), "--connect", f"tcp:127.0.0.1:{proxy.port}", "--lockstep",
                                   "--log-dir", str(tmp_path / "logs"), "--quiet"], capture_output=True, text=True,
                                  timeout=400)
        finally:
            proxy.close()
        disarmed = vehicle_disarmed(sim.port)
    logs = glob.glob(str(tmp_path / "logs" / "*.mcap"))
    assert logs, proc.stdout + proc.stderr
    return proc, logs[0], disarmed


def finished_detail(topics) -> dict:
    return [d["detail"] for _, d in topics["/mission/events"] if d["event"] == "finished"][0]


def assert_safe(proc, log, disarmed) -> dict:
    assert "Traceback" not in proc.stderr, proc.stderr
    assert proc.returncode in (0, 1), proc.stdout + proc.stderr
    assert disarmed, proc.stdout + proc.stderr
    assert whole(log)
    topics = read_all(log)
    assert "finished" in events(topics)
    return topics


def test_unknown_message_ids_are_logged_raw_and_the_mission_completes(tmp_path):
    count = [0]

    def inject(f, msg):
        count[0] += 1
        if count[0] % 20:
            return [f]
        return [f, frame(42000 + count[0] % 7, bytes(range(12)), 1, 1, count[0] % 256)]

    proc, log, disarmed = fly_through(tmp_path, inject)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    topics = assert_safe(proc, log, disarmed)
    link = finished_detail(topics)["link"]
    assert link["unknown"] > 50 and link["handler_errors"] == 0
    unknown = topics["/mavlink/unknown"]
    assert len(unknown) == link["unknown"] and unknown[0][1]["msgid"] >= 42000
    assert link["lost"] == 0  # an injected frame is not loss


def test_garbage_and_forged_vehicle_frames_end_safe(tmp_path):
    mut = Mutator(11)
    rng = random.Random(12)

    def inject(f, msg):
        if rng.random() < 0.05:
            return [f, mut.one(1, 1, [msg])]
        return [f]

    proc, log, disarmed = fly_through(tmp_path, inject)
    topics = assert_safe(proc, log, disarmed)
    link = finished_detail(topics)["link"]
    assert link["received"] > 1000


def test_huge_finite_dvl_deltas_are_refused_and_time_usec_max_is_not_a_time(tmp_path):
    count = [0]

    def rewrite(f, msg):
        if msg.get_type() != "VISION_POSITION_DELTA":
            return [f]
        count[0] += 1
        if count[0] % 25 == 0:
            return [repack(msg, position_delta=[1e30, -1e30, 1e30])]
        if count[0] % 25 == 7:
            return [repack(msg, time_usec=2 ** 64 - 1)]
        return [f]

    # a 30 s hold: at ArduSub's WPNAV_SPEED (5 m/s) the 5 m goto takes seconds, and the flight must still carry
    # enough DVL frames (every 25th rewritten) for five of each
    proc, log, disarmed = fly_through(tmp_path, rewrite, MISSION.replace("duration: 10", "duration: 30"))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    topics = assert_safe(proc, log, disarmed)
    detail = finished_detail(topics)
    assert detail["measurements_refused"] >= 5 and detail["time_fields_refused"] >= 5
    est = [d["murk"]["state_ned"] for _, d in topics["/nav/estimate"]]
    assert max(abs(x[0]) + abs(x[1]) for x in est) < 200.0  # the filter never took a 1e30 m/s velocity


def test_back_jumping_and_bit_flipped_time_stamps_do_not_move_the_clock(tmp_path):
    mut = Mutator(5)
    rng = random.Random(6)
    count, back = [0], [0]

    def rewrite(f, msg):
        names = msg.get_fieldnames()
        if "time_boot_ms" not in names and "time_usec" not in names:
            return [f]
        count[0] += 1
        if msg.get_type() == "ATTITUDE" and count[0] % 15 == 0 and msg.time_boot_ms > 10_000:
            back[0] += 1
            return [repack(msg, time_boot_ms=msg.time_boot_ms - 10_000)]  # one stamp far back
        if rng.random() < 0.01:
            return [mut.bit_flip_times(msg, msg.get_srcSystem(), msg.get_srcComponent())]
        return [f]

    proc, log, disarmed = fly_through(tmp_path, rewrite)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    topics = assert_safe(proc, log, disarmed)
    ev = events(topics)
    assert "vehicle_reboot" not in ev and "clock_correction" not in ev
    detail = finished_detail(topics)
    assert back[0] >= 5 and detail["link"]["implausible_time"] >= back[0]
    assert detail["duration_s"] < 200.0  # vehicle time stayed vehicle time (no false max_duration)


# ---------------------------------------------------------------------- the simulator's boundaries
def alive(c: Client) -> bool:
    c.drain()
    msgs = c.step(1000)
    return any(m.get_type() == "HEARTBEAT" for m in msgs) and c.get_param("SIM_BUOYANCY") == pytest.approx(1.5)


@pytest.mark.parametrize("lat, lon", [(90.0, 0.0), (-90.0, 180.0), (-35.0, -170.0), (-35.363161, 149.165330)])
def test_origin_anywhere_on_earth_never_crashes_the_sim(client, lat, lon):
    client.run(2.0)
    client.send(mavlink.MAVLink_set_gps_global_origin_message(1, int(lat * 1e7), int(lon * 1e7), 0, 0))
    client.run(2.0)
    assert alive(client)
    origin = client.latest("GPS_GLOBAL_ORIGIN")
    moved = abs(origin.latitude - int(lat * 1e7)) < 10
    far = abs(lat - CMAC[0]) > 1 or abs(lon - CMAC[1]) > 1  # the default origin
    assert moved != far  # a datum 1000s of km away is refused (STATUSTEXT), a near one is taken
    if far:
        texts = [s.msg.text for s in client.of_type("STATUSTEXT")]
        assert any("origin refused" in t for t in texts)


@pytest.mark.slow
def test_every_parameter_at_its_limits_and_beyond(client):
    from vehicle_sim.params import SPECS

    skip = {"MAV_SYSID", "MAV_GCS_SYSID", "SIM_SPEEDUP"}  # identity: the client would stop being heard
    link_faults = {"SIM_PAUSE_S", "SIM_LOSS_UP", "SIM_LOSS_DN", "SIM_LATENCY_MS"}  # no answer while on
    client.run(1.0)
    for spec in SPECS.values():
        if spec.name in skip:
            continue
        lo = spec.lo if spec.lo > -1e30 else -1e6
        hi = spec.hi if spec.hi < 1e30 else 1e6
        for value in (lo, hi):
            got = client.set_param(spec.name, value)
            if spec.name in link_faults and value == hi:
                client.set_param(spec.name, spec.default)  # the reset of a fault always passes
                got = client.set_param(spec.name, value)
            else:
                assert got is not None and got.param_value == pytest.approx(value, rel=1e-6, abs=1e-6), spec.name
            client.run(1.0, step_ms=200)
            if spec.name in link_faults:
                reset = client.set_param(spec.name, spec.default)
                assert reset is not None and reset.param_value == spec.default, spec.name
        kept = spec.default if spec.name in link_faults else hi  # the value before the refused set
        beyond = client.set_param(spec.name, hi + max(1.0, abs(hi)))
        assert beyond is not None and beyond.param_value == pytest.approx(kept, rel=1e-6), spec.name
        client.set_param(spec.name, spec.default)
        client.run(0.4, step_ms=200)
    texts = [s.msg.text for s in client.of_type("STATUSTEXT")]
    assert any("Param write denied" in t for t in texts)
    assert alive(client)


def test_an_origin_at_the_pole_is_representable(sim_client):
    c = sim_client(extra=["--origin", "89.995,10,0"])
    c.run(1.0)
    c.send(mavlink.MAVLink_set_gps_global_origin_message(1, 900_000_000, 100_000_000, 0, 0))
    c.run(2.0, manual=(0, 0, 500, 0))
    assert c.latest("GPS_GLOBAL_ORIGIN").latitude == 900_000_000
    assert abs(c.latest("GLOBAL_POSITION_INT").lat) <= 900_000_000
    assert alive(c)


def test_battery_at_zero_volts_and_a_long_dvl_range_are_representable(sim_client):
    c = sim_client(params={"SIM_BATT_VOLTAGE": 0, "SIM_DVL_MAXALT": 650, "SIM_WATER_DEPTH": 5000})
    c.run(3.0)
    status = c.latest("SYS_STATUS")
    ds = c.latest("DISTANCE_SENSOR")
    assert status.voltage_battery == 0 and ds.max_distance == 65000 and ds.current_distance == 65001
    assert alive(c)
    proc = subprocess.run([sys.executable, "-m", "vehicle_sim", "--lockstep", "--param", "SIM_DVL_MAXALT=1000"],
                          capture_output=True, text=True, timeout=30)
    assert proc.returncode == 2 and "SIM_DVL_MAXALT: 1000 is outside 0.1..650" in proc.stderr


def test_murk_run_shows_the_embedded_simulators_error(tmp_path):
    m = tmp_path / "m.yaml"
    m.write_text(MISSION)
    proc = subprocess.run([MURK, "run", str(m), "--lockstep", "--sim-param", "SIM_DVL_MAXALT=1000", "--log-dir",
                           str(tmp_path), "--quiet"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1 and "SIM_DVL_MAXALT: 1000 is outside" in proc.stderr
    assert "Connection refused" not in proc.stderr
