# SPDX-License-Identifier: GPL-3.0-or-later
"""CamPlace Blender extension entry point.

Blender imports this file as ``bl_ext.<repository>.camplace`` (the extension package root) and
calls :func:`register` / :func:`unregister`.  The add-on itself lives in ``camplace_addon/``; the
Blender-independent planner in ``core/`` (imported there as ``from .. import core``).

Nothing is imported at module level, so plain Python (pytest importing ``core`` from the repository
root, or a conftest that makes the repository root a package) never needs ``bpy``.
"""


def register() -> None:
    from .camplace_addon import register as _register

    _register()


def unregister() -> None:
    from .camplace_addon import unregister as _unregister

    _unregister()
