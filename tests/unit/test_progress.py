"""The run's progress line: rewritten in place on a terminal, whole lines into a log or a pipe (compose
and CI logs read `usvcosim run`'s stderr; it was one line of carriage returns thousands of characters
long)."""

from __future__ import annotations

import io

from usvcosim.cli import _progress_printer


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_into_a_log_every_progress_report_is_a_line_of_its_own():
    log = io.StringIO()
    show = _progress_printer(log)
    for k in range(1, 2001):
        show(k, 2000)
    text = log.getvalue()
    assert "\r" not in text
    lines = text.splitlines()
    assert lines and lines[-1].startswith("  step 2000/2000 (100.0 %)") and text.endswith("\n")


def test_on_a_terminal_the_line_is_rewritten_in_place():
    tty = Terminal()
    show = _progress_printer(tty)
    for k in range(1, 2001):
        show(k, 2000)
    text = tty.getvalue()
    assert text.startswith("\r  step 1/2000") and text.count("\n") == 1 and text.endswith("steps/s\n")
