"""Who murk flies: the vehicle's heartbeat against the mission's `vehicle` (target_system, type, autopilot).

A mismatch is a refusal in one line, never a warning: a sysid-7 quadrotor that heartbeats first on a shared link is
not the submarine the mission was written for. Type and autopilot are pymavlink's enum names without their prefix,
lower case (`submarine`, `ardupilotmega`)."""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink

TYPE_PREFIX, AUTOPILOT_PREFIX = "MAV_TYPE_", "MAV_AUTOPILOT_"
MAV_TYPES = {e.name.removeprefix(TYPE_PREFIX).lower(): v for v, e in mavlink.enums["MAV_TYPE"].items()
             if e.name.startswith(TYPE_PREFIX) and not e.name.endswith("_ENUM_END")}
AUTOPILOTS = {e.name.removeprefix(AUTOPILOT_PREFIX).lower(): v for v, e in mavlink.enums["MAV_AUTOPILOT"].items()
              if e.name.startswith(AUTOPILOT_PREFIX) and not e.name.endswith("_ENUM_END")}
TYPE_NAMES = {v: k for k, v in MAV_TYPES.items()}
AUTOPILOT_NAMES = {v: k for k, v in AUTOPILOTS.items()}


class IdentityRefused(RuntimeError):
    """The vehicle on the link is not the mission's: one line, nothing armed."""


def describe(hb) -> str:
    return (f"sysid {hb.get_srcSystem()} ({TYPE_NAMES.get(hb.type, f'MAV_TYPE {hb.type}')}, "
            f"{AUTOPILOT_NAMES.get(hb.autopilot, f'MAV_AUTOPILOT {hb.autopilot}')})")


def check_identity(hb, target_system: int, mav_type: str, autopilot: str) -> None:
    """Raise IdentityRefused unless the heartbeat is the mission's vehicle."""
    wrong = []
    if hb.get_srcSystem() != target_system:
        wrong.append(f"target_system {target_system}")
    if hb.type != MAV_TYPES[mav_type]:
        wrong.append(f"type {mav_type}")
    if hb.autopilot != AUTOPILOTS[autopilot]:
        wrong.append(f"autopilot {autopilot}")
    if wrong:
        raise IdentityRefused(f"the vehicle is {describe(hb)}, not the mission's vehicle ({', '.join(wrong)}): "
                              "nothing was armed (set vehicle.target_system / type / autopilot if it is yours)")
