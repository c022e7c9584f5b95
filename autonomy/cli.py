"""The `murk` command line. Each subcommand is a thin door onto a module that does the work; every command's
--help ends with examples (tests/test_cli.py checks)."""

from __future__ import annotations

import functools
import os
import sys
import textwrap

import click

from . import DISTRIBUTION, __version__

# A module of an optional dependency group (pyproject.toml) -> the extra that installs it.
EXTRAS = {"torch": "learning", "gymnasium": "learning", "serial": "serial", "ray": "ray", "foxglove": "live"}
CONTEXT = {"help_option_names": ["-h", "--help"], "max_content_width": 120}


def examples(*lines: str) -> str:
    """A help epilog: the examples, kept as written (click's \\b)."""
    return "\b\nExamples:\n" + "\n".join(f"  {line}" for line in lines)


class MurkGroup(click.Group):
    """A missing optional dependency is one line naming the extra that brings it, not a traceback. `murk sim` is
    made when it is asked for (it reads the simulator's option table, which imports pymavlink's dialect)."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted([*super().list_commands(ctx), "sim"])

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name == "sim":
            from .sim_cli import sim_command

            return sim_command()
        return super().get_command(ctx, name)

    def invoke(self, ctx: click.Context):
        try:
            return super().invoke(ctx)
        except ModuleNotFoundError as exc:
            extra = EXTRAS.get((exc.name or "").split(".")[0])
            if extra is None:
                raise
            raise click.ClickException(f"this needs {exc.name}, which is not installed: "
                                       f"pip install '{DISTRIBUTION}[{extra}]'") from None


@click.group(cls=MurkGroup, context_settings=CONTEXT, epilog=examples(
    "murk run demo --lockstep                   fly the shipped demo mission on the embedded simulator",
    "murk logs summary logs/*_demo.mcap         what happened in that run",
    "murk sim --lockstep                        a simulator for murk run --connect tcp:127.0.0.1:5760 --lockstep",
    "murk reproduce --list                      the dissertation's figures murk reproduces"))
@click.version_option(__version__, "-V", "--version", prog_name="murk",
                      message=f"%(prog)s %(version)s (the {DISTRIBUTION} distribution)")
def main() -> None:
    """murk: fly an ArduSub vehicle (real or simulated) and learn to navigate under uncertainty."""


def _origin(ctx, param, text: str | None) -> tuple[float, ...] | None:
    if text is None:
        return None
    import math

    try:
        vals = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise click.BadParameter(f"expected LAT,LON[,ALT] in degrees and metres, got {text[:60]!r}") from None
    if len(vals) not in (2, 3) or not all(math.isfinite(v) for v in vals):
        raise click.BadParameter(f"expected 2 or 3 finite numbers LAT,LON[,ALT], got {text[:60]!r}")
    if not (-90 <= vals[0] <= 90 and -180 <= vals[1] <= 180) or (len(vals) == 3 and abs(vals[2]) > 1e5):
        raise click.BadParameter("latitude must be within +-90, longitude within +-180, altitude within +-100 km")
    return vals if len(vals) == 3 else (*vals, 0.0)


@main.command(short_help="Fly a mission and record it to an MCAP log.", epilog=examples(
    "murk run demo                              the shipped demo on the embedded simulator, at wall speed",
    "murk run missions/rings.yaml --speedup 10  SPGP-Sarsa learning at 10x",
    "murk run demo --lockstep --log-dir /tmp/l  deterministic, as fast as the CPU allows",
    "murk run my.yaml --connect udpin:0.0.0.0:14551 --connect-timeout 10    behind BlueOS (README)"))
@click.argument("mission", type=str)
@click.option("--connect", metavar="CONN", help="pymavlink connection string (udpin:0.0.0.0:14551, tcp:HOST:5760, "
              "/dev/ttyACM0,115200); default: the mission's, else the embedded simulator")
@click.option("--connect-timeout", type=click.FloatRange(min=0.5), default=30.0, show_default=True, metavar="S",
              help="wall seconds to wait for the vehicle (TCP connect and its first heartbeat)")
@click.option("--speedup", type=click.FloatRange(min=0.01), help="embedded simulator speed-up (default 1)")
@click.option("--lockstep", is_flag=True, help="drive the simulator tick by tick: the embedded one, or one started "
              "with `murk sim --lockstep` that --connect names")
@click.option("--log-dir", default="logs", show_default=True, metavar="DIR", help="where the MCAP log goes")
@click.option("--seed", type=int, default=0, show_default=True, help="embedded simulator seed")
@click.option("--sim-param", multiple=True, metavar="NAME=VALUE", help="embedded simulator parameter")
@click.option("--origin", callback=_origin, metavar="LAT,LON[,ALT]", help="the EKF origin (degrees, m AMSL of the "
              "surface) the targets are checked about at load, and where the embedded simulator starts; default: "
              "the home of the mission's first plan, else the simulator's own")
@click.option("--save", "save_path", metavar="PATH", help="where the mission's learner saves (default: its save: "
              "under --log-dir)")
@click.option("--yes", is_flag=True, help="do not ask before flying a non-loopback vehicle")
@click.option("--quiet", is_flag=True, help="no progress display")
@click.option("--foxglove", metavar="[HOST:]PORT", help="serve the run live to Foxglove over WebSocket "
              "(default host 127.0.0.1; docs/live.md)")
@click.option("--gcs-udp", metavar="HOST:PORT", help="send the vehicle's telemetry to a ground station on UDP "
              "(QGroundControl: 127.0.0.1:14550); its reads (parameters, the mission) reach the vehicle, its commands "
              "are refused (DENIED) and counted")
@click.option("--gcs-udp-commands", is_flag=True, help="let the --gcs-udp station's commands through to the vehicle")
@click.option("--signing-key", metavar="FILE", help="MAVLink 2 signing key file (murk keys new): everything murk "
              "sends is signed, unsigned answers are refused (docs/signing.md)")
@click.option("--tolerance", type=click.FloatRange(min=0.0, min_open=True), metavar="M", default=None,
              help="a QGC .plan flown directly: a leg is reached this close, horizontally (default: murk's, printed "
                   "with the other defaults it chose)")
@click.option("--via", type=click.Choice(["guided", "auto"]), default=None,
              help="a QGC .plan flown directly: GUIDED legs, or its items as one AUTO mission (default: guided)")
def run(mission, connect, connect_timeout, speedup, lockstep, log_dir, seed, sim_param, origin, save_path, yes, quiet,
        foxglove, gcs_udp, gcs_udp_commands, signing_key, tolerance, via) -> None:
    """Fly MISSION (a YAML file, the name of a shipped one: `murk missions`, or a QGroundControl .plan) and record
    everything to an MCAP log. The progress line shows vehicle time, mode, task, distance to the target and the
    link. A .plan flies as one survey of its items, then surface, with safety limits murk chooses and prints: a
    geofence about the origin a margin beyond its farthest item, max depth a margin below its deepest item
    (docs/missions.md, "A plan flown directly")."""
    from .mission import PlanFlight, is_plan
    from .resources import resolve_mission
    from .run import RunOptions, run_mission

    if speedup and lockstep:
        raise click.UsageError("--speedup and --lockstep exclude each other")
    if (speedup or sim_param) and connect:
        raise click.UsageError("--speedup and --sim-param are for the embedded simulator, not --connect")
    path = resolve_mission(mission)
    if not os.path.exists(path) and is_plan(path):
        path = _shipped_plan(path)
    if not os.path.exists(path):
        _no_such_mission(mission)
    if not is_plan(path) and (tolerance is not None or via is not None):
        raise click.UsageError("--tolerance and --via are for a QGroundControl .plan flown directly; a mission file "
                               "sets them on its survey task")
    given = {"tolerance": tolerance, "via": via}
    flight = PlanFlight(**{k: v for k, v in given.items() if v is not None})
    opts = RunOptions(mission=path, connect=connect, speedup=speedup, lockstep=lockstep,
                      log_dir=log_dir, seed=seed, yes=yes, sim_params=tuple(sim_param), quiet=quiet,
                      connect_timeout=connect_timeout, foxglove=foxglove, gcs_udp=gcs_udp,
                      gcs_udp_commands=gcs_udp_commands, origin=origin, save=save_path, signing_key=signing_key,
                      plan_flight=flight)
    result = run_mission(opts, out=click.echo, err=lambda s: click.echo(s, err=True))
    raise SystemExit(result.code)


SUGGESTED = 3  # shipped missions named for a mission that is not there


def mission_summary(path) -> str:
    """A mission file's opening comment up to the end of its first sentence (which may run over several lines),
    never cut in the middle."""
    import re

    words = []
    with open(path, encoding="utf-8") as fh:
        for line in fh:
            if not line.startswith("#"):
                break
            words.append(line.lstrip("# ").strip())
    text = " ".join(w for w in words if w)
    return re.split(r"(?<=[.!?])\s+(?=[A-Z`(])", text, maxsplit=1)[0]


def _shipped_plan(arg: str) -> str:
    """A shipped plan by its file name (`lake_survey.plan`, `missions/lake_survey.plan`), as resolve_mission finds
    the shipped missions; anything else unchanged."""
    from .resources import missions_dir

    head, base = os.path.split(arg)
    folder = missions_dir()
    if folder is not None and head.rstrip("/") in ("", "missions") and (folder / base).is_file():
        return str(folder / base)
    return arg


def _no_such_mission(name: str):
    """MISSION is neither a file nor a shipped mission: one line with the nearest shipped names, exit 2."""
    import difflib

    from .resources import MISSION_SUFFIX, shipped_missions

    base = os.path.basename(name)
    stem = base[: -len(MISSION_SUFFIX)] if base.endswith(MISSION_SUFFIX) else base
    near = difflib.get_close_matches(stem, list(shipped_missions()), n=SUGGESTED)
    hint = f"did you mean {' or '.join(near)}? " if near else ""
    click.echo(f"murk run: {name}: no such mission file and no shipped mission of that name ({hint}murk missions "
               "lists the shipped ones)", err=True)
    raise SystemExit(2)


@main.command(short_help="The shipped missions and the Foxglove layout.", epilog=examples(
    "murk missions", "murk run demo --lockstep",
    "cp $(murk missions --path demo) my_mission.yaml   a start for your own"))
@click.option("--path", "path_of", metavar="NAME", default=None, help="print just this mission's path")
def missions(path_of) -> None:
    """The mission files murk ships (fly one by name: murk run NAME) and the Foxglove layout for its logs."""
    from .resources import foxglove_layout, missions_dir, shipped_missions

    shipped = shipped_missions()
    if path_of is not None:
        if path_of not in shipped:
            raise click.ClickException(f"no shipped mission {path_of!r} (shipped: {', '.join(shipped) or 'none'})")
        click.echo(str(shipped[path_of]))
        return
    click.echo(f"missions in {missions_dir()}:")
    for name, path in shipped.items():
        click.echo(textwrap.fill(mission_summary(path), width=CONTEXT["max_content_width"],
                                 initial_indent=f"  {name:14s} ", subsequent_indent=" " * 17))
    layout = foxglove_layout()
    click.echo(f"Foxglove layout: {layout if layout else 'not shipped with this install'}")


@main.group(epilog=examples("murk logs summary logs/*.mcap", "murk logs topics logs/RUN.mcap",
                            "murk logs export logs/RUN.mcap --topic /nav/estimate --format parquet"))
def logs() -> None:
    """Analyse MCAP logs of murk runs (docs/logs.md). A file that cannot be read is one line on stderr, exit 1; a
    damaged chunk (its CRC does not match) is skipped, and every command says which and what it held."""


MAX_DAMAGE_NAMED = 3  # damaged stretches named in the one line a command says about them (the rest counted)


def _log_command(fn):
    """A log that cannot be read, or turns out unreadable midway (a message that is not JSON), is one line on
    stderr and exit 1, never a traceback."""

    @functools.wraps(fn)
    def run(*args, **kwargs):
        from .logs.read import LogError

        try:
            return fn(*args, **kwargs)
        except LogError as exc:
            _fail(str(exc))

    return run


def _fail(text: str):
    click.echo(f"murk logs: {text}", err=True)
    raise SystemExit(1)


def _open(path: str, salvage: bool = False, to: str | None = None):
    """The log at `path` (salvage: scanned chunk by chunk whatever its summary says, as recover wants), and one
    line on stderr if it is truncated or damaged: what was skipped and what was lost. `to` (what the command
    does with the messages): a log without any is refused in one line instead."""
    from .logs.read import open_log, salvage_log

    log = salvage_log(path) if salvage else open_log(path)
    if to is not None and not log.counts:
        why = " (it ends after its header)" if log.truncated and not log.damage else \
            " that could be read" if log.damage else ""
        _fail(f"{path} holds no messages{why}: nothing to {to}")
    if log.damage:
        named = "; ".join(d.describe() for d in log.damage[:MAX_DAMAGE_NAMED])
        more = len(log.damage) - MAX_DAMAGE_NAMED
        click.echo(f"murk logs: {path} is damaged: skipped {named}{f'; and {more} more' if more > 0 else ''} "
                   f"({log.losses().describe()}; what follows is from the rest)", err=True)
    elif log.truncated:
        n = sum(log.counts.values())
        click.echo(f"murk logs: {path} is truncated (no footer): read {n} messages up to the last whole record",
                   err=True)
    return log


@logs.command(epilog=examples("murk logs summary logs/20260101T120000Z_demo.mcap",
                              "murk logs summary logs/*_demo.mcap     several runs, one after the other"))
@click.argument("files", nargs=-1, required=True)
@_log_command
def summary(files) -> None:
    """Mission, outcome, events and failsafes, estimator error, tick latency, per-task summaries. A damaged log's
    figures are from its chunks that check, under a `damaged` line that names what was skipped."""
    from .logs.summary import summarize

    for i, f in enumerate(files):
        if i:
            click.echo("")
        click.echo(f"== {f}")
        for line in summarize(_open(f)).lines():
            click.echo(line)


@logs.command(epilog=examples("murk logs plot logs/RUN.mcap              PNGs in logs/RUN_plots/",
                              "murk logs plot logs/RUN.mcap --out figs"))
@click.argument("file")
@click.option("--out", "out_dir", default=None, help="folder for the PNGs (default: beside the log)")
@_log_command
def plot(file, out_dir) -> None:
    """PNG figures: top view, depth, estimator error, learning curves."""
    from .logs.plots import plot_all

    log = _open(file, to="plot")
    out_dir = out_dir or os.path.splitext(file)[0] + "_plots"
    for name, path in plot_all(log, out_dir).items():
        click.echo(f"{name}: {path}")


@logs.command(epilog=examples("murk logs topics logs/RUN.mcap",
                              "murk logs export logs/RUN.mcap --topic /nav/estimate --topic /sensors/usbl",
                              "murk logs export logs/RUN.mcap --topic all --format parquet --out tables"))
@click.argument("file")
@click.option("--topic", "topics", multiple=True, default=("all",), show_default=True,
              help="topic to export (repeatable; `murk logs topics FILE` lists them), or all")
@click.option("--format", "fmt", type=click.Choice(["csv", "parquet", "jsonl"]), default="csv", show_default=True,
              help="csv: nested objects as dotted columns (pose.position.x), each array one cell of JSON text; "
                   "parquet: the same columns, arrays as lists; jsonl: each message as logged, plus vehicle_time")
@click.option("--out", "out_dir", default=".", show_default=True, metavar="DIR")
@_log_command
def export(file, topics, fmt, out_dir) -> None:
    """Topics to CSV, Parquet or JSON lines (one file per topic)."""
    from .logs.export import export as do_export

    log = _open(file, to="export")
    chosen = log.topics if "all" in topics else list(topics)
    missing = [t for t in chosen if t not in log.counts]
    if missing:
        _fail(f"{file} has no topic {missing[0]!r} (`murk logs topics {file}` lists them)")
    for path in do_export(log, chosen, fmt, out_dir):
        click.echo(path)


@logs.command(epilog=examples("murk logs topics logs/RUN.mcap", "murk logs topics logs/RUN.mcap | grep learning"))
@click.argument("file")
@_log_command
def topics(file) -> None:
    """Every topic of a log: message count, schema, topic (the names `murk logs export --topic` takes)."""
    log = _open(file)
    schemas = {}
    for c in log.channels.values():
        schemas.setdefault(c.topic, c.schema)
    counts = log.counts
    for topic in log.topics:
        click.echo(f"{counts[topic]:8d}  {schemas[topic]:28s}  {topic}")


@logs.command(epilog=examples("murk logs recover logs/RUN.mcap            writes logs/RUN.recovered.mcap"))
@click.argument("file")
@click.option("-o", "--out", "out_path", default=None, help="output file (default FILE with .recovered.mcap)")
@_log_command
def recover(file, out_path) -> None:
    """Rewrite a killed or damaged log into a whole, indexed MCAP: every chunk whose CRC checks, before and after
    any damage (the file is scanned for chunks, its summary not trusted); says how many messages it kept and
    dropped, and the new file's metadata says so too."""
    from .logs.export import recover as do_recover
    from .logs.export import recovered_losses

    log = _open(file, salvage=True, to="recover")
    out_path = out_path or os.path.splitext(file)[0] + ".recovered.mcap"
    if os.path.abspath(out_path) == os.path.abspath(file):
        _fail(f"{file}: recover writes a new file; give -o another path than the log itself")
    written = do_recover(log, out_path)
    not_json = len(log.records) - written
    click.echo(f"{out_path}: {recovered_losses(log, written).describe()}"
               + (f" ({not_json} of them not JSON: damage where the log has no CRC)" if not_json else ""))


@logs.command(epilog=examples("murk logs compare logs/A.mcap logs/B.mcap"))
@click.argument("a")
@click.argument("b")
@_log_command
def compare(a, b) -> None:
    """Two runs side by side."""
    from .logs.summary import summarize

    sa, sb = summarize(_open(a)), summarize(_open(b))

    def fmt(v):
        return "-" if v is None else f"{v:.3g}" if isinstance(v, float) else str(v)

    rows = [("mission", sa.mission, sb.mission), ("outcome", sa.outcome, sb.outcome),
            ("duration [s]", sa.duration_s, sb.duration_s),
            ("estimator RMSE [m]", sa.estimator_rmse_m, sb.estimator_rmse_m),
            ("estimator max [m]", sa.estimator_max_m, sb.estimator_max_m), ("ticks", sa.ticks, sb.ticks),
            ("tick p50 [ms]", sa.tick_p50_ms, sb.tick_p50_ms), ("tick p99 [ms]", sa.tick_p99_ms, sb.tick_p99_ms),
            ("deadline misses", sa.deadline_misses, sb.deadline_misses),
            ("link loss [%]", sa.link_loss_percent, sb.link_loss_percent), ("tasks", len(sa.tasks), len(sb.tasks)),
            ("damaged stretches", len(sa.damage), len(sb.damage))]
    click.echo(f"{'':22s} {os.path.basename(a)[:30]:>30s} {os.path.basename(b)[:30]:>30s}")
    for name, x, y in rows:
        click.echo(f"{name:22s} {fmt(x)[:30]:>30s} {fmt(y)[:30]:>30s}")


@main.group(epilog=examples("murk keys new ~/.config/murk/rov.key",
                           "murk keys install ~/.config/murk/rov.key --connect tcp:127.0.0.1:5760"))
def keys() -> None:
    """MAVLink 2 signing keys (docs/signing.md): make one, give it to a vehicle; `murk run --signing-key FILE`
    then signs everything it sends."""


@keys.command("new", epilog=examples("murk keys new ~/.config/murk/rov.key"))
@click.argument("path")
def keys_new(path: str) -> None:
    """Write a new 32-byte key to PATH (64 hex digits, mode 0600; never over an existing file)."""
    from .keys import new_key

    try:
        new_key(path)
    except OSError as exc:
        raise click.ClickException(f"{path}: {exc.strerror}") from None
    click.echo(f"{path}: a new signing key (mode 0600). Keep it out of mission files and logs.")


@keys.command("install", epilog=examples(
    "murk keys install rov.key --connect tcp:127.0.0.1:5760        the simulator (or SITL's SERIAL0)",
    "murk keys install rov.key --connect /dev/ttyACM0,115200       a vehicle's USB port"))
@click.argument("path")
@click.option("--connect", required=True, metavar="CONN", help="pymavlink connection string to the vehicle")
@click.option("--target-system", type=click.IntRange(1, 255), default=1, show_default=True)
@click.option("--connect-timeout", type=click.FloatRange(min=0.5), default=10.0, show_default=True, metavar="S")
def keys_install(path: str, connect: str, target_system: int, connect_timeout: float) -> None:
    """Give the key in PATH to the vehicle by SETUP_SIGNING, then confirm it by a signed parameter read."""
    from .keys import KeyError_, install_key
    from .link import LinkError

    try:
        install_key(path, connect, target_system, connect_timeout)
    except (KeyError_, LinkError) as exc:
        raise click.ClickException(str(exc)) from None
    click.echo(f"{connect}: the vehicle signs with the key in {path} (a signed read was answered)")


@main.command(context_settings={"ignore_unknown_options": True, "allow_extra_args": True,
                                "help_option_names": [], "max_content_width": CONTEXT["max_content_width"]},
              add_help_option=False,
              short_help="Reproduce a figure of the dissertation (--list).", epilog=examples(
    "murk reproduce --list                      the figures, one line each",
    "murk reproduce fig5_2 --help               one figure's options",
    "murk reproduce fig5_2 --quick              a small version in seconds",
    "murk reproduce all --quick --workers 2",
    "murk reproduce fig6_4 --full --cache docs/results/trials"))
@click.argument("figure", required=False)
@click.option("--list", "list_figures", is_flag=True, help="list the figures with what each draws")
@click.pass_context
def reproduce(ctx: click.Context, figure: str | None, list_figures: bool) -> None:
    """Reproduce a figure of the dissertation, or all: PNG + CSV + claim table, written under --out (default
    results/FIGURE, in the current directory). FIGURE --help lists the figure's options: --quick | --full,
    --workers N, --ray local|auto|HOST:PORT, --out DIR, --cache DIR, --fresh, --seed S, --quiet (docs/sweeps.md).

    \b
    Extras: fig5_3, fig6_3, fig6_4, fig6_5 and fig6_6 run on the core install; every other figure (chapters 3, 4
    and 8, and chapter 5's others) needs the learning extra: pip install 'murk-marine[learning]'. --ray needs
    pip install 'murk-marine[ray]'."""
    from .reproduce import ReproduceError, describe_figures, reproduce_all, reproduce_one

    if list_figures:
        figures = describe_figures()
        width = max(len(name) for name, _ in figures)
        for name, what in figures:
            click.echo(f"{name:{width}s} {what}")
        click.echo(f"{'all':{width}s} every figure in turn")
        ctx.exit(0)
    if figure is None or figure in ("-h", "--help"):
        from .reproduce import FIGURES

        click.echo(ctx.get_help() + f"\n\nFigures: {', '.join(FIGURES)}, or all (murk reproduce --list).")
        ctx.exit(0 if figure else 2)
    try:
        if figure == "all":
            reproduce_all(list(ctx.args))
        else:
            reproduce_one(figure, list(ctx.args))
    except ReproduceError as exc:
        click.echo(f"murk reproduce: {exc}", err=True)
        ctx.exit(exc.code)


@main.group(epilog=examples("murk trials list --cache docs/results/trials",
                            "murk trials compact --cache docs/results/trials",
                            "murk trials rekey ch4_drive --cache docs/results/trials --only learner=tabular",
                            "murk trials rekey fig3_4 --cache docs/results/trials --verify 3 --dry-run"))
def trials() -> None:
    """The trial cache of `murk reproduce`: which folders are current, folding them into one compact file each,
    and carrying finished trials over an edit that leaves their results alone (docs/sweeps.md)."""


@trials.command("list", epilog=examples("murk trials list --cache docs/results/trials",
                                        "murk trials list --cache docs/results/trials ch4_drive fig3_4"))
@click.option("--cache", required=True, help="the trial cache's folder (murk reproduce --cache)")
@click.argument("sweeps", nargs=-1)
def trials_list(cache, sweeps) -> None:
    """Each sweep's code-hash folders: trials held, whether the folder is the current code's or stale, and how many
    of its trials are in its compact file, its journal (a stopped sweep's) and JSON files (the layout before)."""
    from learning.experiments.sweep import SweepError
    from learning.experiments.sweep.rekey import folders

    if not os.path.isdir(cache):
        raise click.ClickException(f"no trial cache at {cache}")
    for sweep in sweeps or sorted(n for n in os.listdir(cache) if os.path.isdir(os.path.join(cache, n))):
        try:
            found = folders(cache, sweep)
        except SweepError as exc:
            raise click.ClickException(str(exc)) from None
        for f in found:
            click.echo(f"{sweep:18s} {f.digest}  {len(f.records):5d} trials  {'stale' if f.stale else 'current':7s}  "
                       f"{f.compact} compact, {f.journal} journal, {f.json_files} JSON files")


@trials.command("compact", epilog=examples(
    "murk trials compact --cache docs/results/trials            every sweep",
    "murk trials compact --cache docs/results/trials ch6_pg     one sweep"))
@click.option("--cache", required=True, help="the trial cache's folder (murk reproduce --cache)")
@click.argument("sweeps", nargs=-1)
def trials_compact(cache, sweeps) -> None:
    """Fold each code-hash folder's trials (its per-trial JSON files of the layout before, a stopped sweep's
    journal) into its one compact file, trials.jsonl.xz; it is read back and compared before they are removed."""
    from learning.experiments.sweep import SweepError
    from learning.experiments.sweep.compact import compact_cache

    try:
        reports, alone = compact_cache(cache, tuple(sweeps))
    except SweepError as exc:
        raise click.ClickException(str(exc)) from None
    for r in reports:
        click.echo(r.line())
    for sweep in alone:
        click.echo(f"{sweep}: no code-hash folders (not a sweep's trials): left alone")
    if any(r.done.unreadable for r in reports):
        raise SystemExit(1)


@trials.command("rekey", epilog=examples(
    "murk trials rekey fig3_4 --cache docs/results/trials            every stratum's cheapest trial re-run",
    "murk trials rekey ch4_drive --cache docs/results/trials --only learner=tabular --verify 2",
    "murk trials rekey fig8_1 --cache docs/results/trials --dry-run  compare, move nothing"))
@click.argument("sweep")
@click.option("--cache", required=True, help="the trial cache's folder (murk reproduce --cache)")
@click.option("--verify", default=1, show_default=True, type=int,
              help="trials re-run per stratum (each combination of the config's text fields), cheapest first")
@click.option("--only", "only", multiple=True, metavar="FIELD=VALUE",
              help="carry only trials whose config has this value (repeatable; a list config's by place: 0=qr); "
                   "the rest stay stale")
@click.option("--from", "sources", multiple=True, metavar="HASH",
              help="carry only these stale folders (repeatable; default: every stale folder, each checked)")
@click.option("--dry-run", is_flag=True, help="re-run and compare, move nothing")
def trials_rekey(sweep, cache, verify, only, sources, dry_run) -> None:
    """Re-run the cheapest cached trials of every stratum under the current code; if every result is identical,
    file the stale folders' trials under the current code hash (exit 1, nothing moved, when one differs)."""
    import logging

    from learning.experiments.sweep import SweepError
    from learning.experiments.sweep.rekey import rekey

    pairs = {}
    for item in only:
        field, sep, value = item.partition("=")
        if not sep or not field:
            raise click.ClickException(f"--only wants FIELD=VALUE, got {item!r}")
        pairs[field] = value
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    try:
        report = rekey(cache, sweep, verify, pairs, dry_run, list(sources))
    except SweepError as exc:
        raise click.ClickException(str(exc)) from None
    for line in report.lines():
        click.echo(line)
    if dry_run and report.ok:
        click.echo(f"{sweep}: --dry-run: nothing moved")
    if not report.ok:
        raise SystemExit(1)


@main.command(short_help="Run the benchmarks (a source checkout).", epilog=examples(
    "murk bench                                 every benchmark (a source checkout)",
                              "murk bench --only sim_realtime --only log_read"))
@click.option("--only", multiple=True, metavar="NAME", help="run just these benchmarks (file stems)")
def bench(only) -> None:
    """Run the benchmarks in benchmarks/ and print a table of their JSON results (docs/benchmarks.md)."""
    import json
    import subprocess

    from .resources import benchmarks_dir

    root = benchmarks_dir()
    if root is None:
        click.echo("murk bench: the benchmarks are not installed with murk: they are the benchmarks/ folder of a "
                   "source checkout of murk (run murk bench there, or make bench)", err=True)
        raise SystemExit(1)
    names = sorted(p.stem for p in root.glob("*.py"))
    unknown = [n for n in only if n not in names]
    if unknown:
        raise click.UsageError(f"no benchmark {unknown[0]!r} (benchmarks: {', '.join(names)})")
    for name in names:
        if only and name not in only:
            continue
        proc = subprocess.run([sys.executable, str(root / f"{name}.py")], capture_output=True, text=True)
        last = (proc.stdout.strip().splitlines() or ["{}"])[-1]
        try:
            result = json.loads(last)
        except ValueError:
            result = {"error": proc.stderr.strip().splitlines()[-1:] or "no output"}
        click.echo(f"{name:16s} {json.dumps(result)}")


@logs.command(epilog=examples("murk logs replay logs/RUN_rings.mcap --task learn_spgp --save rings.npz",
                              "murk logs replay logs/RUN.mcap --task learn_spgp --load rings.npz --no-learn "
                              "--out v.csv"))
@click.argument("file")
@click.option("--task", required=True, help="the learner task whose transitions to replay (learn_spgp)")
@click.option("--load", "load_path", default=None, help="a saved learner to evaluate / update instead of the log's")
@click.option("--learn/--no-learn", default=True, show_default=True, help="update the learner with the transitions")
@click.option("--save", "save_path", default=None, help="save the learner after the replay (.npz)")
@click.option("--out", "out_csv", default=None, help="CSV of each transition's value mean, variance and reward")
@_log_command
def replay(file, task, load_path, learn, save_path, out_csv) -> None:
    """Feed a run's logged transitions to a learner offline."""
    import numpy as np

    from .logs.replay import ReplayError
    from .logs.replay import replay as do_replay

    log = _open(file)
    try:
        res = do_replay(log, task, load_path, learn)
    except (ReplayError, ValueError, OSError) as exc:  # a learner file that does not fit; a message not JSON
        _fail(str(exc))
    click.echo(f"replayed {res.transitions} transitions of {task}; learner now holds {res.learner.t}")
    if len(res.rewards):
        err = res.predictions[:, 0] - res.rewards
        click.echo(f"value mean vs immediate reward: mean difference {err.mean():.3f}")
    if save_path:
        res.learner.save(save_path)
        click.echo(f"saved: {save_path}")
    if out_csv:
        np.savetxt(out_csv, np.column_stack([res.predictions, res.rewards]), delimiter=",",
                   header="value_mean,value_var,reward", comments="")
        click.echo(f"wrote: {out_csv}")


@main.command(short_help="Continual distributional learning on the road network.",
              epilog=examples("murk drive --steps 20000 --policy ssd",
                              "murk drive --policy tolerance --margin 0.1 --log-dir /tmp/drive --save ssd.npz",
                              "murk drive --load ssd.npz --steps 50000"))
@click.option("--steps", type=click.IntRange(min=1), default=100_000, show_default=True)
@click.option("--atoms", type=click.IntRange(min=1), default=32, show_default=True)
@click.option("--policy", type=click.Choice(["greedy", "ssd", "tolerance"]), default="greedy", show_default=True,
              help="the target policy")
@click.option("--margin", type=click.FloatRange(min=0.0), default=0.05, show_default=True,
              help="tolerance-SSD's margin (return units)")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--log-dir", default="logs", show_default=True, metavar="DIR",
              help="where the MCAP log goes (drive-<policy>-<seed>.mcap), as for murk run")
@click.option("--log", "log_path", default=None, metavar="PATH", help="the MCAP file itself (the old spelling; "
              "--log-dir is the one murk run also takes)")
@click.option("--load", "load_path", default=None, help="continue from a saved learner (.npz)")
@click.option("--save", "save_path", default=None, help="save the learner at the end (.npz)")
@click.option("--quiet", is_flag=True, help="no progress bar")
def drive(steps, atoms, policy, margin, seed, log_dir, log_path, load_path, save_path, quiet) -> None:
    """Continual distributional learning on the road network (the companion driving module; needs the learning
    extra)."""
    from .drive import DriveConfig
    from .drive import drive as run_drive

    log_path = log_path or os.path.join(log_dir, f"drive-{policy}-{seed}.mcap")
    try:
        res = run_drive(DriveConfig(steps=steps, atoms=atoms, policy=policy, margin=margin, seed=seed,
                                    log_path=log_path, progress=not quiet, load=load_path, save=save_path))
    except ValueError as exc:  # a bad learner file: one line, no traceback
        raise click.ClickException(str(exc)) from None
    for step, ret, n, goal in res.evaluations:
        click.echo(f"evaluation at step {step}: return {ret:.2f} in {n} steps"
                   f"{'' if goal else ' (no goal reached)'}; optimal {res.optimal_return:.2f}")
    import numpy as np

    classes = np.bincount(np.array(res.ssd_classes) + 1, minlength=3) if res.ssd_classes else np.zeros(3, int)
    click.echo(f"split vertex: {res.split_visits} visits; SSD classification none/a0/a1 = "
               f"{classes[0]}/{classes[1]}/{classes[2]}; taxi rides {res.taxi_rides}; "
               f"{res.steps_per_s:.0f} steps/s; log {log_path}")
    click.echo(f"next: murk logs summary {log_path}")
