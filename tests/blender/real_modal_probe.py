"""Real-Blender GUI probe (run by tests/blender/real_addon_check.sh): CAMPLACE_OT_plan as a modal
operator — invoke returns RUNNING_MODAL, the event loop keeps running, the results appear."""
import json, sys, time
import bpy
out = sys.argv[sys.argv.index("--") + 1]
state = {"t0": time.time(), "started": None, "polls": 0}

def start():
    win = bpy.context.window_manager.windows[0]
    area = next(a for a in win.screen.areas if a.type == "VIEW_3D")
    region = next(r for r in area.regions if r.type == "WINDOW")
    with bpy.context.temp_override(window=win, area=area, region=region):
        state["started"] = list(bpy.ops.camplace.plan("INVOKE_DEFAULT"))
    # Modal: invoke only starts the worker thread; results are written later by the timer.
    state["after_invoke"] = bpy.context.scene.camplace.result_kind
    bpy.app.timers.register(poll, first_interval=0.05)
    return None

def poll():
    state["polls"] += 1
    s = bpy.context.scene.camplace
    coll = bpy.data.collections.get("CamPlace Results")
    if s.result_kind != "plan" and time.time() - state["t0"] < 120:
        return 0.1
    state["result_kind"] = s.result_kind
    state["coverage"] = s.coverage
    # The results collection also holds each camera's frustum (a mesh child): count cameras.
    state["cameras"] = [o.name for o in coll.objects if o.type == "CAMERA"] if coll else []
    with open(out, "w") as fh:
        json.dump(state, fh)
    bpy.ops.wm.quit_blender()
    return None

bpy.app.timers.register(start, first_interval=1.0)
