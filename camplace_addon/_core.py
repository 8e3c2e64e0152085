# SPDX-License-Identifier: GPL-3.0-or-later
"""Access to the pure-Python core from the add-on, wherever the add-on was loaded from.

Installed as an extension the core is a sibling package (``bl_ext.<repo>.camplace.core``); run
from the source tree (tests) ``camplace_addon`` and ``core`` are both top-level packages.
"""

import importlib

_parent = __package__.rpartition(".")[0]   # "" for the source tree
_CORE = f"{_parent}.core" if _parent else "core"


def core(sub: str = ""):
    """The core package, or one of its modules (``core("planner")``)."""
    return importlib.import_module(f"{_CORE}.{sub}" if sub else _CORE)
