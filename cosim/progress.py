"""Progress of a long run: a bar on a terminal or in a notebook (tqdm), plain lines elsewhere (CI logs).

On a terminal a redrawn line is what a person watches; in a notebook tqdm's
widget is; a log file or a CI job's output keeps every character, so there a
line is written every ``line_interval`` seconds (none for a run shorter
than that) and a last one when the run ends.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO


def _in_notebook() -> bool:
    """Whether this process is a Jupyter kernel (tqdm then draws its widget)."""
    shell = sys.modules.get("IPython")
    try:
        return shell is not None and type(shell.get_ipython()).__name__ == "ZMQInteractiveShell"
    except Exception:  # noqa: BLE001 - no IPython shell: not a notebook
        return False


class ProgressBar:
    """Callable as ``bar(k, n)`` (tick ``k`` of ``n``); ``close()`` when the run ends.

    Parameters
    ----------
    label
        Shown before the bar (e.g. the case name).
    stream
        Where to write (standard error by default).
    interval
        Least time between two redraws of a bar (s).
    line_interval
        Least time between two plain lines (s), where no bar can be drawn.
    """

    def __init__(self, label: str, stream: TextIO | None = None, interval: float = 0.2, line_interval: float = 10.0):
        self.label = label
        self.stream = stream or sys.stderr
        terminal = bool(getattr(self.stream, "isatty", lambda: False)())
        self.mode = "bar" if terminal or (_in_notebook() and stream is None) else "lines"
        self.interval, self.line_interval = interval, line_interval
        self._start = time.perf_counter()
        self._last_line = self._start
        self._bar = None
        self._lines = 0
        self._latest = (0, 0)

    def __call__(self, k: int, n: int) -> None:
        self._latest = (k, n)
        if self.mode == "bar":
            self._draw(k, n)
            return
        now = time.perf_counter()
        if now - self._last_line >= self.line_interval:
            self._last_line = now
            self._line(k, n, now)

    def _draw(self, k: int, n: int) -> None:
        if self._bar is None:
            from tqdm.auto import tqdm

            self._bar = tqdm(total=n, desc=self.label, unit="tick", unit_scale=True, file=self.stream,
                             mininterval=self.interval, dynamic_ncols=True, leave=True)  # fmt: skip
        self._bar.update(k - self._bar.n)

    def _line(self, k: int, n: int, now: float) -> None:
        fraction = k / n if n else 1.0
        elapsed = now - self._start
        left = f", {elapsed * (1 - fraction) / fraction:.0f} s left" if 0 < fraction < 1 else ""
        self.stream.write(f"cosim: {self.label}: {100 * fraction:.0f}% ({k} of {n} ticks), {elapsed:.0f} s{left}\n")
        self.stream.flush()
        self._lines += 1

    def close(self) -> None:
        """End the bar, or write the last line (if any was written: a short run stays silent)."""
        if self._bar is not None:
            self._bar.close()
        elif self.mode == "lines" and self._lines:
            self._line(*self._latest, time.perf_counter())
