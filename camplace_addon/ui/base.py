# SPDX-License-Identifier: GPL-3.0-or-later
"""What the add-on's panels and operators share: the sidebar panel base and the error message.

Nothing here imports another module of the add-on's ``ui`` or ``scene``, so every module may use it.
"""

from __future__ import annotations

import traceback

from ...core.errors import CellError


class _Panel:
    """The base of every CamPlace panel: the "CamPlace" tab of the 3D View sidebar (N panel)."""
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "CamPlace"


def error_message(exc: BaseException) -> str:
    """The one line an operator reports for ``exc``.

    A :class:`core.errors.CellError` is a bad input: its own message names the input, the problem
    and the fix.  Anything else is a fault of the add-on or the core: its traceback goes to the
    console and the line says so.
    """
    if isinstance(exc, CellError):
        return str(exc)
    traceback.print_exception(type(exc), exc, exc.__traceback__)
    return f"internal error ({type(exc).__name__}: {exc}); see the console"
