"""Garbage and hostile input on every endpoint, free-running speed-up, and the CLI's clean exit."""

import os
import random
import signal
import socket
import subprocess
import sys
import time

import psutil
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from simclient import Client, SimProcess

NAN, INF = float("nan"), float("inf")


def hostile_messages() -> list:
    """Checksum-valid frames with NaN/inf fields, absurd targets and wrong target ids."""
    M = mavlink
    msgs = [
        M.MAVLink_command_long_message(1, 1, 400, 0, NAN, 0, 0, 0, 0, 0, 0),
        M.MAVLink_command_long_message(1, 1, 176, 0, INF, NAN, 0, 0, 0, 0, 0),
        M.MAVLink_command_long_message(1, 1, 511, 0, NAN, INF, 0, 0, 0, 0, 0),
        M.MAVLink_command_long_message(1, 1, 31010, 0, NAN, 1, 0, 0, 0, 0, 0),
        M.MAVLink_command_long_message(1, 1, 31010, 0, 1e12, 2, 0, 0, 0, 0, 0),
        M.MAVLink_command_long_message(9, 1, 400, 0, 1, 2989, 0, 0, 0, 0, 0),  # arm, wrong target system
        M.MAVLink_command_long_message(1, 77, 400, 0, 1, 2989, 0, 0, 0, 0, 0),  # arm, wrong component
        M.MAVLink_command_long_message(1, 1, 115, 0, NAN, 0, 0, 0, 0, 0, 0),
        M.MAVLink_command_long_message(1, 1, 178, 0, 0, 1e30, 0, 0, 0, 0, 0),
        M.MAVLink_command_int_message(1, 1, 6, 192, 0, 0, -1, 1, 0, NAN, 2**31 - 1, -(2**31), NAN),
        M.MAVLink_set_position_target_local_ned_message(0, 1, 1, 1, 0, NAN, INF, 1, 0, 0, 0, 0, 0, 0, 0, 0),
        M.MAVLink_set_position_target_local_ned_message(0, 1, 1, 1, 0, 1e9, 1e9, 1e9, 0, 0, 0, 0, 0, 0, 0, 0),
        M.MAVLink_set_position_target_local_ned_message(0, 1, 1, 1, 0b110111000111, 0, 0, 0, 1e6, 0, 0, 0, 0, 0, 0,
                                                        0),
        M.MAVLink_set_position_target_global_int_message(0, 1, 1, 6, 0, 2**31 - 1, 2**31 - 1, NAN, 0, 0, 0, 0, 0, 0,
                                                         0, 0),
        M.MAVLink_param_set_message(1, 1, b"SIM_BUOYANCY", NAN, 9),
        M.MAVLink_param_set_message(1, 1, b"SIM_BUOYANCY", INF, 9),
        M.MAVLink_param_set_message(1, 1, b"\xff\xff\xff\xff", 1.0, 9),
        M.MAVLink_param_request_read_message(1, 1, b"\xc3\x28", -1),
        M.MAVLink_param_request_read_message(1, 1, b"", 30000),
        M.MAVLink_mission_count_message(1, 1, 65535, 0),
        M.MAVLink_mission_item_int_message(1, 1, 5, 6, 16, 0, 1, NAN, 0, 0, 0, 2**31 - 1, 2**31 - 1, INF, 0),
        M.MAVLink_mission_item_message(1, 1, 0, 3, 16, 0, 1, 0, 0, 0, 0, NAN, INF, 0, 0),
        M.MAVLink_mission_request_int_message(1, 1, 65535, 0),
        M.MAVLink_set_gps_global_origin_message(1, 2**31 - 1, -(2**31), 2**31 - 1, 0),
        M.MAVLink_manual_control_message(1, 32767, -32768, 32767, -32768, 0),
        M.MAVLink_rc_channels_override_message(1, 1, *([65534] * 8)),
        M.MAVLink_set_mode_message(1, 1, 0xFFFFFFFF),
        M.MAVLink_request_data_stream_message(1, 1, 0, 65535, 1),
    ]
    return msgs


def blobs(rng: random.Random, valid: list[bytes]):
    for _ in range(10_000):
        yield bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 300)))
    for _ in range(10_000):
        frame = bytearray(rng.choice(valid))
        for _ in range(rng.randint(1, 4)):
            frame[rng.randrange(len(frame))] = rng.getrandbits(8)
        yield bytes(frame)


def answering(c: Client) -> bool:
    c.drain()
    hb = c.step(1000)
    ok = any(m.get_type() == "HEARTBEAT" for m in hb)
    return ok and c.get_param("SIM_BUOYANCY") == pytest.approx(1.5)


@pytest.mark.slow
@pytest.mark.serial
def test_garbage_and_hostile_frames_on_tcp_and_udp():
    rng = random.Random(7)
    udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    udp.bind(("127.0.0.1", 0))
    udp.settimeout(5)
    port = udp.getsockname()[1]
    with SimProcess(seed=1, extra=["--out", f"udpout:127.0.0.1:{port}"]) as sim:
        proc = psutil.Process(sim.proc.pid)
        c = Client(sim.port)
        c.run(2.0)
        _, sim_udp = udp.recvfrom(65536)  # the simulator's UDP source address
        rss0 = proc.memory_info().rss
        enc = mavlink.MAVLink(None, srcSystem=255, srcComponent=191)
        valid = [m.pack(enc) for m in hostile_messages()] + [
            mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(enc),
            mavlink.MAVLink_param_request_list_message(1, 1).pack(enc)]
        hostile = [m.pack(enc) for m in hostile_messages()]
        raw = socket.create_connection(("127.0.0.1", sim.port))
        for i, blob in enumerate(blobs(rng, valid)):
            raw.sendall(blob)
            udp.sendto(blob, sim_udp)
            if i % 200 == 0:
                time.sleep(0.005)  # let the simulator drain its UDP socket rather than the kernel drop blobs
                c.drain(quiet=0.001)
        for i in range(1000):
            frame = hostile[i % len(hostile)]
            raw.sendall(frame)
            udp.sendto(frame, sim_udp)
        time.sleep(0.5)
        assert sim.proc.poll() is None
        assert answering(c)
        hb = c.latest("HEARTBEAT")
        assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED  # no hostile frame armed it
        grown = (proc.memory_info().rss - rss0) / 1e6
        assert grown < 20.0, f"resident memory grew {grown:.1f} MB"
        raw.close()
    udp.close()


@pytest.mark.serial
def test_free_running_speedup_10():
    with SimProcess(seed=1, lockstep=False, speedup=10) as sim:
        c = Client(sim.port)
        first = c.wait_for(lambda m: m.get_type() == "SYSTEM_TIME")
        w0 = time.monotonic()
        time.sleep(3.0)
        c.drain(quiet=0.01)
        last = c.latest("SYSTEM_TIME")
        w1 = time.monotonic()
        ratio = (last.time_boot_ms - first.time_boot_ms) / 1000.0 / (w1 - w0)
        assert ratio == pytest.approx(10.0, rel=0.15)
        assert c.get_param("SIM_SPEEDUP") == 10


@pytest.mark.parametrize("argv", [[sys.executable, "-m", "vehicle_sim"], ["murk", "sim"]])
def test_cli_prints_endpoints_and_exits_cleanly_on_ctrl_c(argv):
    exe = os.path.join(os.path.dirname(sys.executable), argv[0]) if argv[0] == "murk" else argv[0]
    proc = subprocess.Popen([exe, *argv[1:], "--tcp", "127.0.0.1:0", "--out", "none", "--sim-usbl-aa", "2"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines = [proc.stdout.readline() for _ in range(3)]
    assert any("tcp: 127.0.0.1:" in ln for ln in lines)
    port = int(next(ln for ln in lines if "tcp:" in ln).rsplit(":", 1)[1])
    c = Client(port)
    assert c.get_param("SIM_USBL_AA") == 2.0
    c.close()
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=10)
    assert proc.returncode == 0 and "Traceback" not in err and "stopped" in out


def test_cli_rejects_a_bad_parameter_with_one_line():
    proc = subprocess.run([sys.executable, "-m", "vehicle_sim", "--param", "SIM_NOPE=1"], capture_output=True,
                          text=True, timeout=20)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "unknown parameter 'SIM_NOPE'" in proc.stderr


def test_packages_import_nothing_of_each_other():
    root = os.path.dirname(os.path.dirname(__file__))
    for pkg, banned in (("vehicle_sim", ("autonomy", "learning")), ("learning", ("autonomy", "vehicle_sim"))):
        for dirpath, _, files in os.walk(os.path.join(root, pkg)):
            for f in files:
                if f.endswith(".py"):
                    text = open(os.path.join(dirpath, f)).read()
                    for b in banned:
                        assert f"import {b}" not in text and f"from {b}" not in text, (f, b)


