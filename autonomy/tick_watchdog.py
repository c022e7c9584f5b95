"""The tick watchdog: a task's tick() (or a close) that runs past its bound is interrupted, and the run ends with
the safe stop.

A watcher thread waits for the bound of the call in progress; when it passes with the call still running, the
watcher sends WATCHDOG_SIGNAL to the main thread, whose handler raises `TickOverrun` inside the call. It derives
from BaseException, so a task's `except Exception` cannot swallow it. A signal that ends the run (SIGTERM, Ctrl-C)
during such a call raises `TickInterrupted` there too (`interrupt`), so a task stuck in a loop does not keep the run
from stopping. A call stuck inside C code that never returns to the interpreter cannot be interrupted: the lease
(autonomy/lease.py) is the backstop there, its keepalive goes silent and the vehicle's failsafes act.

Python runs signal handlers in the main thread only: where the executor runs on another thread (a test's), the
watchdog cannot interrupt and says so (`armed` is False).
"""

from __future__ import annotations

import contextlib
import signal
import threading
import time
from collections.abc import Iterator

WATCHDOG_SIGNAL = signal.SIGUSR1  # sent to the main thread by the watcher when a guarded call overruns


class TickOverrun(BaseException):
    """A guarded call ran past its bound (raised inside it)."""


class TickInterrupted(BaseException):
    """A signal that ends the run arrived during a guarded call (raised inside it)."""


class TickWatchdog:
    def __init__(self):
        self._cond = threading.Condition()
        self._call = 0  # the guarded call in progress (0: none)
        self._deadline = 0.0  # time.monotonic() at which it overruns
        self._what = ""
        self._fired = 0  # the call the watcher signalled for
        self._closed = False
        self._old_handler = None
        self.armed = threading.current_thread() is threading.main_thread()
        if self.armed:
            self._old_handler = signal.signal(WATCHDOG_SIGNAL, self._on_signal)
            self._main = threading.main_thread().ident
            threading.Thread(target=self._watch, name="murk-tick-watchdog", daemon=True).start()

    @contextlib.contextmanager
    def guard(self, bound_wall_s: float, what: str) -> Iterator[None]:
        """Run the body with `bound_wall_s` of wall time before TickOverrun is raised inside it."""
        with self._cond:
            self._call += 1
            call = self._call
            self._deadline = time.monotonic() + bound_wall_s
            self._what = f"{what} ran for more than {bound_wall_s:.2f} s of wall time"
            self._cond.notify()
        try:
            yield
        finally:
            with self._cond:
                self._call_done(call)

    def _call_done(self, call: int) -> None:
        if self._call == call:
            self._deadline = 0.0

    @property
    def inside(self) -> bool:
        """A guarded call is in progress."""
        return self._deadline > 0.0

    def interrupt(self, why: str) -> None:
        """From a signal handler (the main thread): end the guarded call in progress, if there is one."""
        if self.inside:
            raise TickInterrupted(why)

    def _on_signal(self, signum, frame) -> None:
        if self.inside and self._fired == self._call:
            raise TickOverrun(self._what)

    def _watch(self) -> None:
        with self._cond:
            while not self._closed:
                if self._deadline <= 0.0 or self._fired == self._call:
                    self._cond.wait()
                    continue
                left = self._deadline - time.monotonic()
                if left > 0:
                    self._cond.wait(left)
                    continue
                self._fired = self._call
                signal.pthread_kill(self._main, WATCHDOG_SIGNAL)

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._deadline = 0.0
            self._cond.notify()
        if self.armed:
            signal.signal(WATCHDOG_SIGNAL, self._old_handler)
