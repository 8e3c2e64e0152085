"""Shared by the GUI scripts run inside a real Blender (blender_gui_probe.py, ur3_gui_view.py).

Imported with the scripts' own folder on sys.path; needs bpy, so only inside Blender.
"""

import os
import sys
import traceback

import bpy

CATEGORY = "CamPlace"
#: Blender 5.0 lets Python set the sidebar tab; 4.x only through a simulated Ctrl+Tab.
CATEGORY_WRITABLE = not bpy.types.Region.bl_rna.properties["active_panel_category"].is_readonly


def guarded(fn):
    """Timer callbacks that quit Blender with status 1 on any exception (not leave it hanging)."""

    def wrapper():
        try:
            return fn()
        except Exception:
            traceback.print_exc()
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(1)

    return wrapper


def sidebar(area):
    """The sidebar (UI) region of a 3D View area."""
    return next(r for r in area.regions if r.type == "UI")


def step_to_category(window, ui) -> None:
    """Move the sidebar region ``ui`` of ``window`` to the CamPlace tab, or one tab nearer."""
    if CATEGORY_WRITABLE:
        ui.active_panel_category = CATEGORY
    else:
        if not bpy.app.use_event_simulate:
            raise RuntimeError("Blender < 5.0: start it with --enable-event-simulate")
        x, y = ui.x + ui.width // 2, ui.y + 12
        window.event_simulate(type="MOUSEMOVE", value="NOTHING", x=x, y=y)
        window.event_simulate(type="TAB", value="PRESS", x=x, y=y, ctrl=True)
        window.event_simulate(type="TAB", value="RELEASE", x=x, y=y, ctrl=True)
    ui.tag_redraw()
