"""Answers matched to who asked: with a second ground station on the same link (a router shows every station
everything the vehicle sends), murk's COMMAND_ACKs are the ones addressed to it (target 0 a wildcard, as older
firmware sends), and a PARAM_VALUE of another value than ours is re-read before it is believed."""

from __future__ import annotations

import socket
import threading
import time

import pytest
from fakevehicle import FakeVehicle, packed
from mavhub import MavHub
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from simclient import SimProcess

from autonomy.link import Link, LinkError, float32
from autonomy.vehicle_time import FreeTime

SPEED = mavlink.MAV_CMD_DO_CHANGE_SPEED
PARAM = "FS_GCS_TIMEOUT"
THEIRS = 60.0  # what the other station sets PARAM to
CALLS = 60  # of each kind: 120 calls in all


class OtherStation:
    """QGroundControl's identity (255/190) on the shared link: as fast as its answers come, the same command
    (DO_CHANGE_SPEED with a speed the vehicle denies) and a PARAM_SET of the same parameter to THEIRS. It keeps
    its own COMMAND_ACKs and the order of every PARAM_VALUE of PARAM the vehicle sent."""

    def __init__(self, port: int):
        self.sock = socket.create_connection(("127.0.0.1", port))
        self.sock.settimeout(0.05)
        self.mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        self.parser = mavlink.MAVLink(None)
        self.acks: list[int] = []
        self.values: list[float] = []
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _send(self, msg) -> None:
        self.sock.sendall(packed(msg, self.mav))

    def _run(self) -> None:
        while not self.stop.is_set():
            self._send(mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                                         0, 3))
            self._send(mavlink.MAVLink_command_long_message(1, 1, SPEED, 0, 1, -1, -1, 0, 0, 0, 0))
            self._send(mavlink.MAVLink_param_set_message(1, 1, PARAM.encode(), THEIRS, mavlink.MAV_PARAM_TYPE_REAL32))
            try:
                data = self.sock.recv(65536)
            except TimeoutError:
                continue
            for m in self.parser.parse_buffer(data) or []:
                kind = m.get_type()
                if kind == "COMMAND_ACK" and m.command == SPEED and (m.target_system, m.target_component) == (255, 190):
                    self.acks.append(m.result)
                elif kind == "PARAM_VALUE" and m.param_id == PARAM:
                    self.values.append(float32(m.param_value))

    def close(self) -> None:
        self.stop.set()
        self.thread.join(2)
        self.sock.close()


def test_no_wrong_answers_in_120_calls_beside_a_second_ground_station():
    with SimProcess(seed=1, lockstep=False, speedup=1.0, params={"FS_PILOT_INPUT": 0, "FS_GCS_ENABLE": 0}) as sim:
        hub = MavHub(sim.port)
        link = Link(f"tcp:127.0.0.1:{hub.port}", clock=FreeTime(), connect_timeout=10)
        try:
            link.start(heartbeat_timeout=10)
            other = OtherStation(hub.port)
            time.sleep(0.3)  # the other station is busy before ours begins
            acks0 = len(other.acks)
            results = [link.command(SPEED, 1, 0.5 + 0.01 * i, -1) for i in range(CALLS)]
            theirs_during_commands = len(other.acks) - acks0
            sets0 = other.values.count(THEIRS)
            ours = [10.0 + 0.25 * i for i in range(CALLS)]
            got = [link.set_param(PARAM, v) for v in ours]
            theirs_during_sets = other.values.count(THEIRS) - sets0
            time.sleep(0.2)
            other.close()
        finally:
            link.close()
            hub.close()
    assert results == [mavlink.MAV_RESULT_ACCEPTED] * CALLS  # the other station's answers are all DENIED
    assert set(other.acks) == {mavlink.MAV_RESULT_DENIED}  # the other station got its own answers
    assert theirs_during_commands >= CALLS // 3 and theirs_during_sets >= CALLS // 3  # and overlapped ours
    stream = other.values  # every PARAM_VALUE of PARAM, in the vehicle's order (the shared link shows them all)
    wrong = []
    for i, (v, r) in enumerate(zip(ours, got, strict=True)):
        if float32(r) == float32(v):
            continue
        # THEIRS is right only where the other station's set came after ours (the vehicle held it when we asked)
        after = stream[stream.index(float32(v)) + 1:] if float32(v) in stream else []
        nxt = float32(ours[i + 1]) if i + 1 < CALLS else None
        upto = after[:after.index(nxt)] if nxt in after else after
        if not (r == THEIRS and THEIRS in upto):
            wrong.append((i, v, r))
    assert wrong == [], wrong


@pytest.mark.parametrize("target, answered", [((0, 0), True), ((255, 191), True), ((255, 190), False),
                                              ((42, 191), False)])
def test_a_command_ack_with_target_0_is_a_wildcard_and_anothers_is_not_ours(target, answered):
    def answer(m):
        if m.get_type() == "COMMAND_LONG":
            return [mavlink.MAVLink_command_ack_message(m.command, mavlink.MAV_RESULT_ACCEPTED, 0, 0, *target)]
        if m.get_type() == "PARAM_REQUEST_READ":  # the link asks SIM_SPEEDUP at start
            return [mavlink.MAVLink_param_value_message(m.param_id.encode(), 1.0, mavlink.MAV_PARAM_TYPE_REAL32, 1, 0)]
        return []

    fake = FakeVehicle(1, mavlink.MAV_TYPE_SUBMARINE, answer)
    link = Link(f"tcp:127.0.0.1:{fake.port}", clock=FreeTime(), connect_timeout=10)
    try:
        link.start(heartbeat_timeout=10)
        if answered:
            assert link.command(SPEED, 1, 1.0, -1, timeout=0.5) == mavlink.MAV_RESULT_ACCEPTED
        else:
            with pytest.raises(LinkError, match="no COMMAND_ACK"):
                link.command(SPEED, 1, 1.0, -1, timeout=0.3, retries=2)
    finally:
        link.close()
        fake.close()


@pytest.mark.parametrize("answer_with", [pytest.param("nothing", marks=pytest.mark.slow), "refusal"])  # ~10 s
def test_a_failed_mode_change_says_what_happened_and_no_older_text(answer_with):
    """A mode change the vehicle neither acknowledges nor makes says so (it once read "refused: Arming motors", the
    vehicle's STATUSTEXT of minutes before); a refusal carries only a STATUSTEXT that came after the request. The
    refusing vehicle answers as ArduSub 4.6 does: MAV_CMD_DO_SET_MODE with a COMMAND_ACK (FAILED, as ArduPilot's
    _set_mode_common answers a mode it refuses), the SET_MODE message with nothing."""
    def answer(m):
        if m.get_type() == "PARAM_REQUEST_READ":
            return [mavlink.MAVLink_param_value_message(m.param_id.encode(), 1.0, mavlink.MAV_PARAM_TYPE_REAL32, 1, 0),
                    mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_INFO, b"Arming motors")]
        if answer_with == "refusal" and m.get_type() == "COMMAND_LONG" and m.command == mavlink.MAV_CMD_DO_SET_MODE:
            return [mavlink.MAVLink_command_ack_message(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_RESULT_FAILED, 0, 0,
                                                        255, 191)]
        return []

    fake = FakeVehicle(1, mavlink.MAV_TYPE_SUBMARINE, answer)
    link = Link(f"tcp:127.0.0.1:{fake.port}", clock=FreeTime(), connect_timeout=10)
    try:
        link.start(heartbeat_timeout=10)
        end = time.monotonic() + 5.0
        while "STATUSTEXT" not in link.latest and time.monotonic() < end:  # it follows the parameter's answer
            time.sleep(0.01)
        assert link.latest["STATUSTEXT"].msg.text == "Arming motors"
        expected = (r"^mode SURFACE not confirmed by the vehicle's heartbeat$" if answer_with == "nothing"
                    else r"^mode change to SURFACE refused \(MAV_RESULT_FAILED\)$")
        with pytest.raises(LinkError, match=expected):
            link.set_mode("SURFACE")
    finally:
        link.close()
        fake.close()
