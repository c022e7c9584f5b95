"""The `murk` command line. Each subcommand is a thin door onto a module that does the work."""

from __future__ import annotations

import os

import click


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
def main() -> None:
    """murk: fly an ArduSub vehicle (real or simulated) and learn to navigate under uncertainty."""


@main.command(context_settings={"ignore_unknown_options": True, "allow_extra_args": True,
                                "help_option_names": []}, add_help_option=False)
@click.pass_context
def sim(ctx: click.Context) -> None:
    """Run the simulated vehicle (options: murk sim --help)."""
    from vehicle_sim.cli import main as sim_main

    ctx.exit(sim_main(list(ctx.args), prog="murk sim"))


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


@main.command()
@click.argument("mission")  # read by autonomy/mission.py, which gives a directory or a device its one line
@click.option("--connect", metavar="CONN", help="pymavlink connection string (udpin:0.0.0.0:14550, tcp:HOST:5760, "
              "/dev/ttyACM0,115200); default: the mission's, else the embedded simulator")
@click.option("--speedup", type=click.FloatRange(min=0.01), help="embedded simulator speed-up (default 1)")
@click.option("--lockstep", is_flag=True, help="drive the simulator tick by tick: the embedded one, or one started "
              "with `murk sim --lockstep` that --connect names")
@click.option("--log-dir", default="logs", show_default=True, help="where the MCAP log goes")
@click.option("--seed", type=int, default=0, show_default=True, help="embedded simulator seed")
@click.option("--sim-param", multiple=True, metavar="NAME=VALUE", help="embedded simulator parameter")
@click.option("--origin", callback=_origin, metavar="LAT,LON[,ALT]", help="the EKF origin (degrees, m AMSL of the "
              "surface) the targets are checked about at load, and where the embedded simulator starts; default: "
              "the home of the mission's first plan, else the simulator's own")
@click.option("--save", "save_path", metavar="PATH", help="where the mission's learner saves (default: its save: "
              "under --log-dir)")
@click.option("--yes", is_flag=True, help="do not ask before flying a non-loopback vehicle")
@click.option("--quiet", is_flag=True, help="no progress display")
def run(mission, connect, speedup, lockstep, log_dir, seed, sim_param, origin, save_path, yes, quiet) -> None:
    """Fly MISSION (a YAML file) and record everything to an MCAP log."""
    from .run import RunOptions, run_mission

    if speedup and lockstep:
        raise click.UsageError("--speedup and --lockstep exclude each other")
    if (speedup or sim_param) and connect:
        raise click.UsageError("--speedup and --sim-param are for the embedded simulator, not --connect")
    opts = RunOptions(mission=mission, connect=connect, speedup=speedup, lockstep=lockstep, log_dir=log_dir, seed=seed,
                      yes=yes, sim_params=tuple(sim_param), quiet=quiet, origin=origin, save=save_path)
    result = run_mission(opts, out=click.echo, err=lambda s: click.echo(s, err=True))
    raise SystemExit(result.code)


@main.group()
def logs() -> None:
    """Analyse MCAP logs of murk runs."""


def _open(path: str):
    from .logs.read import LogError, open_log

    try:
        log = open_log(path)
    except LogError as exc:
        click.echo(f"murk logs: {exc}", err=True)
        raise SystemExit(1) from None
    if log.truncated:
        n = sum(log.counts.values())
        click.echo(f"murk logs: {path} is truncated (no footer): read {n} messages up to the last whole record",
                   err=True)
    return log


@logs.command()
@click.argument("files", nargs=-1, required=True)
def summary(files) -> None:
    """Mission, outcome, events and failsafes, estimator error, tick latency, per-task summaries."""
    from .logs.summary import summarize

    for i, f in enumerate(files):
        if i:
            click.echo("")
        click.echo(f"== {f}")
        for line in summarize(_open(f)).lines():
            click.echo(line)


@logs.command()
@click.argument("file")
@click.option("--out", "out_dir", default=None, help="folder for the PNGs (default: beside the log)")
def plot(file, out_dir) -> None:
    """PNG figures: top view, depth, estimator error, learning curves."""
    from .logs.plots import plot_all

    log = _open(file)
    out_dir = out_dir or os.path.splitext(file)[0] + "_plots"
    for name, path in plot_all(log, out_dir).items():
        click.echo(f"{name}: {path}")


@logs.command()
@click.argument("file")
@click.option("--topic", "topics", multiple=True, required=True, help="topic to export (repeatable)")
@click.option("--format", "fmt", type=click.Choice(["csv", "parquet", "jsonl"]), default="csv", show_default=True)
@click.option("--out", "out_dir", default=".", show_default=True)
def export(file, topics, fmt, out_dir) -> None:
    """Topics to CSV, Parquet or JSON lines (one file per topic)."""
    from .logs.export import export as do_export

    log = _open(file)
    missing = [t for t in topics if t not in log.counts]
    if missing:
        click.echo(f"murk logs: {file} has no topic {missing[0]!r} (see `murk logs summary`; topics: "
                   f"{', '.join(log.topics[:8])}, ...)", err=True)
        raise SystemExit(1)
    for path in do_export(log, list(topics), fmt, out_dir):
        click.echo(path)


@logs.command()
@click.argument("file")
@click.option("-o", "--out", "out_path", default=None, help="output file (default FILE with .recovered.mcap)")
def recover(file, out_path) -> None:
    """Rewrite a truncated log into a whole, indexed MCAP."""
    from .logs.export import recover as do_recover

    log = _open(file)
    out_path = out_path or os.path.splitext(file)[0] + ".recovered.mcap"
    n = do_recover(log, out_path)
    click.echo(f"{out_path}: {n} messages")


@logs.command()
@click.argument("a")
@click.argument("b")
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
            ("link loss [%]", sa.link_loss_percent, sb.link_loss_percent), ("tasks", len(sa.tasks), len(sb.tasks))]
    click.echo(f"{'':22s} {os.path.basename(a)[:30]:>30s} {os.path.basename(b)[:30]:>30s}")
    for name, x, y in rows:
        click.echo(f"{name:22s} {fmt(x)[:30]:>30s} {fmt(y)[:30]:>30s}")


@main.command(context_settings={"ignore_unknown_options": True, "allow_extra_args": True,
                                "help_option_names": []}, add_help_option=False)
@click.argument("figure", required=False)
@click.pass_context
def reproduce(ctx: click.Context, figure: str | None) -> None:
    """Reproduce a figure of the dissertation, or all: PNG + CSV + claim table. FIGURE --help lists the options:
    --quick | --full, --workers N, --ray local|auto|HOST:PORT, --out DIR, --cache DIR, --fresh, --quiet."""
    from learning.experiments import FIGURES

    from .reproduce import ReproduceError, reproduce_all, reproduce_one

    if figure is None or figure in ("-h", "--help"):
        click.echo(ctx.get_help() + f"\n\nFigures: {', '.join(FIGURES)}, or all.")
        ctx.exit(0 if figure else 2)
    try:
        if figure == "all":
            reproduce_all(list(ctx.args))
        else:
            reproduce_one(figure, list(ctx.args))
    except ReproduceError as exc:
        click.echo(f"murk reproduce: {exc}", err=True)
        ctx.exit(exc.code)


@main.command()
@click.option("--only", multiple=True, help="run just these benchmarks (file stems)")
def bench(only) -> None:
    """Run the benchmarks in benchmarks/ and print a table of their JSON results."""
    import json
    import subprocess
    import sys

    root = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "benchmarks")
    names = sorted(f[:-3] for f in os.listdir(root) if f.endswith(".py"))
    for name in names:
        if only and name not in only:
            continue
        proc = subprocess.run([sys.executable, os.path.join(root, f"{name}.py")], capture_output=True, text=True)
        last = (proc.stdout.strip().splitlines() or ["{}"])[-1]
        try:
            result = json.loads(last)
        except ValueError:
            result = {"error": proc.stderr.strip().splitlines()[-1:] or "no output"}
        click.echo(f"{name:16s} {json.dumps(result)}")


@logs.command()
@click.argument("file")
@click.option("--task", required=True, help="the learner task whose transitions to replay (learn_spgp)")
@click.option("--load", "load_path", default=None, help="a saved learner to evaluate / update instead of the log's")
@click.option("--learn/--no-learn", default=True, show_default=True, help="update the learner with the transitions")
@click.option("--save", "save_path", default=None, help="save the learner after the replay (.npz)")
@click.option("--out", "out_csv", default=None, help="CSV of each transition's value mean, variance and reward")
def replay(file, task, load_path, learn, save_path, out_csv) -> None:
    """Feed a run's logged transitions to a learner offline."""
    import numpy as np

    from .logs.replay import ReplayError
    from .logs.replay import replay as do_replay

    log = _open(file)
    try:
        res = do_replay(log, task, load_path, learn)
    except (ReplayError, ValueError, OSError) as exc:
        click.echo(f"murk logs: {exc}", err=True)
        raise SystemExit(1) from None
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


@main.command()
@click.option("--steps", type=click.IntRange(min=1), default=100_000, show_default=True)
@click.option("--atoms", type=click.IntRange(min=1), default=32, show_default=True)
@click.option("--policy", type=click.Choice(["greedy", "ssd", "tolerance"]), default="greedy", show_default=True,
              help="the target policy")
@click.option("--margin", type=click.FloatRange(min=0.0), default=0.05, show_default=True,
              help="tolerance-SSD's margin (return units)")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--log", "log_path", default=None, help="MCAP path (default logs/drive-<policy>-<seed>.mcap)")
@click.option("--load", "load_path", default=None, help="continue from a saved learner (.npz)")
@click.option("--save", "save_path", default=None, help="save the learner at the end (.npz)")
@click.option("--quiet", is_flag=True, help="no progress bar")
def drive(steps, atoms, policy, margin, seed, log_path, load_path, save_path, quiet) -> None:
    """Continual distributional learning on the road network (the companion driving module)."""
    from .drive import DriveConfig
    from .drive import drive as run_drive

    log_path = log_path or os.path.join("logs", f"drive-{policy}-{seed}.mcap")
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
