"""What the vehicle does with what it hears: ArduSub's GCS_MAVLink_Sub, for the subset docs/simulator.md lists.

Pilot input (MANUAL_CONTROL, RC_CHANNELS_OVERRIDE) only from the GCS sysid (MAV_GCS_SYSID); commands and mode
changes addressed to another system are ignored without an answer, as ArduPilot does; every COMMAND_LONG /
COMMAND_INT addressed to us gets a COMMAND_ACK (UNSUPPORTED for what we do not implement), and the acknowledgement
goes only to the link the command came on, as ArduPilot answers on the requesting channel. So do the answers to
parameter reads, mission transfers, message requests and MAVFTP (which murk refuses at once with a NAK, so a ground
station falls back to the PARAM protocol without waiting); status texts, telemetry and the PARAM_VALUE of a
parameter that was set go to every link.

Guided targets are taken as ArduSub takes them (GCS_MAVLink_Sub.cpp, mode_guided.cpp): any target whose fields are
finite and whose position is representable (a latitude within +-90, a longitude within +-180 degrees, as
check_latlng wants) and lies inside the fence when FENCE_ENABLE is set; a target ArduSub would drop is dropped
silently (SET_POSITION_TARGET_* have no acknowledgement), and one with non-finite fields is refused and counted.
The lockstep step command (MAV_CMD_USER_1) is handled by the server, which owns time.
"""

from __future__ import annotations

import math
import struct
import sys
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from .autopilot import FORCE_ARM_MAGIC, MODES, SEV_INFO, SEV_WARNING, MissionItem, YawTarget
from .params import ParamError, Params
from .telemetry import COMP_AUTOPILOT, MSG_NAMES, Telemetry
from .vehicle import Vehicle

if TYPE_CHECKING:
    from .mavlink_server import Peer  # the link a message came on: an opaque token here, passed back to `send`

MISSION_TIMEOUT = 8.0  # s of silence that cancels a mission transfer
MISSION_RETRY = 1.0  # s between re-requests of a missing item
MAX_ORIGIN_SHIFT_M = 50_000.0  # the flat-earth frame holds to a few km; a datum this far off is refused
MAX_ALT_M = 10_000.0  # |altitude| of an origin, m AMSL
HOSTILE_CONTENT = (ValueError, TypeError, ArithmeticError, IndexError, KeyError, UnicodeError, struct.error)
LAT_E7, LON_E7 = 900_000_000, 1_800_000_000  # check_latlng's bounds, degE7
GLOBAL_FRAMES = {mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_INT}
REL_FRAMES = {mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
TERRAIN_FRAMES = {mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT, mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT}
LOCAL_FRAMES = {mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_LOCAL_OFFSET_NED, mavlink.MAV_FRAME_BODY_NED,
                mavlink.MAV_FRAME_BODY_OFFSET_NED, mavlink.MAV_FRAME_BODY_FRD}
BODY_FRAMES = {mavlink.MAV_FRAME_BODY_NED, mavlink.MAV_FRAME_BODY_OFFSET_NED, mavlink.MAV_FRAME_BODY_FRD}
POS_IGNORE, VEL_IGNORE, ACC_IGNORE = 0b111, 0b111 << 3, 0b111 << 6  # MAVLINK_SET_POS_TYPE_MASK_*_IGNORE
Z_IGNORE = mavlink.POSITION_TARGET_TYPEMASK_Z_IGNORE
YAW_IGNORE = mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE
YAW_RATE_IGNORE = mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
SPEED_TYPE_AIRSPEED, SPEED_TYPE_GROUNDSPEED = 0, 1
UINT8_MAX, UINT32_MAX = 2 ** 8 - 1, 2 ** 32 - 1  # MAV_CMD_DO_SET_MODE's base mode and custom mode, as ArduPilot casts
STREAM_IDS = {mavlink.MAV_DATA_STREAM_EXTENDED_STATUS: "SR0_EXT_STAT", mavlink.MAV_DATA_STREAM_POSITION: "SR0_POSITION",
              mavlink.MAV_DATA_STREAM_RC_CHANNELS: "SR0_RC_CHAN", mavlink.MAV_DATA_STREAM_RAW_SENSORS: "SR0_RAW_SENS",
              mavlink.MAV_DATA_STREAM_EXTRA1: "SR0_EXTRA1", mavlink.MAV_DATA_STREAM_EXTRA2: "SR0_EXTRA2",
              mavlink.MAV_DATA_STREAM_EXTRA3: "SR0_EXTRA3"}
# MAVFTP (FILE_TRANSFER_PROTOCOL payload): opcodes and the NAK's error codes
FTP_TERMINATE_SESSION, FTP_RESET_SESSIONS, FTP_ACK, FTP_NAK = 1, 2, 128, 129
FTP_ERR_FILE_NOT_FOUND = 10
FTP_HEADER = struct.Struct("<HBBBBBBI")  # seq, session, opcode, size, req_opcode, burst_complete, padding, offset


def finite(*xs: float) -> bool:
    return all(math.isfinite(x) for x in xs)


def latlng_ok(lat_e7: int, lon_e7: int) -> bool:
    """ArduPilot's check_latlng on degE7 integers."""
    return abs(lat_e7) <= LAT_E7 and abs(lon_e7) <= LON_E7


@dataclass
class Transfer:
    """A mission upload in progress, answered on the link it came from."""

    count: int
    peer: tuple[int, int]
    items: list[MissionItem]
    route: Peer | None = None
    next_seq: int = 0
    last_activity: float = 0.0
    last_request: float = 0.0


class GcsMavlink:
    def __init__(self, vehicle: Vehicle, telemetry: Telemetry, send: Callable[..., None]):
        """`send(msg, comp, always=False, to=None)`: `to` the link to answer on (a Peer), None for every link."""
        self.v = vehicle
        self.ap = vehicle.autopilot
        self.tm = telemetry
        self.send = send
        self.rejected = 0  # hostile or malformed messages refused
        self._reported: dict[str, int] = {}
        self._route: Peer | None = None  # the link the message being handled came on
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
            "FILE_TRANSFER_PROTOCOL": self._ftp,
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
        return int(self.v.p["MAV_SYSID"])

    def for_us(self, target_system: int) -> bool:
        return target_system in (0, self.sysid)

    def handle(self, msg: mavlink.MAVLink_message, route: Peer | None = None) -> None:
        """Act on one message; `route` is the link it came on (answers go back there only)."""
        handler = self.handlers.get(msg.get_type())
        if handler is None:
            return
        self._route = route
        try:
            handler(msg)
        except HOSTILE_CONTENT as exc:  # contents the handler could not use: refused, counted, said once
            self.rejected += 1
            self.report(f"refused {msg.get_type()} from {msg.get_srcSystem()}/{msg.get_srcComponent()}", exc)
        finally:
            self._route = None

    def reply(self, msg: mavlink.MAVLink_message, route: Peer | None = None) -> None:
        """Send an answer to the link the current message came on (or to `route`)."""
        self.send(msg, COMP_AUTOPILOT, to=route if route is not None else self._route)

    def broadcast(self, msg: mavlink.MAVLink_message) -> None:
        self.send(msg, COMP_AUTOPILOT)

    def tick(self, now: float) -> None:
        """Mission transfer timeouts and re-requests, once per physics step."""
        up = self.upload
        if up is None:
            return
        if now - up.last_activity > MISSION_TIMEOUT:
            self.upload = None
            self.reply(mavlink.MAVLink_mission_ack_message(up.peer[0], up.peer[1],
                                                           mavlink.MAV_MISSION_OPERATION_CANCELLED, 0), up.route)
        elif now - up.last_request > MISSION_RETRY:
            self._request_item(up, now)

    def ack(self, msg, command: int, result: int, param2: int = 0) -> None:
        self.reply(mavlink.MAVLink_command_ack_message(command, result, 0, param2, msg.get_srcSystem(),
                                                       msg.get_srcComponent()))

    # ------------------------------------------------------------------ pilot and GCS presence
    def _from_gcs(self, msg) -> bool:
        return msg.get_srcSystem() == int(self.v.p["MAV_GCS_SYSID"])

    def _heartbeat(self, msg) -> None:
        if self._from_gcs(msg):
            self.ap.gcs_heartbeat(self.v.time)

    def _manual_control(self, msg) -> None:
        if not self._from_gcs(msg) or msg.target != self.sysid:  # ArduSub: only control aimed at us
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
    def _set_mode_common(self, base_mode: int, custom_mode: int) -> int:
        """GCS_MAVLINK::_set_mode_common, for SET_MODE and MAV_CMD_DO_SET_MODE: only a custom mode is taken
        (ACCEPTED, or FAILED when the vehicle refuses the mode); without MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, DENIED."""
        if not base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return mavlink.MAV_RESULT_DENIED
        ok, _ = self.ap.set_mode(custom_mode)
        return mavlink.MAV_RESULT_ACCEPTED if ok else mavlink.MAV_RESULT_FAILED

    def _set_mode(self, msg) -> None:
        """SET_MODE: ArduPilot no longer answers it (the COMMAND_ACK "of command 11" was removed as a wrong use of
        the message); SIM_SET_MODE_ACK 1 sends it, as older firmware did."""
        if not self.for_us(msg.target_system):
            return
        result = self._set_mode_common(int(msg.base_mode), int(msg.custom_mode))
        if self.v.p["SIM_SET_MODE_ACK"]:
            self.ack(msg, mavlink.MAVLINK_MSG_ID_SET_MODE, result)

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
        if cmd == R.MAV_CMD_DO_SET_MODE:  # param1 the base mode (uint8), param2 the custom mode (uint32)
            if not finite(p[0], p[1]) or not 0 <= p[0] <= UINT8_MAX or not 0 <= p[1] <= UINT32_MAX:
                return R.MAV_RESULT_DENIED
            return self._set_mode_common(int(p[0]), int(p[1]))
        if cmd == R.MAV_CMD_MISSION_START:
            if p[0] != 0.0 or p[1] != 0.0:  # first/last item are not supported
                return R.MAV_RESULT_DENIED
            ok = ap.armed and ap.set_mode(MODES["AUTO"])[0]
            return R.MAV_RESULT_ACCEPTED if ok else R.MAV_RESULT_FAILED
        if cmd == R.MAV_CMD_NAV_LOITER_UNLIM:
            ok, _ = ap.set_mode(MODES["POSHOLD"])
            return R.MAV_RESULT_ACCEPTED if ok else R.MAV_RESULT_FAILED
        if cmd == R.MAV_CMD_NAV_LAND:
            ok, _ = ap.set_mode(MODES["SURFACE"])
            return R.MAV_RESULT_ACCEPTED if ok else R.MAV_RESULT_FAILED
        if cmd == R.MAV_CMD_CONDITION_YAW:
            # param1 angle 0..360 deg, param2 rate deg/s, param3 direction -1 ccw / +1 cw, param4 1 relative 0 absolute
            if not finite(*p[:4]) or not 0.0 <= p[0] <= 360.0 or p[3] not in (0.0, 1.0):
                return R.MAV_RESULT_DENIED
            ap.condition_yaw(p[0], p[1], int(p[2]), p[3] == 1.0)
            return R.MAV_RESULT_ACCEPTED
        if cmd == R.MAV_CMD_DO_CHANGE_SPEED:
            if not finite(p[0], p[1]) or not p[1] > 0.0:
                return R.MAV_RESULT_DENIED
            if int(p[0]) not in (SPEED_TYPE_AIRSPEED, SPEED_TYPE_GROUNDSPEED):  # climb / descent speeds: denied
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
            self.reply(self.tm.autopilot_version())
            return R.MAV_RESULT_ACCEPTED
        if cmd == R.MAV_CMD_GET_HOME_POSITION:
            if not self.v.origin_known:  # ArduPilot: no home yet
                return R.MAV_RESULT_FAILED
            self.reply(self.tm.origin_messages()[1])
            return R.MAV_RESULT_ACCEPTED
        return R.MAV_RESULT_UNSUPPORTED

    def _request_message(self, msg_id: float) -> int:
        """MAV_CMD_REQUEST_MESSAGE. As ArduPilot, a message the vehicle cannot send yet (the EKF origin, home,
        LOCAL_POSITION_NED before there is an origin) is accepted and not sent."""
        mid = int(msg_id)
        if mid in MSG_NAMES:
            out = self.tm.builders[MSG_NAMES[mid]]()
        elif mid == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            out = self.tm.autopilot_version()
        elif mid in (mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN, mavlink.MAVLINK_MSG_ID_HOME_POSITION):
            datum = self.tm.origin_messages() if self.v.origin_known else [None, None]
            out = datum[0] if mid == mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN else datum[1]
        else:
            return mavlink.MAV_RESULT_UNSUPPORTED
        if out is not None:
            self.reply(out)
        return mavlink.MAV_RESULT_ACCEPTED

    def location_depth(self, frame: int, alt: float) -> float | None:
        """Depth (m) of a global target's altitude in its frame: AMSL, relative to home (the origin at the surface)
        or above the floor (the DVL's range, ArduSub's terrain frame); None where it cannot be had."""
        if frame in GLOBAL_FRAMES:
            return self.v.origin.alt - alt
        if frame in REL_FRAMES:
            return -alt
        if frame in TERRAIN_FRAMES:
            rng = self.v.estimate.rangefinder(self.v.time)
            return None if rng is None else self.v.estimate.d + rng - alt
        return None

    def _reposition(self, p: list[float], frame: int | None) -> int:
        """handle_command_int_do_reposition: DENIED unless GUIDED or the change-mode flag; DENIED for an unusable
        location; FAILED where the destination is refused (the fence) or the mode cannot change."""
        R, ap = mavlink, self.ap
        change_mode = finite(p[1]) and int(p[1]) & R.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
        if ap.mode != "GUIDED" and not change_mode:
            return R.MAV_RESULT_DENIED
        if frame is None or not latlng_ok(int(p[4]), int(p[5])) or not finite(p[6]):
            return R.MAV_RESULT_DENIED
        if int(p[4]) == 0 and int(p[5]) == 0:  # Location::sanitize would replace it: not a location
            return R.MAV_RESULT_DENIED
        depth = self.location_depth(frame, p[6])
        if depth is None:
            return R.MAV_RESULT_DENIED if frame not in TERRAIN_FRAMES else R.MAV_RESULT_FAILED
        n, e = self.v.origin.to_ne(int(p[4]) / 1e7, int(p[5]) / 1e7)
        target = (n, e, max(depth, 0.0))
        if not ap.within_fence(target):
            return R.MAV_RESULT_FAILED
        if ap.mode != "GUIDED" and not ap.set_mode(MODES["GUIDED"])[0]:
            return R.MAV_RESULT_FAILED
        ok = ap.guided_position(self.v.time, target)
        return R.MAV_RESULT_ACCEPTED if ok else R.MAV_RESULT_FAILED

    # ------------------------------------------------------------------ guided targets
    def _yaw_state(self, mask: int, yaw: float, yaw_rate: float, relative: bool) -> YawTarget:
        """guided_set_yaw_state: a heading (optionally slewed at the rate), a rate, or hold."""
        use_yaw, use_rate = not mask & YAW_IGNORE, not mask & YAW_RATE_IGNORE
        if use_yaw:
            heading = (self.v.estimate.psi + yaw) if relative else yaw
            return YawTarget("heading", heading=math.atan2(math.sin(heading), math.cos(heading)),
                             slew=abs(yaw_rate) if use_rate and yaw_rate != 0 else None, commanded=True)
        if use_rate:
            return YawTarget("rate", rate=yaw_rate, commanded=True)
        return YawTarget("hold")

    def _target_local(self, msg) -> None:
        if not self.for_us(msg.target_system) or self.ap.mode != "GUIDED" or msg.coordinate_frame not in LOCAL_FRAMES:
            return
        mask, est, frame = msg.type_mask, self.v.estimate, msg.coordinate_frame
        use_pos, use_vel, use_acc = not mask & POS_IGNORE, not mask & VEL_IGNORE, not mask & ACC_IGNORE
        used = [*((msg.x, msg.y, msg.z) if use_pos else ()), *((msg.vx, msg.vy, msg.vz) if use_vel else ()),
                *((msg.afx, msg.afy, msg.afz) if use_acc else ()),
                *((msg.yaw,) if not mask & YAW_IGNORE else ()),
                *((msg.yaw_rate,) if not mask & YAW_RATE_IGNORE else ())]
        if not finite(*used):
            self.rejected += 1
            return
        c, s = (math.cos(est.psi), math.sin(est.psi)) if frame in BODY_FRAMES else (1.0, 0.0)
        x, y = c * msg.x - s * msg.y, s * msg.x + c * msg.y
        pos = (x, y, msg.z)
        if frame != mavlink.MAV_FRAME_LOCAL_NED:
            pos = (x + est.n, y + est.e, msg.z + est.d)
        vel = (c * msg.vx - s * msg.vy, s * msg.vx + c * msg.vy, msg.vz)
        acc = (c * msg.afx - s * msg.afy, s * msg.afx + c * msg.afy, msg.afz)
        yaw = self._yaw_state(mask, msg.yaw, msg.yaw_rate, frame == mavlink.MAV_FRAME_BODY_OFFSET_NED)
        now = self.v.time
        if use_pos and use_vel and not use_acc:
            self.ap.guided_posvelaccel(now, pos, vel, yaw=yaw)
        elif not use_pos and use_vel and not use_acc:
            self.ap.guided_velocity(now, vel, yaw=yaw)
        elif use_pos and not use_vel and not use_acc:
            self.ap.guided_position(now, pos, yaw=yaw)
        elif use_pos and use_vel and use_acc:
            self.ap.guided_posvelaccel(now, pos, vel, acc, yaw=yaw)

    def _target_global(self, msg) -> None:
        ap = self.ap
        if not self.for_us(msg.target_system) or ap.mode not in ("GUIDED", "ALT_HOLD"):
            return
        mask = msg.type_mask
        if ap.mode == "ALT_HOLD":
            if not mask & Z_IGNORE:  # depth only, the altitude taken as above the origin whatever the frame
                if not finite(msg.alt):
                    self.rejected += 1
                    return
                ap.depth_target(-msg.alt)
            return
        use_pos, use_vel, use_acc = not mask & POS_IGNORE, not mask & VEL_IGNORE, not mask & ACC_IGNORE
        if not finite(*((msg.alt,) if use_pos else ()), *((msg.vx, msg.vy, msg.vz) if use_vel else ())):
            self.rejected += 1
            return
        pos = None
        if use_pos:
            if not latlng_ok(msg.lat_int, msg.lon_int):
                return
            depth = self.location_depth(msg.coordinate_frame, msg.alt)
            if depth is None:  # unknown frame, or no range to the floor for a terrain altitude
                return
            n, e = self.v.origin.to_ne(msg.lat_int / 1e7, msg.lon_int / 1e7)
            pos = (n, e, max(depth, 0.0))
        vel = (msg.vx, msg.vy, msg.vz)
        now = self.v.time
        if use_pos and use_vel and not use_acc:
            ap.guided_posvelaccel(now, pos, vel)
        elif not use_pos and use_vel and not use_acc:
            ap.guided_velocity(now, vel)
        elif use_pos and not use_vel and not use_acc:
            ap.guided_position(now, pos)

    # ------------------------------------------------------------------ MAVFTP
    def _ftp(self, msg) -> None:
        """Refuse every MAVFTP request at once (a NAK, "file not found"; session resets are acknowledged), so a
        ground station that tries parameters over FTP falls back to the PARAM protocol without a timeout."""
        if msg.target_system not in (0, self.sysid) or msg.target_component not in (0, COMP_AUTOPILOT):
            return
        payload = bytes(msg.payload)
        seq, session, opcode, _size, _req, _burst, _pad, offset = FTP_HEADER.unpack_from(payload.ljust(12, b"\0"))
        if opcode in (FTP_TERMINATE_SESSION, FTP_RESET_SESSIONS):
            head, data = FTP_HEADER.pack((seq + 1) & 0xFFFF, session, FTP_ACK, 0, opcode, 0, 0, offset), b""
        else:
            head = FTP_HEADER.pack((seq + 1) & 0xFFFF, session, FTP_NAK, 1, opcode, 0, 0, offset)
            data = bytes([FTP_ERR_FILE_NOT_FOUND])
        self.reply(mavlink.MAVLink_file_transfer_protocol_message(0, msg.get_srcSystem(), msg.get_srcComponent(),
                                                                  list((head + data).ljust(251, b"\0"))))

    # ------------------------------------------------------------------ parameters
    def param_value(self, name: str, reply_name: str | None = None):
        """PARAM_VALUE of canonical `name`, as `reply_name` (an old alias, in its units) when asked that way."""
        p = self.v.p
        value = p.value_as(reply_name) if reply_name else p[name]
        return mavlink.MAVLink_param_value_message((reply_name or name).encode(), value, p.mav_type(name), len(p),
                                                   p.index(name))

    def _param_list(self, msg) -> None:
        if not self.for_us(msg.target_system):
            return
        for name in self.v.p.names():
            self.reply(self.param_value(name))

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
                self.reply(self.param_value(name))
            return
        asked = self._param_name(msg.param_id)
        canon = Params.canonical(asked)
        if canon is not None:
            self.reply(self.param_value(canon, asked.upper()))

    def _param_set(self, msg) -> None:
        if not self.for_us(msg.target_system):
            return
        asked = self._param_name(msg.param_id)
        canon = Params.canonical(asked)
        if canon is None or not math.isfinite(msg.param_value):
            self.rejected += 1
            return
        if canon == "SIM_SPEEDUP":
            self.broadcast(mavlink.MAVLink_statustext_message(SEV_WARNING, b"Param write denied (SIM_SPEEDUP)", 0, 0))
        else:
            try:
                self.v.p.set(asked, msg.param_value)  # an old alias in its own units
            except ParamError as exc:  # out of range: refused as ArduPilot refuses, the old value sent back
                self.rejected += 1
                self.broadcast(mavlink.MAVLink_statustext_message(
                    SEV_WARNING, f"Param write denied: {exc}"[:50].encode(), 0, 0))
            else:
                self.v.apply_param(canon)
        self.broadcast(self.param_value(canon, asked.upper()))  # a set value is told to every link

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
            self.reply(mavlink.MAVLink_mission_ack_message(*peer, mavlink.MAV_MISSION_UNSUPPORTED, msg.mission_type))
            return
        if msg.count == 0:
            self.ap.mission = [self._home_item()]
            self.reply(mavlink.MAVLink_mission_ack_message(*peer, mavlink.MAV_MISSION_ACCEPTED, 0))
            return
        capacity = int(self.v.p["SIM_MIS_MAX"])
        if msg.count > capacity:  # as ArduPilot's MissionItemProtocol: refused, the stored mission untouched
            self.reply(mavlink.MAVLink_mission_ack_message(*peer, mavlink.MAV_MISSION_NO_SPACE, 0))
            self.broadcast(mavlink.MAVLink_statustext_message(SEV_WARNING, f"Only {capacity} items are supported"
                                                              .encode(), 0, 0))
            return
        self.upload = Transfer(count=msg.count, peer=peer, items=[], route=self._route, last_activity=self.v.time)
        self._request_item(self.upload, self.v.time)

    def _request_item(self, up: Transfer, now: float) -> None:
        up.last_request = now
        self.reply(mavlink.MAVLink_mission_request_message(up.peer[0], up.peer[1], up.next_seq, 0), up.route)

    def _mission_item(self, msg) -> None:
        up = self.upload
        if not self.for_us(msg.target_system) or up is None:
            return
        peer = (msg.get_srcSystem(), msg.get_srcComponent())
        if msg.seq >= up.count:
            self.reply(mavlink.MAVLink_mission_ack_message(*peer, mavlink.MAV_MISSION_INVALID_SEQUENCE, 0))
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
            self.reply(mavlink.MAVLink_mission_ack_message(*peer, mavlink.MAV_MISSION_INVALID, 0))
            self.upload = None
            return
        if msg.command == mavlink.MAV_CMD_NAV_WAYPOINT and msg.seq > 0 and msg.frame not in GLOBAL_FRAMES | REL_FRAMES:
            self.reply(mavlink.MAVLink_mission_ack_message(*peer, mavlink.MAV_MISSION_UNSUPPORTED_FRAME, 0))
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
            self.reply(mavlink.MAVLink_mission_ack_message(*peer, mavlink.MAV_MISSION_ACCEPTED, 0))
            self.broadcast(mavlink.MAVLink_statustext_message(SEV_INFO, f"Flight plan received: {up.count} items"
                                                              .encode(), 0, 0))
        else:
            self._request_item(up, self.v.time)

    def _mission_request_list(self, msg) -> None:
        if not self.for_us(msg.target_system):
            return
        mtype = getattr(msg, "mission_type", 0)
        count = len(self.ap.mission) if mtype == 0 else 0
        self.reply(mavlink.MAVLink_mission_count_message(msg.get_srcSystem(), msg.get_srcComponent(), count, mtype))

    def _mission_request(self, msg) -> None:
        if not self.for_us(msg.target_system):
            return
        peer = (msg.get_srcSystem(), msg.get_srcComponent())
        if not 0 <= msg.seq < len(self.ap.mission):
            self.reply(mavlink.MAVLink_mission_ack_message(*peer, mavlink.MAV_MISSION_INVALID_SEQUENCE, 0))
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
        self.reply(out)

    def _mission_clear(self, msg) -> None:
        if not self.for_us(msg.target_system):
            return
        self.ap.mission = [self._home_item()]
        self.ap.mission_seq = 0
        self.reply(mavlink.MAVLink_mission_ack_message(msg.get_srcSystem(), msg.get_srcComponent(),
                                                       mavlink.MAV_MISSION_ACCEPTED, 0))

    def _mission_set_current(self, msg) -> None:
        if not self.for_us(msg.target_system) or not 0 <= msg.seq < len(self.ap.mission):
            return
        self.ap.mission_seq = msg.seq
        self.broadcast(self.tm.mission_current())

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
            self.broadcast(mavlink.MAVLink_statustext_message(
                SEV_WARNING, b"EKF origin refused: too far from the vehicle", 0, 0))
            return
        self.v.shift_origin(lat, lon, alt)
        for out in self.tm.origin_messages():
            self.broadcast(out)
        self.broadcast(mavlink.MAVLink_statustext_message(SEV_WARNING, b"EKF origin moved", 0, 0))

    def _request_data_stream(self, msg) -> None:
        if not self.for_us(msg.target_system) or msg.req_message_rate > 50:
            return
        rate = float(msg.req_message_rate) if msg.start_stop else 0.0
        names = STREAM_IDS.values() if msg.req_stream_id == mavlink.MAV_DATA_STREAM_ALL else \
            [STREAM_IDS[msg.req_stream_id]] if msg.req_stream_id in STREAM_IDS else []
        for name in names:
            self.v.p.set(name, rate)
