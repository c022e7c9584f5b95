"""What a person watching a sweep sees: a tqdm bar on stderr (only where stderr is a terminal, never with
`--quiet`) with trials done / total, cached and failed counts, elapsed time and the ETA over all workers; and
every failed trial, with its seed and traceback, whether or not the bar shows."""

from __future__ import annotations

import sys

from tqdm import tqdm


class Progress:
    def __init__(self, figure: str, total: int, cached: int, backend: str, quiet: bool):
        self.figure, self.cached, self.failed = figure, cached, 0
        # disable=None: tqdm shows the bar only on a terminal. smoothing=0: the ETA from the mean rate so far,
        # steadier than a moving average when trials differ in length. The rate counts computed trials only.
        self.bar = tqdm(total=total, initial=cached, desc=f"{figure} [{backend}]", unit="trial", file=sys.stderr,
                        disable=True if quiet else None, smoothing=0, dynamic_ncols=True, postfix=self._counts())

    def _counts(self) -> str:
        return f"{self.cached} cached, {self.failed} failed"

    def _postfix(self) -> None:
        self.bar.set_postfix_str(self._counts(), refresh=False)

    def done(self) -> None:
        self.bar.update(1)

    def fail(self, what: str, error: str) -> None:
        self.failed += 1
        self._postfix()
        self.bar.update(1)
        tqdm.write(f"{self.figure}: trial {what} failed:\n{error.rstrip()}", file=sys.stderr)

    def close(self) -> None:
        self.bar.close()
