"""The sweep engine on the local backend (learning/experiments/sweep): the same CSV in this process, in a process
pool and from the cache; a killed sweep resumed computes only the missing trials (from its journal); an edit to
the code a trial runs invalidates its cached trials and an unrelated edit does not; a failed trial is reported and
does not sink the sweep; threads are pinned to the trial's CPUs; progress shows on a terminal and not with --quiet."""

from __future__ import annotations

import fcntl
import json
import os
import pty
import shutil
import signal
import struct
import subprocess
import sys
import termios
import time

import pytest
from sweeprun import MURK, cached_records, counts, reproduce

from learning.experiments import fig5_2
from learning.experiments.sweep import SweepOptions, Trial, TrialsFailed, run_trials
from learning.experiments.sweep.codehash import code_hash
from learning.experiments.sweep.worker import to_plain

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
QUICK_FIG6_3 = 6  # trials of `fig6_3 --quick`: 3 worlds x N in (1, 2)


def _csv(folder, figure="fig5_2") -> bytes:
    with open(os.path.join(folder, f"{figure}.csv"), "rb") as fh:
        return fh.read()


def _cached(cache) -> int:
    """The trials a cache holds (its compact files and journals)."""
    return len(cached_records(cache))


def test_plain_data_conversion_is_exact_and_loud():
    import numpy as np

    v = to_plain({"a": np.float32(0.1), "b": np.arange(3), "c": (1, np.True_), "d": [np.float64(np.nan)]})
    assert v["a"] == float(np.float32(0.1)) and type(v["a"]) is float
    assert v["b"] == [0, 1, 2] and all(type(x) is int for x in v["b"])
    assert v["c"] == [1, True] and v["d"][0] != v["d"][0]
    with pytest.raises(TypeError, match=r"result has a key 1"):
        to_plain({1: 2})
    with pytest.raises(TypeError, match=r"result\['x'\] is a object"):
        to_plain({"x": object()})


def test_code_hash_covers_what_a_trial_imports_and_nothing_else(tmp_path):
    shutil.copytree(os.path.join(ROOT, "learning"), tmp_path / "learning",
                    ignore=shutil.ignore_patterns("__pycache__"))
    root = str(tmp_path)
    base = code_hash("learning.experiments.fig5_2", root)
    assert {"learning.experiments.fig5_2", "learning.spgp_sarsa", "learning.kernels",
            "learning.transition"} <= set(base.modules)
    assert not {m for m in base.modules if "sweep" in m or m.endswith(("common", "fig5_3", "ship"))}
    # pg_trial imports model_based_pg inside the function: the walk sees function-local imports
    assert "learning.model_based_pg" in code_hash("learning.experiments.ch6_setups", root).modules

    def edited(rel: str) -> str:
        path = tmp_path / "learning" / rel
        original = path.read_text()
        path.write_text(original + "\n# an edit\n")
        try:
            return code_hash("learning.experiments.fig5_2", root).digest
        finally:
            path.write_text(original)

    assert edited("experiments/fig5_2.py") != base.digest  # the experiment's own file
    assert edited("spgp_sarsa.py") != base.digest  # a module it imports
    for unrelated in ("experiments/fig5_3.py", "worlds/ship.py", "experiments/__init__.py", "experiments/common.py",
                      "experiments/sweep/engine.py"):
        assert edited(unrelated) == base.digest, unrelated
    assert code_hash("learning.experiments.fig5_2", root).digest == base.digest


@pytest.mark.slow  # ~12 s on the 2-core machine
def test_an_edit_to_the_experiment_invalidates_its_cached_trials(tmp_path):
    # a copy of the learning package first on the path, so the test can edit it
    src = tmp_path / "src"
    shutil.copytree(os.path.join(ROOT, "learning"), src / "learning", ignore=shutil.ignore_patterns("__pycache__"))
    env = {"PYTHONPATH": os.pathsep.join(p for p in (str(src), ROOT, os.environ.get("PYTHONPATH")) if p)}

    def run(*extra: str) -> tuple:
        proc = reproduce("fig6_3", "--quick", "--out", str(tmp_path / "out"), "--quiet", *extra, env=env)
        assert proc.returncode == 0, proc.stderr
        c = counts(proc.stdout, "fig6_3")
        return c.computed, c.cached

    assert run() == (QUICK_FIG6_3, 0)
    first = _csv(tmp_path / "out", "fig6_3")
    with open(src / "learning" / "experiments" / "ch6_fits.py", "a") as fh:  # fig6_3's trial lives there
        fh.write("\n# an edit to the trial's source\n")
    assert run() == (QUICK_FIG6_3, 0)
    with open(src / "learning" / "experiments" / "fig6_3.py", "a") as fh:
        fh.write("\n# an edit to the figure's claim table (not its trial)\n")
    assert run() == (0, QUICK_FIG6_3)
    with open(src / "learning" / "experiments" / "fig5_3.py", "a") as fh:
        fh.write("\n# an edit to another figure\n")
    assert run() == (0, QUICK_FIG6_3)
    assert _csv(tmp_path / "out", "fig6_3") == first


@pytest.mark.slow
def test_a_killed_sweep_resumes_with_only_the_missing_trials(tmp_path):
    # fig5_6 --quick with 3 seeds: 9 trials (3 learners x 3 seeds) of a few hundred ms each, in this process
    cache = tmp_path / "trials"
    argv = ["fig5_6", "--quick", "--trials", "3", "--out", str(tmp_path), "--cache", str(cache), "--quiet"]
    proc = subprocess.Popen([MURK, "reproduce", *argv], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while _cached(cache) < 3 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL, "the sweep ended before it could be killed half-way"
    done = _cached(cache)
    assert 3 <= done < 9
    resumed = reproduce(*argv)
    assert resumed.returncode == 0, resumed.stderr
    c = counts(resumed.stdout, "ch5_control")  # fig5_6 and fig5_6_optimism share one sweep
    assert (c.total, c.cached, c.computed, c.failed) == (9, done, 9 - done, 0)
    resumed_csv = _csv(tmp_path, "fig5_6")
    # the whole sweep again, never killed: --fresh, in two processes, and a check that the local backend never
    # imports Ray; the same CSV as the resumed one
    script = ("import sys; from learning.experiments import fig5_6; fig5_6.main(sys.argv[1:]); "
              "print('ray imported:', 'ray' in sys.modules)")
    whole = subprocess.run([sys.executable, "-c", script, *argv[1:], "--fresh", "--workers", "2"],
                           capture_output=True, text=True, timeout=120)
    assert whole.returncode == 0, whole.stderr
    assert "ray imported: False" in whole.stdout
    c = counts(whole.stdout, "ch5_control")
    assert (c.computed, c.cached) == (9, 0)
    assert _csv(tmp_path, "fig5_6") == resumed_csv
    one_more = reproduce(*[a if a != "3" else "4" for a in argv])  # one more seed: one trial per learner
    c = counts(one_more.stdout, "ch5_control")
    assert (c.total, c.cached, c.computed) == (12, 9, 3)
    assert _cached(cache) == 12


FAILING_SUBSETS = {2001}


def flaky_fig5_2_trial(job):
    """fig5_2's trial, failing for the subset seeds in FAILING_SUBSETS."""
    if job[2] in FAILING_SUBSETS:
        raise ValueError(f"injected failure for subset seed {job[2]}")
    return ORIGINAL_FIG5_2_TRIAL(job)


ORIGINAL_FIG5_2_TRIAL = fig5_2.trial


def test_a_failed_trial_is_reported_and_does_not_sink_the_sweep(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(fig5_2, "trial", flaky_fig5_2_trial)
    argv = ["--quick", "--out", str(tmp_path), "--quiet"]
    with pytest.raises(TrialsFailed, match=r"1 of 6 trials failed \(seeds 2001\)"):
        fig5_2.main(argv)
    out, err = capsys.readouterr()
    assert "fig5_2: 6 trials: 5 computed, 0 cached, 1 failed" in out
    assert "| dissertation's claim |" in out and "the rows above use the other 5" in out
    assert "trial seed=2001" in err and "ValueError: injected failure for subset seed 2001" in err
    assert len(_csv(tmp_path).splitlines()) == 1 + 5  # header + the five trials that ran
    assert _cached(tmp_path / "trials") == 5  # the failure is not cached as a success
    monkeypatch.setattr(sys.modules[__name__], "FAILING_SUBSETS", set())
    fig5_2.main(argv)
    assert "fig5_2: 6 trials: 1 computed, 5 cached, 0 failed" in capsys.readouterr().out


def thread_probe(config) -> dict:
    """What a trial sees of its threads: BLAS / OpenMP pools (threadpoolctl) and torch's intra-op pool."""
    import torch
    from threadpoolctl import threadpool_info

    return {"pools": sorted({p["num_threads"] for p in threadpool_info()}), "torch": torch.get_num_threads()}


@pytest.mark.parametrize("workers", [1, 2])
def test_threads_are_pinned_to_the_cpus_a_trial_declares(workers):
    trials = [Trial(("probe", cpus), seed=cpus, cpus=cpus) for cpus in (1, 2)]
    res, report = run_trials("probe", thread_probe, trials, SweepOptions(workers=workers, quiet=True))
    assert report.computed == 2
    assert [r["torch"] for r in res] == [1, 2]
    assert [r["pools"] for r in res] == [[1], [2]]


def square(config) -> int:
    return config * config


def test_a_damaged_cache_file_is_reported_and_computed_again(tmp_path, caplog):
    """The per-trial JSON files of the layout before the compact file (read until `murk trials compact`): one cut
    short and one holding another trial are said and computed again. The compact file's damage:
    tests/test_trial_cache.py."""
    from learning.experiments.sweep.cache import Identity
    from learning.experiments.sweep.codehash import FORMAT, code_hash_once

    trials = [Trial(k, seed=k) for k in range(3)]
    folder = tmp_path / "squares" / code_hash_once(__name__).digest
    folder.mkdir(parents=True)
    files = []
    for k in range(3):  # what the engine wrote before the compact file: one <key>.json per trial
        ident = Identity(f"{__name__}.square", k, k, 1)
        files.append(folder / f"{ident.key()}.json")
        files[-1].write_text(json.dumps({"format": FORMAT, "figure": "squares", "code_hash": folder.name,
                                         **ident.as_dict(), "seconds": 0.0, "host": "h", "result": k * k}) + "\n")
    files[0].write_text('{"format": "murk-trial-1", "result": ')  # a file cut short
    text = files[1].read_text()
    files[1].write_text(text.replace('"seed": ', '"seed": 1000'))  # another trial's record under this one's name
    opts = SweepOptions(cache=str(tmp_path), quiet=True)
    res, report = run_trials("squares", square, trials, opts)
    assert res == [0, 1, 4] and (report.computed, report.cached) == (2, 1)
    assert "unreadable cached trial" in caplog.text and "holds another trial" in caplog.text
    res, report = run_trials("squares", square, trials, opts)  # the two computed again are in the new form now
    assert res == [0, 1, 4] and (report.computed, report.cached) == (0, 3)


def _on_a_terminal(argv: list[str]) -> str:
    """Everything `murk reproduce ARGV` writes when stdout and stderr are a terminal (a pseudo-terminal here)."""
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 40, 120, 0, 0))  # a 120 x 40 terminal
    proc = subprocess.Popen([MURK, "reproduce", *argv], stdin=slave, stdout=slave, stderr=slave, close_fds=True)
    os.close(slave)
    chunks = []
    while True:
        try:
            data = os.read(master, 4096)
        except OSError:  # EIO: the other end closed
            break
        if not data:
            break
        chunks.append(data)
    os.close(master)
    assert proc.wait(timeout=120) == 0
    return b"".join(chunks).decode(errors="replace")


def test_progress_shows_on_a_terminal_and_not_with_quiet(tmp_path):
    shown = _on_a_terminal(["fig6_3", "--quick", "--out", str(tmp_path)])
    assert f"{QUICK_FIG6_3}/{QUICK_FIG6_3} [" in shown and "0 failed" in shown and "fig6_3 [local]" in shown
    # the same trials, now cached: without --quiet the bar would show 6/6 at once
    quiet = _on_a_terminal(["fig6_3", "--quick", "--out", str(tmp_path), "--quiet"])
    assert "fig6_3: 6 trials: 0 computed, 6 cached" in quiet
    assert f"{QUICK_FIG6_3}/{QUICK_FIG6_3} [" not in quiet and "fig6_3 [local]" not in quiet


def test_bad_options_are_one_line(tmp_path):
    proc = reproduce("fig6_3", "--quick", "--workers", "0", "--out", str(tmp_path))
    assert proc.returncode == 2 and "--workers must be at least 1" in proc.stderr
    proc = reproduce("fig6_3", "--quick", "--full")
    assert proc.returncode == 2 and "not allowed with argument" in proc.stderr
