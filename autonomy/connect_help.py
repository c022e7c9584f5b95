"""What to tell a person whose vehicle did not answer: the error, what pymavlink said while trying, and what to
check for that kind of connection (BlueOS's endpoint, a port QGroundControl holds, a serial port's permissions).

The BlueOS recipe (README, docs/missions.md): in BlueOS's MAVLink Endpoints add a UDP Client endpoint to this
computer's address (192.168.2.1 on a BlueROV2 tether), port BLUEOS_PORT, and `murk run MISSION --connect
udpin:0.0.0.0:14551`. Port 14550 is QGroundControl's: BlueOS's default endpoint already sends there, and two
programs bound to one UDP port (pymavlink sets SO_REUSEADDR) split the vehicle's messages between them.
"""

from __future__ import annotations

import re

QGC_PORT = 14550  # QGroundControl listens here, and BlueOS's default GCS endpoint sends here
BLUEOS_PORT = 14551  # the port of murk's own BlueOS endpoint
SIM_TCP = "127.0.0.1:5760"  # `murk sim`'s default, and ArduSub SITL's
SAID_SHOWN = 3  # distinct lines of what pymavlink said


def hints(connection: str, error: str) -> list[str]:
    """What to check, most likely first, for a connection string and the error it ended with."""
    m = re.match(r"(udpin|udpout|udp|udpbcast|tcp|tcpin):([^:]*):(\d+)$", connection)
    out: list[str] = []
    if m is None:  # a serial device, DEVICE[,BAUD]
        device, _, baud = connection.partition(",")
        permission = (f"you may open {device}: `ls -l {device}`, and join its group (`sudo usermod -aG dialout "
                      "$USER`, then log in again)")
        exists = f"{device} exists: the autopilot is plugged in and powered (`ls /dev/ttyACM* /dev/ttyUSB*`)"
        denied = "ermission denied" in error
        if "pyserial" in error:
            out.append("pyserial is installed: pip install 'murk-marine[serial]'")
        out += [permission, exists] if denied else [exists, permission]
        out += [f"the baud rate ({baud or '115200'}) is the autopilot's (SERIALn_BAUD)",
                "no other program (QGroundControl, MAVProxy) holds the port"]
        return out
    scheme, host, port = m.group(1), m.group(2), int(m.group(3))
    if scheme in ("udpin", "udp"):
        clash = (f"port {port} is QGroundControl's: if QGroundControl (or BlueOS's default endpoint) uses it on "
                 f"this computer, the vehicle's messages are split between the two. Give murk its own port: a "
                 f"BlueOS endpoint to port {BLUEOS_PORT} and --connect udpin:0.0.0.0:{BLUEOS_PORT}")
        if port == QGC_PORT or "in use" in error:
            out.append(clash)
        out += [f"BlueOS: MAVLink Endpoints has a UDP Client endpoint to this computer's address (192.168.2.1 on a "
                f"BlueROV2 tether), port {port}",
                f"no firewall drops UDP port {port} (`sudo ufw status`)",
                "the vehicle's sysid is the mission's vehicle.target_system (1 unless changed)"]
    elif scheme == "udpout":
        out += [f"the vehicle side listens on {host}:{port} (a UDP Server endpoint in BlueOS); murk speaks first"]
    elif scheme == "tcp":
        out += [f"something listens on {host}:{port}: `murk sim` ({SIM_TCP} by default), ArduSub SITL "
                f"({SIM_TCP}), or a TCP Server endpoint in BlueOS",
                f"no firewall drops TCP port {port}"]
    else:  # tcpin
        out += [f"the vehicle side connects to this computer's port {port} (a TCP Client endpoint in BlueOS)"]
    return out


def message(connection: str, error: str, said: list[str], timeout_s: float) -> str:
    """Several lines: what failed, what to check, what pymavlink said."""
    lines = [f"murk run: {error}" if connection in error else f"murk run: no vehicle on {connection}: {error}",
             "check that:"]
    lines += [f"  - {h}" for h in hints(connection, error)]
    lines.append(f"  - the vehicle needs longer than {timeout_s:g} s to answer (--connect-timeout S)")
    distinct = list(dict.fromkeys(said))[-SAID_SHOWN:]
    if distinct:
        lines.append(f"pymavlink said: {' | '.join(distinct)}")
    return "\n".join(lines)
