"""The Ray backend: the same trials as Ray tasks, one CPU each unless a trial declares more.

`--ray local` starts a fresh cluster inside this process (`ray.init(address="local")`: a plain `ray.init()` would
join RAY_ADDRESS or the last cluster `ray start` began) on the loopback address with `--workers` CPUs (default:
every core), and shuts it down at the end. `--ray auto` is Ray's own meaning: the cluster RAY_ADDRESS or a running
head on this machine names. `--ray HOST:PORT` is that head. Only this file imports Ray.
"""

from __future__ import annotations

import collections
import logging
import os
import socket
from collections.abc import Iterator
from contextlib import contextmanager

from .errors import SweepError
from .worker import Outcome, Task, run_one

LOCAL_OBJECT_STORE_BYTES = 256 * 1024 ** 2  # a `--ray local` cluster's object store: results are small
CONNECT_TIMEOUT_S = 5.0  # how long HOST:PORT may take to accept a TCP connection before we say nobody is there


def _import_ray():
    try:
        import ray
    except ImportError as exc:
        raise SweepError(f"--ray needs Ray, which is not installed ({exc}): pip install 'murk[ray]'") from exc
    return ray


def _check_reachable(address: str) -> None:
    host, _, port = address.rpartition(":")
    if not host or not port.isdigit():
        raise SweepError(f"--ray {address}: expected local, auto or HOST:PORT")
    try:
        socket.create_connection((host, int(port)), timeout=CONNECT_TIMEOUT_S).close()
    except OSError as exc:
        raise SweepError(f"--ray {address}: no Ray head answers there ({exc})") from exc


@contextmanager
def ray_session(address: str, workers: int | None, quiet: bool = False):
    """Ray, connected as `address` asks, for the duration of the block. Inside a session that is already open
    (`murk reproduce all` opens one for every figure) it reuses it and leaves it open."""
    ray = _import_ray()
    if ray.is_initialized():
        yield ray
        return
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    common = dict(include_dashboard=False, logging_level=logging.WARNING if quiet else logging.INFO,
                  log_to_driver=True)
    try:
        if address == "local":
            ray.init(address="local", num_cpus=workers or os.cpu_count(), _node_ip_address="127.0.0.1",
                     object_store_memory=LOCAL_OBJECT_STORE_BYTES, **common)
        else:
            if address != "auto" and not address.startswith("ray://"):
                _check_reachable(address)
            ray.init(address=address, **common)
    except ConnectionError as exc:
        raise SweepError(f"--ray {address}: {str(exc).strip().splitlines()[0]}") from exc
    try:
        yield ray
    finally:
        ray.shutdown()


def run_ray(tasks: list[Task], address: str, workers: int | None, quiet: bool) -> Iterator[tuple[int, Outcome]]:
    """(index, outcome) of each task as it finishes; at most `workers` in flight when given (else Ray queues
    them all, which is what lets an autoscaling cluster grow)."""
    with ray_session(address, workers, quiet) as ray:
        remote = ray.remote(run_one)
        queue = collections.deque(tasks)
        pending: dict = {}
        limit = workers or len(tasks)
        while queue or pending:
            while queue and len(pending) < limit:
                t = queue.popleft()
                pending[remote.options(num_cpus=t.cpus).remote(t.fn, t.config, t.cpus)] = t
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                t = pending.pop(ref)
                try:
                    outcome = ray.get(ref)
                except ray.exceptions.RayError as exc:  # the worker or its node died, or the task could not run
                    outcome = Outcome(False, None, f"Ray could not run the trial: {exc}", 0.0, "", "")
                yield t.index, outcome
