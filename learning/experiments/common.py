"""What every experiment shares: its command line, the claim table, and writing PNG + CSV."""

from __future__ import annotations

import argparse
import csv
import os
import textwrap
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import matplotlib

from .sweep import SweepOptions, SweepReport, TrialsFailed, default_cache

matplotlib.use("Agg")

SAME_AS_DEFAULT = "the full protocol; for this figure the same as the default (the reproduction issues may raise it)"
RESULTS = "results"  # --out's default is RESULTS/<figure>, under the current directory
HELP_WIDTH = 120  # characters of a line of `murk reproduce FIG --help`, as click's help of the other commands


VERDICTS = ("holds", "does not hold", "not separated", "not converged", "not run")


@dataclass
class Claim:
    claim: str  # what the dissertation says
    ours: str  # what we measured
    holds: bool
    mode: str  # quick | full, and the trial count
    verdict: str = ""  # one of VERDICTS (claim_tests.py decides them); "" = yes / no from `holds`
    test: str = ""  # the statistical test and its result, where `ours` does not already state it

    def __post_init__(self):
        if self.verdict and self.verdict not in VERDICTS:
            raise ValueError(f"a claim's verdict is one of {VERDICTS}, got {self.verdict!r}")


class ClickStyleHelp(argparse.RawDescriptionHelpFormatter):
    """A figure's --help laid out as the other murk commands' (click's): "Usage: ... [OPTIONS]", the description
    indented, then "Options:" with each flag's help and its default."""

    def __init__(self, prog: str):
        super().__init__(prog, max_help_position=30, width=HELP_WIDTH)

    def add_usage(self, usage, actions, groups, prefix=None):
        super().add_usage(usage, actions, groups, prefix="Usage: ")


def parse(name: str, argv: list[str] | None, doc: str, full: str = SAME_AS_DEFAULT,
          extra: Callable[[argparse.ArgumentParser], None] | None = None) -> argparse.Namespace:
    """The options every figure takes; `full` says what --full runs (where it differs from the default); `extra`
    adds a figure's own flags. args.sweep holds the sweep engine's options (learning/experiments/sweep). The
    figure's files go under --out, by default RESULTS/<name> (`all`: each figure's own)."""
    out_default = os.path.join(RESULTS, "FIGURE" if name == "all" else name)
    ap = argparse.ArgumentParser(prog=f"murk reproduce {name}", usage=f"murk reproduce {name} [OPTIONS]",
                                 description=textwrap.indent(doc.strip(), "  "), formatter_class=ClickStyleHelp,
                                 add_help=False)
    opts = ap.add_argument_group("Options")
    size = opts.add_mutually_exclusive_group()
    size.add_argument("--quick", action="store_true", help="a small version that runs in under 10 s")
    size.add_argument("--full", action="store_true", help=full)
    opts.add_argument("--workers", type=int, default=None, metavar="N",
                      help="trials at once: processes here (default 1), or the CPUs of a --ray local cluster "
                           "(default: every core), or at most this many in flight on a cluster")
    opts.add_argument("--ray", metavar="local|auto|HOST:PORT", default=None,
                      help="run the trials on Ray (pip install 'murk-marine[ray]'): a fresh cluster in this process "
                           "(local), the cluster RAY_ADDRESS or a running head names (auto), or the head at HOST:PORT")
    opts.add_argument("--out", default=None, metavar="DIR",
                      help=f"folder for the PNG, the CSV and the trial cache  [default: {out_default}]")
    opts.add_argument("--cache", default=None, metavar="DIR",
                      help="folder of finished trials, so a stopped sweep resumes  [default: OUT/trials]")
    opts.add_argument("--fresh", action="store_true", help="recompute every trial, ignoring (and overwriting) the "
                                                           "cache")
    opts.add_argument("--quiet", action="store_true", help="no progress bar")
    opts.add_argument("--seed", type=int, default=0, metavar="S",
                      help="the base seed of the figure's trials: the same seed, the same figure  [default: 0]")
    opts.add_argument("-h", "--help", action="help", help="Show this message and exit.")
    if extra is not None:
        extra(ap)
    args = ap.parse_args(argv)
    if args.workers is not None and args.workers < 1:
        ap.error(f"--workers must be at least 1 (got {args.workers})")
    if args.out is None:
        args.out = os.path.join(RESULTS, name)
    args.sweep = SweepOptions(workers=args.workers, ray=args.ray, cache=args.cache or default_cache(args.out),
                              fresh=args.fresh, quiet=args.quiet)
    return args


def mode_name(args: argparse.Namespace) -> str:
    """quick, full (--full) or default: the first word of every claim row's mode."""
    return "quick" if args.quick else "full" if args.full else "default"


def write_csv(path: str, header: list[str], rows: Iterable[Iterable]) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)


def finish(name: str, out: str, fig, header: list[str], rows: list, claims: list[Claim],
           reports: Iterable[SweepReport] = ()) -> list[Claim]:
    """Write the PNG and CSV, print the claim table; then, if any trial of the sweeps failed, say so (the rows
    above come from the others) and raise TrialsFailed so the exit status says the figure is incomplete."""
    import matplotlib.pyplot as plt

    os.makedirs(out, exist_ok=True)
    png, csv_path = os.path.join(out, f"{name}.png"), os.path.join(out, f"{name}.csv")
    fig.tight_layout()
    fig.savefig(png, dpi=90)
    plt.close(fig)
    write_csv(csv_path, header, rows)
    print(f"{name}: wrote {png} and {csv_path}")
    print(claim_table(claims))
    failed = [r for r in reports if r.failures]
    for r in failed:
        print(f"{r.failed_line()}: the rows above use the other {r.total - len(r.failures)}")
    if failed:
        raise TrialsFailed("; ".join(r.failed_line() for r in failed))
    return claims


def cell(text: str) -> str:
    """Text as one markdown table cell: a literal | (|ratio - 1|) escaped, so it does not end the cell."""
    return str(text).replace("|", "\\|")


def claim_table(claims: list[Claim]) -> str:
    if any(c.verdict for c in claims):  # rows with a statistical test: holds / does not hold / not separated
        lines = ["| dissertation's claim | ours | test | verdict | mode |", "|---|---|---|---|---|"]
        lines += ["| " + " | ".join(cell(x) for x in (c.claim, c.ours, c.test, c.verdict or (
            "holds" if c.holds else "does not hold"), c.mode)) + " |" for c in claims]
        return "\n".join(lines)
    lines = ["| dissertation's claim | ours | holds? | mode |", "|---|---|---|---|"]
    lines += ["| " + " | ".join(cell(x) for x in (c.claim, c.ours, c.verdict or ("yes" if c.holds else "no"), c.mode))
              + " |" for c in claims]
    return "\n".join(lines)
