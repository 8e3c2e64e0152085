"""Exceptions shared by every front end.

A :class:`CellError` is a user error (bad input): front ends show its one-line message and
exit with code 2 (CLI) or report it (Blender). Anything else is an internal error.
"""


class CellError(ValueError):
    """Bad input: the message names the input, the problem and the fix."""


class Cancelled(Exception):
    """Raised from a progress callback to abort a long computation cleanly."""
