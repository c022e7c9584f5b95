"""A new user's first hour, each stumble through the `murk` command: a missing extra is one line before
any trial runs; a QGroundControl plan flies by itself with safety limits it prints; a misspelled mission gets the
nearest names; a plug-in's exception names its file and line, and the plug-in guide's code runs as it stands; the
drive progress bar counts steps; `murk logs summary` reads as prose (rounded, the finished event's counts in
labelled lines, each in docs/logs.md, a drive log as one); every figure is titled, labelled and its legend lists
what is drawn; `murk reproduce` writes under results/FIG and its help is click's; `murk missions` never cuts a
description; a refused TCP connection is said at once."""

from __future__ import annotations

import glob
import importlib.util
import json
import os
import re
import socket
import subprocess
import time

import pytest
from harness import MURK, ROOT, murk, murk_run
from logread import read_all

from autonomy.reproduce import CORE_FIGURES

TORCH = importlib.util.find_spec("torch") is not None
needs_torch = pytest.mark.skipif(not TORCH, reason="needs the learning extra")
BLOCKER = '''"""tests/test_first_hour.py: these modules cannot be imported here, as on a core install."""
import sys

BLOCKED = {blocked!r}


class Blocked:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ModuleNotFoundError(f"No module named {{name!r}}", name=name)
        return None


sys.meta_path.insert(0, Blocked())
'''


def without(tmp_path, *modules: str) -> dict:
    """An environment whose Python cannot import `modules` (a sitecustomize on PYTHONPATH), as a core install."""
    shim = tmp_path / "shim"
    shim.mkdir(exist_ok=True)
    (shim / "sitecustomize.py").write_text(BLOCKER.format(blocked=set(modules)))
    return {**os.environ, "PYTHONPATH": str(shim)}


# ------------------------------------------------------------------------------------------- 1. missing extras
@pytest.mark.parametrize("figure", ["fig5_2", "fig3_3"])
def test_a_missing_learning_extra_is_one_line_before_any_trial(tmp_path, figure):
    out = tmp_path / "out"
    proc = murk("reproduce", figure, "--quick", "--out", str(out), env=without(tmp_path, "torch"), timeout=120)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr and "trials:" not in proc.stdout  # no trial ran
    (line,) = proc.stderr.strip().splitlines()
    assert "torch" in line and "pip install 'murk-marine[learning]'" in line, line
    assert f"murk reproduce {figure} --quick --out {out}" in line
    assert not out.exists()


def test_the_core_figures_run_without_the_learning_extra_and_ray_is_named(tmp_path):
    env = without(tmp_path, "torch", "gymnasium", "numba", "Box2D", "ray")
    proc = murk("reproduce", CORE_FIGURES[0], "--quick", "--quiet", "--out", str(tmp_path / "core"), env=env,
                timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert os.path.exists(tmp_path / "core" / f"{CORE_FIGURES[0]}.png")
    proc = murk("reproduce", CORE_FIGURES[0], "--quick", "--ray", "local", "--out", str(tmp_path / "r"), env=env,
                timeout=120)
    (line,) = proc.stderr.strip().splitlines()
    assert proc.returncode == 1 and "pip install 'murk-marine[ray]'" in line, proc.stderr
    help_text = " ".join(murk("reproduce", "--help").stdout.split())
    assert all(f in help_text for f in CORE_FIGURES) and "pip install 'murk-marine[learning]'" in help_text
    assert "pip install 'murk-marine[ray]'" in help_text


def test_the_docs_name_the_distribution_not_the_unrelated_murk():
    texts = [open(p).read() for p in glob.glob(os.path.join(ROOT, "docs", "*.md")) + [os.path.join(ROOT, "README.md")]]
    assert not any(re.search(r"pip install '?murk\[", t) for t in texts)


# ---------------------------------------------------------------------------------- 2. a plan flown directly
@pytest.fixture(scope="module")
def plan_flight(tmp_path_factory):
    logs = tmp_path_factory.mktemp("plan")
    proc = murk("run", "missions/lake_survey.plan", "--lockstep", "--quiet", "--log-dir", str(logs), cwd=ROOT,
                timeout=600)
    (log,) = glob.glob(str(logs / "*.mcap"))
    return proc, log


def test_a_qgc_plan_flies_directly_with_the_safety_limits_it_prints(plan_flight):
    proc, log = plan_flight
    assert proc.returncode == 0, proc.stdout + proc.stderr
    said = [ln for ln in proc.stdout.splitlines() if ln.startswith("lake_survey.plan: ")]
    assert re.search(r"geofence: radius [\d.]+ m about the origin \(46\.500200, 6\.630100\)", said[0]), said
    assert re.search(r"max depth: 7\.0 m: its deepest item 5\.0 m \+ 2 m", said[1]), said
    assert "--via" in said[2] and "--tolerance" in said[2]
    assert "lake_survey: completed" in proc.stdout
    topics = read_all(log)
    done = [d["detail"] for _, d in topics["/mission/events"] if d["event"] == "task_done"]
    assert [d["kind"] for d in done] == ["survey", "surface"]
    assert done[0]["summary"]["legs_done"] == done[0]["summary"]["legs"] > 0


def test_plan_flags_are_for_plans_and_a_plan_without_a_home_needs_an_origin(tmp_path):
    proc = murk("run", "demo", "--via", "auto")
    assert proc.returncode == 2 and "--tolerance and --via are for a QGroundControl .plan" in proc.stderr
    plan = json.load(open(os.path.join(ROOT, "missions", "lake_survey.plan")))
    plan["mission"].pop("plannedHomePosition")
    for item in plan["mission"]["items"]:
        item["frame"] = 3 if item.get("frame") == 0 else item.get("frame")
        if item.get("command") == 16 and item["params"][6] > 0:
            item["params"][6] = -2.0
    (tmp_path / "nohome.plan").write_text(json.dumps(plan))
    proc = murk("run", str(tmp_path / "nohome.plan"), "--lockstep", "--log-dir", str(tmp_path / "logs"))
    (line,) = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and "murk run --origin" in line, proc.stderr


# -------------------------------------------------------------------------------- 3. a misspelled mission
def test_a_misspelled_mission_name_gets_the_nearest_shipped_names(tmp_path):
    proc = murk("run", "dmeo", cwd=str(tmp_path))
    (line,) = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and "did you mean demo?" in line and "murk missions" in line, line


# ------------------------------------------------------------------------------------------- 4. plug-ins
EXAMPLE = os.path.join(ROOT, "docs", "examples", "orbit_task.py")
BLIP = '''
from autonomy.tasks.api import Command, Task
from autonomy.tasks.registry import TaskKind


class Blip(Task):
    kind = "blip"

    def tick(self, obs):
        self.done = True
        return Command()

    def summary(self):
        return {"blips": 1}


KIND = TaskKind("blip", "blip_task:Blip", "done at once")
'''


def test_a_plugins_exception_names_its_file_and_line_on_the_console(tmp_path):
    source = open(EXAMPLE).read().replace('return Command(mode="GUIDED"', 'return Comand(mode="GUIDED"')
    bad = tmp_path / "bad_orbit.py"
    bad.write_text(source.replace('"orbit_task:Orbit"', '"bad_orbit:Orbit"'))
    line_no = next(i for i, ln in enumerate(source.splitlines(), 1) if "Comand(" in ln)
    (tmp_path / "m.yaml").write_text("name: bad\nsafety: {geofence: {radius: 60}, max_depth: 10}\ntasks:\n"
                                     "  - {kind: orbit, module: bad_orbit.py, radius: 4, depth: 2}\n")
    proc, log = murk_run(tmp_path / "m.yaml", tmp_path / "logs", "--lockstep")
    assert proc.returncode == 1
    (line,) = [ln for ln in proc.stderr.splitlines() if ln.startswith("murk run: aborted")]
    assert line == (f"murk run: aborted: NameError: name 'Comand' is not defined ({bad}:{line_no}, in tick, the "
                    "orbit plug-in)"), line
    texts = [d["message"] for _, d in read_all(log)["/log"] if d.get("name") == "orbit"]
    assert any("Traceback" in t and "NameError" in t for t in texts)


def test_a_plugins_own_summary_keeps_kind_and_done(tmp_path):
    (tmp_path / "blip_task.py").write_text(BLIP)
    (tmp_path / "m.yaml").write_text("name: blip\ntasks:\n  - {kind: blip, module: blip_task.py}\n")
    proc, log = murk_run(tmp_path / "m.yaml", tmp_path / "logs", "--lockstep")
    assert proc.returncode == 0, proc.stderr
    summary = murk("logs", "summary", log).stdout
    assert "task 1: kind=blip, done=True, blips=1" in summary


def test_the_plugin_guides_code_is_the_example_and_flies_as_it_stands(tmp_path):
    doc = open(os.path.join(ROOT, "docs", "writing-a-task.md")).read()
    code = "\n\n\n".join(b.rstrip("\n") for b in re.findall(r"```python\n(.*?)```", doc, re.S)) + "\n"
    assert code == open(EXAMPLE).read().split('"""\n\n', 1)[1]  # the whole example, its docstring aside
    (tmp_path / "orbit_task.py").write_text(code)
    (yaml_block,) = re.findall(r"```yaml\n(.*?)```", doc, re.S)
    (tmp_path / "orbit.yaml").write_text(yaml_block)
    proc, log = murk_run(tmp_path / "orbit.yaml", tmp_path / "logs", "--lockstep")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert re.search(r"task 2: kind=orbit, done=True, swept_deg=3\d\d", murk("logs", "summary", log).stdout)


# ------------------------------------------------------------------------------- 5./6. drive, summaries
@pytest.fixture(scope="module")
def drive_log(tmp_path_factory):
    if not TORCH:
        pytest.skip("needs the learning extra")
    d = tmp_path_factory.mktemp("drive")
    proc = subprocess.run([MURK, "drive", "--steps", "300", "--log-dir", str(d)], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    return proc, glob.glob(str(d / "*.mcap"))[0]


def test_the_drive_progress_bar_counts_one_per_step(drive_log):
    proc, _ = drive_log
    counts = [int(n) for n, _ in re.findall(r"\| *(\d+)/(\d+) \[", proc.stderr)]
    assert counts and max(counts) == 300 and "300/300" in proc.stderr, proc.stderr[-500:]


def test_a_drive_log_is_summarised_as_a_drive(drive_log):
    _, log = drive_log
    out = murk("logs", "summary", log).stdout
    assert re.search(r"^steps     300 \(atoms 32, seed 0\)(, \d+ steps/s)?$", out, re.M), out
    assert "ticks" not in out and "vehicle time" not in out and "latency" not in out
    assert re.search(r"^  step +300: return -?[\d.]+ in \d+ steps", out, re.M), out


def test_a_summary_a_person_reads(plan_flight):
    _, log = plan_flight
    out = murk("logs", "summary", log).stdout
    assert not re.search(r"\d\.\d{5,}", out), out  # rounded: no 16-digit floats
    finished = next(ln for ln in out.splitlines() if re.match(r"\s+[\d.]+ s  finished", ln))
    assert finished.endswith("finished  outcome=completed")
    counts = out.split("counts at the finish", 1)[1].split("\ntask ", 1)[0].strip().splitlines()[1:]
    assert [ln.split()[0] for ln in counts] == ["ticks", "estimator", "link", "frames", "recorder"], counts
    assert all(len(ln) <= 160 for ln in counts)
    assert re.search(r"^task 1: kind=survey, done=True", out, re.M) and "task_start  task=1 (survey)" in out
    topics = read_all(log)
    detail = next(d["detail"] for _, d in topics["/mission/events"] if d["event"] == "finished")
    docs = open(os.path.join(ROOT, "docs", "logs.md")).read().split("### The finished event", 1)[1]
    rows = re.findall(r"^\| (.*?) \|", docs, re.M)
    named = {n for r in rows for n in re.findall(r"`([\w.]+)`", r)}
    missing = [k for k in detail if k not in named] + [f"link.{k}" for k in detail["link"] if f"link.{k}" not in
                                                       named and not any(f"link.{k}" in r for r in rows)]
    assert not missing, missing


# ------------------------------------------------------------------------------------------------ 7. plots
def walk(fig) -> list[str]:
    """What a reader would miss in a figure: an Axes without a title or axis labels, a colour bar without a
    label, a legend entry for nothing drawn in the view."""
    from autonomy.logs.plots import _shown

    problems = []
    for ax in fig.axes:
        if getattr(ax, "_colorbar", None) is not None:
            if not (ax.get_ylabel() or ax.get_xlabel()):
                problems.append("a colour bar without a label")
            continue
        for what, text in (("title", ax.get_title()), ("x label", ax.get_xlabel()), ("y label", ax.get_ylabel())):
            if not text:
                problems.append(f"an Axes without a {what} ({ax.get_title()!r})")
        legend = ax.get_legend()
        if legend is not None:
            handles, labels = ax.get_legend_handles_labels()
            drawn = {lab for h, lab in zip(handles, labels, strict=True) if _shown(h, ax)}
            problems += [f"legend entry {t.get_text()!r} not drawn" for t in legend.get_texts()
                         if t.get_text() not in drawn]
    return problems


def figures_of(log_path, monkeypatch) -> dict[str, object]:
    """Every figure `murk logs plot` draws of a log, by file name, still open for inspection."""
    import matplotlib.figure
    import matplotlib.pyplot as plt

    from autonomy.logs.plots import plot_all
    from autonomy.logs.read import open_log

    kept = {}
    save = matplotlib.figure.Figure.savefig

    def keep(self, path, *a, **kw):
        kept[os.path.basename(str(path))] = self
        return save(self, path, *a, **kw)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", keep)
    monkeypatch.setattr(plt, "close", lambda fig=None: None)
    plot_all(open_log(log_path), str(log_path) + "_plots")
    return kept


def test_every_plot_of_a_plan_flight_is_titled_labelled_and_its_legend_drawn(plan_flight, monkeypatch):
    _, log = plan_flight
    proc = murk("logs", "plot", log)
    assert proc.returncode == 0, proc.stderr
    figs = figures_of(log, monkeypatch)
    assert {"top_view.png", "depth.png", "error.png"} <= set(figs)
    for name, fig in figs.items():
        assert not walk(fig), (name, walk(fig))
    top = figs["top_view.png"].axes[0]
    labels = top.get_legend_handles_labels()[1]
    legend = [t.get_text() for t in top.get_legend().get_texts()]
    assert "geofence" in labels and "geofence" not in legend  # the 31.7 m fence is drawn, beyond the view
    assert "geofence lies beyond the axes" in top.get_title()


RINGS = """
name: minirings
safety: {geofence: {radius: 60}, max_depth: 10, max_duration: 1000, link_loss: {action: abort, timeout: 20}}
tasks:
  - {kind: learn_spgp, start: [0, 0], goal: [8, 0], ring_radius: 2.5, depth: 2, episodes: 5, max_steps: 10,
     pseudo_inputs: 20, seed: 0, evaluate: 1}
"""


@needs_torch
def test_a_learning_runs_top_view_shows_learning_and_every_figure_is_labelled(tmp_path, monkeypatch):
    (tmp_path / "rings.yaml").write_text(RINGS)
    proc, log = murk_run(tmp_path / "rings.yaml", tmp_path / "logs", "--lockstep")
    assert proc.returncode == 0, proc.stderr
    figs = figures_of(log, monkeypatch)
    assert {"top_view.png", "learning_learn_spgp.png", "learn_spgp_value.png"} <= set(figs)
    for name, fig in figs.items():
        assert not walk(fig), (name, walk(fig))
    top = figs["top_view.png"].axes[0]
    highlighted = [ln for ln in top.get_lines() if ln.get_label().startswith("episode ")]
    assert [ln.get_label().split(" (")[0] for ln in highlighted] == ["episode 1", "episode 3", "episode 5"]
    assert next(ln for ln in top.get_lines() if ln.get_label().startswith("truth")).get_alpha() < 0.5


def test_depth_plot_task_labels_are_not_crowded():
    import matplotlib.pyplot as plt

    from autonomy.logs.plots import task_boundaries

    class Log:
        def messages(self, topic):
            starts = [0.0, 1.0, 2.0, 3.0, 5.0, 60.0, 120.0]
            return [(t, {"event": "task_start", "t": t, "detail": {"index": i, "kind": "goto"}})
                    for i, t in enumerate(starts)]

    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.plot([0, 150], [0, 4])
    labels = task_boundaries(Log(), ax)
    plt.close(fig)
    assert labels == ["1-5 goto, goto, goto, ...", "6 goto", "7 goto"]


@needs_torch
def test_fig5_2_is_titled_with_a_legend_and_its_claim_table_escapes_bars(tmp_path, monkeypatch):
    proc = murk("reproduce", "fig5_2", "--quick", "--quiet", "--out", str(tmp_path / "cli"), timeout=300)
    assert proc.returncode == 0, proc.stderr
    rows = [ln for ln in proc.stdout.splitlines() if ln.startswith("| ")]
    assert len(rows) >= 3 and any("\\|ratio - 1\\|" in r for r in rows)
    assert all(len(re.split(r"(?<!\\)\|", r)) == len(re.split(r"(?<!\\)\|", rows[0])) for r in rows), rows
    import matplotlib.figure

    kept = []
    save = matplotlib.figure.Figure.savefig
    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", lambda self, *a, **kw: (kept.append(self),
                                                                                      save(self, *a, **kw)))
    from learning.experiments import fig5_2

    fig5_2.main(["--quick", "--quiet", "--out", str(tmp_path / "inproc")])
    (fig,) = kept
    assert not walk(fig), walk(fig)
    assert [t.get_text() for t in fig.axes[0].get_legend().get_texts()][:2] == ["before optimising Z",
                                                                                 "after optimising Z"]


# ----------------------------------------------------------------------- 8. reproduce's output, help; missions
def test_reproduce_writes_under_results_by_default_and_its_help_is_clicks(tmp_path):
    figure = CORE_FIGURES[0]
    proc = murk("reproduce", figure, "--quick", "--quiet", cwd=str(tmp_path), timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert sorted(os.listdir(tmp_path)) == ["results"]
    assert {f"{figure}.png", f"{figure}.csv", "trials"} <= set(os.listdir(tmp_path / "results" / figure))
    out = murk("reproduce", figure, "--help").stdout
    assert out.startswith(f"Usage: murk reproduce {figure} [OPTIONS]\n") and "\nOptions:\n" in out
    options = out.split("\nOptions:\n", 1)[1]
    entries = re.findall(r"^  (-[-\w, ]+?)(?: [A-Z|:a-z]+)?(?:  +(\S.*))?$", options, re.M)
    flags = {f.split(",")[-1].strip(): text for f, text in entries}
    for flag in ("--quick", "--full", "--workers", "--ray", "--out", "--cache", "--fresh", "--quiet", "--seed",
                 "--help"):
        assert flags.get(flag), (flag, options)
    assert "[default: results/" in options


def test_shipped_mission_descriptions_end_whole_and_the_demo_says_what_flies_it():
    from autonomy.cli import mission_summary
    from autonomy.resources import shipped_missions

    out = murk("missions").stdout
    for name, path in shipped_missions().items():
        text = mission_summary(path)
        assert re.search(r"[.!?)]$", text), (name, text)
        block = re.split(r"\n(?=  \S|\S)", out.split(f"  {name:14s} ", 1)[1], maxsplit=1)[0]
        assert " ".join(block.split()) == " ".join(text.split()), (name, block)
    readme = open(os.path.join(ROOT, "README.md")).read()
    assert "`make run` flies `missions/rings.yaml`" in readme
    demo = mission_summary(shipped_missions()["demo"])
    assert "murk run demo" in demo and "`make run` flies it" not in demo


# ---------------------------------------------------------------------------------- 9. a refused connection
def test_a_refused_tcp_connection_is_said_at_once_then_retried_with_progress(tmp_path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    (tmp_path / "m.yaml").write_text("name: nc\ntasks:\n  - {kind: hold, duration: 5}\n")
    t0 = time.monotonic()
    proc = subprocess.Popen([MURK, "run", str(tmp_path / "m.yaml"), "--connect", f"tcp:127.0.0.1:{port}",
                             "--connect-timeout", "7", "--log-dir", str(tmp_path / "logs")],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    said = [(time.monotonic() - t0, line.rstrip("\n")) for line in proc.stderr]
    proc.wait(60)
    assert proc.returncode == 1
    first, last = said[0], next(s for s in said if "no vehicle on" in s[1])
    assert first[1].startswith(f"murk run: tcp:127.0.0.1:{port} refused the connection"), said
    assert "--connect-timeout 7 s" in first[1]
    assert last[0] - first[0] >= 5.0, said  # said at once, not after the wait
    assert any(re.search(r"still refused after \d+ of 7 s", line) for _, line in said), said
