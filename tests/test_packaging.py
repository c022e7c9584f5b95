"""The wheel as a user installs it: built from a copy of the source, installed with --no-deps into a fresh venv that
sees this test environment's packages (a .pth) but where importing torch, gymnasium, numba, foxglove or ray fails,
and then `murk --version`, `murk missions`, `murk run demo` (the shipped mission, from a folder without missions/),
`murk logs summary|topics`, `murk sim`, `murk bench` (one line: no benchmarks in a wheel) and `murk drive` (one
line: the learning extra) run from it. The core needs no extra."""

from __future__ import annotations

import glob
import os
import re
import shutil
import signal
import subprocess
import sys
import sysconfig
import zipfile

import pytest
from harness import ROOT

from autonomy import DISTRIBUTION, __version__

pytestmark = pytest.mark.slow

SOURCES = ("autonomy", "learning", "vehicle_sim", "missions", "foxglove", "docs/examples", "pyproject.toml", "setup.py",
           "README.md")
# every extra's big import, and filterpy (the test extra: only the tests compare the estimator with it): the core
# needs none
BLOCKED = ("torch", "gymnasium", "foxglove", "ray", "numba", "filterpy")
BLOCKER = f'''"""Installed by tests/test_packaging.py: the extras are absent here."""
import sys


class NoLearningExtra:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in {BLOCKED!r}:
            raise ModuleNotFoundError(f"{{name}} is not installed here (tests/test_packaging.py)", name=name)
        return None


sys.meta_path.insert(0, NoLearningExtra())
'''


@pytest.fixture(scope="module")
def venv(tmp_path_factory):
    d = tmp_path_factory.mktemp("wheel")
    src = d / "src"
    for name in SOURCES:
        if os.path.isdir(os.path.join(ROOT, name)):
            shutil.copytree(os.path.join(ROOT, name), src / name, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            shutil.copy(os.path.join(ROOT, name), src / name)
    clean = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}  # pip must see only the new venv
    run = dict(capture_output=True, text=True, timeout=300, env=clean)
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", str(src), "--no-deps", "--no-build-isolation",
                           "--quiet", "-w", str(d / "dist")], **run)
    assert proc.returncode == 0, proc.stderr
    (wheel,) = glob.glob(str(d / "dist" / "*.whl"))
    env = d / "venv"
    proc = subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(env)], **run)
    assert proc.returncode == 0, proc.stderr
    python = str(env / "bin" / "python")
    proc = subprocess.run([sys.executable, "-m", "pip", "--python", python, "install", "--no-deps", "--no-index",
                           "--quiet", wheel], **run)
    assert proc.returncode == 0, proc.stderr
    site = subprocess.run([python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          **run).stdout.strip()
    shared = dict.fromkeys(sysconfig.get_paths()[k] for k in ("purelib", "platlib"))
    with open(os.path.join(site, "murk_test_shared.pth"), "w") as fh:  # this environment's packages, after its own
        fh.write("\n".join(shared) + "\nimport murk_test_no_learning\n")
    with open(os.path.join(site, "murk_test_no_learning.py"), "w") as fh:
        fh.write(BLOCKER)
    work = d / "work"
    work.mkdir()
    return {"wheel": wheel, "bin": env / "bin", "python": python, "site": site, "cwd": str(work),
            "env": clean}


def run_in(venv, *args, timeout=300):
    return subprocess.run([str(venv["bin"] / args[0]), *args[1:]], capture_output=True, text=True, cwd=venv["cwd"],
                          env=venv["env"], timeout=timeout)


def test_the_wheel_carries_the_missions_and_the_layout_and_not_the_tests(venv):
    names = zipfile.ZipFile(venv["wheel"]).namelist()
    assert os.path.basename(venv["wheel"]).startswith(f"{DISTRIBUTION.replace('-', '_')}-{__version__}-")
    for f in ("autonomy/missions/demo.yaml", "autonomy/missions/rings.yaml", "autonomy/foxglove/murk_layout.json",
              "autonomy/examples/orbit_task.py"):
        assert f in names, f
    assert not any(n.startswith(("tests/", "benchmarks/", "docs/")) for n in names)
    meta = zipfile.ZipFile(venv["wheel"]).read(f"{DISTRIBUTION.replace('-', '_')}-{__version__}.dist-info/METADATA")
    requires = re.findall(r"^Requires-Dist: (\S+?)[<>=;\s]", meta.decode(), re.M)
    core = [r for r, line in zip(requires, re.findall(r"^Requires-Dist: .*$", meta.decode(), re.M), strict=True)
            if "extra ==" not in line]
    assert "torch" not in core and "gymnasium" not in core and {"scipy", "matplotlib"} <= set(core)
    assert "filterpy" not in core and re.search(r"^Requires-Dist: filterpy\S*; extra == \"test\"$", meta.decode(), re.M)


def test_the_core_install_flies_the_demo_without_torch(venv):
    py = venv["python"]
    blocked = subprocess.run([py, "-c", "import torch"], capture_output=True, text=True, env=venv["env"])
    assert blocked.returncode == 1 and "torch is not installed here" in blocked.stderr
    where = subprocess.run([py, "-c", "import autonomy; print(autonomy.__file__)"], capture_output=True, text=True,
                           env=venv["env"], cwd=venv["cwd"])
    assert where.stdout.strip().startswith(venv["site"]), where.stdout  # the wheel's code, not the checkout's
    assert run_in(venv, "murk", "--version").stdout.strip() == f"murk {__version__} (the {DISTRIBUTION} distribution)"
    listed = run_in(venv, "murk", "missions").stdout
    assert re.search(r"^  demo\s+The demo", listed, re.M)
    assert f"Foxglove layout: {os.path.join(venv['site'], 'autonomy', 'foxglove', 'murk_layout.json')}" in listed

    proc = run_in(venv, "murk", "run", "demo", "--lockstep", "--log-dir", "logs", "--quiet", timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "torch" not in proc.stderr
    log = proc.stdout.strip().splitlines()[-1].removeprefix("next: murk logs summary ")
    assert log.startswith("logs/") and log.endswith("_demo.mcap")
    summary = run_in(venv, "murk", "logs", "summary", log)
    assert summary.returncode == 0 and "outcome   completed" in summary.stdout, summary.stderr
    topics = run_in(venv, "murk", "logs", "topics", log)
    assert topics.returncode == 0 and re.search(r"^\s+\d+\s+foxglove.PoseInFrame\s+/nav/estimate$", topics.stdout,
                                                re.M)


def test_the_core_install_runs_the_simulator_and_names_what_it_lacks(venv):
    sim = subprocess.Popen([str(venv["bin"] / "murk"), "sim", "--lockstep", "--tcp", "127.0.0.1:0", "--out", "none"],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=venv["env"])
    try:
        assert sim.stdout.readline().startswith("murk sim: BlueROV2")
    finally:
        sim.send_signal(signal.SIGTERM)
        try:
            sim.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            sim.kill()
            sim.communicate()
    bench = run_in(venv, "murk", "bench")
    assert bench.returncode == 1 and len(bench.stderr.strip().splitlines()) == 1
    assert "benchmarks/ folder of a source checkout" in bench.stderr
    drive = run_in(venv, "murk", "drive", "--steps", "10", "--quiet", "--log-dir", "logs")
    assert drive.returncode == 1 and "Traceback" not in drive.stderr
    assert drive.stderr.strip() == ("Error: this needs torch, which is not installed: "
                                    f"pip install '{DISTRIBUTION}[learning]'")
