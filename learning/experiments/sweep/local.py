"""The local backend: trials in this process (one worker) or in a pool of processes on this machine. It never
imports Ray. A trial that declares more than one CPU holds that many of the pool's slots while it runs."""

from __future__ import annotations

import collections
from collections.abc import Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool

from .worker import Outcome, Task, init_process, run_one


def run_local(tasks: list[Task], workers: int, host: str) -> Iterator[tuple[int, Outcome]]:
    """(index, outcome) of each task as it finishes."""
    if workers <= 1:
        for t in tasks:
            yield t.index, run_one(t.fn, t.config, t.cpus)
        return
    queue = collections.deque(tasks)
    running: dict[Future, Task] = {}
    free = workers
    pool = ProcessPoolExecutor(max_workers=workers, initializer=init_process)
    try:
        while queue or running:
            while queue and min(queue[0].cpus, workers) <= free:
                t = queue.popleft()
                try:
                    running[pool.submit(run_one, t.fn, t.config, t.cpus)] = t
                except BrokenProcessPool as exc:  # a worker died earlier: nothing more can start in this pool
                    yield t.index, Outcome(False, None, f"not started: the process pool broke ({exc})", 0.0, "", host)
                    continue
                free -= min(t.cpus, workers)
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            for fut in done:
                t = running.pop(fut)
                free += min(t.cpus, workers)
                try:
                    outcome = fut.result()
                except BrokenProcessPool as exc:  # the worker process died (killed, out of memory, a crash)
                    outcome = Outcome(False, None, f"the worker process died: {exc}", 0.0, "", host)
                yield t.index, outcome
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
