"""The vehicle's protocols on the link: commands and their COMMAND_ACK (arming, modes confirmed by the heartbeat,
message intervals), parameters, and the mission protocol (upload, download, the capacity probe).

`VehicleProtocol` is a part of `Link` (autonomy/link.py), kept apart because it is another job: it speaks through
the link's `request` (send and wait for the answer a predicate picks), `send`, `watching` (every message while a
transfer runs), `_blocking` (the lease covers a bounded wait) and the pacer's `settle` / `poll` / `before_retry`,
and reads what the receiver keeps (`mode`, `armed`, `latest`).
"""

from __future__ import annotations

import struct
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from .link_errors import LinkError
from .wire import FORCE_ARM_MAGIC, FORCE_DISARM_MAGIC, MODES

MODE_CONFIRMED_BY = {"SURFACE": ("SURFACE", "ALT_HOLD")}  # ArduSub's SURFACE hands over to ALT_HOLD at the surface
REFUSAL_TEXT_WAIT_S = 0.5  # wall s a refused command's STATUSTEXT is waited for


def result_name(result: int) -> str:
    """MAV_RESULT_FAILED for 4: pymavlink's name of a COMMAND_ACK result."""
    entry = mavlink.enums["MAV_RESULT"].get(result)
    return entry.name if entry is not None else f"MAV_RESULT {result}"


def float32(x: float) -> float:
    """x as a float32 carries it (PARAM_VALUE's param_value); beyond float32's range, x itself."""
    try:
        return struct.unpack("<f", struct.pack("<f", x))[0]
    except OverflowError:
        return x


@dataclass(frozen=True)
class MissionProbe:
    """The vehicle's answer to a MISSION_COUNT of the size murk would upload (Link.probe_mission_capacity)."""

    count: int  # the items asked for
    result: int  # MAV_MISSION_RESULT: ACCEPTED when the vehicle asked for the first item

    @property
    def accepted(self) -> bool:
        return self.result == mavlink.MAV_MISSION_ACCEPTED

    @property
    def result_name(self) -> str:
        entry = mavlink.enums["MAV_MISSION_RESULT"].get(self.result)
        return entry.name if entry is not None else f"MAV_MISSION_RESULT {self.result}"


class VehicleProtocol:
    """Commands, parameters and missions over the link (mixed into Link)."""

    def from_vehicle(self, m) -> bool:
        """The message comes from the vehicle we fly (its autopilot component)."""
        return (m.get_srcSystem(), m.get_srcComponent()) == (self.target_system, self.target_component)

    def answer_to_us(self, m, kind: str) -> bool:
        """An answer of `kind` from our vehicle addressed to us. Target fields of 0 are a wildcard: older firmware and
        MAVLink 1 frames leave COMMAND_ACK's (an extension) unset."""
        return (m.get_type() == kind and self.from_vehicle(m) and m.target_system in (0, self.sysid)
                and m.target_component in (0, self.compid))

    def command(self, cmd: int, *params: float, timeout: float = 1.5, retries: int = 3) -> int:
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        msg = mavlink.MAVLink_command_long_message(self.target_system, self.target_component, cmd, 0, *p)
        ack = self.request(msg, lambda m: self.answer_to_us(m, "COMMAND_ACK") and m.command == cmd, timeout, retries)
        if ack is None:
            raise LinkError(f"no COMMAND_ACK for command {cmd} after {retries} tries")
        return ack.result

    def _confirm(self, check: Callable[[], bool], what: str, timeout: float) -> None:
        with self._blocking(timeout):
            deadline = time.monotonic() + timeout
            self.clock.settle(self)
            while time.monotonic() < deadline:
                if check():
                    return
                self.clock.poll(self)
        raise LinkError(f"{what} not confirmed by the vehicle's heartbeat")

    def arm(self, force: bool = False, timeout: float = 5.0) -> None:
        asked = time.time()
        result = self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, FORCE_ARM_MAGIC if force else 0)
        if result != mavlink.MAV_RESULT_ACCEPTED:
            raise LinkError(f"arming refused{self._text_since(asked)}")
        self._confirm(lambda: self.armed, "arming", timeout)
        self.armed_by_murk = True

    def disarm(self, force: bool = False, timeout: float = 5.0) -> None:
        """Disarm; `force` sends ArduPilot's force-disarm magic (disarms even where a check would refuse)."""
        self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, FORCE_DISARM_MAGIC if force else 0)
        self._confirm(lambda: not self.armed, "disarming", timeout)
        self.armed_by_murk = False

    def set_mode(self, name: str, timeout: float = 5.0) -> None:
        """MAV_CMD_DO_SET_MODE (param1 MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, param2 ArduSub's mode number), confirmed by
        the vehicle's HEARTBEAT. ArduPilot acknowledges the command (ACCEPTED, or FAILED with a STATUSTEXT saying why)
        but no longer the SET_MODE message; a vehicle that does not know the command (UNSUPPORTED, or no answer)
        gets SET_MODE, confirmed by the heartbeat alone. SURFACE is also confirmed by ALT_HOLD: ArduSub hands over
        to it by itself at the surface."""
        number = MODES[name]
        asked = time.time()
        result = None
        if self.mode_command == "DO_SET_MODE":
            try:
                result = self.command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, number)
            except LinkError:  # no COMMAND_ACK at all: a vehicle that knows only SET_MODE (from now on)
                result = None
            if result is None or result == mavlink.MAV_RESULT_UNSUPPORTED:
                self.mode_command = "SET_MODE"
        if self.mode_command == "SET_MODE":
            self.send(mavlink.MAVLink_set_mode_message(self.target_system, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                                       number))
        elif result != mavlink.MAV_RESULT_ACCEPTED:
            raise LinkError(f"mode change to {name} refused ({result_name(result)})"
                            f"{self._refusal_text(asked)}")
        accepted = MODE_CONFIRMED_BY.get(name, (name,))
        try:
            self._confirm(lambda: self.mode in accepted, f"mode {name}", timeout)
        except LinkError as exc:
            raise LinkError(f"{exc}{self._refusal_text(asked)}") from None

    def _refusal_text(self, wall: float) -> str:
        """The vehicle's reason for a refusal: its STATUSTEXT after `wall`, waited for briefly (ArduPilot sends it
        just after the COMMAND_ACK)."""
        deadline = time.monotonic() + REFUSAL_TEXT_WAIT_S
        while not self._text_since(wall) and time.monotonic() < deadline:
            self.clock.poll(self)
        return self._text_since(wall)

    def _text_since(self, wall: float) -> str:
        """The vehicle's newest STATUSTEXT if it came after `wall` (time.time()): the reason it gave, not an
        older line (a refusal once read "refused: Arming motors")."""
        rec = self.latest.get("STATUSTEXT")
        return f": {rec.msg.text}" if rec is not None and rec.wall_time >= wall else ""

    def set_message_interval(self, msg_id: int, hz: float) -> int:
        us = -1 if hz < 0 else 0 if hz == 0 else 1e6 / hz
        return self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, us)

    # ------------------------------------------------------------------ parameters
    def _param_value(self, m, name: str) -> bool:
        """PARAM_VALUE has no target fields: matched on its source (our vehicle's autopilot) and param_id."""
        return m.get_type() == "PARAM_VALUE" and self.from_vehicle(m) and m.param_id == name

    def get_param(self, name: str, timeout: float = 1.5, retries: int = 2) -> float | None:
        msg = mavlink.MAVLink_param_request_read_message(self.target_system, self.target_component, name.encode(), -1)
        got = self.request(msg, lambda m: self._param_value(m, name), timeout, retries)
        return None if got is None else float(got.param_value)

    def set_param(self, name: str, value: float, timeout: float = 1.5, retries: int = 3) -> float:
        """Set a parameter; returns the value the vehicle holds. PARAM_VALUE has no request id and a set's answer
        goes to every link, so the answer is a PARAM_VALUE of our value (as float32, as it travels); one of
        another value (another ground station's set of the same parameter, or an old answer) is not taken for it.
        If ours does not come while another value has (the vehicle kept its own), a re-read says what it holds."""
        msg = mavlink.MAVLink_param_set_message(self.target_system, self.target_component, name.encode(), value,
                                                mavlink.MAV_PARAM_TYPE_REAL32)
        want = float32(value)
        other: list[float] = []

        def ours(m) -> bool:
            if not self._param_value(m, name):
                return False
            if float32(m.param_value) == want:
                return True
            other.append(float(m.param_value))
            return False

        for _ in range(retries):
            got = self.request(msg, ours, timeout, retries=1)
            if got is not None:
                return float(got.param_value)
            if other:
                break
            self.clock.before_retry(self)
        if not other:
            raise LinkError(f"parameter {name} not acknowledged")
        held = self.get_param(name, timeout, retries)
        if held is None:
            raise LinkError(f"parameter {name}: answered {other[-1]:g}, not {value:g}, and could not be re-read")
        return held

    # ------------------------------------------------------------------ missions
    def upload_mission(self, items: list[mavlink.MAVLink_mission_item_int_message], timeout: float = 10.0) -> None:
        """Send MISSION_COUNT and answer MISSION_REQUEST and MISSION_REQUEST_INT until MISSION_ACK."""
        pending: deque = deque()

        def collect(m) -> bool:  # queue every request to us, never 'satisfy' the waiter
            if any(self.answer_to_us(m, kind) for kind in ("MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK")):
                pending.append(m)
            return False

        with self.watching(collect), self._blocking(timeout):
            self.send(mavlink.MAVLink_mission_count_message(self.target_system, self.target_component, len(items), 0))
            deadline = time.monotonic() + timeout
            while time.monotonic() < deadline:
                while pending:
                    m = pending.popleft()
                    if m.get_type() == "MISSION_ACK":
                        if m.type != mavlink.MAV_MISSION_ACCEPTED:
                            raise LinkError(f"mission upload refused (MAV_MISSION_RESULT {m.type})")
                        return
                    if 0 <= m.seq < len(items):
                        self.send(items[m.seq])
                self.clock.poll(self)
            raise LinkError("mission upload timed out")

    def probe_mission_capacity(self, count: int, timeout: float = 1.5, retries: int = 3) -> MissionProbe:
        """Whether the vehicle would take a mission of `count` items, without sending one: MISSION_COUNT, then its
        answer. A MISSION_REQUEST(_INT) for seq 0 says it would: the transfer is cancelled at once (MISSION_ACK
        OPERATION_CANCELLED); a MISSION_ACK says it would not (MAV_MISSION_NO_SPACE: more than it holds). ArduPilot
        ignores a ground station's cancel and gives the transfer up itself after 8 s, asking for seq 0 again
        meanwhile (our next MISSION_COUNT restarts it); its stored mission stays, cut to `count` items if longer.
        LinkError when the vehicle does not answer."""
        def answer(m) -> bool:
            if getattr(m, "mission_type", mavlink.MAV_MISSION_TYPE_MISSION) != mavlink.MAV_MISSION_TYPE_MISSION:
                return False
            if self.answer_to_us(m, "MISSION_ACK"):
                return True
            return m.get_type() in ("MISSION_REQUEST", "MISSION_REQUEST_INT") and self.answer_to_us(m, m.get_type()) \
                and m.seq == 0

        msg = mavlink.MAVLink_mission_count_message(self.target_system, self.target_component, count,
                                                    mavlink.MAV_MISSION_TYPE_MISSION)
        got = self.request(msg, answer, timeout, retries)
        if got is None:
            raise LinkError(f"no answer to MISSION_COUNT {count} after {retries} tries")
        if got.get_type() == "MISSION_ACK":
            return MissionProbe(count, got.type)
        self.send(mavlink.MAVLink_mission_ack_message(self.target_system, self.target_component,
                                                      mavlink.MAV_MISSION_OPERATION_CANCELLED,
                                                      mavlink.MAV_MISSION_TYPE_MISSION))
        return MissionProbe(count, mavlink.MAV_MISSION_ACCEPTED)

    def download_mission(self, timeout: float = 1.5) -> list:
        cnt = self.request(mavlink.MAVLink_mission_request_list_message(self.target_system, self.target_component, 0),
                           lambda m: self.answer_to_us(m, "MISSION_COUNT"), timeout)
        if cnt is None:
            raise LinkError("no MISSION_COUNT")
        items = []
        for seq in range(cnt.count):
            it = self.request(mavlink.MAVLink_mission_request_int_message(self.target_system, self.target_component,
                                                                           seq, 0),
                              lambda m, s=seq: self.answer_to_us(m, "MISSION_ITEM_INT") and m.seq == s, timeout)
            if it is None:
                raise LinkError(f"mission item {seq} not received")
            items.append(it)
        self.send(mavlink.MAVLink_mission_ack_message(self.target_system, self.target_component,
                                                      mavlink.MAV_MISSION_ACCEPTED, 0))
        return items
