"""`murk reproduce FIG | all`: run one figure's experiment (learning/experiments/FIG.py, or autonomy/experiments/FIG.py
for a figure that flies the simulated vehicle) or every figure in turn
on the sweep engine (learning/experiments/sweep, docs/sweeps.md). Exit status: 0 drawn; 1 a sweep that could not
start, or a figure drawn without some failed trials (or with nothing to draw); 2 an unknown figure or bad option."""

from __future__ import annotations

import ast
import importlib
import importlib.util
import re
import sys

from learning.experiments import FIGURES as LEARNING_FIGURES
from learning.experiments.sweep import SweepError, TrialsFailed

from . import DISTRIBUTION

# figures that fly the simulated vehicle need autonomy, so they live in autonomy/experiments (learning imports
# nothing of ours); `murk reproduce` knows both
VEHICLE_FIGURES = ("fig5_7",)
FIGURES = LEARNING_FIGURES + VEHICLE_FIGURES


def figure_module(figure: str) -> str:
    return f"autonomy.experiments.{figure}" if figure in VEHICLE_FIGURES else f"learning.experiments.{figure}"

EXIT_INCOMPLETE, EXIT_USAGE = 1, 2
EXIT_MISSING_EXTRA = 1  # an optional dependency is not installed: said before any trial runs
# The figures that run on a core install (`pip install murk-marine`): every other one needs the learning extra.
# Measured by running each --quick where none of the learning extra's modules imports (tests/test_first_hour.py
# runs a core figure and two others that way).
CORE_FIGURES = ("fig5_3", "fig6_3", "fig6_4", "fig6_5", "fig6_6")
LEARNING_MODULES = ("torch", "gymnasium", "numba", "Box2D")  # what the learning extra installs (pyproject.toml)
RAY_MODULE = "ray"
HELP_FLAGS = ("-h", "--help")
LIST_LINE = 120  # characters of a line of `murk reproduce --list`: the figure's name, a space, its description
ALL_DOC = ("Every figure in turn with the same options (the figure-specific ones, such as fig5_6's --episodes, "
           "are for one figure only). With --ray, one Ray session serves them all.")


class ReproduceError(RuntimeError):
    def __init__(self, message: str, code: int):
        super().__init__(message)
        self.code = code


def _main(figure: str):
    if figure not in FIGURES:
        raise ReproduceError(f"unknown figure {figure!r} (available: {', '.join(FIGURES)}, or all)", EXIT_USAGE)
    return importlib.import_module(figure_module(figure)).main


def describe_figures() -> list[tuple[str, str]]:
    """(figure, the first sentence of its module docstring), read from the source without importing it (so the
    list needs neither torch nor the figure's own dependencies)."""
    out = []
    width = LIST_LINE - 1 - max(len(f) for f in FIGURES)
    for figure in FIGURES:
        spec = importlib.util.find_spec(figure_module(figure))
        with open(spec.origin, encoding="utf-8") as fh:
            doc = ast.get_docstring(ast.parse(fh.read())) or ""
        paragraph = " ".join(doc.split("\n\n")[0].split())
        title = re.sub(r"^Fig\. [\d.]+:\s*", "", paragraph)
        first = re.split(r"(?<=[a-z0-9)])\. (?=[A-Z])", title, maxsplit=1)[0].rstrip(".")
        out.append((figure, first if len(first) <= width else first[: width - 3].rstrip() + "..."))
    return out


def needs_learning(figure: str) -> bool:
    return figure not in CORE_FIGURES


def _importable(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):  # a finder that refuses it; a module left half-imported
        return False


def missing_extra(figure: str, argv: list[str]) -> str | None:
    """What `murk reproduce FIGURE ARGV` needs that is not installed, as one line naming the extra to install, or
    None. Asked before any trial runs (a trial would fail on it, each with its traceback); --help needs nothing."""
    if any(a in HELP_FLAGS for a in argv):
        return None
    figures = FIGURES if figure == "all" else (figure,)
    command = " ".join(["murk reproduce", figure, *argv])
    if any(needs_learning(f) for f in figures):
        absent = [m for m in LEARNING_MODULES if not _importable(m)]
        if absent:
            alone = f"; without it only {', '.join(CORE_FIGURES)} run" if figure == "all" else ""
            return (f"{figure} needs the learning extra ({', '.join(absent)} not installed): pip install "
                    f"'{DISTRIBUTION}[learning]', then {command}{alone}")
    if any(a == "--ray" or a.startswith("--ray=") for a in argv) and not _importable(RAY_MODULE):
        return f"--ray needs Ray, which is not installed: pip install '{DISTRIBUTION}[ray]', then {command}"
    return None


def _check_extras(figure: str, argv: list[str]) -> None:
    problem = missing_extra(figure, argv)
    if problem:
        raise ReproduceError(problem, EXIT_MISSING_EXTRA)


def reproduce_one(figure: str, argv: list[str]) -> None:
    main = _main(figure)
    _check_extras(figure, argv)
    try:
        main(argv)
    except (SweepError, TrialsFailed) as exc:
        raise ReproduceError(str(exc), EXIT_INCOMPLETE) from exc


def reproduce_all(argv: list[str]) -> None:
    """Every figure with the same options. A figure with failed trials does not stop the others (its trials
    are cached; a re-run computes only the failed ones); the exit status says which were incomplete."""
    from learning.experiments.common import parse

    args = parse("all", argv, ALL_DOC)  # the options every figure takes: --help, and bad input, stop here
    _check_extras("all", argv)
    try:
        if args.ray is None:
            incomplete = _each_figure(argv)
        else:
            from learning.experiments.sweep.ray_backend import ray_session

            with ray_session(args.ray, args.workers, args.quiet):
                incomplete = _each_figure(argv)
    except SweepError as exc:
        raise ReproduceError(str(exc), EXIT_INCOMPLETE) from exc
    print(f"all: {len(FIGURES) - len(incomplete)} of {len(FIGURES)} figures complete"
          + (f"; incomplete: {', '.join(incomplete)}" if incomplete else ""))
    if incomplete:
        raise ReproduceError(f"incomplete: {', '.join(incomplete)} (the failed trials are reported above)",
                             EXIT_INCOMPLETE)


def _each_figure(argv: list[str]) -> list[str]:
    incomplete = []
    for figure in FIGURES:
        print(f"== {figure} ==", flush=True)
        try:
            _main(figure)(list(argv))
        except TrialsFailed as exc:
            print(f"{figure}: {exc}", file=sys.stderr)
            incomplete.append(figure)
    return incomplete
