"""`murk run`: validate a mission, open the link (or launch the embedded simulator), fly, leave a finished log.

Without --connect the simulator is started on a free loopback port (lockstep or at a speed-up) as a child that
dies with us even on kill -9 (Linux PR_SET_PDEATHSIG), and is stopped afterwards. Its EKF origin is `--origin`,
else the home of the mission's first plan, else EMBEDDED_ORIGIN; every target is checked about that origin before
it starts (with --connect: about `--origin` or the plan's home when given, and at preflight about the vehicle's).
A learner's `save:` is a file under the log directory, unless `--save` names another path.

The log directory is checked before anything is sent: it must be a writable directory (else one line, exit 2) with
room for the longest run the mission allows (`logs.write.required_log_bytes`; else one line, exit 1). A run whose
log was lost or damaged on the way exits 1 and says so, and names no log file that is not there.
"""

from __future__ import annotations

import ctypes
import dataclasses
import datetime as dt
import hashlib
import ipaddress
import logging
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from importlib import metadata

from . import DISTRIBUTION, __version__
from .connect_help import message as connection_message
from .gcs_udp import GcsUdp, GcsUdpError
from .gcs_udp import parse_endpoint as parse_gcs_endpoint
from .geodesy import Origin
from .keys import KeyError_, read_key
from .link import PYMAVLINK_LOG, Link, LinkError
from .logs.live import LiveError, LiveView
from .logs.live import parse_endpoint as parse_live_endpoint
from .logs.write import (
    LOG_BYTES_PER_VEHICLE_HOUR,
    LOG_SPACE_MARGIN_BYTES,
    Recorder,
    errno_text,
    free_bytes,
    required_log_bytes,
)
from .mission import Mission, MissionError, PlanFlight, check_targets, is_plan, load_mission, mission_from_plan
from .mode_change import gcs_timeout, handover_warning
from .tasks import registry
from .vehicle_time import FreeTime, LockstepTime

PR_SET_PDEATHSIG = 1
EMBEDDED_ORIGIN = (-35.363261, 149.165230, 584.0)  # lat, lon, m AMSL: the simulator's default (vehicle_sim CMAC)
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT)  # each ends the run with the safe stop
LOG_NAME_CHARS = 64  # of the mission's name in a log's file name (longer: cut, with a hash of the whole)
REFUSED_SAID = "refused"  # in pymavlink's line for each failed TCP connect: "[Errno 111] Connection refused sleeping"
REFUSED_PROGRESS_S = 5.0  # wall s between the progress lines of a TCP connection that is refused


@dataclass
class RunResult:
    code: int  # 0 completed, 1 failed / aborted, 2 bad mission file, 130 interrupted
    outcome: str = ""
    log: str | None = None
    stats: object | None = None  # the executor's TickStats


@dataclass
class RunOptions:
    mission: str
    connect: str | None = None
    speedup: float | None = None
    lockstep: bool = False
    log_dir: str = "logs"
    seed: int = 0
    yes: bool = False
    sim_params: tuple[str, ...] = ()
    quiet: bool = False
    connect_timeout: float = 30.0  # wall s: for a TCP connect, and then for the vehicle's first heartbeat
    foxglove: str | None = None  # [HOST:]PORT of the live view (Foxglove WebSocket)
    gcs_udp: str | None = None  # HOST:PORT of a ground station that watches (QGroundControl)
    gcs_udp_commands: bool = False  # let that station's commands through to the vehicle
    origin: tuple[float, ...] | None = None  # lat, lon[, alt]: the EKF origin the targets are checked about
    save: str | None = None  # where the mission's one learner saves (instead of its save: under log_dir)
    signing_key: str | None = None  # a key file (murk keys new): every frame murk sends is signed with it
    plan_flight: PlanFlight = PlanFlight()  # how a QGroundControl .plan given as the mission flies (--tolerance, --via)


def _die_with_parent() -> None:
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    except OSError:
        pass


class SimErrors:
    """The embedded simulator's stderr, line by line, to whoever listens: `murk run`'s user, and the log once it
    is open. Lines that come before anyone listens are kept and replayed to a new listener."""

    def __init__(self, stream):
        self._lock = threading.Lock()
        self._lines: list[str] = []
        self._sinks: list = []
        self._thread = threading.Thread(target=self._pump, args=(stream,), name="murk-sim-stderr", daemon=True)
        self._thread.start()

    def _pump(self, stream) -> None:
        for raw in stream:
            line = raw.rstrip("\n")
            with self._lock:
                self._lines.append(line)
                sinks = list(self._sinks)
            for sink in sinks:
                sink(line)

    def listen(self, sink) -> None:
        with self._lock:
            self._sinks.append(sink)
            old = list(self._lines)
        for line in old:
            sink(line)

    def text(self, wait_s: float = 0.0) -> str:
        """Everything it said so far; wait_s waits that long for the simulator to close its stderr (it exited)."""
        self._thread.join(wait_s)
        with self._lock:
            return "\n".join(self._lines)


class SimReport:
    """What the embedded simulator says on stdout when it stops: its vehicle time and the largest gap between the
    pilot inputs it received while armed (the gap its pilot-input failsafe saw)."""

    def __init__(self):
        self.line: str | None = None
        self.done = threading.Event()

    def pump(self, stream) -> None:
        for raw in stream:
            if "stopped at vehicle time" in raw:
                self.line = raw.strip()
        self.done.set()


def launch_sim(seed: int, lockstep: bool, speedup: float, params: tuple[str, ...], origin: Origin | None = None,
               gcs_sysid: int = 255) -> tuple[subprocess.Popen, int, SimErrors, SimReport]:
    """The embedded simulator, on loopback TCP only, obeying only our sysid (MAV_OPTIONS bit 0; a --sim-param
    may turn it off again)."""
    args = [sys.executable, "-m", "vehicle_sim", "--tcp", "127.0.0.1:0", "--out", "none", "--seed", str(seed),
            "--param", "MAV_OPTIONS=1", "--param", f"MAV_GCS_SYSID={gcs_sysid}"]
    if origin is not None:
        args.append(f"--origin={origin.lat!r},{origin.lon!r},{origin.alt!r}")  # "=": a latitude may be negative
    args += ["--lockstep"] if lockstep else ["--speedup", str(speedup)]
    for p in params:
        args += ["--param", p]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None)
    errors = SimErrors(proc.stderr)
    # While the simulator starts in its own process (~0.4 s to its port), the executor's imports (~0.3 s, most of it
    # scipy.linalg for the estimator), which run_mission needs next, instead of after.
    from . import executor  # noqa: F401
    while True:
        line = proc.stdout.readline()
        if not line:
            proc.wait(10)
            said = errors.text(wait_s=5.0).strip()
            raise LinkError(f"the embedded simulator did not start: {said or f'exit code {proc.returncode}'}")
        m = re.search(r"tcp: [\d.]+:(\d+)", line)
        if m:
            port = int(m.group(1))
            break
    # keep reading its stdout so it never blocks on a full pipe, and keep its last word
    report = SimReport()
    threading.Thread(target=report.pump, args=(proc.stdout,), name="murk-sim-stdout", daemon=True).start()
    return proc, port, errors, report


def is_loopback(connection: str) -> bool:
    hosts = re.findall(r"(?:udpin|udpout|udp|tcp|tcpin):([^:]+):\d+", connection)
    if not hosts:
        return False  # serial ports and the like: a real vehicle
    for h in hosts:
        if h in ("localhost",):
            continue
        try:
            if not ipaddress.ip_address(h).is_loopback:
                return False
        except ValueError:
            return False
    return True


def log_path(log_dir: str, name: str) -> str:
    os.makedirs(log_dir, exist_ok=True)
    stamp = dt.datetime.now(dt.UTC).strftime("%Y%m%dT%H%M%SZ")
    safe = re.sub(r"[^A-Za-z0-9_.-]+", "_", name).lstrip(".") or "mission"
    if len(safe) > LOG_NAME_CHARS:  # a file name has at most 255 bytes: cut, and keep long names apart by a hash
        safe = f"{safe[:LOG_NAME_CHARS - 9]}-{hashlib.sha256(name.encode()).hexdigest()[:8]}"
    path = os.path.join(log_dir, f"{stamp}_{safe}.mcap")
    k = 1
    while os.path.exists(path):
        path = os.path.join(log_dir, f"{stamp}_{safe}_{k}.mcap")
        k += 1
    return path


def log_dir_problem(log_dir: str) -> str | None:
    """Why murk cannot keep its log in `log_dir` (made if missing), as one line, or None. A file is made and
    removed there, since permissions alone do not tell (root, a read-only mount)."""
    try:
        os.makedirs(log_dir, exist_ok=True)
        with tempfile.TemporaryFile(dir=log_dir):
            pass
    except (FileExistsError, NotADirectoryError):
        return f"--log-dir {log_dir}: is a file, not a directory (or lies under a file)"
    except OSError as exc:
        return f"--log-dir {log_dir}: cannot write there: {errno_text(exc)}"
    return None


def log_space_problem(log_dir: str, max_duration_s: float) -> str | None:
    """Whether the log's filesystem has room for a run of up to `max_duration_s` vehicle seconds, as one line."""
    need, free = required_log_bytes(max_duration_s), free_bytes(log_dir)
    if free >= need:
        return None
    return (f"--log-dir {log_dir}: {free / 1e6:.1f} MB free, but a run of up to {max_duration_s:g} s (safety."
            f"max_duration) needs {need / 1e6:.0f} MB for its log ({LOG_BYTES_PER_VEHICLE_HOUR / 1e6:g} MB per "
            f"vehicle hour and a {LOG_SPACE_MARGIN_BYTES / 1e6:g} MB margin)")


class RefusedWatch(logging.Handler):
    """While a TCP connection opens (pymavlink tries once a second until --connect-timeout): its first refusal is
    said at once, in one line, then a progress line every REFUSED_PROGRESS_S, and the answer when one comes."""

    def __init__(self, connection: str, timeout_s: float, say, clock=time.monotonic):
        super().__init__(logging.INFO)
        self.connection, self.timeout_s, self.say, self.clock = connection, timeout_s, say, clock
        self.t0 = clock()
        self.refused_at: float | None = None
        self.shown_at = 0.0

    def emit(self, record: logging.LogRecord) -> None:
        if REFUSED_SAID not in record.getMessage().lower():
            return
        now = self.clock()
        if self.refused_at is None:
            self.refused_at = self.shown_at = now
            self.say(f"murk run: {self.connection} refused the connection (nothing listens there yet): trying again "
                     f"every second until --connect-timeout {self.timeout_s:g} s (Ctrl-C to stop)")
        elif now - self.shown_at >= REFUSED_PROGRESS_S:
            self.shown_at = now
            self.say(f"murk run: {self.connection}: still refused after {now - self.t0:.0f} of {self.timeout_s:g} s")

    def opened(self) -> None:
        """The connection opened: after a refusal, say when."""
        if self.refused_at is not None:
            self.say(f"murk run: {self.connection} accepted the connection after {self.clock() - self.t0:.0f} s")


def _open_link(connection: str, watch: RefusedWatch, **kw) -> Link:
    """Link(connection, **kw), with `watch` hearing pymavlink while the connection opens."""
    PYMAVLINK_LOG.addHandler(watch)
    try:
        link = Link(connection, **kw)
    finally:
        PYMAVLINK_LOG.removeHandler(watch)
    watch.opened()
    return link


def _version(pkg: str) -> str:
    try:
        return metadata.version(pkg)
    except metadata.PackageNotFoundError:
        return "?"


def run_mission(opts: RunOptions, out=print, err=None) -> RunResult:
    err = err or (lambda s: print(s, file=sys.stderr))
    connection = None
    try:
        origin = Origin(*opts.origin) if opts.origin else None
        mission = mission_from_plan(opts.mission, origin, opts.plan_flight) if is_plan(opts.mission) else \
            load_mission(opts.mission, origin=origin)
        connection = opts.connect or mission.vehicle.connection
        if connection is None and mission.origin is None:  # the embedded simulator's own origin
            mission.origin = Origin(*EMBEDDED_ORIGIN)
            check_targets(mission, mission.origin)
        place_saves(mission, opts.log_dir, opts.save)
    except MissionError as exc:
        err(str(exc))
        return RunResult(2, str(exc))
    for line in mission.chosen:  # the defaults of a plan flown directly
        out(f"{os.path.basename(opts.mission)}: {line}")
    bad_dir = log_dir_problem(opts.log_dir)
    if bad_dir:
        err(f"murk run: {bad_dir}: nothing was sent")
        return RunResult(2, bad_dir)
    no_room = log_space_problem(opts.log_dir, mission.safety.max_duration)
    if no_room:
        err(f"murk run: {no_room}: nothing was sent")
        return RunResult(1, no_room)
    key = None
    if opts.signing_key:
        try:
            key = read_key(opts.signing_key)
        except KeyError_ as exc:
            err(f"murk run: {exc}")
            return RunResult(2, str(exc))
    embedded = connection is None
    if not embedded and not is_loopback(connection) and not opts.yes:
        s = mission.safety
        out(f"murk run will connect to {connection}, set parameters {mission.params or '{}'}, ARM the vehicle and "
            f"fly {len(mission.tasks)} tasks in GUIDED/ALT_HOLD/AUTO within a "
            f"{'radius ' + str(s.geofence.radius) + ' m' if s.geofence.radius else 'polygon'} geofence, "
            f"max depth {s.max_depth:g} m, for at most {s.max_duration:g} s.")
        try:
            answer = input("Proceed? [y/N] ")
        except EOFError:
            answer = ""
        if answer.strip().lower() not in ("y", "yes"):
            err("not confirmed: nothing was sent")
            return RunResult(1, "not confirmed")
    try:
        fox_endpoint = parse_live_endpoint(opts.foxglove) if opts.foxglove else None
        gcs_endpoint = parse_gcs_endpoint(opts.gcs_udp) if opts.gcs_udp else None
    except (LiveError, GcsUdpError) as exc:
        err(f"murk run: {exc}")
        return RunResult(2, str(exc))
    live = None
    if fox_endpoint:
        try:
            live = LiveView(*fox_endpoint, name=f"murk: {mission.name}")
        except LiveError as exc:
            err(f"murk run: {exc}")
            return RunResult(1, str(exc))
        out(f"live view: ws://{live.host}:{live.port} (Foxglove: Open connection, Foxglove WebSocket)")
    lockstep = opts.lockstep
    speedup = opts.speedup or 1.0
    sim = sim_errors = sim_report = None
    if embedded:
        try:
            sim, port, sim_errors, sim_report = launch_sim(opts.seed, lockstep, speedup, opts.sim_params,
                                                           mission.origin, mission.vehicle.sysid)
        except LinkError as exc:
            err(f"murk run: {exc}")
            if live:
                live.close()
            return RunResult(1, str(exc))
        sim_errors.listen(lambda line: err(f"murk sim: {line}"))
        connection = f"tcp:127.0.0.1:{port}"
    path = log_path(opts.log_dir, mission.name)
    wall_start = time.time()
    meta = {"wall_start": repr(wall_start), "mission": mission.path, "mission_name": mission.name,
            "connection": connection,
            "embedded_sim": str(embedded), "lockstep": str(lockstep), "speedup": str(speedup), "seed": str(opts.seed),
            "murk": __version__, "distribution": f"{DISTRIBUTION} {_version(DISTRIBUTION)}",
            "pymavlink": _version("pymavlink"), "mcap": _version("mcap"),
            "python": sys.version.split()[0]}
    try:
        rec = Recorder(path, meta, {os.path.basename(mission.path): mission.text.encode()}, wall_start=wall_start,
                       live=live)
    except OSError as exc:  # the directory passed its check a moment ago: gone or made read-only since
        err(f"murk run: cannot open the log {path}: {exc.strerror or exc}: nothing was sent")
        if sim:
            sim.kill()
        if live:
            live.close()
        return RunResult(2, str(exc))
    try:
        clock = LockstepTime() if lockstep else FreeTime()
        link = _open_link(connection, RefusedWatch(connection, opts.connect_timeout, err),
                          sysid=mission.vehicle.sysid, compid=mission.vehicle.compid, clock=clock,
                          target_system=mission.vehicle.target_system, connect_timeout=opts.connect_timeout,
                          signing_key=key)
    except (LinkError, KeyboardInterrupt) as exc:  # the port would not open: nothing happened, so no log
        rec.close()
        if not rec.gone:
            os.remove(path)
        if sim:
            sim.kill()
        if live:
            live.close()
        if isinstance(exc, KeyboardInterrupt):
            err("murk run: interrupted while connecting; nothing was sent")
            return RunResult(130, "interrupted while connecting")
        err(connection_message(connection, str(exc).removeprefix(f"cannot open {connection!r}: "), [],
                               opts.connect_timeout))
        return RunResult(1, f"never connected: {exc}")
    from .executor import REFUSED, YIELDED, Executor  # here, not at the top: see launch_sim

    gcs = GcsUdp(link, *gcs_endpoint, commands=opts.gcs_udp_commands, say=err) if gcs_endpoint else None
    progress = None if opts.quiet else _progress_printer(out)
    relaying = gcs is not None and opts.gcs_udp_commands
    ex = Executor(mission, link, rec, progress=progress, say=out, relay_commands=relaying,
                  station=gcs)
    if sim_errors is not None:
        sim_errors.listen(lambda line: rec.log(link.clock.now(), "warning", line, "sim"))

    def on_signal(signum, frame):
        # the first signal starts the safe stop; a second one skips its waits (it still disarms)
        ex.on_signal(signal.Signals(signum).name)

    old = {s: signal.signal(s, on_signal) for s in STOP_SIGNALS}
    try:
        code = ex.run()
        if relaying and ex.outcome.startswith(YIELDED):
            _hold_relay(out, ex, gcs)
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        if gcs is not None:
            gcs.close()
            rec.record("/gcs_udp/stats", "murk.GcsUdpStats", link.clock.now(),
                       {"destination": f"{gcs.dest[0]}:{gcs.dest[1]}", "commands": gcs.commands,
                        **dataclasses.asdict(gcs.stats)})
        end = link.clock.now()
        link.close()
        if sim is not None:
            sim.terminate()
            try:
                sim.wait(10)
            except subprocess.TimeoutExpired:
                sim.kill()
            if sim_report is not None and sim_report.done.wait(2.0) and sim_report.line:
                rec.log(end, "info", sim_report.line, "sim")  # the vehicle's view of our pilot input
        rec.close()
        if live is not None:
            live.close()
    if progress:
        progress.end()
    outcome, kept = ex.outcome, None if rec.gone else path
    if rec.problem and (rec.gone or rec.damaged):  # the log itself failed: never a completed run
        code = code or 1
        if outcome.startswith("completed"):
            outcome = f"failed: {rec.problem} (the tasks ran to their end)"
    if not ex.connected:
        said = [text for _, text in link.said]
        err(connection_message(connection, ex.outcome.partition(": ")[2], said, opts.connect_timeout))
        out(f"{mission.name}: never connected; nothing was sent but heartbeats")
        _say_log(out, err, rec, "(what the link heard while it waited)")
        return RunResult(code, outcome, kept, ex.stats)
    out(f"{mission.name}: {outcome}; ticks {ex.stats.ticks}, tick latency p50 {ex.stats.percentile(50):.1f} ms "
        f"p99 {ex.stats.percentile(99):.1f} ms, deadline misses {ex.stats.deadline_misses}")
    for task in ex.tasks:
        line = task.headline()
        if line:
            out(f"{task.kind}: {line}")
    _say_log(out, err, rec)
    if kept is not None and not rec.damaged:
        for curve in _learning_curves(path, rec.topics):
            out(f"learning curve: {curve}")
        out(f"next: murk logs summary {path}")
    if code != 0 and outcome.startswith(("aborted", "failed", REFUSED, YIELDED)):
        err(f"murk run: {outcome}")
    if outcome.startswith(YIELDED):
        err(f"murk run: warning: the vehicle is the operator's; {handover_warning(ex.failsafes)}")
    return RunResult(code, outcome, kept, ex.stats)


def _hold_relay(out, ex, gcs: GcsUdp) -> None:
    """After a hand-over with --gcs-udp-commands the operator may reach the vehicle only through murk: the relay
    goes on (nothing of murk's own) until the station has been silent for the vehicle's FS_GCS_TIMEOUT, or a
    signal."""
    silent_s = gcs_timeout(ex.failsafes)
    out(f"murk: relaying the ground station's frames to the vehicle until it has been silent for {silent_s:g} s "
        "(FS_GCS_TIMEOUT), with nothing of murk's own; Ctrl-C ends the relay")
    why = gcs.hold_open(silent_s, lambda: ex.stop_requested is not None)
    ex.rec.log(ex.link.clock.now(), "info", f"the relay, held open after the hand-over, ended: {why}", "gcs_udp")
    out(f"murk: the relay ended: {why}")


def _say_log(out, err, rec: Recorder, note: str = "") -> None:
    """Where the log is, or what became of it: `log: PATH` only for a file that is there."""
    if rec.gone:
        err(f"murk run: the log is lost: {rec.gone}")
    elif rec.damaged:
        out(f"log: {rec.path} (damaged: {rec.problem}; {rec.write_failures} write failures, "
            f"{rec.messages_dropped} messages not recorded)")
        out(f"next: murk logs recover {rec.path}")
    else:
        out(f"log: {rec.path}{' ' + note if note else ''}")


def _learning_curves(path: str, topics: frozenset[str]) -> list[str]:
    """The learning-curve PNGs beside the log, for tasks that logged episodes (autonomy/logs/plots.py). The
    reader and matplotlib (seconds of CPU to import) are loaded only for a run that has curves to draw."""
    if not any(t.endswith("/episode") and t.startswith("/learning/") for t in topics):
        return []
    from .logs.plots import write_learning_curves
    from .logs.read import LogError, open_log

    try:
        log = open_log(path)
    except LogError:
        return []
    stem = os.path.splitext(os.path.basename(path))[0]
    return write_learning_curves(log, os.path.dirname(path) or ".", stem)


def place_saves(mission: Mission, log_dir: str, save: str | None) -> None:
    """Each learner's `save:` becomes a path under log_dir; `save` (murk run --save) names the file of the
    mission's one saving task instead. The task writes it only when it finished."""
    savers = [spec for spec in mission.tasks if registry.get(spec.kind).option("save") is not None]
    if save is not None:
        if len(savers) != 1:
            raise MissionError(mission.path, None, "", f"--save names one learner's file, but the mission has "
                               f"{len(savers)} tasks that save (kinds with a save option)")
        savers[0].options = {**savers[0].options, "save": save}
        return
    for spec in savers:
        if spec.options.get("save"):
            spec.options = {**spec.options, "save": os.path.join(log_dir, spec.options["save"])}




LINK_OK_S = 1.5  # vehicle s of silence still shown as "link ok" (telemetry arrives several times a second)


def progress_line(s: dict, columns: int) -> str:
    """One line of `murk run`'s progress, at most columns - 1 characters: vehicle time, mode, task, distance to
    the target, the estimate's spread, the link. The less important parts go first when the terminal is narrow."""
    silent, loss = s["silent"], s["loss"]
    link = (f"link silent {silent:.0f} s" if silent > LINK_OK_S
            else f"link loss {loss:.1f}%" if loss >= 0.05 else "link ok")
    # (rank, text): the highest rank goes first when the line is too long
    parts = [(0, f"t {s['t']:7.1f} s"), (4, f"{s.get('mode') or '?':9s}"), (1, f"task {s['task']}")]
    if s.get("to_target") is not None:
        parts.append((3, f"{s['to_target']:5.1f} m to target"))
    parts += [(2, link), (5, f"+-{s['std']:.1f} m")]
    while len(parts) > 1:
        line = "  ".join(text for _, text in parts)
        if len(line) < columns:
            return line
        parts.remove(max(parts))
    return parts[0][1][: max(columns - 1, 1)]


class _Progress:
    """`murk run`'s progress: one line rewritten in place on a terminal (as wide as it is), one line every
    NON_TTY_EVERY ticks otherwise."""

    NON_TTY_EVERY = 10

    def __init__(self, out, stream=None, columns: int | None = None):
        self.out = out
        self.stream = stream or sys.stdout
        self.tty = self.stream.isatty()
        self.columns = columns
        self.k = 0
        self.shown = False

    def __call__(self, s: dict) -> None:
        self.k += 1
        columns = self.columns or shutil.get_terminal_size((80, 24)).columns
        line = progress_line(s, columns)
        if self.tty:
            self.stream.write("\r" + line.ljust(columns - 1))
            self.stream.flush()
            self.shown = True
        elif self.k % self.NON_TTY_EVERY == 1:
            self.out(line)

    def end(self) -> None:
        if self.shown:
            self.stream.write("\n")
            self.stream.flush()


def _progress_printer(out, stream=None, columns: int | None = None) -> _Progress:
    return _Progress(out, stream, columns)
