# SPDX-License-Identifier: GPL-3.0-or-later
"""Startup script of scripts/render_real_check.sh: the importance display as a designer sees it.

    blender PLANNED.blend --enable-event-simulate --python scripts/voxels_gui_view.py -- READY_FLAG DONE_FLAG [TOP_SHARE]

In the running GUI (bpy.app.timers callbacks): runs Compute Importance with the add-on's modal
operator as the Plan panel's button does, waits for the one "CamPlace Importance" object, goes to a
frame in the middle of the cycle, sets the display's Top Share, leaves the viewport in Solid
shading with its default (Material) colours, frames the workspace and cameras, opens the sidebar
on the CamPlace tab, lets it redraw, writes READY_FLAG (JSON: frame, importance objects, cubes
shown, voxel-steps, seconds from the button to the object) and waits for DONE_FLAG (screenshot
taken), then quits.  Any exception, or no result after TIMEOUT_S, quits with exit status 1.
"""

import json
import math
import os
import sys
import time

import bpy
from mathutils import Euler

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from gui_common import CATEGORY, guarded, sidebar, step_to_category  # noqa: E402

SETTLE_S = 3.0
TIMEOUT_S = 300.0
VIEW_EULER_DEG = (60.0, 0.0, 32.0)   # from the front right, looking down ~30°

args = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
if len(args) not in (2, 3):
    raise SystemExit("usage: blender FILE.blend --python voxels_gui_view.py -- READY_FLAG DONE_FLAG [TOP_SHARE]")
READY, DONE = args[:2]
TOP_SHARE = float(args[2]) if len(args) > 2 else None
state = {"tab_cycles": 0}


def view3d():
    win = bpy.context.window_manager.windows[0]
    area = next((a for a in win.screen.areas if a.type == "VIEW_3D"), None)
    region = next(r for r in area.regions if r.type == "WINDOW") if area else None
    return win, area, region


def addon(name):
    import importlib
    return importlib.import_module(f"bl_ext.user_default.camplace.camplace_addon.{name}")


@guarded
def start_importance():
    win, area, region = view3d()
    if area is None:
        return 0.5
    state["started"] = time.monotonic()
    with bpy.context.temp_override(window=win, area=area, region=region):
        state["invoke"] = list(bpy.ops.camplace.compute_importance("INVOKE_DEFAULT"))
    if state["invoke"] == ["CANCELLED"]:
        raise RuntimeError("compute_importance was cancelled")
    bpy.app.timers.register(wait_importance, first_interval=0.2)
    return None


@guarded
def wait_importance():
    if addon("scene.voxels").importance_object() is None:
        if time.monotonic() - state["started"] > TIMEOUT_S:
            raise RuntimeError("no importance object after %.0f s" % TIMEOUT_S)
        return 0.2
    state["importance_s"] = round(time.monotonic() - state["started"], 1)
    bpy.app.timers.register(set_view, first_interval=0.5)
    return None


@guarded
def set_view():
    voxels = addon("scene.voxels")
    scene = bpy.context.scene
    frame = (scene.frame_start + scene.frame_end) // 2
    scene.frame_set(frame)
    obj = voxels.importance_object()
    if TOP_SHARE is not None:
        voxels.set_input(obj, "Top Share", TOP_SHARE)
    coll = bpy.data.collections.get("CamPlace Importance")
    state.update(frame=frame, importance_objects=[o.name for o in coll.objects],
                 voxel_steps=len(obj.data.vertices), cubes_shown=len(voxels.shown_points(obj)),
                 top_share=voxels.get_input(obj, "Top Share"))
    for name in ("Cube", "Camera", "Light"):   # the factory scene's objects, if still there
        o = scene.objects.get(name)
        if o is not None and o.camplace.role == "NONE":
            o.hide_set(True)
    results = bpy.data.collections.get("CamPlace Results")
    cams = [o for o in (results.objects if results else []) if o.type == "CAMERA"]
    workspace = [o for o in scene.objects if o.camplace.role == "WORKSPACE"]
    win, area, region = view3d()
    space = area.spaces.active
    space.shading.type = "SOLID"   # default colours: the display's materials
    space.overlay.show_relationship_lines = False
    r3d = space.region_3d
    r3d.view_perspective = "PERSP"
    r3d.view_rotation = Euler([math.radians(a) for a in VIEW_EULER_DEG], "XYZ").to_quaternion()
    for o in bpy.context.view_layer.objects:
        o.select_set(False)
    for o in workspace:
        o.select_set(True)
    bpy.context.view_layer.objects.active = workspace[0]
    with bpy.context.temp_override(window=win, area=area, region=region):
        bpy.ops.view3d.view_selected()
    r3d.view_distance *= 1.15
    for o in workspace + cams:
        o.select_set(False)
    space.show_region_ui = True
    area.tag_redraw()
    bpy.app.timers.register(select_category, first_interval=0.5)
    return None


@guarded
def select_category():
    win, area, _ = view3d()
    ui = sidebar(area)
    if ui.active_panel_category == CATEGORY:
        bpy.app.timers.register(report_ready, first_interval=SETTLE_S)
        return None
    if state["tab_cycles"] >= 20:
        raise RuntimeError(f"could not select the {CATEGORY!r} tab")
    state["tab_cycles"] += 1
    step_to_category(win, ui)
    return 0.3


@guarded
def report_ready():
    state.pop("started", None)
    with open(READY + ".tmp", "w") as fh:
        json.dump(state, fh, indent=2)
    os.replace(READY + ".tmp", READY)
    print("VOXELS_GUI_READY", json.dumps(state))
    sys.stdout.flush()
    bpy.app.timers.register(wait_for_screenshot, first_interval=0.5)
    return None


@guarded
def wait_for_screenshot():
    if os.path.exists(DONE):
        bpy.ops.wm.quit_blender()
        return None
    return 0.5


bpy.app.timers.register(start_importance, first_interval=1.0)
