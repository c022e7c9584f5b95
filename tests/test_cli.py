"""The `murk` command line teaches: an example in every command's help, --version, the figure list and each figure's
options, `murk sim` on click with each default shown once as it is typed, a progress line that fits the terminal,
topics listed and all of them exported, one spelling of the log option, the shipped missions, a missing extra
named. In process through click's CliRunner where nothing is flown (fast), `murk` itself where the process matters."""

from __future__ import annotations

import json
import os
import re
import sys

import click
import pytest
from click.testing import CliRunner
from harness import ROOT, murk

from autonomy import DISTRIBUTION, __version__, resources
from autonomy.cli import main
from autonomy.logs.write import Recorder
from autonomy.run import _progress_printer, progress_line


def invoke(*args: str, check: bool = True):
    res = CliRunner().invoke(main, list(args), prog_name="murk", catch_exceptions=False)
    assert res.exit_code == 0 or not check, res.output
    return res


def command_paths(group: click.Group, ctx: click.Context, prefix=()):
    for name in group.list_commands(ctx):
        cmd = group.get_command(ctx, name)
        yield (*prefix, name)
        if isinstance(cmd, click.Group):
            yield from command_paths(cmd, click.Context(cmd, parent=ctx), (*prefix, name))


def test_every_command_has_examples_in_its_help():
    paths = list(command_paths(main, click.Context(main)))
    assert {("run",), ("sim",), ("logs", "topics"), ("logs", "export"), ("reproduce",), ("drive",), ("bench",),
            ("missions",)} <= set(paths)
    assert "Examples:" in invoke("--help").output
    for path in paths:
        out = invoke(*path, "--help").output
        assert "Examples:" in out, path
        lines = [ln.split() for ln in out.split("Examples:", 1)[1].strip().splitlines()]
        assert any(ln[:1 + len(path)] == ["murk", *path] for ln in lines) or path == ("logs",), (path, lines)


def test_version():
    res = invoke("--version")
    assert res.exit_code == 0 and res.output.strip() == f"murk {__version__} (the {DISTRIBUTION} distribution)"


def test_reproduce_lists_its_figures_and_shows_each_figures_options():
    from autonomy.reproduce import FIGURES

    out = invoke("reproduce", "--list").output.splitlines()
    assert [ln.split()[0] for ln in out] == [*FIGURES, "all"]
    assert all(len(ln) <= 120 for ln in out)
    assert re.match(r"fig5_2\s+SPGP-Sarsa's log likelihood", out[0])
    assert "murk reproduce --list" in invoke("reproduce", "--help").output
    proc = murk("reproduce", "fig5_2", "--help", timeout=120)  # the figure's own parser, in its own process
    assert proc.returncode == 0
    assert proc.stdout.startswith("Usage: murk reproduce fig5_2 [OPTIONS]") and "Fig. 5.2" in proc.stdout
    for opt in ("--quick", "--full", "--workers", "--ray", "--cache", "--fresh"):
        assert opt in proc.stdout, opt


def test_sim_help_is_clicks_and_shows_each_default_once_as_it_is_typed():
    out = invoke("sim", "--help").output
    assert out.startswith("Usage: murk sim [OPTIONS]")
    assert "[default: 127.0.0.1:5760]" in out and "('127.0.0.1', 5760)" not in out
    assert re.search(r"--origin LAT,LON\[,ALT\]\s+EKF origin.*\[default:\s+[-\d.]+,[-\d.]+,[-\d.]+\]", out, re.S)
    assert "(default: None)" not in out
    assert re.search(r"--sim-usbl-aa V\s+SIM_USBL_AA: .*\(default [\d.e-]+\)", out)
    assert out.count("default 255)") == 1  # a parameter's default, once
    res = invoke("sim", "--lockstep", "--speedup", "2", check=False)
    assert res.exit_code == 2 and "--speedup and --lockstep exclude each other" in res.output
    res = invoke("sim", "--tcp", "nonsense", check=False)
    assert res.exit_code == 2 and "expected HOST:PORT" in res.output


def test_murk_sim_serves_through_click_and_stops_on_sigterm():
    import signal
    import subprocess
    import time

    from harness import MURK

    proc = subprocess.Popen([MURK, "sim", "--lockstep", "--tcp", "127.0.0.1:0", "--out", "none", "--seed", "4"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        first = proc.stdout.readline()
        assert first.startswith("murk sim: BlueROV2") and "seed 4, lockstep" in first, first
        assert re.match(r"\s+tcp: 127\.0\.0\.1:\d+", proc.stdout.readline())
        assert "Ctrl-C to stop" in proc.stdout.readline()
        time.sleep(1.0)  # into serve_forever (a stop before it starts serving is not seen)
    finally:
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0 and "stopped at vehicle time" in out, err


STATUS = {"task": "2/5 goto", "t": 123.4, "mode": "GUIDED", "pos": (1.0, 2.0, 3.0), "std": 0.4, "to_target": 12.3,
          "loss": 0.0, "silent": 0.2}


@pytest.mark.parametrize("columns", [40, 60, 80, 120, 200])
def test_the_progress_line_fits_the_terminal_and_keeps_what_matters(columns):
    line = progress_line(STATUS, columns)
    assert len(line) < columns
    assert "t   123.4 s" in line and "task 2/5 goto" in line
    if columns >= 80:
        for part in ("GUIDED", "12.3 m to target", "link ok"):
            assert part in line, (columns, line)
    lost = progress_line({**STATUS, "silent": 7.0}, columns)
    assert len(lost) < columns and ("link silent 7 s" in lost or columns < 60)


def test_the_progress_printer_rewrites_one_line_on_a_terminal():
    class Tty:
        def __init__(self):
            self.text = ""

        def isatty(self):
            return True

        def write(self, s):
            self.text += s

        def flush(self):
            pass

    tty = Tty()
    show = _progress_printer(print, stream=tty, columns=80)
    show(STATUS)
    show({**STATUS, "to_target": 3.0})
    show.end()
    frames = tty.text.split("\r")[1:]
    assert len(frames) == 2 and all(len(f.rstrip("\n")) == 79 for f in frames) and tty.text.endswith("\n")


@pytest.fixture
def small_log(tmp_path):
    path = str(tmp_path / "small.mcap")
    rec = Recorder(path, {"mission_name": "small", "wall_start": "1000.0"}, wall_start=1000.0)
    for k in range(5):
        rec.record("/mission/events", "murk.MissionEvent", float(k), {"t": float(k), "event": f"e{k}", "detail": {}})
        rec.record("/executor/tick", "murk.Tick", float(k), {"t": float(k), "latency_ms": 1.0 + k, "task": "goto",
                                                              "task_ms": 0.1})
    rec.record("/tasks/goto/step", "murk.TaskStep", 4.0, {"t": 4.0, "index": 0, "info": {}, "offset": [0, 0, 0]})
    rec.close()
    return path


def test_logs_topics_lists_every_topic_with_its_count_and_schema(small_log):
    res = invoke("logs", "topics", small_log)
    assert res.exit_code == 0
    rows = [ln.split() for ln in res.output.splitlines()]
    assert rows == [["5", "murk.Tick", "/executor/tick"], ["5", "murk.MissionEvent", "/mission/events"],
                    ["1", "murk.TaskStep", "/tasks/goto/step"]]


def test_logs_export_all_topics_by_default_and_by_name(small_log, tmp_path):
    for args in ((), ("--topic", "all")):
        out = tmp_path / f"out{len(args)}"
        res = invoke("logs", "export", small_log, "--format", "jsonl", "--out", str(out), *args)
        assert res.exit_code == 0, res.output
        assert sorted(os.listdir(out)) == ["executor_tick.jsonl", "mission_events.jsonl", "tasks_goto_step.jsonl"]
        ticks = [json.loads(ln) for ln in open(out / "executor_tick.jsonl")]
        assert [t["latency_ms"] for t in ticks] == [1.0, 2.0, 3.0, 4.0, 5.0]
    res = invoke("logs", "export", small_log, "--topic", "/nope", check=False)
    assert res.exit_code == 1 and "murk logs topics" in res.output


def test_one_spelling_of_the_log_option():
    for cmd in ("run", "drive"):
        assert re.search(r"--log-dir DIR\s", invoke(cmd, "--help").output), cmd
    assert "--log PATH" in invoke("drive", "--help").output  # the old spelling, kept


def test_shipped_missions_are_listed_and_flown_by_name(tmp_path, monkeypatch):
    out = invoke("missions").output
    assert re.search(r"^  demo\s+The demo: dive", out, re.M) and "Foxglove layout: " in out
    assert out.rstrip().endswith(os.path.join("foxglove", "murk_layout.json"))
    demo = os.path.join(ROOT, "missions", "demo.yaml")
    assert invoke("missions", "--path", "demo").output.strip() == demo
    monkeypatch.chdir(tmp_path)  # no missions/ here: the names still find the shipped files
    for name in ("demo", "demo.yaml", "missions/demo.yaml"):
        assert resources.resolve_mission(name) == demo
    (tmp_path / "demo.yaml").write_text("name: mine\n")
    assert resources.resolve_mission("demo.yaml") == "demo.yaml"  # a file that exists is itself
    assert resources.resolve_mission("nope") == "nope"


def test_bench_from_a_checkout_and_one_line_where_there_are_no_benchmarks(monkeypatch):
    res = invoke("bench", "--only", "no_such_bench", check=False)
    assert res.exit_code == 2 and "sim_realtime" in res.output  # it found benchmarks/ beside the package
    monkeypatch.setattr(resources, "benchmarks_dir", lambda: None)
    res = invoke("bench", check=False)
    lines = res.output.strip().splitlines()
    assert res.exit_code == 1 and len(lines) == 1 and "benchmarks/ folder of a source checkout" in lines[0]


def test_a_missing_learning_extra_is_one_line(monkeypatch):
    monkeypatch.setitem(sys.modules, "torch", None)  # import torch now raises ModuleNotFoundError
    res = invoke("drive", "--steps", "1", "--quiet", "--log-dir", "/nonexistent", check=False)
    assert res.exit_code == 1, res.output
    assert res.output.strip().splitlines()[-1] == (f"Error: this needs torch, which is not installed: "
                                                   f"pip install '{DISTRIBUTION}[learning]'")
