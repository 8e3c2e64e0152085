# SPDX-License-Identifier: GPL-3.0-or-later
"""Save and restore what a render changes in the scene (render and colour settings, display
shading, Cycles settings, camera, world, frame) and remove the datablocks it made."""

from __future__ import annotations

import bpy

_RENDER_ATTRS = ("engine", "resolution_x", "resolution_y", "resolution_percentage", "pixel_aspect_x",
                 "pixel_aspect_y", "filepath", "film_transparent", "use_file_extension", "fps", "fps_base")
_SHADING_ATTRS = ("light", "color_type", "show_object_outline", "show_cavity", "show_shadows")
_KINDS = ("objects", "meshes", "cameras", "materials", "images", "scenes", "worlds", "lights")


def save_state(scene):
    r = scene.render
    shading = scene.display.shading
    state = {
        "render": {a: getattr(r, a) for a in _RENDER_ATTRS},
        "image": {a: getattr(r.image_settings, a) for a in ("file_format", "color_mode")
                  if hasattr(r.image_settings, a)},
        "shading": {a: getattr(shading, a) for a in _SHADING_ATTRS if hasattr(shading, a)},
        "cycles": (scene.cycles.device, scene.cycles.samples, scene.cycles.use_denoising)
        if hasattr(scene, "cycles") else None,
        "camera": scene.camera, "frame": (scene.frame_current, scene.frame_subframe),
        "view": {a: getattr(scene.view_settings, a) for a in ("view_transform", "look", "exposure", "gamma")},
        "world": scene.world,
    }
    if hasattr(r.image_settings, "media_type"):   # Blender 5
        state["image"] = {"media_type": r.image_settings.media_type, **state["image"]}
    return state


def restore_state(scene, state):
    r = scene.render
    for a, v in state["render"].items():
        setattr(r, a, v)
    for a, v in state["image"].items():
        setattr(r.image_settings, a, v)
    for a, v in state["shading"].items():
        setattr(scene.display.shading, a, v)
    for a, v in state["view"].items():
        setattr(scene.view_settings, a, v)
    if state["cycles"] is not None:
        scene.cycles.device, scene.cycles.samples, scene.cycles.use_denoising = state["cycles"]
    scene.camera = state["camera"]
    scene.world = state["world"]
    scene.frame_set(state["frame"][0], subframe=state["frame"][1])



def datablock_names() -> dict:
    """{kind: set of names} of the datablocks a render may add (objects, meshes, materials, ...)."""
    return {kind: set(getattr(bpy.data, kind).keys()) for kind in _KINDS}


def remove_new_datablocks(before: dict) -> None:
    """Remove every datablock that is not in ``before`` (:func:`datablock_names`): the render's own.
    Blender's "Render Result" image stays, as after any render (removing it crashes the next render)."""
    for kind in _KINDS:
        coll = getattr(bpy.data, kind)
        for name in set(coll.keys()) - before[kind]:
            if name in coll and getattr(coll[name], "type", None) != "RENDER_RESULT":
                coll.remove(coll[name])
