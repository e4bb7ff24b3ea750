"""Progress: a bar on a terminal, plain lines at an interval elsewhere (a CI log), silent for a short run."""

from __future__ import annotations

import io

from cosim.progress import ProgressBar


class Terminal(io.StringIO):
    def isatty(self):
        return True


def test_a_terminal_gets_a_bar_that_reaches_the_end():
    out = Terminal()
    bar = ProgressBar("pd", stream=out, interval=0.0)
    for k in (0, 50, 100):
        bar(k, 100)
    bar.close()
    text = out.getvalue()
    assert bar.mode == "bar" and "pd" in text and "100%" in text and "\r" in text


def test_a_log_gets_plain_lines_at_its_interval_and_a_last_one():
    out = io.StringIO()
    bar = ProgressBar("pd", stream=out, line_interval=0.0)
    for k in (10, 50, 100):
        bar(k, 100)
    bar.close()
    lines = out.getvalue().splitlines()
    assert bar.mode == "lines" and "\r" not in out.getvalue()
    assert lines[0].startswith("cosim: pd: 10% (10 of 100 ticks)") and "s left" in lines[0]
    assert lines[-1].startswith("cosim: pd: 100% (100 of 100 ticks)") and len(lines) == 4


def test_a_short_run_writes_nothing_to_a_log():
    out = io.StringIO()
    bar = ProgressBar("pd", stream=out)  # lines every 10 s: this run is over long before
    bar(10, 100)
    bar(100, 100)
    bar.close()
    assert out.getvalue() == ""
