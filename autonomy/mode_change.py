"""Whose mode change it is: a mode murk did not ask for, decided in one place.

The executor knows which mode it set (`expected`); when the vehicle's heartbeat shows another, `whose()` says
whose the change was, by these rules, in this order:

1. **The end of murk's own surfacing**: SURFACE -> ALT_HOLD while murk had set SURFACE. ArduSub hands over to
   ALT_HOLD by itself at the surface (mode_surface.cpp): no change at all, decided first.
2. **The vehicle's own**: its HEARTBEAT's system_status is CRITICAL or worse (ArduSub's any_failsafe_triggered():
   pilot input, battery, GCS, EKF), or the change follows a STATUSTEXT of the vehicle's of severity WARNING or worse
   within VEHICLE_TEXT_S (a leak, which ArduSub does not count among its failsafes, says "Leak Detected" before it
   surfaces), whatever the mode. The change lies between the last heartbeat that showed the old mode and the first
   that showed the new one (ArduSub heartbeats at 1 Hz): a text counts from VEHICLE_TEXT_S before the former. murk
   logs it, stops commanding, lets it complete and ends safe (the safe stop).
3. **An operator's**, when one is evidently there: the relayed ground station (`--gcs-udp` with
   `--gcs-udp-commands`) asked for that mode (SET_MODE or MAV_CMD_DO_SET_MODE) within OPERATOR_RECENT_S before the
   change, or another station with the vehicle's GCS sysid (SYSID_MYGCS, which is murk's own: ArduSub takes sticks
   and heartbeats only from it), from another component than murk's, was heard within OPERATOR_RECENT_S of the change
   (QGroundControl, 255/190, heartbeats at 1 Hz and streams MANUAL_CONTROL with a joystick; the link's
   `stats.last_heard`). The policy is `safety.pilot_override.action` (yield by default for a mode change): a
   hand-over, murk stops and sends nothing more.
4. Otherwise **a stranger's**: a `stranger_change` event and `safety.strangers.action` (abort: the safe stop).

The vehicle's own wins over an operator's: a failsafe acting while an operator is connected still ends safe.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from .lease import acting_failsafes

SURFACE_COMPLETE_MODE = "ALT_HOLD"  # ArduSub's SURFACE hands over to it at the surface (mode_surface.cpp)
VEHICLE_TEXT_S = 1.0  # vehicle s: a WARNING-or-worse text this long before a change makes it the vehicle's own
OPERATOR_RECENT_S = 3.0  # vehicle s: an operator heard (or a relayed request) this long before a change is there
CRITICAL_STATES = (mavlink.MAV_STATE_CRITICAL, mavlink.MAV_STATE_EMERGENCY, mavlink.MAV_STATE_POWEROFF,
                   mavlink.MAV_STATE_FLIGHT_TERMINATION)  # MAV_STATE CRITICAL "or worse"
DEFAULT_GCS_TIMEOUT_S = 5.0  # ArduSub's FS_GCS_TIMEOUT default, where the vehicle did not say

SURFACED, VEHICLE, OPERATOR, STRANGER = "surface_complete", "vehicle", "operator", "stranger"


@dataclass(frozen=True)
class ModeChange:
    """The vehicle shows `mode` where murk had set `expected`: first seen at vehicle s `at` (the first heartbeat
    in it), last seen otherwise at `before` (-inf: unknown)."""

    mode: str | None
    expected: str
    at: float
    before: float = -math.inf


@dataclass(frozen=True)
class ModeRequest:
    """A mode the relayed ground station asked the vehicle for, at murk's vehicle s `t`; `who` is its sys/comp."""

    t: float
    mode: str | None
    who: str


@dataclass(frozen=True)
class Evidence:
    """What the executor knows around a change. texts: the vehicle's STATUSTEXTs as (vehicle s, severity, text);
    heard: (sysid, compid) -> vehicle s last heard (the link's stats.last_heard); ours: murk's (sysid, compid), the
    sysid being the vehicle's GCS sysid; relayed: the relayed station's mode requests."""

    system_status: int
    texts: Iterable[tuple[float, int, str]] = ()
    heard: Mapping[tuple[int, int], float] | None = None
    ours: tuple[int, int] = (255, 191)
    relayed: Iterable[ModeRequest] = ()


@dataclass(frozen=True)
class Verdict:
    """whose: SURFACED, VEHICLE, OPERATOR or STRANGER; why: a sentence for the log; who: the operator's sys/comp."""

    whose: str
    why: str
    who: str = ""


def whose(change: ModeChange, ev: Evidence) -> Verdict:
    """Whose the change is, by the module's rules in their order."""
    mode = change.mode or "an unknown mode"
    if change.expected == "SURFACE" and change.mode == SURFACE_COMPLETE_MODE:
        return Verdict(SURFACED, "ArduSub's SURFACE handed over to ALT_HOLD at the surface")
    if ev.system_status in CRITICAL_STATES:
        return Verdict(VEHICLE, f"the vehicle reports system_status {_state_name(ev.system_status)} (a failsafe)")
    since = change.before - VEHICLE_TEXT_S if math.isfinite(change.before) else change.at - VEHICLE_TEXT_S
    warned = [(t, sev, text) for t, sev, text in ev.texts
              if sev <= mavlink.MAV_SEVERITY_WARNING and since <= t <= change.at]
    if warned:
        t, sev, text = warned[-1]
        return Verdict(VEHICLE, f"the vehicle said {text!r} ({_severity_name(sev)}) just before")
    for req in ev.relayed:
        if req.mode == change.mode and change.at - OPERATOR_RECENT_S <= req.t:
            return Verdict(OPERATOR, f"the relayed ground station {req.who} asked for {mode}",
                           f"{req.who} on --gcs-udp")
    gcs, own_comp = ev.ours
    present = sorted((t, f"{s}/{c}") for (s, c), t in (ev.heard or {}).items()
                     if s == gcs and c != own_comp and t >= change.at - OPERATOR_RECENT_S)
    if present:
        who = present[-1][1]
        return Verdict(OPERATOR, f"a ground station with the vehicle's GCS sysid ({who}) is on the link", who)
    return Verdict(STRANGER, f"no failsafe of the vehicle's and no operator of its GCS sysid {gcs} on the link")


def handover_warning(failsafes: Mapping[str, float | None]) -> str:
    """What the vehicle's failsafes will do now that murk sends nothing (FAILSAFE_PARAMS as read at preflight):
    "its failsafes act unless the operator streams: disarm after 3 s without MANUAL_CONTROL (FS_PILOT_INPUT 2,
    FS_PILOT_TIMEOUT), ..."."""
    parts = [(f.timeout, f"{f.action} after {f.timeout:g} s without its {f.wanted} ({f.enable_param} {f.value:g}, "
                         f"{f.timeout_param})") for f in acting_failsafes(failsafes)]
    if not parts:
        return ("murk sends nothing more; the vehicle's failsafes (FS_PILOT_INPUT, FS_GCS_ENABLE) are off or unknown: "
                "it stays armed whatever the operator does")
    return ("murk sends nothing more: the vehicle's failsafes act unless the operator streams: "
            + "; ".join(text for _, text in sorted(parts)))


def handover_text(failsafes: Mapping[str, float | None]) -> str:
    """The STATUSTEXT murk sends the vehicle's link at a hand-over (50 characters at most)."""
    times = [f.timeout for f in acting_failsafes(failsafes)]
    if not times:
        return "murk handed over: the vehicle is yours"
    return f"murk handed over; no input: failsafe in {min(times):g} s"[:50]


def gcs_timeout(failsafes: Mapping[str, float | None]) -> float:
    """FS_GCS_TIMEOUT as the vehicle said it (its default where it did not)."""
    value = failsafes.get("FS_GCS_TIMEOUT")
    return float(value) if value is not None and math.isfinite(value) and value > 0 else DEFAULT_GCS_TIMEOUT_S


def _state_name(state: int) -> str:
    entry = mavlink.enums["MAV_STATE"].get(state)
    return entry.name.removeprefix("MAV_STATE_") if entry is not None else str(state)


def _severity_name(severity: int) -> str:
    entry = mavlink.enums["MAV_SEVERITY"].get(severity)
    return entry.name.removeprefix("MAV_SEVERITY_") if entry is not None else str(severity)
