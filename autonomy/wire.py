"""What murk says on the wire, in one leaf module the link, the keepalive, the executor and the tasks import: ArduSub's
mode table, neutral sticks, the lockstep command, ArduPilot's force magic numbers and the keepalive's rates.

Nothing of murk is imported here (so importing the link loads no task registry). The mode table is pymavlink's
`mode_mapping_sub` with the two modes it lacks; vehicle_sim keeps its own copy (it imports nothing of ours), and a
test checks that the two agree.
"""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

# ArduSub's custom_mode numbers: pymavlink's table plus MOTOR_DETECT (20) and SURFTRAK (21) (ArduSub/mode.h)
MODE_NAMES: dict[int, str] = {**mavutil.mode_mapping_sub, 20: "MOTOR_DETECT", 21: "SURFTRAK"}
MODES: dict[str, int] = {name: number for number, name in MODE_NAMES.items()}

NEUTRAL_STICKS = (0, 0, 500, 0)  # MANUAL_CONTROL x, y, z, r with no input (z 500: neutral throttle)
PILOT_DEADBAND = 50  # MANUAL_CONTROL units (of 1000) about neutral that are no pilot input: a QGC stream at rest

HEARTBEAT_HZ = 1.0  # our HEARTBEAT frames per vehicle second
MANUAL_HZ = 4.0  # our MANUAL_CONTROL frames per vehicle second

LOCKSTEP_CMD = mavlink.MAV_CMD_USER_1  # a lockstep simulator's step: param1 vehicle ms, param2 a sequence number
FORCE_ARM_MAGIC, FORCE_DISARM_MAGIC = 2989, 21196  # ArduPilot's param2 values that skip the (pre-)arm checks


def mode_name(custom_mode: int) -> str:
    """ArduSub's name of a custom_mode number, or the number itself as text."""
    return MODE_NAMES.get(custom_mode, str(custom_mode))
