"""Who commands the simulator, as ArduPilot decides it: any sysid by default; with MAV_OPTIONS bit 0 (old name
SYSID_ENFORCE) only MAV_GCS_SYSID..MAV_GCS_SYSID_HI. The embedded simulator of `murk run` turns it on; `murk sim`'s
UDP socket binds loopback unless told."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest
from harness import murk
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from simclient import Client, SimProcess

from autonomy.run import launch_sim

FORCE = 2989  # ArduPilot's force-arm magic: the pre-arm checks are not what is tested


def stranger_arms(c: Client):
    """The stranger's forced ARM and its COMMAND_ACK (None: unanswered within 0.5 s; an answer comes at once)."""
    c.send(mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, FORCE, 0, 0, 0, 0,
                                                0))
    return c.wait_for(lambda m: m.get_type() == "COMMAND_ACK" and m.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
                      timeout=0.5)


def armed(c: Client) -> bool:
    hbs = [m for m in c.step(1100) if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1]
    return bool(hbs[-1].base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)


@pytest.mark.parametrize("params, obeyed", [
    ({}, True),  # ArduPilot's default: any sysid is obeyed
    ({"MAV_OPTIONS": 1}, False),
    ({"SYSID_ENFORCE": 1}, False),  # the old name
    ({"MAV_OPTIONS": 1, "MAV_GCS_SYSID": 40, "MAV_GCS_SYSID_HI": 255}, True),  # 42 is inside the range
])
def test_a_strangers_arm_is_obeyed_only_without_enforcement(params, obeyed):
    with SimProcess(seed=1, params={"FS_PILOT_INPUT": 0, **params}) as sim:
        ours = Client(sim.port)  # 255/191: always a ground station here
        stranger = Client(sim.port, sysid=42, compid=1)
        try:
            ours.step(200)
            ack = stranger_arms(stranger)
            assert (ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED) == obeyed
            assert armed(ours) == obeyed
            if not obeyed:  # our own station is still obeyed
                assert ours.arm(force=True).result == mavlink.MAV_RESULT_ACCEPTED and armed(ours)
                assert ours.get_param("MAV_OPTIONS") == 1 and ours.get_param("SYSID_ENFORCE") == 1
        finally:
            ours.close()
            stranger.close()


def test_the_embedded_simulator_obeys_only_the_missions_sysid():
    proc, port, _errors, _report = launch_sim(1, True, 1.0, ())
    try:
        ours, stranger = Client(port), Client(port, sysid=42, compid=1)
        ours.step(200)
        assert stranger_arms(stranger) is None
        assert ours.get_param("MAV_OPTIONS") == 1 and not armed(ours)
        ours.close()
        stranger.close()
    finally:
        proc.kill()
        proc.wait(10)


def test_udp_binds_loopback_unless_told():
    with SimProcess(seed=1, extra=["--out", "udpout:127.0.0.1:14599"]) as sim:
        (line,) = [ln for ln in sim.banner if "udpout:" in ln]
        assert re.search(r"udpout: 127\.0\.0\.1:14599 \(from 127\.0\.0\.1:\d+\)", line), line
    bad = subprocess.run([sys.executable, "-m", "vehicle_sim", "--lockstep", "--tcp", "127.0.0.1:0", "--out",
                          "udpout:192.168.2.1:14550"], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "add --udp-bind 0.0.0.0" in bad.stderr
    assert "--udp-bind" in murk("sim", "--help").stdout
