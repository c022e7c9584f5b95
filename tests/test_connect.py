"""A vehicle that does not answer: pymavlink's retry noise is captured, --connect-timeout bounds the wait, the
message says what to check for that kind of connection, and the run leaves no log (the port would not open) or one
whose summary says "never connected"."""

from __future__ import annotations

import glob
import socket

import pytest
from harness import murk

from autonomy.connect_help import BLUEOS_PORT, QGC_PORT, hints, message
from autonomy.link import Link, LinkError
from autonomy.logs.read import open_log
from autonomy.logs.summary import summarize

MISSION = """
name: nc
tasks:
  - {kind: hold, duration: 5}
"""


def closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]  # nothing listens on it once the socket is closed


def test_pymavlinks_retry_prints_are_captured_not_printed(capfd):
    port = closed_port()
    with pytest.raises(LinkError, match="Connection refused"):
        Link(f"tcp:127.0.0.1:{port}", connect_timeout=2)
    out, err = capfd.readouterr()
    assert "sleeping" not in out + err and out + err == ""


def test_a_refused_tcp_connection_leaves_no_log_and_says_what_to_check(tmp_path):
    (tmp_path / "m.yaml").write_text(MISSION)
    port = closed_port()
    proc = murk("run", str(tmp_path / "m.yaml"), "--connect", f"tcp:127.0.0.1:{port}", "--connect-timeout", "2",
                "--log-dir", str(tmp_path / "logs"), timeout=120)
    assert proc.returncode == 1
    assert "sleeping" not in proc.stdout + proc.stderr and "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert lines[0].startswith(f"murk run: tcp:127.0.0.1:{port} refused the connection")  # said at once
    assert lines[1] == f"murk run: no vehicle on tcp:127.0.0.1:{port}: [Errno 111] Connection refused"
    assert lines[2] == "check that:" and "murk sim" in lines[3] and "--connect-timeout" in lines[-1]
    assert glob.glob(str(tmp_path / "logs" / "*.mcap")) == []


def test_a_silent_udp_port_times_out_and_its_log_says_never_connected(tmp_path):
    (tmp_path / "m.yaml").write_text(MISSION)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    proc = murk("run", str(tmp_path / "m.yaml"), "--connect", f"udpin:127.0.0.1:{port}", "--connect-timeout", "1",
                "--log-dir", str(tmp_path / "logs"), timeout=120)
    assert proc.returncode == 1
    assert f"murk run: no vehicle heartbeat on udpin:127.0.0.1:{port} within 1 s" in proc.stderr
    assert "BlueOS: MAVLink Endpoints has a UDP Client endpoint" in proc.stderr
    assert "nc: never connected" in proc.stdout
    (log,) = glob.glob(str(tmp_path / "logs" / "*.mcap"))
    s = summarize(open_log(log))
    assert s.outcome.startswith("never connected: no vehicle heartbeat") and s.ticks == 0
    assert [e for _, e, _ in s.events] == ["connect", "finished"]


def test_hints_name_the_likely_cause_first():
    qgc = hints(f"udpin:0.0.0.0:{QGC_PORT}", "no vehicle heartbeat")
    assert "QGroundControl" in qgc[0] and f"udpin:0.0.0.0:{BLUEOS_PORT}" in qgc[0]
    own = hints(f"udpin:0.0.0.0:{BLUEOS_PORT}", "no vehicle heartbeat")
    assert "QGroundControl" not in own[0] and "BlueOS" in own[0]
    assert "QGroundControl" in hints(f"udpin:0.0.0.0:{BLUEOS_PORT}", "[Errno 98] Address already in use")[0]
    denied = hints("/dev/ttyACM0,57600", "could not open port /dev/ttyACM0: [Errno 13] Permission denied")
    assert "dialout" in denied[0] and any("57600" in h for h in denied)
    assert "exists" in hints("/dev/ttyACM0", "could not open port: No such file or directory")[0]
    no_pyserial = "a serial link needs pyserial (no module 'serial'): pip install 'x'"
    assert "pyserial" in hints("/dev/ttyACM0,115200", no_pyserial)[0]
    assert "murk sim" in hints("tcp:10.0.0.2:5760", "timed out")[0]
    text = message("udpin:0.0.0.0:14551", "no vehicle heartbeat on udpin:0.0.0.0:14551 within 5 s",
                   ["a sleeping", "a sleeping", "b"], 5)
    assert text.splitlines()[0] == "murk run: no vehicle heartbeat on udpin:0.0.0.0:14551 within 5 s"
    assert text.splitlines()[-1] == "pymavlink said: a sleeping | b"


def test_a_serial_port_names_what_to_check(tmp_path, monkeypatch):
    (tmp_path / "m.yaml").write_text(MISSION)
    proc = murk("run", str(tmp_path / "m.yaml"), "--connect", "/dev/ttyMURKNONE,115200", "--yes",
                "--connect-timeout", "1", "--log-dir", str(tmp_path / "logs"), timeout=120)
    assert proc.returncode == 1 and "Traceback" not in proc.stderr
    assert proc.stderr.startswith("murk run: no vehicle on /dev/ttyMURKNONE,115200: ")
    # with pyserial: the device does not exist; without it: the extra that brings it
    assert "/dev/ttyMURKNONE exists" in proc.stderr or "pip install 'murk-marine[serial]'" in proc.stderr
    assert glob.glob(str(tmp_path / "logs" / "*.mcap")) == []
