"""The documents stay true: every module docs/architecture.md names exists, every option of every task kind is in
docs/missions.md, the README stays a front door, and the README's example commands run."""

from __future__ import annotations

import os
import re
import subprocess

import pytest
from harness import MURK, ROOT

from autonomy.tasks import registry


def test_every_module_the_architecture_names_exists():
    text = open(os.path.join(ROOT, "docs", "architecture.md")).read()
    named = set(re.findall(r"`((?:autonomy|learning|vehicle_sim)/[\w/]*(?:\.py|/))`", text))
    for table_row in re.findall(r"^\| `((?:autonomy|learning|vehicle_sim)/[^|]*)\|", text, re.M):
        base = table_row.split("`")[0]
        directory = os.path.dirname(base)
        named.add(base)
        named.update(os.path.join(directory, f) for f in re.findall(r"`([\w]+\.py)`", table_row))
    assert len(named) > 40
    missing = sorted(p for p in named if not os.path.exists(os.path.join(ROOT, p)))
    assert not missing, missing


def test_every_task_option_is_documented():
    text = open(os.path.join(ROOT, "docs", "missions.md")).read()
    for name, kind in registry.kinds().items():
        assert f"### `{name}`" in text, name
        section = text.split(f"### `{name}`", 1)[1].split("\n### ", 1)[0]
        for opt in kind.options:
            assert f"| `{opt.name}` |" in section, (name, opt.name)


def test_the_readme_is_a_front_door():
    text = open(os.path.join(ROOT, "README.md")).read()
    assert len(text.splitlines()) <= 150
    for doc in re.findall(r"`(docs/[\w./-]+)`", text):
        assert os.path.exists(os.path.join(ROOT, doc)), doc


@pytest.mark.slow
def test_the_readmes_example_commands_run(tmp_path):
    text = open(os.path.join(ROOT, "README.md")).read()
    blocks = re.findall(r"```\n(.*?)```", text, re.S)
    commands = [ln.split("#")[0].strip() for b in blocks for ln in b.splitlines()
                if re.match(r"murk (run|logs|reproduce) \S", ln) and "[" not in ln and "|" not in ln.split("#")[0]]
    assert len(commands) >= 4, commands
    os.symlink(os.path.join(ROOT, "missions"), tmp_path / "missions")
    for cmd in commands:
        proc = subprocess.run(cmd.replace("murk ", f"{MURK} ", 1), shell=True, cwd=tmp_path, capture_output=True,
                              text=True, timeout=120)
        assert proc.returncode == 0, (cmd, proc.stdout[-2000:], proc.stderr[-2000:])
