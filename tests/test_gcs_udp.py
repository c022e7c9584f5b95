"""A ground station on `murk run --gcs-udp` (autonomy/gcs_udp.py) works beside murk: it downloads every parameter
and the mission through the telemetry-only relay, sees murk's progress as STATUSTEXTs of murk's own ids, and a
command it sends is answered COMMAND_ACK DENIED in the vehicle's name and said once on murk's console."""

from __future__ import annotations

import glob
import os
import socket
import subprocess

os.environ.setdefault("MAVLINK20", "1")
from harness import MURK  # noqa: E402
from logread import read_all  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

MISSION = """
name: station
safety: {geofence: {radius: 50}, max_depth: 10, max_duration: 600}
tasks:
  - {kind: goto, n: 4, e: 0, depth: 1, tolerance: 1.5, timeout: 120}
  - {kind: hold, duration: 25}
  - {kind: surface}
"""
MURK_IDS = (255, 191)
STATION_IDS = (255, 190)  # QGroundControl's


class Station:
    """What QGroundControl does on connecting, as a pymavlink script: the parameter list, then the mission,
    then an ARM command (which murk must refuse), each step once the one before has finished."""

    def __init__(self):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.port = self.sock.getsockname()[1]
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True
        self.mav = mavlink.MAVLink(None, srcSystem=STATION_IDS[0], srcComponent=STATION_IDS[1])
        self.relay = None
        self.params: dict[str, float] = {}
        self.param_count: int | None = None
        self.mission_count: int | None = None
        self.items: dict[int, object] = {}
        self.texts: list[tuple[tuple[int, int], str]] = []
        self.acks: list[object] = []
        self.step = "params"

    def send(self, msg) -> None:
        self.sock.sendto(bytes(msg.pack(self.mav)), self.relay)

    def take(self) -> None:
        try:
            data, self.relay = self.sock.recvfrom(65536)
        except TimeoutError:
            return
        for m in self.parser.parse_buffer(data) or []:
            kind = m.get_type()
            if kind == "PARAM_VALUE" and m.get_srcSystem() == 1:
                self.params[m.param_id] = m.param_value
                self.param_count = m.param_count
            elif kind == "MISSION_COUNT" and m.target_component == STATION_IDS[1]:
                self.mission_count = m.count
            elif kind == "MISSION_ITEM_INT" and m.target_component == STATION_IDS[1]:
                self.items[m.seq] = m
            elif kind == "STATUSTEXT":
                self.texts.append(((m.get_srcSystem(), m.get_srcComponent()), m.text))
            elif kind == "COMMAND_ACK" and m.target_component == STATION_IDS[1]:
                self.acks.append(m)

    def act(self) -> None:
        if self.relay is None:
            return
        if self.step == "params":
            self.send(mavlink.MAVLink_param_request_list_message(1, 1))
            self.step = "params_wait"
        elif self.step == "params_wait" and self.param_count and len(self.params) >= self.param_count:
            self.send(mavlink.MAVLink_mission_request_list_message(1, 1, 0))
            self.step = "mission_wait"
        elif self.step == "mission_wait" and self.mission_count is not None:
            missing = [s for s in range(self.mission_count) if s not in self.items]
            if missing:
                self.send(mavlink.MAVLink_mission_request_int_message(1, 1, missing[0], 0))
            else:
                self.send(mavlink.MAVLink_mission_ack_message(1, 1, mavlink.MAV_MISSION_ACCEPTED, 0))
                self.send(mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                                               0, 0, 0, 0, 0, 0, 0))
                self.send(mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID,
                                                            0, 0, mavlink.MAV_STATE_ACTIVE, 3))
                self.step = "done"


def test_a_station_on_the_relay_downloads_everything_sees_progress_and_is_denied_commands(tmp_path):
    station = Station()
    mission = tmp_path / "station.yaml"
    mission.write_text(MISSION)
    proc = subprocess.Popen([MURK, "run", str(mission), "--lockstep", "--quiet", "--log-dir", str(tmp_path / "logs"),
                             "--gcs-udp", f"127.0.0.1:{station.port}"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        while proc.poll() is None:
            station.take()
            station.act()
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
        station.sock.close()
    assert proc.returncode == 0, out + err
    assert station.param_count and len(station.params) == station.param_count > 50  # every parameter
    assert station.step == "done" and station.mission_count is not None  # the mission downloaded, item by item
    assert len(station.items) == station.mission_count
    ours = [text for who, text in station.texts if who == MURK_IDS]
    assert "murk: task 1/3 goto started" in ours and "murk: task 3/3 surface done" in ours, ours
    denied = [a for a in station.acks if a.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM]
    assert denied and denied[0].result == mavlink.MAV_RESULT_DENIED and denied[0].get_srcSystem() == 1
    assert "murk: not relayed: MAV_CMD_COMPONENT_ARM_DISARM" in ours, ours
    assert err.count("MAV_CMD_COMPONENT_ARM_DISARM was not relayed to the vehicle") == 1, err
    assert "HEARTBEAT" not in err  # the station's heartbeats are dropped without a word (and never relayed)
    stats = read_all(glob.glob(str(tmp_path / "logs" / "*.mcap"))[0])["/gcs_udp/stats"][-1][1]
    assert stats["reads_passed"] >= 2 + station.mission_count and stats["denied"] == 1
