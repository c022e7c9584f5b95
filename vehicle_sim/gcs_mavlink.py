"""What the vehicle does with what it hears: ArduSub's GCS_MAVLink_Sub, for the subset DESIGN section 3 lists.

Pilot input (MANUAL_CONTROL, RC_CHANNELS_OVERRIDE) only from the GCS sysid (MAV_GCS_SYSID); commands and mode
changes addressed to another system are ignored without an answer, as ArduPilot does; every COMMAND_LONG /
COMMAND_INT addressed to us gets a COMMAND_ACK (UNSUPPORTED for what we do not implement). Messages with hostile
contents (NaN or infinite where a number is used, absurd targets) are refused and counted, never acted on.
The lockstep step command (MAV_CMD_USER_1) is handled by the server, which owns time.
"""

from __future__ import annotations

import math
import struct
import sys
import traceback
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from .autopilot import FORCE_ARM_MAGIC, MODES, SEV_INFO, SEV_WARNING, MissionItem
from .params import ParamError, Params
from .telemetry import COMP_AUTOPILOT, MSG_NAMES, Telemetry
from .vehicle import Vehicle

MISSION_TIMEOUT = 8.0  # s of silence that cancels a mission transfer
MISSION_RETRY = 1.0  # s between re-requests of a missing item
MAX_TARGET_M = 10_000.0  # targets further than this are absurd
MAX_ORIGIN_SHIFT_M = 50_000.0  # the flat-earth frame holds to a few km; a datum this far off is refused
MAX_ALT_M = 10_000.0  # |altitude| of an origin, m AMSL
HOSTILE_CONTENT = (ValueError, TypeError, ArithmeticError, IndexError, KeyError, UnicodeError, struct.error)
MAX_SPEED = 10.0  # m/s
GLOBAL_FRAMES = {mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_INT}
REL_FRAMES = {mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
LOCAL_FRAMES = {mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_LOCAL_OFFSET_NED, mavlink.MAV_FRAME_BODY_NED,
                mavlink.MAV_FRAME_BODY_OFFSET_NED, mavlink.MAV_FRAME_BODY_FRD}
STREAM_IDS = {mavlink.MAV_DATA_STREAM_EXTENDED_STATUS: "SR0_EXT_STAT", mavlink.MAV_DATA_STREAM_POSITION: "SR0_POSITION",
              mavlink.MAV_DATA_STREAM_RC_CHANNELS: "SR0_RC_CHAN", mavlink.MAV_DATA_STREAM_RAW_SENSORS: "SR0_RAW_SENS",
              mavlink.MAV_DATA_STREAM_EXTRA1: "SR0_EXTRA1", mavlink.MAV_DATA_STREAM_EXTRA2: "SR0_EXTRA2",
              mavlink.MAV_DATA_STREAM_EXTRA3: "SR0_EXTRA3"}


def finite(*xs: float) -> bool:
    return all(math.isfinite(x) for x in xs)


@dataclass
class Transfer:
    """A mission upload in progress."""

    count: int
    peer: tuple[int, int]
    items: list[MissionItem]
    next_seq: int = 0
    last_activity: float = 0.0
    last_request: float = 0.0


class GcsMavlink:
    def __init__(self, vehicle: Vehicle, telemetry: Telemetry,
                 send: Callable[[mavlink.MAVLink_message, int], None]):
        self.v = vehicle
        self.ap = vehicle.autopilot
        self.tm = telemetry
        self.send = send
        self.rejected = 0  # hostile or malformed messages refused
        self._reported: dict[str, int] = {}
        self.upload: Transfer | None = None
        self.ap.mission = [self._home_item()]
        self.handlers = {
            "HEARTBEAT": self._heartbeat, "MANUAL_CONTROL": self._manual_control,
            "RC_CHANNELS_OVERRIDE": self._rc_override, "COMMAND_LONG": self._command_long,
            "COMMAND_INT": self._command_int, "SET_MODE": self._set_mode,
            "SET_POSITION_TARGET_LOCAL_NED": self._target_local, "SET_POSITION_TARGET_GLOBAL_INT": self._target_global,
            "PARAM_REQUEST_LIST": self._param_list, "PARAM_REQUEST_READ": self._param_read,
            "PARAM_SET": self._param_set, "MISSION_COUNT": self._mission_count,
            "MISSION_ITEM_INT": self._mission_item, "MISSION_ITEM": self._mission_item,
            "MISSION_REQUEST_LIST": self._mission_request_list, "MISSION_REQUEST_INT": self._mission_request,
            "MISSION_REQUEST": self._mission_request, "MISSION_CLEAR_ALL": self._mission_clear,
            "MISSION_SET_CURRENT": self._mission_set_current, "MISSION_ACK": lambda m: None,
            "SET_GPS_GLOBAL_ORIGIN": self._set_origin, "REQUEST_DATA_STREAM": self._request_data_stream,
        }

    def report(self, what: str, exc: BaseException) -> None:
        """One line on stderr per kind of refusal (with the traceback the first time), then only the count."""
        key = f"{what.split(' from ')[0]}: {type(exc).__name__}"
        n = self._reported.get(key, 0) + 1
        self._reported[key] = n
        if n == 1:  # where it was refused, without Python's "Traceback" header: this is no crash
            where = "".join(traceback.format_tb(exc.__traceback__, limit=-3)).rstrip()
            print(f"vehicle_sim: {what}: {type(exc).__name__}: {exc} (further ones only counted)\n{where}",
                  file=sys.stderr, flush=True)

    @property
    def sysid(self) -> int:
        return int(self.v.p["SYSID_THISMAV"])

    def for_us(self, target_system: int) -> bool:
        return target_system in (0, self.sysid)

    def handle(self, msg: mavlink.MAVLink_message) -> None:
        handler = self.handlers.get(msg.get_type())
        if handler is None:
            return
        try:
            handler(msg)
        except HOSTILE_CONTENT as exc:  # contents the handler could not use: refused, counted, said once
            self.rejected += 1
            self.report(f"refused {msg.get_type()} from {msg.get_srcSystem()}/{msg.get_srcComponent()}", exc)

    def tick(self, now: float) -> None:
        """Mission transfer timeouts and re-requests, once per physics step."""
        up = self.upload
        if up is None:
            return
        if now - up.last_activity > MISSION_TIMEOUT:
            self.upload = None
            self.send(mavlink.MAVLink_mission_ack_message(up.peer[0], up.peer[1],
                                                          mavlink.MAV_MISSION_OPERATION_CANCELLED, 0), COMP_AUTOPILOT)
        elif now - up.last_request > MISSION_RETRY:
            self._request_item(up, now)

    def ack(self, msg, command: int, result: int, param2: int = 0) -> None:
        self.send(mavlink.MAVLink_command_ack_message(command, result, 0, param2, msg.get_srcSystem(),
                                                      msg.get_srcComponent()), COMP_AUTOPILOT)

    # ------------------------------------------------------------------ pilot and GCS presence
    def _from_gcs(self, msg) -> bool:
        return msg.get_srcSystem() == int(self.v.p["MAV_GCS_SYSID"])

    def _heartbeat(self, msg) -> None:
        if self._from_gcs(msg):
            self.ap.gcs_heartbeat(self.v.time)

    def _manual_control(self, msg) -> None:
        if not self._from_gcs(msg) or not self.for_us(msg.target):
            return
        x, y, z, r = (int(v) for v in (msg.x, msg.y, msg.z, msg.r))
        if not (-1000 <= x <= 1000 and -1000 <= y <= 1000 and -1000 <= z <= 1000 and -1000 <= r <= 1000):
            self.rejected += 1
            return
        self.ap.manual_control(self.v.time, x, y, min(max(z, 0), 1000), r)

    def _rc_override(self, msg) -> None:
        if not self._from_gcs(msg) or not self.for_us(msg.target_system):
            return
        chans = [msg.chan1_raw, msg.chan2_raw, msg.chan3_raw, msg.chan4_raw, msg.chan5_raw, msg.chan6_raw,
                 msg.chan7_raw, msg.chan8_raw]
        self.ap.rc_override(self.v.time, chans)

    # ------------------------------------------------------------------ commands
    def _set_mode(self, msg) -> None:
        if not self.for_us(msg.target_system):
            return
        if not msg.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            self.ack(msg, mavlink.MAVLINK_MSG_ID_SET_MODE, mavlink.MAV_RESULT_UNSUPPORTED)
            return
        ok, _ = self.ap.set_mode(int(msg.custom_mode))
        self.ack(msg, mavlink.MAVLINK_MSG_ID_SET_MODE, mavlink.MAV_RESULT_ACCEPTED if ok else mavlink.MAV_RESULT_FAILED)

    def _command_long(self, msg) -> None:
        if not self.for_us(msg.target_system) or msg.target_component not in (0, COMP_AUTOPILOT):
            return
        params = [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7]
        self.ack(msg, msg.command, self._run_command(msg, msg.command, params, None))

    def _command_int(self, msg) -> None:
        if not self.for_us(msg.target_system) or msg.target_component not in (0, COMP_AUTOPILOT):
            return
        params = [msg.param1, msg.param2, msg.param3, msg.param4, msg.x, msg.y, msg.z]
        self.ack(msg, msg.command, self._run_command(msg, msg.command, params, msg.frame))

    def _run_command(self, msg, cmd: int, p: list[float], frame: int | None) -> int:
        ap, R = self.ap, mavlink
        if cmd == R.MAV_CMD_COMPONENT_ARM_DISARM:
            if not finite(p[0], p[1]) or p[0] not in (0.0, 1.0):
                return R.MAV_RESULT_DENIED
            ok, _ = ap.arm(p[0] == 1.0, int(p[1]) == FORCE_ARM_MAGIC)
            return R.MAV_RESULT_ACCEPTED if ok else R.MAV_RESULT_FAILED
        if cmd == R.MAV_CMD_DO_SET_MODE:
            if not finite(p[0], p[1]):
                return R.MAV_RESULT_DENIED
            ok, _ = ap.set_mode(int(p[1]))
            return R.MAV_RESULT_ACCEPTED if ok else R.MAV_RESULT_FAILED
        if cmd == R.MAV_CMD_MISSION_START:
            if not ap.armed:
                return R.MAV_RESULT_FAILED
            ok, _ = ap.set_mode(MODES["AUTO"])
            return R.MAV_RESULT_ACCEPTED if ok else R.MAV_RESULT_FAILED
        if cmd == R.MAV_CMD_NAV_LOITER_UNLIM:
            ok, _ = ap.set_mode(MODES["POSHOLD"])
            return R.MAV_RESULT_ACCEPTED if ok else R.MAV_RESULT_FAILED
        if cmd == R.MAV_CMD_NAV_LAND:
            ok, _ = ap.set_mode(MODES["SURFACE"])
            return R.MAV_RESULT_ACCEPTED if ok else R.MAV_RESULT_FAILED
        if cmd == R.MAV_CMD_CONDITION_YAW:
            if not finite(p[0], p[2], p[3]) or not -360.0 <= p[0] <= 360.0:
                return R.MAV_RESULT_DENIED
            ap.condition_yaw(p[0], p[3] != 0.0, p[2])
            return R.MAV_RESULT_ACCEPTED
        if cmd == R.MAV_CMD_DO_CHANGE_SPEED:
            if not finite(p[1]) or not 0.0 < p[1] <= MAX_SPEED:
                return R.MAV_RESULT_DENIED
            ap.wp_speed = p[1]
            return R.MAV_RESULT_ACCEPTED
        if cmd == R.MAV_CMD_DO_REPOSITION:
            return self._reposition(p, frame)
        if cmd == R.MAV_CMD_SET_MESSAGE_INTERVAL:
            if not finite(p[0], p[1]):
                return R.MAV_RESULT_DENIED
            return R.MAV_RESULT_ACCEPTED if self.tm.set_interval(int(p[0]), p[1]) else R.MAV_RESULT_UNSUPPORTED
        if cmd == R.MAV_CMD_REQUEST_MESSAGE:
            return self._request_message(p[0]) if finite(p[0]) else R.MAV_RESULT_DENIED
        if cmd == R.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self.send(self.tm.autopilot_version(), COMP_AUTOPILOT)
            return R.MAV_RESULT_ACCEPTED
        if cmd == R.MAV_CMD_GET_HOME_POSITION:
            self.send(self.tm.origin_messages()[1], COMP_AUTOPILOT)
            return R.MAV_RESULT_ACCEPTED
        return R.MAV_RESULT_UNSUPPORTED

    def _request_message(self, msg_id: float) -> int:
        mid = int(msg_id)
        if mid in MSG_NAMES:
            self.send(self.tm.builders[MSG_NAMES[mid]](), COMP_AUTOPILOT)
        elif mid == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            self.send(self.tm.autopilot_version(), COMP_AUTOPILOT)
        elif mid == mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN:
            self.send(self.tm.origin_messages()[0], COMP_AUTOPILOT)
        elif mid == mavlink.MAVLINK_MSG_ID_HOME_POSITION:
            self.send(self.tm.origin_messages()[1], COMP_AUTOPILOT)
        else:
            return mavlink.MAV_RESULT_UNSUPPORTED
        return mavlink.MAV_RESULT_ACCEPTED

    def _reposition(self, p: list[float], frame: int | None) -> int:
        R = mavlink
        if frame is None or frame not in GLOBAL_FRAMES | REL_FRAMES:
            return R.MAV_RESULT_DENIED
        lat, lon, alt = p[4] / 1e7, p[5] / 1e7, p[6]
        if not finite(lat, lon, alt) or abs(lat) > 90 or abs(lon) > 180:
            return R.MAV_RESULT_DENIED
        if self.ap.mode != "GUIDED":
            if not (finite(p[1]) and int(p[1]) & R.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE):
                return R.MAV_RESULT_FAILED
            ok, _ = self.ap.set_mode(MODES["GUIDED"])
            if not ok:
                return R.MAV_RESULT_FAILED
        n, e = self.v.origin.to_ne(lat, lon)
        depth = self.v.origin.alt - alt if frame in GLOBAL_FRAMES else -alt
        if math.hypot(n, e) > MAX_TARGET_M or not 0.0 <= depth <= MAX_TARGET_M:
            return R.MAV_RESULT_DENIED
        yaw = math.radians(p[3]) if finite(p[3]) else None
        self.ap.guided_target(self.v.time, (n, e, depth), None, yaw, None)
        return R.MAV_RESULT_ACCEPTED

    # ------------------------------------------------------------------ guided targets
    def _target_local(self, msg) -> None:
        if not self.for_us(msg.target_system) or msg.coordinate_frame not in LOCAL_FRAMES:
            return
        mask, est = msg.type_mask, self.v.estimate
        use_pos, use_vel = not mask & 0b111, not mask & 0b111000
        use_yaw, use_rate = not mask & 1024, not mask & 2048
        used = [*((msg.x, msg.y, msg.z) if use_pos else ()), *((msg.vx, msg.vy, msg.vz) if use_vel else ()),
                *((msg.yaw,) if use_yaw else ()), *((msg.yaw_rate,) if use_rate else ())]
        if not finite(*used) or not (use_pos or use_vel or use_yaw or use_rate):
            self.rejected += 1
            return
        x, y, z, vx, vy, vz = msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz
        frame = msg.coordinate_frame
        if frame in (mavlink.MAV_FRAME_BODY_NED, mavlink.MAV_FRAME_BODY_OFFSET_NED, mavlink.MAV_FRAME_BODY_FRD):
            c, s = math.cos(est.psi), math.sin(est.psi)
            x, y = c * x - s * y, s * x + c * y
            vx, vy = c * vx - s * vy, s * vx + c * vy
        pos = vel = None
        if use_pos:
            if frame != mavlink.MAV_FRAME_LOCAL_NED:
                x, y, z = x + est.n, y + est.e, z + est.d
            pos = (x, y, max(z, 0.0))
            if math.hypot(x, y) > MAX_TARGET_M or z > MAX_TARGET_M:
                self.rejected += 1
                return
        if use_vel:
            if math.sqrt(vx * vx + vy * vy + vz * vz) > MAX_SPEED:
                self.rejected += 1
                return
            vel = (vx, vy, vz)
        self.ap.guided_target(self.v.time, pos, vel, msg.yaw if use_yaw else None,
                              msg.yaw_rate if use_rate else None)

    def _target_global(self, msg) -> None:
        if not self.for_us(msg.target_system) or msg.coordinate_frame not in GLOBAL_FRAMES | REL_FRAMES:
            return
        mask = msg.type_mask
        if mask & 0b111 or not finite(msg.alt):
            self.rejected += 1
            return
        depth = self.v.origin.alt - msg.alt if msg.coordinate_frame in GLOBAL_FRAMES else -msg.alt
        if not 0.0 <= depth <= MAX_TARGET_M:
            self.rejected += 1
            return
        if self.ap.mode == "ALT_HOLD":
            self.ap.depth_target(depth)
            return
        lat, lon = msg.lat_int / 1e7, msg.lon_int / 1e7
        if abs(lat) > 90 or abs(lon) > 180:
            self.rejected += 1
            return
        n, e = self.v.origin.to_ne(lat, lon)
        if math.hypot(n, e) > MAX_TARGET_M:
            self.rejected += 1
            return
        yaw = msg.yaw if not mask & 1024 and finite(msg.yaw) else None
        self.ap.guided_target(self.v.time, (n, e, depth), None, yaw, None)

    # ------------------------------------------------------------------ parameters
    def param_value(self, name: str, reply_name: str | None = None):
        p = self.v.p
        return mavlink.MAVLink_param_value_message((reply_name or name).encode(), p[name], p.mav_type(name), len(p),
                                                   p.index(name))

    def _param_list(self, msg) -> None:
        if not self.for_us(msg.target_system):
            return
        for name in self.v.p.names():
            self.send(self.param_value(name), COMP_AUTOPILOT)

    @staticmethod
    def _param_name(raw) -> str:
        if isinstance(raw, bytes):
            raw = raw.decode("utf-8")  # UnicodeError -> refused
        return raw.rstrip("\x00")

    def _param_read(self, msg) -> None:
        if not self.for_us(msg.target_system):
            return
        p = self.v.p
        if msg.param_index >= 0:
            name = p.name_at(msg.param_index)
            if name is not None:
                self.send(self.param_value(name), COMP_AUTOPILOT)
            return
        asked = self._param_name(msg.param_id)
        canon = Params.canonical(asked)
        if canon is not None:
            self.send(self.param_value(canon, asked.upper()), COMP_AUTOPILOT)

    def _param_set(self, msg) -> None:
        if not self.for_us(msg.target_system):
            return
        asked = self._param_name(msg.param_id)
        canon = Params.canonical(asked)
        if canon is None or not math.isfinite(msg.param_value):
            self.rejected += 1
            return
        if canon == "SIM_SPEEDUP":
            self.send(mavlink.MAVLink_statustext_message(SEV_WARNING, b"Param write denied (SIM_SPEEDUP)", 0, 0),
                      COMP_AUTOPILOT)
        else:
            try:
                self.v.p.set(canon, msg.param_value)
            except ParamError as exc:  # out of range: refused as ArduPilot refuses, the old value sent back
                self.rejected += 1
                self.send(mavlink.MAVLink_statustext_message(SEV_WARNING, f"Param write denied: {exc}"[:50].encode(),
                                                             0, 0), COMP_AUTOPILOT)
            else:
                self.v.apply_param(canon)
        self.send(self.param_value(canon, asked.upper()), COMP_AUTOPILOT)

    # ------------------------------------------------------------------ mission protocol
    def _home_item(self) -> MissionItem:
        o = self.v.origin
        return MissionItem(0, mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0,
                           int(round(o.lat * 1e7)), int(round(o.lon * 1e7)), o.alt)

    def _mission_count(self, msg) -> None:
        if not self.for_us(msg.target_system):
            return
        peer = (msg.get_srcSystem(), msg.get_srcComponent())
        if getattr(msg, "mission_type", 0) != 0:
            self.send(mavlink.MAVLink_mission_ack_message(*peer, mavlink.MAV_MISSION_UNSUPPORTED,
                                                          msg.mission_type), COMP_AUTOPILOT)
            return
        if msg.count == 0:
            self.ap.mission = [self._home_item()]
            self.send(mavlink.MAVLink_mission_ack_message(*peer, mavlink.MAV_MISSION_ACCEPTED, 0), COMP_AUTOPILOT)
            return
        if msg.count > 700:
            self.send(mavlink.MAVLink_mission_ack_message(*peer, mavlink.MAV_MISSION_NO_SPACE, 0), COMP_AUTOPILOT)
            return
        self.upload = Transfer(count=msg.count, peer=peer, items=[], last_activity=self.v.time)
        self._request_item(self.upload, self.v.time)

    def _request_item(self, up: Transfer, now: float) -> None:
        up.last_request = now
        self.send(mavlink.MAVLink_mission_request_message(up.peer[0], up.peer[1], up.next_seq, 0), COMP_AUTOPILOT)

    def _mission_item(self, msg) -> None:
        up = self.upload
        if not self.for_us(msg.target_system) or up is None:
            return
        peer = (msg.get_srcSystem(), msg.get_srcComponent())
        if msg.seq >= up.count:
            self.send(mavlink.MAVLink_mission_ack_message(*peer, mavlink.MAV_MISSION_INVALID_SEQUENCE, 0),
                      COMP_AUTOPILOT)
            return
        if msg.seq != up.next_seq:
            self._request_item(up, self.v.time)
            return
        if msg.get_type() == "MISSION_ITEM_INT":
            x, y = int(msg.x), int(msg.y)
        else:
            if not finite(msg.x, msg.y):
                raise ValueError("non-finite mission item")
            x, y = int(round(msg.x * 1e7)), int(round(msg.y * 1e7))
        if not finite(msg.z, msg.param1, msg.param2) or abs(x) > 900_000_000 or abs(y) > 1_800_000_000:
            self.send(mavlink.MAVLink_mission_ack_message(*peer, mavlink.MAV_MISSION_INVALID, 0), COMP_AUTOPILOT)
            self.upload = None
            return
        if msg.command == mavlink.MAV_CMD_NAV_WAYPOINT and msg.seq > 0 and msg.frame not in GLOBAL_FRAMES | REL_FRAMES:
            self.send(mavlink.MAVLink_mission_ack_message(*peer, mavlink.MAV_MISSION_UNSUPPORTED_FRAME, 0),
                      COMP_AUTOPILOT)
            self.upload = None
            return
        up.items.append(MissionItem(msg.seq, msg.frame, msg.command, msg.current, msg.autocontinue, msg.param1,
                                    msg.param2, msg.param3, msg.param4, x, y, msg.z))
        up.next_seq += 1
        up.last_activity = self.v.time
        if up.next_seq == up.count:
            up.items[0] = self._home_item()
            self.ap.mission = up.items
            self.ap.mission_seq = 1 if len(up.items) > 1 else 0
            self.upload = None
            self.send(mavlink.MAVLink_mission_ack_message(*peer, mavlink.MAV_MISSION_ACCEPTED, 0), COMP_AUTOPILOT)
            self.send(mavlink.MAVLink_statustext_message(SEV_INFO, f"Flight plan received: {up.count} items"
                                                         .encode(), 0, 0), COMP_AUTOPILOT)
        else:
            self._request_item(up, self.v.time)

    def _mission_request_list(self, msg) -> None:
        if not self.for_us(msg.target_system):
            return
        mtype = getattr(msg, "mission_type", 0)
        count = len(self.ap.mission) if mtype == 0 else 0
        self.send(mavlink.MAVLink_mission_count_message(msg.get_srcSystem(), msg.get_srcComponent(), count, mtype),
                  COMP_AUTOPILOT)

    def _mission_request(self, msg) -> None:
        if not self.for_us(msg.target_system):
            return
        peer = (msg.get_srcSystem(), msg.get_srcComponent())
        if not 0 <= msg.seq < len(self.ap.mission):
            self.send(mavlink.MAVLink_mission_ack_message(*peer, mavlink.MAV_MISSION_INVALID_SEQUENCE, 0),
                      COMP_AUTOPILOT)
            return
        it = self.ap.mission[msg.seq]
        current = 1 if it.seq == self.ap.mission_seq else 0
        if msg.get_type() == "MISSION_REQUEST_INT":
            out = mavlink.MAVLink_mission_item_int_message(*peer, it.seq, it.frame, it.command, current,
                                                           it.autocontinue, it.param1, it.param2, it.param3,
                                                           it.param4, it.x, it.y, it.z, 0)
        else:
            out = mavlink.MAVLink_mission_item_message(*peer, it.seq, it.frame, it.command, current,
                                                       it.autocontinue, it.param1, it.param2, it.param3, it.param4,
                                                       it.x / 1e7, it.y / 1e7, it.z, 0)
        self.send(out, COMP_AUTOPILOT)

    def _mission_clear(self, msg) -> None:
        if not self.for_us(msg.target_system):
            return
        self.ap.mission = [self._home_item()]
        self.ap.mission_seq = 0
        self.send(mavlink.MAVLink_mission_ack_message(msg.get_srcSystem(), msg.get_srcComponent(),
                                                      mavlink.MAV_MISSION_ACCEPTED, 0), COMP_AUTOPILOT)

    def _mission_set_current(self, msg) -> None:
        if not self.for_us(msg.target_system) or not 0 <= msg.seq < len(self.ap.mission):
            return
        self.ap.mission_seq = msg.seq
        self.send(self.tm.mission_current(), COMP_AUTOPILOT)

    # ------------------------------------------------------------------ datum and legacy streams
    def _set_origin(self, msg) -> None:
        if not self.for_us(msg.target_system):
            return
        lat, lon, alt = msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1000.0
        if abs(lat) > 90 or abs(lon) > 180 or abs(alt) > MAX_ALT_M:
            self.rejected += 1
            return
        dn, de = self.v.origin.to_ne(lat, lon)
        if math.hypot(dn, de) > MAX_ORIGIN_SHIFT_M:
            self.rejected += 1
            self.send(mavlink.MAVLink_statustext_message(SEV_WARNING, b"EKF origin refused: too far from the vehicle",
                                                         0, 0), COMP_AUTOPILOT)
            return
        self.v.shift_origin(lat, lon, alt)
        for out in self.tm.origin_messages():
            self.send(out, COMP_AUTOPILOT)
        self.send(mavlink.MAVLink_statustext_message(SEV_WARNING, b"EKF origin moved", 0, 0), COMP_AUTOPILOT)

    def _request_data_stream(self, msg) -> None:
        if not self.for_us(msg.target_system) or msg.req_message_rate > 50:
            return
        rate = float(msg.req_message_rate) if msg.start_stop else 0.0
        names = STREAM_IDS.values() if msg.req_stream_id == mavlink.MAV_DATA_STREAM_ALL else \
            [STREAM_IDS[msg.req_stream_id]] if msg.req_stream_id in STREAM_IDS else []
        for name in names:
            self.v.p.set(name, rate)
