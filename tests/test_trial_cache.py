"""The trial cache's compact form (learning/experiments/sweep/store.py): a sweep stopped half-way resumes from the
compact file and its journal with results bit-identical to an uninterrupted run; the same trials give the same
bytes, whatever order they were computed in; the per-trial JSON files of the layout before are read beside the
compact file (which wins) and `murk trials compact` folds them in keeping every trial; a journal line cut short, a
compact file cut short and a damaged xz stream are each said in one line, lose only what was not whole and are
computed again; `murk trials rekey` carries a folder of JSON files. Toy trials in this process: about a second."""

from __future__ import annotations

import json
import logging
import lzma
import os
import subprocess

import pytest
from sweeprun import MURK, folder_records

from learning.experiments.sweep import SweepOptions, Trial, run_trials
from learning.experiments.sweep import store as store_mod
from learning.experiments.sweep.cache import Identity, canonical
from learning.experiments.sweep.codehash import FORMAT, code_hash_once
from learning.experiments.sweep.compact import compact_cache
from learning.experiments.sweep.rekey import rekey
from learning.experiments.sweep.store import COMPACT_FILE, JOURNAL_FILE, XZ_MAGIC, TrialStore

SWEEP = "toy"
N_TRIALS = 12
SMALL_STREAM_BYTES = 1000  # bytes of text per xz stream in the tests that need several streams (a few trials each)


def wobble(config) -> dict:
    """A toy trial with floats that need every digit (so a round trip that lost one would show)."""
    x = config["x"]
    return {"x": x, "y": [x / 3.0, x * 1e-300, -x / 7.0], "kind": config["kind"]}


def _trials(n: int = N_TRIALS) -> list[Trial]:
    return [Trial({"x": i, "kind": "ab"[i % 2]}, seed=i) for i in range(n)]


def _folder(cache) -> str:
    return os.path.join(str(cache), SWEEP, code_hash_once(__name__).digest)


def _run(cache, trials, **kw) -> tuple[list, tuple[int, int]]:
    res, report = run_trials(SWEEP, wobble, trials, SweepOptions(cache=str(cache), quiet=True, **kw))
    return res, (report.computed, report.cached)


def _text(results) -> str:
    return json.dumps(results, allow_nan=True)


def _legacy_files(cache, trials) -> None:
    """What the engine wrote before the compact file: one <key>.json per trial, exactly its bytes."""
    folder = _folder(cache)
    os.makedirs(folder, exist_ok=True)
    for t in trials:
        ident = Identity(f"{__name__}.wobble", t.config, t.seed, 1)
        head = json.dumps({"format": FORMAT, "figure": SWEEP, "code_hash": os.path.basename(folder),
                           **ident.as_dict(), "seconds": 0.001, "host": "old"}, allow_nan=True)
        with open(os.path.join(folder, ident.key() + ".json"), "w") as fh:
            fh.write(head[:-1] + ', "result": ' + json.dumps(wobble(t.config), allow_nan=True) + "}\n")


def _streams(data: bytes) -> list[tuple[int, int]]:
    """(start, end) of each xz stream of a compact file."""
    out, pos = [], 0
    while pos < len(data):
        dec = lzma.LZMADecompressor(format=lzma.FORMAT_XZ)
        dec.decompress(data[pos:])
        end = len(data) - len(dec.unused_data)
        out.append((pos, end))
        pos = end
    return out


def test_a_sweep_resumes_from_the_compact_file_and_its_journal_bit_identical(tmp_path):
    whole, counts = _run(tmp_path / "whole", _trials())
    assert counts == (N_TRIALS, 0)
    cache = tmp_path / "resumed"
    _, counts = _run(cache, _trials()[: N_TRIALS // 2])  # half the sweep, compacted when it ended
    assert counts == (N_TRIALS // 2, 0)
    assert sorted(os.listdir(_folder(cache))) == ["code.json", COMPACT_FILE]
    # a sweep killed after two more trials: their lines in the journal, never compacted
    store, more = TrialStore(_folder(cache)), _trials()[N_TRIALS // 2: N_TRIALS // 2 + 2]
    for t in more:
        ident = Identity(f"{__name__}.wobble", t.config, t.seed, 1)
        store.append(store_mod.line_of(ident.key(), {"format": FORMAT, "figure": SWEEP, "code_hash": code_hash_once(
            __name__).digest, **ident.as_dict(), "result": wobble(t.config)}))
    resumed, counts = _run(cache, _trials())
    assert counts == (N_TRIALS // 2 - 2, N_TRIALS // 2 + 2)
    assert _text(resumed) == _text(whole)
    assert sorted(os.listdir(_folder(cache))) == ["code.json", COMPACT_FILE]  # the journal folded in
    again, counts = _run(cache, _trials())
    assert counts == (0, N_TRIALS) and _text(again) == _text(whole)


def test_the_same_trials_give_the_same_bytes_whatever_the_order(tmp_path, monkeypatch):
    monkeypatch.setattr(store_mod, "STREAM_TEXT_BYTES", SMALL_STREAM_BYTES)
    _run(tmp_path / "a", _trials())
    for part in (_trials()[::-1][:5], _trials()[::-1]):  # another order, in two runs
        _run(tmp_path / "b", part)
    a, b = (open(os.path.join(_folder(tmp_path / c), COMPACT_FILE), "rb").read() for c in "ab")
    assert len(_streams(a)) > 2
    # records differ only in their timings ("seconds"): the same records give the same bytes
    ra, rb = folder_records(_folder(tmp_path / "a")), folder_records(_folder(tmp_path / "b"))
    assert {k: r["result"] for k, r in ra.items()} == {k: r["result"] for k, r in rb.items()}
    lines = {k: store_mod.line_of(k, r) for k, r in ra.items()}
    assert store_mod.compress(lines) == a == store_mod.compress(dict(reversed(list(lines.items()))))
    assert store_mod.compress({k: store_mod.line_of(k, r) for k, r in rb.items()}) == b  # built in two runs
    assert store_mod.compress({k: store_mod.line_of(k, {**r, "seconds": ra[k]["seconds"]}) for k, r in rb.items()}) == a
    assert b.count(XZ_MAGIC) == len(_streams(b))


def test_json_files_and_the_compact_file_are_read_together_and_the_compact_one_wins(tmp_path):
    cache = tmp_path / "c"
    _run(cache, _trials()[:4])  # 4 trials in the compact form
    _legacy_files(cache, _trials())  # every trial as a JSON file, the first 4 too
    store = TrialStore(_folder(cache))
    first = sorted(store.load().lines)[0]
    line = json.loads(store.load().lines[first])
    line["result"]["y"][0] = -1.0  # the compact file's record of this trial differs from its JSON file's
    store.compact(add={first: json.dumps(line)})
    res, counts = _run(cache, _trials())
    assert counts == (0, N_TRIALS)
    expected = [wobble(t.config) for t in _trials()]
    winner = next(i for i, t in enumerate(_trials()) if Identity(f"{__name__}.wobble", t.config, t.seed, 1).key()
                  == first)
    expected[winner]["y"][0] = -1.0
    assert _text(res) == _text(expected)


def test_murk_trials_compact_keeps_every_trial(tmp_path):
    cache = tmp_path / "c"
    _legacy_files(cache, _trials())
    folder = _folder(cache)
    before = {n: open(os.path.join(folder, n)).read() for n in os.listdir(folder)}
    proc = subprocess.run([MURK, "trials", "compact", "--cache", str(cache)], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert f"{N_TRIALS} trials ({N_TRIALS} from JSON files" in proc.stdout
    assert os.listdir(folder) == [COMPACT_FILE]
    after = folder_records(folder)
    assert len(after) == len(before) == N_TRIALS
    for name, text in before.items():  # each record as its file held it, to the byte
        assert json.dumps(after[name[: -len(".json")]], allow_nan=True) + "\n" == text
    data = open(os.path.join(folder, COMPACT_FILE), "rb").read()
    reports, _ = compact_cache(str(cache))  # compacting again changes nothing
    assert reports[0].done.trials == N_TRIALS and open(os.path.join(folder, COMPACT_FILE), "rb").read() == data
    res, counts = _run(cache, _trials())
    assert counts == (0, N_TRIALS) and _text(res) == _text([wobble(t.config) for t in _trials()])


def test_a_journal_line_cut_short_is_dropped_and_computed_again(tmp_path, caplog):
    cache = tmp_path / "c"
    _run(cache, _trials()[:3])
    store = TrialStore(_folder(cache))
    t = _trials()[3]
    ident = Identity(f"{__name__}.wobble", t.config, t.seed, 1)
    line = store_mod.line_of(ident.key(), {"format": FORMAT, **ident.as_dict(), "result": wobble(t.config)})
    with open(store.journal_path, "w") as fh:  # a writer killed half-way through its line
        fh.write(line[: len(line) // 2])
    with caplog.at_level(logging.WARNING):
        res, counts = _run(cache, _trials()[:5])
    assert counts == (2, 3) and _text(res) == _text([wobble(t.config) for t in _trials()[:5]])
    said = [r.getMessage() for r in caplog.records if JOURNAL_FILE in r.getMessage()]
    assert len(said) == 1 and "cut short" in said[0] and "computed again" in said[0]
    # the next append starts on a line of its own
    with open(store.journal_path, "w") as fh:
        fh.write(line[:10])
    store.append(line)
    assert store.load().lines[ident.key()] == line and store.load().problems == []


@pytest.mark.parametrize("damage", ["cut short", "a byte changed"])
def test_a_damaged_compact_file_loses_only_what_was_not_whole(tmp_path, monkeypatch, caplog, damage):
    monkeypatch.setattr(store_mod, "STREAM_TEXT_BYTES", SMALL_STREAM_BYTES)
    cache = tmp_path / "c"
    whole, _ = _run(cache, _trials())
    path = os.path.join(_folder(cache), COMPACT_FILE)
    data = open(path, "rb").read()
    streams = _streams(data)
    assert len(streams) >= 3
    start, end = streams[1]
    lost_text = lzma.decompress(data[start:end]).decode()
    if damage == "cut short":  # the file ends inside its second stream's footer: the whole lines decoded stay
        damaged = data[: end - 1]
        dec = lzma.LZMADecompressor(format=lzma.FORMAT_XZ)
        partial = dec.decompress(damaged[start:])
        assert partial.count(b"\n") > 0 and not dec.eof
        lost = lost_text.count("\n") - partial.count(b"\n") + sum(
            lzma.decompress(data[s:e]).count(b"\n") for s, e in streams[2:])
    else:  # a byte in the middle of the second stream: that stream's trials are lost, no other
        damaged = data[: (start + end) // 2] + bytes([data[(start + end) // 2] ^ 0xFF]) + data[(start + end) // 2 + 1:]
        lost = lost_text.count("\n")
    assert lost > 0
    with open(path, "wb") as fh:
        fh.write(damaged)
    with caplog.at_level(logging.WARNING):
        res, counts = _run(cache, _trials())
    assert counts == (lost, N_TRIALS - lost)
    assert _text(res) == _text(whole)
    said = [r.getMessage() for r in caplog.records if COMPACT_FILE in r.getMessage()]
    assert len(said) == 1 and ("cut short" if damage == "cut short" else "damaged xz stream") in said[0], said
    # the run that computed them again wrote the compact file whole
    held = TrialStore(_folder(cache)).load()
    assert held.problems == [] and len(held.lines) == N_TRIALS


def test_rekey_carries_a_folder_of_json_files_into_the_compact_form(tmp_path):
    cache = tmp_path / "c"
    _legacy_files(cache, _trials())
    stale = os.path.join(str(cache), SWEEP, "0123456789abcdef")  # an older code's folder, in the old layout
    os.rename(_folder(cache), stale)
    for name in os.listdir(stale):
        record = json.load(open(os.path.join(stale, name)))
        with open(os.path.join(stale, name), "w") as fh:
            json.dump({**record, "code_hash": "0123456789abcdef"}, fh)
    report = rekey(str(cache), SWEEP)
    assert report.ok and report.carried == N_TRIALS, report.lines()
    assert not os.path.exists(stale) and sorted(os.listdir(_folder(cache))) == ["code.json", COMPACT_FILE]
    records = folder_records(_folder(cache))
    assert {r["migrated_from"] for r in records.values()} == {"0123456789abcdef"}
    res, counts = _run(cache, _trials())
    assert counts == (0, N_TRIALS) and canonical(res) == canonical([wobble(t.config) for t in _trials()])
