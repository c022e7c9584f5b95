"""What every experiment shares: its command line, the claim table, and writing PNG + CSV."""

from __future__ import annotations

import argparse
import csv
import os
from collections.abc import Iterable
from dataclasses import dataclass

import matplotlib

from .sweep import SweepOptions, SweepReport, TrialsFailed, default_cache

matplotlib.use("Agg")

SAME_AS_DEFAULT = "the full protocol; for this figure the same as the default (the reproduction issues may raise it)"


VERDICTS = ("holds", "does not hold", "not separated", "not converged")


@dataclass
class Claim:
    claim: str  # what the dissertation says
    ours: str  # what we measured
    holds: bool
    mode: str  # quick | full, and the trial count
    test: str = ""  # the statistical test and its result (tables that state one print the verdict column)
    verdict: str = ""  # one of VERDICTS; "" = yes / no from `holds`

    def __post_init__(self):
        if self.verdict and self.verdict not in VERDICTS:
            raise ValueError(f"a claim's verdict is one of {VERDICTS}, got {self.verdict!r}")


def parse(name: str, argv: list[str] | None, doc: str, full: str = SAME_AS_DEFAULT) -> argparse.Namespace:
    """The options every figure takes; `full` says what --full runs (where it differs from the default).
    args.sweep holds the sweep engine's options (learning/experiments/sweep)."""
    ap = argparse.ArgumentParser(prog=f"murk reproduce {name}", description=doc,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    size = ap.add_mutually_exclusive_group()
    size.add_argument("--quick", action="store_true", help="a small version that runs in under 10 s")
    size.add_argument("--full", action="store_true", help=full)
    ap.add_argument("--workers", type=int, default=None,
                    help="trials at once: processes here (default 1), or the CPUs of a --ray local cluster "
                         "(default: every core), or at most this many in flight on a cluster")
    ap.add_argument("--ray", metavar="local|auto|HOST:PORT", default=None,
                    help="run the trials on Ray: a fresh cluster in this process (local), the cluster RAY_ADDRESS "
                         "or a running head names (auto), or the head at HOST:PORT")
    ap.add_argument("--out", default=".", help="folder for the PNG and CSV")
    ap.add_argument("--cache", default=None, help="folder of finished trials, so a stopped sweep resumes "
                                                  "(default: OUT/trials)")
    ap.add_argument("--fresh", action="store_true", help="recompute every trial, ignoring (and overwriting) the cache")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    if args.workers is not None and args.workers < 1:
        ap.error(f"--workers must be at least 1 (got {args.workers})")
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


def claim_table(claims: list[Claim]) -> str:
    if any(c.verdict for c in claims):  # rows with a statistical test: holds / does not hold / not separated
        lines = ["| dissertation's claim | ours | test | verdict | mode |", "|---|---|---|---|---|"]
        lines += [f"| {c.claim} | {c.ours} | {c.test} | {c.verdict or ('holds' if c.holds else 'does not hold')} "
                  f"| {c.mode} |" for c in claims]
        return "\n".join(lines)
    lines = ["| dissertation's claim | ours | holds? | mode |", "|---|---|---|---|"]
    lines += [f"| {c.claim} | {c.ours} | {'yes' if c.holds else 'no'} | {c.mode} |" for c in claims]
    return "\n".join(lines)
