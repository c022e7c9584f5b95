"""`murk trials rekey` (learning/experiments/sweep/rekey.py): after an edit that leaves results alone, the cached
trials are re-run per stratum, found identical and filed under the new code hash, so the next sweep computes none
of them; after an edit that changes one stratum's results nothing moves (exit 1, the trial named); --only carries
the unchanged stratum and leaves the other stale. A toy trial module in a temporary folder, the sweeps run in
subprocesses (each imports the code on disk now), the CLI as a user runs it."""

from __future__ import annotations

import os
import subprocess
import sys

from harness import MURK, ROOT
from sweeprun import REPORT, folder_records

TOY = '''
OFFSET = {offset}
SCALE_B = {scale_b}


def trial(cfg):
    scale = SCALE_B if cfg["kind"] == "b" else 1.0
    return {{"y": (cfg["x"] * 0.1 + OFFSET) * scale, "kind": cfg["kind"]}}
'''
SWEEP = '''
import toytrial
from learning.experiments.sweep import SweepOptions, Trial, run_trials
trials = [Trial({"x": i, "kind": k, "seed": i}, seed=i) for k in ("a", "b") for i in range(3)]
run_trials("toy", toytrial.trial, trials, SweepOptions(cache=CACHE, quiet=True))
'''


def _env(tmp_path) -> dict:
    return {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (str(tmp_path), ROOT,
                                                                    os.environ.get("PYTHONPATH")) if p)}


def _write_toy(tmp_path, offset="1.0", scale_b="1.0", comment=""):
    (tmp_path / "toytrial.py").write_text(TOY.format(offset=offset, scale_b=scale_b) + comment)


def _sweep(tmp_path) -> tuple[int, int]:
    code = f"CACHE = {str(tmp_path / 'cache')!r}\n" + SWEEP
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                          env=_env(tmp_path), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    m = REPORT.search(proc.stdout)
    return int(m.group(3)), int(m.group(4))  # computed, cached


def _rekey(tmp_path, *extra) -> subprocess.CompletedProcess:
    return subprocess.run([MURK, "trials", "rekey", "toy", "--cache", str(tmp_path / "cache"), *extra],
                          capture_output=True, text=True, timeout=120, env=_env(tmp_path), cwd=tmp_path)


def _folders(tmp_path) -> dict[str, int]:
    """code hash -> the trials its folder holds."""
    root = tmp_path / "cache" / "toy"
    return {d: len(folder_records(root / d)) for d in os.listdir(root)}


def test_a_neutral_edit_is_carried_over_and_computes_nothing(tmp_path):
    _write_toy(tmp_path)
    assert _sweep(tmp_path) == (6, 0)
    (old,) = _folders(tmp_path)
    _write_toy(tmp_path, comment="\n# a comment: the code hash changes, no result does\n")
    proc = _rekey(tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "2 of 2 re-run trials identical" in proc.stdout  # one per stratum: kind a, kind b
    assert "6 trials re-keyed from " + old in proc.stdout
    (new,) = _folders(tmp_path).items()
    assert new[0] != old and new[1] == 6
    assert sorted(os.listdir(tmp_path / "cache" / "toy" / new[0])) == ["code.json", "trials.jsonl.xz"]
    record = next(iter(folder_records(tmp_path / "cache" / "toy" / new[0]).values()))
    assert record["code_hash"] == new[0] and record["migrated_from"] == old
    assert _sweep(tmp_path) == (0, 6)
    listing = subprocess.run([MURK, "trials", "list", "--cache", str(tmp_path / "cache")], capture_output=True,
                             text=True, timeout=60, env=_env(tmp_path), cwd=tmp_path)
    assert listing.returncode == 0 and f"{new[0]}      6 trials  current" in listing.stdout


def test_an_edit_that_changes_a_result_moves_nothing_and_only_carries_the_rest(tmp_path):
    _write_toy(tmp_path)
    assert _sweep(tmp_path) == (6, 0)
    before = _folders(tmp_path)
    _write_toy(tmp_path, scale_b="2.0")  # kind b's results change, kind a's do not
    proc = _rekey(tmp_path, "--verify", "2")
    assert proc.returncode == 1
    assert "REFUSED: 2 of 4 re-run trials identical" in proc.stdout
    assert "different: folder" in proc.stdout and ", trial " in proc.stdout
    assert '"kind":"b"' in proc.stdout and "result['y']" in proc.stdout
    assert _folders(tmp_path) == before  # nothing moved
    dry = _rekey(tmp_path, "--only", "kind=a", "--dry-run")
    assert dry.returncode == 0 and "nothing moved" in dry.stdout and _folders(tmp_path) == before
    proc = _rekey(tmp_path, "--only", "kind=a")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "3 trials re-keyed" in proc.stdout and "3 left (outside --only)" in proc.stdout
    after = _folders(tmp_path)
    assert sorted(after.values()) == [3, 3] and set(before) < set(after)
    assert _sweep(tmp_path) == (3, 3)  # kind b computed again under the new code


def test_each_stale_folder_is_checked_on_its_own_trials(tmp_path):
    """Two stale folders: one of an older code whose results differ, one of a neutral edit. Checking all trials
    together could draw every check from the good folder and carry the old results; each folder is checked."""
    _write_toy(tmp_path, offset="2.0")
    assert _sweep(tmp_path) == (6, 0)  # the older code's results
    (older,) = _folders(tmp_path)
    _write_toy(tmp_path)
    assert _sweep(tmp_path) == (6, 0)  # the newer code's, another folder
    newer = next(d for d in _folders(tmp_path) if d != older)
    _write_toy(tmp_path, comment="\n# a neutral edit\n")
    proc = _rekey(tmp_path)
    assert proc.returncode == 1 and f"different: folder {older}" in proc.stdout and newer not in proc.stdout
    assert "--from" in proc.stdout and len(_folders(tmp_path)) == 2
    proc = _rekey(tmp_path, "--from", newer)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert f"6 trials re-keyed from {newer}" in proc.stdout
    assert set(_folders(tmp_path)) == {older, next(d for d in _folders(tmp_path) if d != older)}
    assert _sweep(tmp_path) == (0, 6)
    bad = _rekey(tmp_path, "--from", "0123456789abcdef")
    assert bad.returncode == 1 and "is not a stale folder" in bad.stderr


def test_bad_requests_are_one_line(tmp_path):
    _write_toy(tmp_path)
    assert _sweep(tmp_path) == (6, 0)
    for extra, words in (((), "no sweep 'nope'"), (("--only", "kind"), "FIELD=VALUE"),
                         (("--verify", "0"), "at least 1")):
        cmd = [MURK, "trials", "rekey", "nope" if not extra else "toy", "--cache", str(tmp_path / "cache"), *extra]
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=60, env=_env(tmp_path), cwd=tmp_path)
        assert proc.returncode == 1 and words in proc.stderr and "Traceback" not in proc.stderr, proc.stderr


def test_only_selects_a_list_configs_field_by_place():
    from learning.experiments.sweep.rekey import Record, _matches

    qr = Record("x.json", "k", {"function": "m.f", "config": ["qr", 5, 0.1]})
    wgf = Record("y.json", "k", {"function": "m.f", "config": ["wgf", 5, 0.1]})
    assert _matches(qr, {"0": "qr"}) and not _matches(wgf, {"0": "qr"})
    assert _matches(qr, {"1": "5"}) and not _matches(qr, {"7": "qr"}) and not _matches(qr, {"method": "qr"})
    assert qr.stratum() == ("m.f", ("0", "qr")) != wgf.stratum()
