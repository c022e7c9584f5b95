"""`murk sim` as a click command, made from the simulator's own option table.

vehicle_sim imports nothing of ours, and it keeps its argparse parser (`python -m vehicle_sim`, which `murk run`
launches). This module reads that parser's options (names, types, defaults, help; every vehicle parameter is one)
and declares the same options to click, so `murk sim --help` looks like the rest of the CLI and shows each default
once, in the form it is typed (`127.0.0.1:5760`, `47.3769,8.5417,0`); the parsed values go back to
`vehicle_sim.cli.serve` as the Namespace argparse would have made. An option added to the simulator appears here
by itself.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

import click
from click.core import ParameterSource

EXAMPLES = """\b
Examples:
  murk sim                                  at wall speed, TCP 127.0.0.1:5760, UDP out to 14550 (QGroundControl)
  murk sim --lockstep --out none            for `murk run MISSION --lockstep --connect tcp:127.0.0.1:5760`
  murk sim --speedup 10 --seed 3 --sim-usbl-aa 0.02
  murk sim --param SIM_DVL_MAXALT=30 --start 5,0,2,90
"""


class ArgparseType(click.ParamType):
    """One of the simulator's argparse converters (HOST:PORT, udpout:HOST:PORT, LAT,LON[,ALT]) as a click type."""

    def __init__(self, convert: Callable[[str], object], metavar: str):
        self._convert = convert
        self.name = metavar

    def convert(self, value, param, ctx):
        if not isinstance(value, str):  # a default, already in its parsed form
            return value
        try:
            return self._convert(value)
        except (argparse.ArgumentTypeError, ValueError) as exc:
            self.fail(str(exc) or f"{value!r} is not valid", param, ctx)


def _typed(default):
    """A converted default back in the form it is typed (so click shows it that way, and parses it back to the
    same value: floats by repr, which round-trips)."""
    if isinstance(default, tuple) and len(default) == 2:  # (host, port)
        return f"{default[0]}:{default[1]}"
    if isinstance(default, list):
        return ",".join(str(v) for v in default)
    return default


def _click_type(action: argparse.Action):
    if action.type in (None, str):
        return click.STRING
    if action.type is float:
        return click.FLOAT
    if action.type is int:
        return click.INT
    return ArgparseType(action.type, action.metavar or action.dest.upper())


def _option(action: argparse.Action) -> click.Option:
    if isinstance(action, argparse._StoreTrueAction):
        return click.Option([*action.option_strings, action.dest], is_flag=True, default=False, help=action.help)
    multiple = isinstance(action, argparse._AppendAction)
    default = () if multiple else _typed(action.default)
    return click.Option([*action.option_strings, action.dest], type=_click_type(action), multiple=multiple,
                        default=default, metavar=action.metavar, help=action.help,
                        show_default=default not in (None, ()))


def sim_command() -> click.Command:
    from vehicle_sim.cli import build_parser

    parser = build_parser("murk sim")
    actions = [a for a in parser._actions if not isinstance(a, argparse._HelpAction)]
    exclusive = [[a.dest for a in g._group_actions] for g in parser._mutually_exclusive_groups]

    @click.pass_context
    def run_sim(ctx: click.Context, **values) -> None:
        from vehicle_sim.cli import serve

        for group in exclusive:
            given = [d for d in group if ctx.get_parameter_source(d) == ParameterSource.COMMANDLINE]
            if len(given) > 1:
                raise click.UsageError(" and ".join(f"--{d.replace('_', '-')}" for d in given)
                                       + " exclude each other")
        for a in actions:
            if isinstance(a, argparse._AppendAction):  # argparse: the default when absent, else a list
                values[a.dest] = list(values[a.dest]) if values[a.dest] else a.default
        ctx.exit(serve(argparse.Namespace(**values), prog="murk sim"))

    return click.Command("sim", callback=run_sim, params=[_option(a) for a in actions],
                         help=f"{parser.description} Every vehicle parameter is an option (also settable over "
                              "MAVLink PARAM_SET); docs/simulator.md.", epilog=EXAMPLES,
                         short_help="Run the simulated vehicle until Ctrl-C.")
