"""`murk sim` / `python -m vehicle_sim`: run the simulated vehicle until Ctrl-C.

Every vehicle parameter is an option twice over: `--param NAME=VALUE` and a generated `--sim-usbl-aa`-style flag
(the parameter name in lower case with dashes), so a noise model or a fault can be set from the shell.
"""

from __future__ import annotations

import argparse
import signal
import sys

from .geodesy import CMAC, Origin
from .params import SPECS, ParamError, Params, parse_assignment


def _host_port(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    try:
        return host or "127.0.0.1", int(port)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, got {text!r}") from None


def _udp_out(text: str) -> tuple[str, int] | None:
    if text == "none":
        return None
    if not text.startswith("udpout:"):
        raise argparse.ArgumentTypeError(f"expected udpout:HOST:PORT or none, got {text!r}")
    return _host_port(text[len("udpout:"):])


def _floats(n_min: int, n_max: int):
    def parse(text: str) -> list[float]:
        try:
            vals = [float(x) for x in text.split(",")]
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None
        if not n_min <= len(vals) <= n_max:
            raise argparse.ArgumentTypeError(f"expected {n_min} to {n_max} numbers, got {len(vals)}")
        return vals
    return parse


def flag_for(name: str) -> str:
    return "--" + name.lower().replace("_", "-")


def build_parser(prog: str = "murk sim") -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog=prog, description="Run the simulated ArduSub vehicle (BlueROV2-class) "
                                 "until Ctrl-C.", formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    time_group = ap.add_mutually_exclusive_group()
    time_group.add_argument("--speedup", type=float, default=1.0, help="vehicle time / wall time")
    time_group.add_argument("--lockstep", action="store_true",
                            help="the clock moves only when a client steps it (MAV_CMD_USER_1)")
    ap.add_argument("--seed", type=int, default=0, help="seed of every random stream")
    ap.add_argument("--tcp", type=_host_port, default=("127.0.0.1", 5760), metavar="HOST:PORT",
                    help="TCP server address (port 0 picks a free one)")
    ap.add_argument("--out", type=_udp_out, action="append", metavar="udpout:HOST:PORT",
                    help="UDP destination, repeatable; 'none' for no UDP (default udpout:127.0.0.1:14550)")
    ap.add_argument("--udp-bind", default="127.0.0.1", metavar="HOST",
                    help="address the UDP socket binds (0.0.0.0: every interface, needed for a udpout off this "
                         "machine; anyone who can reach it can then command the vehicle)")
    ap.add_argument("--signing-key", metavar="FILE", help="MAVLink 2 signing key file (64 hex digits, as `murk keys "
                    "new` writes; or SETUP_SIGNING over MAVLink): UDP links then take only signed frames")
    ap.add_argument("--sign-all-links", action="store_true", help="with a key, refuse unsigned frames on TCP too "
                    "(murk's option: ArduPilot accepts them on SERIAL0, which the TCP server plays)")
    ap.add_argument("--origin", type=_floats(2, 3), default=list(CMAC), metavar="LAT,LON[,ALT]",
                    help="EKF origin (degrees, m AMSL of the surface); ArduPilot SITL's CMAC by default")
    ap.add_argument("--start", type=_floats(3, 4), default=[0.0, 0.0, 0.0, 0.0], metavar="N,E,D[,YAW]",
                    help="start position in NED metres and heading in degrees")
    ap.add_argument("--param", action="append", default=[], metavar="NAME=VALUE", help="set a vehicle parameter")
    group = ap.add_argument_group("vehicle parameters (also settable over MAVLink PARAM_SET)")
    for spec in SPECS.values():
        group.add_argument(flag_for(spec.name), dest=f"p_{spec.name}", type=float, default=None, metavar="V",
                           help=f"{spec.name}: {spec.doc} (default {spec.default:g})")
    return ap


def make_server(args: argparse.Namespace):
    from .mavlink_server import SimServer
    from .vehicle import Vehicle

    overrides: dict[str, float] = {}
    for text in args.param:
        name, value = parse_assignment(text)
        overrides[name] = value
    for spec in SPECS.values():
        v = getattr(args, f"p_{spec.name}")
        if v is not None:
            overrides[spec.name] = v
    params = Params(overrides)
    origin = Origin(*args.origin)
    n, e, d, *yaw = args.start
    import math
    vehicle = Vehicle(params, seed=args.seed, origin=origin, start=(n, e, d, math.radians(yaw[0] if yaw else 0.0)))
    outs = [o for o in (args.out or [("127.0.0.1", 14550)]) if o is not None]
    if args.speedup <= 0:
        raise ParamError(f"--speedup must be positive, got {args.speedup}")
    for host, port in outs:
        if args.udp_bind in ("127.0.0.1", "localhost") and not _loopback(host):
            raise ParamError(f"--out udpout:{host}:{port} is off this machine: the UDP socket binds {args.udp_bind} "
                             "(add --udp-bind 0.0.0.0, or this machine's address on that network)")
    key = None
    if args.signing_key:
        from .signing import read_key
        try:
            key = read_key(args.signing_key)
        except (OSError, ValueError) as exc:
            raise ParamError(f"--signing-key: {exc}") from None
    server = SimServer(vehicle, tcp=args.tcp, udp_outs=outs, speedup=args.speedup, lockstep=args.lockstep,
                       udp_bind=args.udp_bind, sign_all_links=args.sign_all_links)
    if key is not None:
        server.set_signing_key(key)
    return server


def _loopback(host: str) -> bool:
    import ipaddress
    try:
        return host == "localhost" or ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def main(argv: list[str] | None = None, prog: str = "murk sim") -> int:
    return serve(build_parser(prog).parse_args(argv), prog)


def serve(args: argparse.Namespace, prog: str = "murk sim") -> int:
    """Run the simulator the parsed options describe until Ctrl-C or SIGTERM (`murk sim` parses them with click)."""
    try:
        server = make_server(args)
    except ParamError as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"{prog}: cannot open the endpoints: {exc}", file=sys.stderr)
        return 1

    def on_term(signum, frame):
        server.stop()

    signal.signal(signal.SIGTERM, on_term)
    signal.signal(signal.SIGINT, on_term)  # Ctrl-C stops it the same way, also before it has begun serving
    clock = "lockstep" if args.lockstep else f"speed-up {args.speedup:g}"
    print(f"{prog}: BlueROV2 (ArduSub-like) sysid {int(server.v.p['MAV_SYSID'])}, seed {args.seed}, {clock}")
    for line in server.endpoints():
        print(f"  {line}")
    if not args.lockstep and args.speedup != 1.0:
        print(f"  {speedup_warning(args.speedup, server.v.p)}", flush=True)
    print("  Ctrl-C to stop", flush=True)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        server.close()
    gaps = server.v.autopilot.pilot_gaps
    print(f"{prog}: stopped at vehicle time {server.v.time:.1f} s; pilot input: {gaps.count} messages, largest gap "
          f"while armed {gaps.largest:.2f} s (at {gaps.at:.1f} s)", flush=True)
    return 0


def speedup_warning(speedup: float, params: Params) -> str:
    """What a ground station on wall time does to a vehicle whose clock runs at `speedup`."""
    gcs_s, pilot_s = params["FS_GCS_TIMEOUT"], params["FS_PILOT_TIMEOUT"]
    return (f"warning: vehicle time runs at {speedup:g}x wall time. A ground station that keeps wall time "
            f"(QGroundControl, MAVProxy) sends its heartbeats {speedup:g}x too rarely in vehicle time: the GCS "
            f"failsafe (FS_GCS_TIMEOUT {gcs_s:g} s = {gcs_s / speedup:.2g} s of wall time) and the pilot-input "
            f"failsafe (FS_PILOT_TIMEOUT {pilot_s:g} s = {pilot_s / speedup:.2g} s) will trip. Fly it with murk, "
            f"which keeps vehicle time, or use --speedup 1 for a wall-time ground station.")
