"""A one-line progress bar for long runs (shown on a terminal only)."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class ProgressBar:
    """Callable as ``bar(k, n)``; redraws at most every ``interval`` seconds.

    Parameters
    ----------
    label
        Shown before the bar (e.g. the case name).
    stream
        Where to draw; nothing is drawn unless it is a terminal.
    """

    def __init__(self, label: str, stream: TextIO | None = None, interval: float = 0.2):
        self.label = label
        self.stream = stream or sys.stderr
        self.enabled = bool(getattr(self.stream, "isatty", lambda: False)())
        self.interval = interval
        self._start = time.perf_counter()
        self._last = 0.0

    def __call__(self, k: int, n: int) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if now - self._last < self.interval and k < n:
            return
        self._last = now
        fraction = k / n if n else 1.0
        elapsed = now - self._start
        eta = elapsed * (1 - fraction) / fraction if fraction > 0 else float("nan")
        filled = int(30 * fraction)
        self.stream.write(
            f"\r{self.label:>12} [{'#' * filled}{'.' * (30 - filled)}] "
            f"{100 * fraction:5.1f}%  {elapsed:6.1f} s elapsed, {eta:6.1f} s left"
        )
        self.stream.flush()

    def close(self) -> None:
        """End the line."""
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()
