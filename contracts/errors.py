"""The one kind of error a user causes: a mistake in a file, a value, a command-line option or the host's
permissions, found before anything starts. The command (usvcosim.cli) catches `UserError` alone: it exits
2 with the message, nothing started and nothing written. Any other exception is a bug of ours and keeps
its traceback."""

from __future__ import annotations


class UserError(Exception):
    """A user's mistake; its message names what (a key path, an option, a file) and why."""


class InputError(UserError, ValueError):
    """A user's mistake outside a scenario or campaign file: an option, a folder, a name, the host."""
