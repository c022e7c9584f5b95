"""The Ray backend on real clusters bound to loopback: `--ray local` (a fresh cluster inside `murk reproduce`)
and a head this test starts (`ray start --head --block`, 2 CPUs, dashboard off, usage stats off), reached as
HOST:PORT and as `--ray auto` through RAY_ADDRESS; each gives the CSV of the local backend. The head is stopped by
its own pid (never `ray stop`, which would stop every Ray of this user)."""

from __future__ import annotations

import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time

import psutil
import pytest
from sweeprun import counts, reproduce

pytestmark = pytest.mark.serial

HEAD_START_TIMEOUT_S = 60
# Ray (2.61 on) authenticates with a token; given one, it writes none to ~/.ray/auth_token
AUTH_TOKEN = secrets.token_hex(32)
QUICK_FIG5_2 = 6


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def ray_tmp():
    """A short, empty folder for Ray's files (its socket paths must fit in 107 bytes)."""
    path = tempfile.mkdtemp(prefix="murkray", dir="/tmp")
    yield path
    shutil.rmtree(path, ignore_errors=True)


def _no_cluster_env(ray_tmp: str) -> dict:
    """The environment of a user with no Ray cluster: no RAY_ADDRESS, and Ray's temp folder (where `ray start`
    notes the head it began, for `ray.init("auto")`) an empty one of our own. (`auto` also joins any gcs_server
    running on this machine: there is none while these tests run, except the head of `ray_head`.) Usage stats
    off, and this module's auth token, shared by the head and the drivers."""
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    env.update(RAY_USAGE_STATS_ENABLED="0", RAY_TMPDIR=ray_tmp, RAY_AUTH_TOKEN=AUTH_TOKEN)
    return env


@pytest.fixture(scope="module")
def local_csv(tmp_path_factory) -> bytes:
    out = tmp_path_factory.mktemp("local")
    proc = reproduce("fig5_2", "--quick", "--workers", "2", "--out", str(out), "--quiet")
    assert proc.returncode == 0, proc.stderr
    return (out / "fig5_2.csv").read_bytes()


@pytest.fixture(scope="module")
def ray_head(ray_tmp):
    """A one-node Ray cluster on 127.0.0.1 with 2 CPUs, for this module's tests; its address."""
    port = _free_port()
    temp = tempfile.mkdtemp(prefix="head", dir=ray_tmp)
    log = open(os.path.join(temp, "head.log"), "w+")
    ray_cli = os.path.join(os.path.dirname(sys.executable), "ray")
    head = subprocess.Popen([ray_cli, "start", "--head", "--node-ip-address", "127.0.0.1", "--port", str(port),
                             "--num-cpus", "2", "--include-dashboard", "false", "--disable-usage-stats",
                             "--temp-dir", temp, "--block"], stdout=log, stderr=subprocess.STDOUT,
                            env=_no_cluster_env(ray_tmp))
    try:
        deadline = time.monotonic() + HEAD_START_TIMEOUT_S
        while time.monotonic() < deadline and head.poll() is None:
            log.seek(0)
            if "Ray runtime started" in log.read():
                break
            time.sleep(0.2)
        log.seek(0)
        assert head.poll() is None and "Ray runtime started" in log.read(), f"the Ray head did not start:\n{log.read()}"
        yield f"127.0.0.1:{port}"
    finally:
        started = psutil.Process(head.pid).children(recursive=True) if head.poll() is None else []
        head.send_signal(signal.SIGTERM)  # `ray start --block` stops the processes it started
        try:
            head.wait(timeout=30)
        except subprocess.TimeoutExpired:
            head.kill()
            head.wait(timeout=10)
        gone, alive = psutil.wait_procs(started, timeout=15)
        for p in alive:  # a straggler of the head we started, by its pid
            p.kill()
        log.close()
        assert not alive, f"Ray processes outlived their head: {[p.pid for p in alive]}"


def test_ray_local_gives_the_csv_of_local_processes(tmp_path, local_csv, ray_tmp):
    proc = reproduce("fig5_2", "--quick", "--ray", "local", "--workers", "2", "--out", str(tmp_path), "--quiet",
                     env=_no_cluster_env(ray_tmp))
    assert proc.returncode == 0, proc.stderr
    assert counts(proc.stdout, "fig5_2").computed == QUICK_FIG5_2
    assert "ray local)" in proc.stdout
    assert (tmp_path / "fig5_2.csv").read_bytes() == local_csv


def test_ray_auto_without_a_cluster_is_one_line(tmp_path, ray_tmp):
    proc = reproduce("fig5_2", "--quick", "--ray", "auto", "--out", str(tmp_path), env=_no_cluster_env(ray_tmp))
    assert proc.returncode == 1
    assert proc.stderr.strip().splitlines()[-1].startswith("murk reproduce: --ray auto: ")
    assert "Traceback" not in proc.stderr


def test_an_address_nobody_answers_is_one_line(tmp_path):
    proc = reproduce("fig5_2", "--quick", "--ray", f"127.0.0.1:{_free_port()}", "--out", str(tmp_path))
    assert proc.returncode == 1 and "no Ray head answers there" in proc.stderr and "Traceback" not in proc.stderr
    proc = reproduce("fig5_2", "--quick", "--ray", "nonsense", "--out", str(tmp_path))
    assert proc.returncode == 1 and "expected local, auto or HOST:PORT" in proc.stderr


def test_a_cluster_started_by_the_test_by_address_and_by_auto(ray_head, tmp_path, local_csv, ray_tmp):
    by_address = reproduce("fig5_2", "--quick", "--ray", ray_head, "--out", str(tmp_path / "a"), "--quiet",
                           env=_no_cluster_env(ray_tmp))
    assert by_address.returncode == 0, by_address.stderr
    assert counts(by_address.stdout, "fig5_2").computed == QUICK_FIG5_2
    assert (tmp_path / "a" / "fig5_2.csv").read_bytes() == local_csv
    auto = reproduce("fig5_2", "--quick", "--ray", "auto", "--out", str(tmp_path / "b"), "--quiet",
                     env={**_no_cluster_env(ray_tmp), "RAY_ADDRESS": ray_head})
    assert auto.returncode == 0, auto.stderr
    assert counts(auto.stdout, "fig5_2").computed == QUICK_FIG5_2
    assert (tmp_path / "b" / "fig5_2.csv").read_bytes() == local_csv
