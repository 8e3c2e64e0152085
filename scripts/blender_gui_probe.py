# SPDX-License-Identifier: GPL-3.0-or-later
"""Startup script for the GUI step of scripts/real_blender_check.sh (real Blender, under Xvfb).

    blender [--enable-event-simulate] --python scripts/blender_gui_probe.py -- READY_JSON DONE_FLAG

Opens the 3D View sidebar on the "CamPlace" tab, lets Blender redraw, writes READY_JSON (what
it set up, for the shell script to check), then waits for DONE_FLAG to appear (the screenshot has
been taken) and quits.  Gives up and quits with exit status 1 after TIMEOUT_S.
"""

import json
import os
import sys
import time

import bpy

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from gui_common import CATEGORY, guarded, sidebar, step_to_category  # noqa: E402

SETTLE_S = 3.0  # redraws after opening the sidebar, before the screenshot
TIMEOUT_S = 120.0

args = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
if len(args) != 2:
    raise SystemExit("usage: blender --python blender_gui_probe.py -- READY_JSON DONE_FLAG")
READY, DONE = args
STARTED = time.monotonic()


def view3d_areas():
    for window in bpy.context.window_manager.windows:
        for area in window.screen.areas:
            if area.type == "VIEW_3D":
                yield window, area






@guarded
def open_sidebar():
    areas = list(view3d_areas())
    if not areas:
        print("blender_gui_probe: no 3D View area yet")
        return 0.5
    for _window, area in areas:
        area.spaces.active.show_region_ui = True
        area.tag_redraw()
    bpy.app.timers.register(select_category, first_interval=0.5)
    return None


_cycles = 0


@guarded
def select_category():
    """Make CATEGORY the active sidebar tab.

    Blender 5.0+ lets Python set ``Region.active_panel_category``; before that (Debian's 4.3) it is
    read-only, so the tabs are cycled with simulated Ctrl+Tab key presses (which needs Blender
    started with --enable-event-simulate), over the empty bottom of the sidebar.
    """
    global _cycles
    pending = [(w, a) for w, a in view3d_areas() if sidebar(a).active_panel_category != CATEGORY]
    if not pending:
        bpy.app.timers.register(report_ready, first_interval=SETTLE_S)
        return None
    if _cycles >= 20:
        raise RuntimeError(f"could not select the {CATEGORY!r} sidebar tab "
                           f"(active: {[sidebar(a).active_panel_category for _w, a in pending]})")
    _cycles += 1
    for window, area in pending:
        step_to_category(window, sidebar(area))
    return 0.3


@guarded
def report_ready():
    areas = []
    for window, area in view3d_areas():
        ui = sidebar(area)
        areas.append({
            "sidebar_shown": area.spaces.active.show_region_ui,
            "category": ui.active_panel_category,
            "sidebar_width": ui.width,
            "area_size": [area.width, area.height],
        })
    settings = bpy.context.scene.camplace
    info = {
        "blender": bpy.app.version_string,
        "window_size": [bpy.context.window_manager.windows[0].width, bpy.context.window_manager.windows[0].height],
        "view3d": areas,
        "tab_cycles": _cycles,
        "panel_registered": hasattr(bpy.types, "CAMPLACE_PT_main"),
        "settings": {"voxel_size": settings.voxel_size, "max_cameras": settings.max_cameras},
    }
    with open(READY + ".tmp", "w") as fh:
        json.dump(info, fh, indent=2)
    os.replace(READY + ".tmp", READY)
    print("blender_gui_probe: ready", json.dumps(info))
    bpy.app.timers.register(wait_for_screenshot, first_interval=0.5)
    return None


@guarded
def wait_for_screenshot():
    if os.path.exists(DONE):
        print("blender_gui_probe: screenshot taken, quitting")
        bpy.ops.wm.quit_blender()
        return None
    if time.monotonic() - STARTED > TIMEOUT_S:
        print("blender_gui_probe: gave up waiting for", DONE)
        os._exit(1)
    return 0.5


bpy.app.timers.register(open_sidebar, first_interval=1.0)
