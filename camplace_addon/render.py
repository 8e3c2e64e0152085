# SPDX-License-Identifier: GPL-3.0-or-later
"""Headless presentation images: the workspace's importance or coverage at the current frame.

``render_image(context, path, view, resolution, camera_name)`` renders with Workbench (Cycles
CPU, 8 samples, if Workbench fails) from a temporary camera framing the workspace box (or the
camera object ``camera_name``).  Shown: voxels (importance: the existing "CamPlace Importance"
objects, else a temporary one for the current step computed by the core; coverage: a temporary
object, green = seen, red = unseen by the "CamPlace Results" cameras at the current frame's step,
from ``core.planner.evaluate``'s ``seen``), each result camera as a small blue pyramid, and the
scene's meshes.  Helpers (workspace, mount, access, zone) are hidden from the render meanwhile.
Every temporary datablock is removed and the render settings, active camera and frame restored,
also on errors.
"""

from __future__ import annotations

import math

import numpy as np

import bpy
from mathutils import Vector

from . import compute, extract, scene_build
from ._core import core

HELPER_ROLES = ("workspace", "mount", "access_plane", "worker_zone")
_RENDER_ATTRS = ("engine", "resolution_x", "resolution_y", "resolution_percentage", "pixel_aspect_x",
                 "pixel_aspect_y", "filepath", "film_transparent", "use_file_extension")


def parse_resolution(text: str):
    CellError = core("errors").CellError
    try:
        w, h = (int(v) for v in str(text).lower().split("x"))
    except ValueError:
        raise CellError(f"--resolution {text!r}: give WIDTHxHEIGHT, e.g. 960x540") from None
    if w < 4 or h < 4 or w > 8192 or h > 8192:
        raise CellError(f"--resolution {text!r}: width and height must be 4…8192 pixels")
    return w, h


def _step_of_frame(scene):
    frames = extract.cycle_frames(scene)[0]
    f = scene.frame_current + scene.frame_subframe
    return int(np.clip(np.searchsorted(frames, f + 1e-9, side="right") - 1, 0, len(frames) - 1))


def _result_cameras():
    coll = bpy.data.collections.get(scene_build.RESULTS)
    if coll is None:
        return []
    return sorted((o for o in coll.objects if o.type == "CAMERA"), key=lambda o: o.name)


def _coloured_object(scene, name, mesh):
    mesh.materials.append(scene_build._importance_material())
    obj = bpy.data.objects.new(name, mesh)
    scene.collection.objects.link(obj)
    return obj


def _pyramids(scene, cams, size):
    """One mesh of small view pyramids (apex at each camera, base along its -Z view axis)."""
    verts, faces = [], []
    for cam in cams:
        mw = cam.matrix_world
        base = len(verts)
        verts.append(tuple(mw.translation))
        for x, y in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
            verts.append(tuple(mw @ Vector((0.6 * size * x, 0.4 * size * y, -size))))
        faces += [(base, base + 1 + i, base + 1 + (i + 1) % 4) for i in range(4)]
        faces.append((base + 4, base + 3, base + 2, base + 1))
    mesh = bpy.data.meshes.new("CamPlace Render Cameras")
    mesh.from_pydata(verts, [], faces)
    mesh.update()
    attr = mesh.color_attributes.new("importance", "FLOAT_COLOR", "POINT")
    attr.data.foreach_set("color", np.tile([0.1, 0.3, 1.0, 1.0], len(verts)).astype(np.float32))
    mesh.color_attributes.active_color = attr
    return _coloured_object(scene, "CamPlace Render Cameras", mesh)


def _voxels(context, scene, view):
    """Temporary voxel object(s) for the view, or [] when existing importance objects are shown."""
    cell = extract.extract_workcell(context)
    t = _step_of_frame(scene)
    size = cell.grid.voxel_size * 0.9
    if view == "importance":
        coll = bpy.data.collections.get(scene_build.IMPORTANCE)
        if coll is not None and any(o.get("camplace_role") == scene_build.IMPORTANCE_ROLE for o in coll.objects):
            return []
        imp = core("planner").importance_for(compute.prepared_for(cell))
        k = imp.importance
        flat = np.flatnonzero(k[t].reshape(-1) > 0)
        mesh = scene_build._voxel_cubes("CamPlace Render Voxels", cell.grid.centers_of(flat), size,
                                        scene_build.importance_shade(k[t].reshape(-1)[flat], float(k.max())))
        return [_coloured_object(scene, "CamPlace Render Voxels", mesh)]
    cams = _result_cameras()
    if not cams:
        raise core("errors").CellError("coverage view: no cameras in \"CamPlace Results\"; plan first")
    poses = [core("camera").pose_from_quaternion(tuple(o.matrix_world.translation),
                                                 tuple(o.matrix_world.to_quaternion())) for o in cams]
    prepared, result = compute.run_evaluate(cell, poses, [o.name for o in cams])
    support = prepared.support
    sl = support.step_slice(t)
    vox, seen = support.voxels[sl], result.seen[sl]
    weights = support.gather(core("planner").importance_for(prepared).importance)[sl]
    keep = weights > 0   # voxels that matter at this step
    vox, seen = vox[keep], seen[keep]
    mesh = scene_build._voxel_cubes("CamPlace Render Voxels", cell.grid.centers_of(vox), size,
                                    np.where(seen, 0.5, 1.0))   # green seen, red unseen
    return [_coloured_object(scene, "CamPlace Render Voxels", mesh)]


def _framing_camera(scene, lo, hi, aspect):
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    centre = (lo + hi) / 2
    radius = float(np.linalg.norm(hi - lo)) / 2 or 1.0
    data = bpy.data.cameras.new("CamPlace Render Camera")
    data.sensor_fit = "AUTO"
    data.angle = math.radians(40.0)
    half = data.angle / 2 if aspect >= 1 else math.atan(math.tan(data.angle / 2) * aspect)
    dist = radius / math.sin(half) * 1.05
    direction = Vector((1.0, -1.4, 0.9)).normalized()
    obj = bpy.data.objects.new("CamPlace Render Camera", data)
    obj.location = Vector(tuple(centre)) + direction * dist
    obj.rotation_mode = "QUATERNION"
    obj.rotation_quaternion = (-direction).to_track_quat("-Z", "Y")
    data.clip_start, data.clip_end = 0.01, dist + 4 * radius
    scene.collection.objects.link(obj)
    return obj


def _render(scene, engine):
    scene.render.engine = engine
    if engine == "CYCLES":
        scene.cycles.device = "CPU"
        scene.cycles.samples = 8
    else:
        shading = scene.display.shading
        shading.light, shading.color_type = "STUDIO", "VERTEX"
    bpy.ops.render.render(write_still=True)


def render_image(context, path, view="importance", resolution=(960, 540), camera_name=None):
    """Render ``view`` ('importance' | 'coverage') to the PNG ``path``; the scene is left as it was."""
    CellError = core("errors").CellError
    if view not in ("importance", "coverage"):
        raise CellError(f"view {view!r}: use 'importance' or 'coverage'")
    scene = context.scene
    ws = extract.workspace_object(scene)
    if ws is None:
        raise CellError("the scene has no CamPlace workspace; add one (CamPlace ▸ Add Workspace)")
    if camera_name and (camera_name not in bpy.data.objects or bpy.data.objects[camera_name].type != "CAMERA"):
        raise CellError(f"--camera {camera_name!r}: no camera object of that name in the scene")
    before = {kind: set(getattr(bpy.data, kind).keys()) for kind in ("objects", "meshes", "cameras", "materials")}
    r = scene.render
    saved = {a: getattr(r, a) for a in _RENDER_ATTRS}
    saved_fmt = (r.image_settings.file_format, r.image_settings.color_mode)
    shading = scene.display.shading
    saved_shading = (shading.light, shading.color_type)
    saved_cycles = (scene.cycles.device, scene.cycles.samples) if hasattr(scene, "cycles") else None
    saved_camera, frame = scene.camera, (scene.frame_current, scene.frame_subframe)
    hidden = [o for o in scene.objects if extract.role(o) in HELPER_ROLES and not o.hide_render]
    try:
        temp = _voxels(context, scene, view)
        cams = _result_cameras()
        if cams:
            temp.append(_pyramids(scene, cams, 0.04 * float(np.linalg.norm(np.subtract(*extract.world_bounds(ws))))))
        for o in hidden:
            o.hide_render = True
        r.resolution_x, r.resolution_y = resolution
        r.resolution_percentage, r.pixel_aspect_x, r.pixel_aspect_y = 100, 1.0, 1.0
        r.film_transparent, r.use_file_extension = False, False
        r.image_settings.file_format, r.image_settings.color_mode = "PNG", "RGB"
        r.filepath = str(path)
        scene.camera = bpy.data.objects[camera_name] if camera_name else \
            _framing_camera(scene, *extract.world_bounds(ws), resolution[0] / resolution[1])
        scene.frame_set(frame[0], subframe=frame[1])
        try:
            _render(scene, "BLENDER_WORKBENCH")
        except RuntimeError:
            _render(scene, "CYCLES")
    finally:
        for o in hidden:
            o.hide_render = False
        scene.camera = saved_camera
        for a, v in saved.items():
            setattr(r, a, v)
        r.image_settings.file_format, r.image_settings.color_mode = saved_fmt
        shading.light, shading.color_type = saved_shading
        if saved_cycles is not None:
            scene.cycles.device, scene.cycles.samples = saved_cycles
        for kind in ("objects", "meshes", "cameras", "materials"):
            coll = getattr(bpy.data, kind)
            for name in set(coll.keys()) - before[kind]:
                coll.remove(coll[name])
        scene.frame_set(frame[0], subframe=frame[1])
    return str(path)


class CAMPLACE_OT_render(bpy.types.Operator):
    """Render a presentation image (importance or coverage voxels and the result cameras) to a PNG"""
    bl_idname = "camplace.render"
    bl_label = "Render Image"
    bl_options = {"REGISTER"}

    filepath: bpy.props.StringProperty(name="File", subtype="FILE_PATH", default="//camplace.png")
    filter_glob: bpy.props.StringProperty(default="*.png", options={"HIDDEN"})
    view: bpy.props.EnumProperty(name="View", items=(
        ("importance", "Importance", "Importance voxels of the current step"),
        ("coverage", "Coverage", "Voxels seen (green) / unseen (red) by the CamPlace Results cameras")))
    width: bpy.props.IntProperty(name="Width", default=960, min=4, max=8192)
    height: bpy.props.IntProperty(name="Height", default=540, min=4, max=8192)
    camera: bpy.props.StringProperty(name="Camera", description="Render from this camera (empty: frame the workspace)")

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def execute(self, context):
        from .ops import _message
        path = bpy.path.abspath(self.filepath)
        try:
            render_image(context, path, self.view, (self.width, self.height), self.camera or None)
        except Exception as exc:
            self.report({"ERROR"}, _message(exc))
            return {"CANCELLED"}
        self.report({"INFO"}, f"CamPlace: {self.view} image written to {path}")
        return {"FINISHED"}


CLASSES = (CAMPLACE_OT_render,)
