"""Progress reporting without global state.

Long functions take ``progress: ProgressFn | None``; it is called as ``progress(stage, done,
total)``. A front end that wants to cancel raises :class:`core.errors.Cancelled` from it.
"""

from __future__ import annotations

import sys
import time
from typing import Callable, Optional

ProgressFn = Callable[[str, int, int], None]


def report(progress: Optional[ProgressFn], stage: str, done: int, total: int) -> None:
    """Call ``progress`` if one was given."""
    if progress is not None:
        progress(stage, done, total)


class TerminalBar:
    """A progress bar on stderr, redrawn at most every 0.1 s (one line per stage)."""

    def __init__(self, stream=None, width: int = 30):
        self.stream = stream if stream is not None else sys.stderr
        self.width = width
        self._stage = None
        self._last = 0.0
        self._start = 0.0

    def __call__(self, stage: str, done: int, total: int) -> None:
        now = time.perf_counter()
        if stage != self._stage:
            if self._stage is not None:
                self.stream.write("\n")
            self._stage, self._start, self._last = stage, now, 0.0
        finished = total > 0 and done >= total
        if not finished and now - self._last < 0.1:
            return
        self._last = now
        frac = done / total if total > 0 else 1.0
        filled = int(round(frac * self.width))
        bar = "#" * filled + "-" * (self.width - filled)
        self.stream.write(f"\r{stage:<22} [{bar}] {done}/{total} {now - self._start:6.1f} s")
        self.stream.flush()

    def close(self) -> None:
        if self._stage is not None:
            self.stream.write("\n")
            self.stream.flush()
            self._stage = None
