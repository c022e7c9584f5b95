"""Background jobs for tasks: a learner's fit or model update in a separate process, so it never delays the
control tick, with one error policy for every task.

`jobs.submit(name, fn, payload)` starts `fn(payload)` in the mission's worker process (spawned on first use; `fn`
must be importable and `payload` picklable) and returns a Job. `jobs.ready(job, fixed_tick)` says whether to take
its result now: free-running, whenever it is done; in lockstep only at the tick the task set aside for it
(`fixed_tick=True`), where it is waited for, so runs stay deterministic. `jobs.result(job)` never raises: a job
that failed is logged with its traceback (the worker's, too) and comes back as a JobResult with `error` set; the
task decides what that means (keep the old hyperparameters and fly on, or raise TaskFailed). The mission never dies
from a learner's exception unless its task says so. The executor closes the runner at the end of the mission.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing as mp
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from ..vehicle_time import VehicleTime

WORKERS = 1  # one learner job at a time: the other core runs the control loop


@dataclass
class Job:
    name: str
    future: cf.Future


@dataclass(frozen=True)
class JobResult:
    name: str
    value: Any = None
    error: str | None = None  # "<type>: <message>" when the job failed (the traceback went to the log)

    @property
    def ok(self) -> bool:
        return self.error is None


class JobRunner:
    def __init__(self, clock: VehicleTime, log: Callable[[str, str], None]):
        self.clock = clock
        self._log = log
        self._pool: cf.ProcessPoolExecutor | None = None
        self.failed = 0

    def submit(self, name: str, fn: Callable[[Any], Any], payload: Any) -> Job:
        if self._pool is None:
            self._pool = cf.ProcessPoolExecutor(max_workers=WORKERS, mp_context=mp.get_context("spawn"))
        return Job(name, self._pool.submit(fn, payload))

    def ready(self, job: Job, fixed_tick: bool = False) -> bool:
        """Whether to take the job's result now (lockstep: only at the fixed tick, waiting for it there)."""
        return self.clock.collect(job.future, fixed_tick)

    def result(self, job: Job, timeout: float | None = None) -> JobResult:
        """The job's value, or its failure (logged with the traceback); waits up to `timeout` wall seconds."""
        try:
            return JobResult(job.name, value=job.future.result(timeout=timeout))
        except cf.TimeoutError:
            self.failed += 1
            self._log("error", f"background job {job.name}: no result within {timeout:g} s")
            return JobResult(job.name, error=f"TimeoutError: no result within {timeout:g} s")
        except Exception as exc:  # noqa: BLE001 - the policy: any failure of a job is logged and handed to the task
            self.failed += 1
            tb = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
            self._log("error", f"background job {job.name} failed: {type(exc).__name__}: {exc}\n{tb}")
            return JobResult(job.name, error=f"{type(exc).__name__}: {exc}")

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None
