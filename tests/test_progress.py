"""The progress bar draws on a terminal and stays silent elsewhere."""

from __future__ import annotations

import io

from cosim.progress import ProgressBar


class Terminal(io.StringIO):
    def isatty(self):
        return True


def test_bar_draws_on_a_terminal_and_finishes_the_line():
    out = Terminal()
    bar = ProgressBar("pd", stream=out, interval=0.0)
    for k in (0, 50, 100):
        bar(k, 100)
    bar.close()
    text = out.getvalue()
    assert "  0.0%" in text and " 50.0%" in text and "100.0%" in text and text.endswith("\n")
    assert "#" * 30 in text


def test_bar_is_silent_when_not_on_a_terminal():
    out = io.StringIO()
    bar = ProgressBar("pd", stream=out, interval=0.0)
    bar(10, 100)
    bar.close()
    assert out.getvalue() == ""
