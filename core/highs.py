"""A quiet HiGHS instance, shared by the planners' integer programmes (camplace.selection.maxcover
for redundancy >= 2, camplace.mobile.programme for the sensor sets)."""

from __future__ import annotations

from .errors import CellError


def new_highs(missing: str) -> tuple:
    """``(highspy, a new HiGHS instance)``; CellError ``missing`` (what needs it and the fix)
    when highspy is not installed. The plain class is used where it exists: ``highspy.Highs()``
    prints a banner when it is made."""
    try:
        import highspy
    except ImportError as exc:
        raise CellError(missing) from exc
    try:
        from highspy._core import _Highs as cls
    except ImportError:
        cls = highspy.Highs
    return highspy, cls()
