# SPDX-License-Identifier: GPL-3.0-or-later
"""Inside the real Blender GUI for scripts/live_gui.py: scripts/designer_blender.py (the same
request/answer timer) plus two requests about live coverage:

- ``{"do": "live"}``: the add-on's live state (``camplace_addon.live.STATE``: coverage, each
  camera's gain and cumulative coverage, latency and the largest one, message, update count) and
  the Live Coverage toggle;
- ``{"do": "set_live", "on": true}``: the toggle set as its checkbox sets it.

    blender FILE.blend --window-geometry 0 0 W H --python scripts/live_blender.py -- DIR
"""

import os

import bpy

HERE = os.path.dirname(os.path.abspath(__file__))
_g = {"__name__": "designer_blender", "__file__": os.path.join(HERE, "designer_blender.py")}
with open(_g["__file__"]) as fh:
    exec(compile(fh.read(), _g["__file__"], "exec"), _g)   # its timer looks `handle` up in _g
_designer_handle = _g["handle"]


def handle(req):
    do = req["do"]
    if do == "live":
        st = _g["_addon_module"]("live").STATE
        return {"on": bpy.context.scene.camplace.live_coverage, "coverage": st.coverage, "cameras": st.cameras,
                "latency": st.latency, "max_latency": st.max_latency, "compute_seconds": st.compute_seconds,
                "message": st.message, "updates": st.updates, "max_tick_gap": st.max_tick_gap, "has_numbers": st.seen is not None,
                "uncovered_at_frame": (lambda v: None if v is None else int(len(v[1])))(
                    _g["_addon_module"]("live").display_voxels(bpy.context.scene))}
    if do == "set_live":
        bpy.context.scene.camplace.live_coverage = bool(req["on"])
        return {"on": bpy.context.scene.camplace.live_coverage}
    return _designer_handle(req)


_g["handle"] = handle
