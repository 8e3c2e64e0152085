# SPDX-License-Identifier: GPL-3.0-or-later
"""Startup script of scripts/ur3_gui_screenshot.sh: the planned UR3 cell as a user sees it.

    blender PLANNED.blend --enable-event-simulate --python scripts/ur3_gui_view.py -- READY_FLAG DONE_FLAG

In the running GUI (all from bpy.app.timers callbacks): computes the importance map with the
add-on's modal operator (``INVOKE_DEFAULT`` with a window/area override, as the Plan panel's
button does) and waits for it, goes to a frame in the middle of the cycle, sets Solid shading (the
importance display's material colours), enlarges the planned cameras' icons,
frames the workspace and cameras from the front-left above, opens the sidebar on the "CamPlace"
tab (simulated Ctrl+Tab, as scripts/blender_gui_probe.py), lets it redraw, prints
``UR3_GUI_READY`` and writes READY_FLAG, then waits for DONE_FLAG (screenshot taken) and quits.
Any exception, or no result after TIMEOUT_S, quits with exit status 1.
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
TIMEOUT_S = 240.0
CAMERA_DISPLAY_SIZE = 0.4    # m; the cameras' icon (frustum) size in the viewport, this session only
VIEW_EULER_DEG = (62.0, 0.0, -40.0)   # view rotation: from the front-left (-X, -Y), looking down ~28°

args = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
if len(args) != 2:
    raise SystemExit("usage: blender FILE.blend --python ur3_gui_view.py -- READY_FLAG DONE_FLAG")
READY, DONE = args
STARTED = time.monotonic()
state = {"tab_cycles": 0}




def view3d():
    win = bpy.context.window_manager.windows[0]
    area = next((a for a in win.screen.areas if a.type == "VIEW_3D"), None)
    if area is None:
        return win, None, None
    region = next(r for r in area.regions if r.type == "WINDOW")
    return win, area, region




def role(obj) -> str:
    """An object's CamPlace role (``obj.camplace.role``: "WORKSPACE", "NONE", ...)."""
    return obj.camplace.role


def importance_objects():
    coll = bpy.data.collections.get("CamPlace Importance")
    return list(coll.objects) if coll else []


@guarded
def start_importance():
    win, area, region = view3d()
    if area is None:
        return 0.5
    with bpy.context.temp_override(window=win, area=area, region=region):
        state["importance_invoke"] = list(bpy.ops.camplace.compute_importance("INVOKE_DEFAULT"))
    print("ur3_gui_view: compute_importance", state["importance_invoke"])
    if state["importance_invoke"] == ["CANCELLED"]:
        raise RuntimeError("compute_importance was cancelled")
    bpy.app.timers.register(wait_importance, first_interval=0.5)
    return None


@guarded
def wait_importance():
    if not importance_objects():
        if time.monotonic() - STARTED > TIMEOUT_S:
            raise RuntimeError("no importance objects after %.0f s" % TIMEOUT_S)
        return 0.5
    state["importance_s"] = round(time.monotonic() - STARTED, 1)
    print("ur3_gui_view: importance objects", len(importance_objects()), "after", state["importance_s"], "s")
    bpy.app.timers.register(set_view, first_interval=0.5)
    return None


@guarded
def set_view():
    scene = bpy.context.scene
    frame = (scene.frame_start + scene.frame_end) // 2
    scene.frame_set(frame)
    state["frame"] = frame
    state["visible_importance"] = [o.name for o in importance_objects() if not o.hide_viewport]

    results = bpy.data.collections.get("CamPlace Results")
    cams = [o for o in (results.objects if results else []) if o.type == "CAMERA"]
    state["cameras"] = [o.name for o in cams]
    for cam in cams:
        cam.data.display_size = CAMERA_DISPLAY_SIZE
    workspace = [o for o in scene.objects if role(o) == "WORKSPACE"]
    if not workspace:
        raise RuntimeError("no object with the CamPlace role WORKSPACE in the scene")
    # import-cell starts from the factory scene: its 2 m Cube would hide the table and the robot
    state["hidden"] = []
    for name in ("Cube", "Camera", "Light"):
        obj = scene.objects.get(name)
        if obj is not None and role(obj) == "NONE":
            obj.hide_set(True)
            state["hidden"].append(name)
    win, area, region = view3d()
    space = area.spaces.active
    # Solid view with its default Material colours: the importance display's see-through bands
    space.shading.type = "SOLID"
    space.overlay.show_relationship_lines = False
    r3d = space.region_3d
    r3d.view_perspective = "PERSP"
    r3d.view_rotation = Euler([math.radians(a) for a in VIEW_EULER_DEG], "XYZ").to_quaternion()

    for obj in bpy.context.view_layer.objects:
        obj.select_set(False)
    for obj in workspace + cams:
        obj.select_set(True)
    bpy.context.view_layer.objects.active = (workspace + cams)[0]
    with bpy.context.temp_override(window=win, area=area, region=region):
        bpy.ops.view3d.view_selected()
    r3d.view_distance *= 0.8
    workspace[0].select_set(False)   # the cameras stay selected: highlighted in the picture
    bpy.context.view_layer.objects.active = cams[0] if cams else None

    space.show_region_ui = True
    area.tag_redraw()
    bpy.app.timers.register(select_category, first_interval=0.5)
    return None




@guarded
def select_category():
    win, area, _region = view3d()
    ui = sidebar(area)
    if ui.active_panel_category == CATEGORY:
        bpy.app.timers.register(report_ready, first_interval=SETTLE_S)
        return None
    if state["tab_cycles"] >= 20:
        raise RuntimeError(f"could not select the {CATEGORY!r} tab (active: {ui.active_panel_category!r})")
    state["tab_cycles"] += 1
    step_to_category(win, ui)
    return 0.3


@guarded
def report_ready():
    s = bpy.context.scene.camplace
    state["results"] = [{"camera": r.camera, "gain": r.gain, "coverage": r.coverage} for r in s.results]
    state["result_kind"], state["coverage"] = s.result_kind, s.coverage
    with open(READY + ".tmp", "w") as fh:
        json.dump(state, fh, indent=2)
    os.replace(READY + ".tmp", READY)
    print("UR3_GUI_READY", json.dumps(state))
    sys.stdout.flush()
    bpy.app.timers.register(wait_for_screenshot, first_interval=0.5)
    return None


@guarded
def wait_for_screenshot():
    if os.path.exists(DONE):
        print("ur3_gui_view: screenshot taken, quitting")
        bpy.ops.wm.quit_blender()
        return None
    if time.monotonic() - STARTED > TIMEOUT_S + 60:
        print("ur3_gui_view: gave up waiting for", DONE)
        os._exit(1)
    return 0.5


bpy.app.timers.register(start_importance, first_interval=1.0)
