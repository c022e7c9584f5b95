"""Hostile mission files and QGroundControl plans made by field-wise mutation of valid ones, for
tests/test_mission_hostile.py and benchmarks/reliability.py (`missions_tried`).

A mutant is a valid file with one change: one field's value replaced by a hostile one (wrong type, huge, non-finite,
long, control characters, deep nesting, a YAML tag or alias, a non-scalar key), a key renamed or dropped, or the file
as a whole cut short, made non-UTF-8, too large, or not a regular file at all (a directory, /dev/zero, a pipe, a
missing file, a name too long, a symlink loop). Half the mutants change a mission (every shipped mission and one that
uses every section), half change the plan of missions/lake_survey.yaml. `stage_of` names the validator that
refused one, in the order load_mission runs them (STAGES).
"""

from __future__ import annotations

import json
import os
import random
import shutil
import time
import traceback
from collections import Counter
from dataclasses import dataclass

import yaml

from autonomy.mission import MAX_MISSION_BYTES, MissionError, load_mission
from autonomy.plans import MAX_PLAN_BYTES

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MISSIONS = os.path.join(ROOT, "missions")
FULL = """
name: full
vehicle: {connection: tcp:127.0.0.1:5760, sysid: 255, compid: 191, target_system: 1}
safety:
  geofence: {polygon: [[-50, -50], [60, -50], [60, 60], [-50, 60]]}
  max_depth: 20
  max_duration: 900
  min_battery: 13.5
  link_loss: {action: continue, timeout: 30}
estimator: {usbl_model: linear, converged_std: 3.0, beacon: [0, 0, 0], dvl_sigma: 0.05, gate: true}
finish: hold
params: {FS_PILOT_INPUT: 2, WPNAV_SPEED: 60}
tasks:
  - {kind: goto, n: 10, e: 0, depth: 3, tolerance: 1.5, timeout: 120}
  - {kind: goto, lat: 47.3770, lon: 8.5418, depth: 3}
  - {kind: hold, duration: 10, depth: 2}
  - {kind: pattern, steps: [{duration: 5, x: 300, z: 500}], mode: STABILIZE}
  - {kind: survey, waypoints: [[0, 10], [10, 10]], depth: 3, via: auto, timeout: 600}
  - {kind: learn_spgp, episodes: 2, save: spgp.npz}
  - {kind: learn_hetero_pg, start: [10, 10], goal: [20, 20], batches: 1, save: sub/policy.npz}
  - {kind: surface, timeout: 60}
"""
PLAN_MISSION = "lake_survey.yaml"
STAGES = ("read", "syntax", "top", "vehicle", "safety", "estimator", "finish", "params", "tasks", "plan", "targets")
LONG = "n" * 300
VALUES = [None, True, False, 0, -1, 1, 7, 2 ** 31, 2 ** 64, 1e300, -1e300, 1e-300, 3.5e38, -0.0, float("nan"),
          float("inf"), float("-inf"), "", "abc", LONG, "x" * 20000, "a\nb", "\x00", "\u2028", "../../etc/passwd",
          "/dev/zero", "~/x", [], {}, [1, 2], [[1, 2], [3]], [[1, 2]] * 3, {"a": 1}, {"kind": "goto"}, [None],
          list(range(3000)), {"polygon": [[0, 0]]}, {"radius": -5}]
RAW_YAML = ["{[1, 2]: 3}", "!!python/object:os.system x", "!!float abc", "!!int zz", "!!binary zz", "!!timestamp x",
            "*nope", "&a 1", ".nan", ".inf", "-.inf", "1e400", "9" * 5000, "1.0e+300", "-1.0e+300",
            "0x7fffffffffffffff", "~", "!!set {a, b}", "[" * 40 + "]" * 40, "[\n" * 20000 + "]" * 20000,
            "{a: " * 100 + "1" + "}" * 100, "'unterminated", '"\\x00"', '"\\ud800"', "@x", "`x", "[&a 1, *a, *a]"]
RAW_KEYS = ["[1, 2]", "{a: 1}", "? [1, 2]", "!!python/name:os.system", "*nope", "'a\\nb'", LONG, "''"]
RAW_JSON = ["{[1, 2]: 3}", "[" * 20000 + "]" * 20000, "[" * 36 + "1" + "]" * 36, "1e400", "NaN", "Infinity",
            "-Infinity", "9" * 5000, "1.0e+300", '"\\ud800"', '"\\ud83d\\ude00"', "null", '"abc"', "{}", "[]",
            "1e5", "-0", "00", "'x'", "[1,]", "{\"a\": 1, \"a\": 2}"]
SPECIALS = ("dir", "devzero", "fifo", "missing", "longname", "loop", "large")
MARK = "@@HOSTILE@@"
DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)


@dataclass
class Mutant:
    mission: bytes | None  # the mission file's bytes (None: `special` says what the mission path is)
    plan: bytes | None  # the plan's bytes, for a mission that flies p.plan (None: `special`, or no plan)
    special: str = ""  # one of SPECIALS, applied to the mutated file
    target: str = "mission"  # mission | plan
    what: str = ""  # the mutation, for a report


def stage_of(exc) -> str:
    """The validator that refused a mutant (a MissionError): where load_mission was when it said no."""
    if exc.stage:
        return exc.stage
    if exc.path.endswith(".plan"):
        return "plan"
    head = exc.where.split(".")[0].split("[")[0]
    return head if head in STAGES else "top"


def _paths(data, prefix=()):
    """Every field of a parsed file, as a path of keys and indices."""
    out = []
    if isinstance(data, dict):
        for k, v in data.items():
            out.append(prefix + (k,))
            out += _paths(v, prefix + (k,))
    elif isinstance(data, list):
        for i, v in enumerate(data[:50]):  # long lists: their first items stand for the rest
            out.append(prefix + (i,))
            out += _paths(v, prefix + (i,))
    return out


def _parent(data, path):
    for k in path[:-1]:
        data = data[k]
    return data


class MissionMutator:
    def __init__(self, seed: int):
        self.rng = random.Random(seed)
        self.plan_mission = open(os.path.join(MISSIONS, PLAN_MISSION)).read().replace("lake_survey.plan", "p.plan")
        self.plan = json.load(open(os.path.join(MISSIONS, "lake_survey.plan")))
        plan_bytes = json.dumps(self.plan, indent=4).encode()
        texts = [(open(os.path.join(MISSIONS, f)).read(), None) for f in sorted(os.listdir(MISSIONS))
                 if f.endswith(".yaml") and f != PLAN_MISSION] + [(FULL, None), (self.plan_mission, plan_bytes)]
        self.bases = [(text, json.dumps(yaml.safe_load(text)), plan) for text, plan in texts]

    def one(self) -> Mutant:
        rng = self.rng
        target = "plan" if rng.random() < 0.5 else "mission"
        if rng.random() < 0.06:
            return self._whole_file(target)
        if target == "plan":
            text, what = self._mutate(json.loads(json.dumps(self.plan)), plan=True)
            return Mutant(self.plan_mission.encode(), text.encode("utf-8", "surrogatepass"), target="plan", what=what)
        _, data, plan = rng.choice(self.bases)
        text, what = self._mutate(json.loads(data), plan=False)
        return Mutant(text.encode("utf-8", "surrogatepass"), plan, what=what)

    def _mutate(self, data, plan: bool) -> tuple[str, str]:
        rng = self.rng
        path = rng.choice(_paths(data))
        parent, key = _parent(data, path), path[-1]
        op = rng.choices(("value", "raw", "drop", "rename", "rawkey", "wrap"), (50, 20, 10, 10, 5, 5))[0]
        raw = None
        if op == "value":
            parent[key] = rng.choice(VALUES)
        elif op == "raw":
            parent[key] = MARK
            raw = rng.choice(RAW_JSON if plan else RAW_YAML)
        elif op == "drop":
            del parent[key]
        elif op == "rename" and isinstance(parent, dict):
            new = rng.choice((str(key)[:-1], str(key) + "x", str(key).upper(), LONG, " " + str(key)))
            parent[new if new not in parent else str(key) + "_"] = parent.pop(key)
        elif op == "rawkey" and isinstance(parent, dict) and not plan:
            parent[MARK] = parent.pop(key)
            raw = rng.choice(RAW_KEYS)
        else:
            parent[key] = [parent[key]]
            op = "wrap"
        what = f"{op} {'/'.join(str(p) for p in path)[:80]}" + (f" = {raw[:40]!r}" if raw else "")
        if plan:
            text = json.dumps(data, indent=4, ensure_ascii=False)
            return (text.replace(f'"{MARK}"', raw) if raw else text), what
        if raw is None:
            return yaml.dump(data, Dumper=DUMPER, sort_keys=False, allow_unicode=True, width=10 ** 6), what
        text = yaml.dump(data, Dumper=DUMPER, sort_keys=False, allow_unicode=True, width=10 ** 6,
                         default_flow_style=True)
        return text.replace(f"'{MARK}'", raw).replace(MARK, raw), what

    def _whole_file(self, target: str) -> Mutant:
        rng = self.rng
        good = (json.dumps(self.plan, indent=4) if target == "plan" else rng.choice(self.bases)[0]).encode()
        op = rng.choice(("cut", "notutf8", "nul", "empty", "bom", "special"))
        if op == "cut":
            data = good[:rng.randrange(len(good))]
        elif op == "notutf8":
            i = rng.randrange(len(good))
            data = good[:i] + b"\xff\xfe" + good[i:]
        elif op == "nul":
            i = rng.randrange(len(good))
            data = good[:i] + b"\x00" + good[i:]
        elif op == "empty":
            data = b""
        elif op == "bom":
            data = b"\xef\xbb\xbf" + good
        else:
            special = rng.choice(SPECIALS)
            if target == "plan":
                return Mutant(self.plan_mission.encode(), None, special, "plan", f"special {special}")
            return Mutant(None, None, special, "mission", f"special {special}")
        if target == "plan":
            return Mutant(self.plan_mission.encode(), data, target="plan", what=f"file {op}")
        return Mutant(data, None, what=f"file {op}")

    def write(self, m: Mutant, folder: str) -> str:
        """Put the mutant in `folder` (empty or missing); returns the mission path to load."""
        os.makedirs(folder, exist_ok=True)
        mission = os.path.join(folder, "m.yaml")
        plan = os.path.join(folder, "p.plan")
        if m.mission is not None:
            with open(mission, "wb") as fh:
                fh.write(m.mission)
        if m.plan is not None:
            with open(plan, "wb") as fh:
                fh.write(m.plan)
        if m.special:
            path = plan if m.target == "plan" else mission
            if m.special == "longname":
                path = os.path.join(folder, "n" * 300 + ".yaml")
                if m.target == "plan":
                    with open(mission, "wb") as fh:
                        fh.write(m.mission.replace(b"p.plan", b"n" * 300 + b".plan"))
                    return mission
                return path
            if m.special == "dir":
                os.mkdir(path)
            elif m.special == "devzero":
                os.symlink("/dev/zero", path)
            elif m.special == "fifo":
                os.mkfifo(path)
            elif m.special == "loop":
                os.symlink(path, path)
            elif m.special == "large":
                size = (MAX_PLAN_BYTES if m.target == "plan" else MAX_MISSION_BYTES) + 1
                with open(path, "wb") as fh:
                    fh.write(b"#" * size if m.target == "mission" else b" " * size)
        return mission


def try_mutants(n: int, seed: int, folder: str) -> dict:
    """Load n mutants in this process: how many each validator refused (`refused_at`), how many reached each
    (`reached`: got as far as that validator), how many were accepted, and the tracebacks (any exception but a
    one-line MissionError) with the first few mutations that caused them."""
    mut = MissionMutator(seed)
    refused: Counter = Counter()
    out = {"tried": 0, "accepted": 0, "tracebacks": 0, "not_one_line": 0, "examples": []}
    t0 = time.perf_counter()
    for k in range(n):
        m = mut.one()
        where = os.path.join(folder, f"m{k}")
        path = mut.write(m, where)
        out["tried"] += 1
        try:
            load_mission(path)
            out["accepted"] += 1
        except MissionError as exc:
            refused[stage_of(exc)] += 1
            text = str(exc)
            if "\n" in text or "\r" in text or len(text) > 1200:
                out["not_one_line"] += 1
                out["examples"].append((m.what, text[:300]))
        except Exception:  # noqa: BLE001 - counting them is the point
            out["tracebacks"] += 1
            if len(out["examples"]) < 5:
                out["examples"].append((m.what, traceback.format_exc()[-600:]))
        finally:
            shutil.rmtree(where, ignore_errors=True)
    out["seconds"] = time.perf_counter() - t0
    out["refused_at"] = {s: refused[s] for s in STAGES}
    later = out["accepted"]
    reached = {}
    for s in reversed(STAGES):
        later += refused[s]
        reached[s] = later
    out["reached"] = {s: reached[s] for s in STAGES}
    return out
