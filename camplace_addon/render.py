# SPDX-License-Identifier: GPL-3.0-or-later
"""Presentation images: the workspace's importance or coverage at the current frame.

Three parts, so the operator can compute in a worker thread and render on the main thread
(Blender renders there only): :func:`setup_render` (main thread: checks the inputs, extracts the
cell, binds the computation), the bound ``compute(progress)`` (any thread: the voxels to show,
through :mod:`.compute` and the pipeline) and :func:`render_setup` (main thread: temporary
objects, the render, and the restore). :func:`render_image` runs the three in a row (the
command line).

Rendered with Workbench (Cycles CPU, 8 samples, if Workbench fails) from a temporary camera
framing the workspace box (or the camera object ``camera_name``).  Shown: voxels (importance: the
existing "CamPlace Importance" objects, else a temporary one for the current step; coverage: a
temporary object, green = seen, red = unseen by the "CamPlace Results" cameras at the current
frame's step, from the evaluation's ``seen``), each result camera as a small blue pyramid, and
the scene's meshes.  Helpers (workspace, mount, access, zone) are hidden from the render
meanwhile.  Every temporary datablock is removed and the render settings, active camera and
frame restored, also on errors.  An existing file that is not a PNG is never written over.
"""

from __future__ import annotations

import functools
import math
import os
from dataclasses import dataclass

import numpy as np

import bpy
from bpy.props import EnumProperty, IntProperty, StringProperty
from bpy_extras.io_utils import ExportHelper
from mathutils import Vector

from ..core.camera import pose_from_quaternion
from ..core.errors import CellError
from . import compute, extract, scene_build
from .ops import _Threaded

HELPER_ROLES = ("WORKSPACE", "MOUNT_VOLUME", "ACCESS_PLANE", "WORKER_ZONE")
_RENDER_ATTRS = ("engine", "resolution_x", "resolution_y", "resolution_percentage", "pixel_aspect_x",
                 "pixel_aspect_y", "filepath", "film_transparent", "use_file_extension")
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def parse_resolution(text: str):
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


def check_output(path) -> str:
    """The absolute image path; CellError when it is a folder, its folder is missing, or it is an
    existing file that is not a PNG (a .blend, say): that is never written over."""
    path = os.path.abspath(str(path))
    if os.path.isdir(path):
        raise CellError(f"{path} is a folder; give a .png file name")
    if not os.path.isdir(os.path.dirname(path)):
        raise CellError(f"{path}: the folder {os.path.dirname(path)} does not exist")
    if os.path.exists(path):
        with open(path, "rb") as fh:
            if fh.read(len(PNG_SIGNATURE)) != PNG_SIGNATURE:
                raise CellError(f"{path} exists and is not a PNG image; refusing to write over it — choose a new .png name")
    return path


def default_image_path(view: str) -> str:
    """A new ``<blend name>_<view>.png`` beside the .blend (``untitled_<view>.png`` when unsaved),
    numbered ``_2``, ``_3``… when that name is taken."""
    blend = bpy.data.filepath
    folder, stem = (os.path.dirname(blend), os.path.splitext(os.path.basename(blend))[0]) if blend else ("", "untitled")
    base = os.path.join(folder, f"{stem}_{view}")
    path, k = base + ".png", 2
    while os.path.exists(path):
        path, k = f"{base}_{k}.png", k + 1
    return path


@dataclass(frozen=True)
class RenderSetup:
    """What a render needs, gathered on the main thread; ``compute(progress)`` (None: nothing to
    compute, the existing importance objects are shown) gives (flat voxel indices, colour values)."""

    path: str
    view: str
    resolution: tuple
    camera_name: str | None
    voxel_centres: object       # grid.centers_of
    voxel_size: float
    compute: object


def _coverage_colours(cell, poses, names, step, progress):
    vox, seen = compute.coverage_voxels(cell, poses, names, step, progress)
    return vox, np.where(seen, 0.5, 1.0)   # green seen, red unseen


def setup_render(context, path, view="importance", resolution=(960, 540), camera_name=None) -> RenderSetup:
    """Check the inputs and bind the computation of a render (main thread; the scene is not changed)."""
    if view not in ("importance", "coverage"):
        raise CellError(f"view {view!r}: use 'importance' or 'coverage'")
    scene = context.scene
    if extract.workspace_object(scene) is None:
        raise CellError("the scene has no CamPlace workspace; add one (CamPlace ▸ Add Workspace)")
    if camera_name and (camera_name not in bpy.data.objects or bpy.data.objects[camera_name].type != "CAMERA"):
        raise CellError(f"--camera {camera_name!r}: no camera object of that name in the scene")
    path = check_output(path)
    cell = extract.extract_workcell(context)
    step = _step_of_frame(scene)
    fn = None
    if view == "importance":
        coll = bpy.data.collections.get(scene_build.IMPORTANCE)
        shown = coll is not None and any(extract.role(o) == scene_build.IMPORTANCE_ROLE for o in coll.objects)
        if not shown:
            fn = functools.partial(compute.importance_voxels, cell, step)
    else:
        cams = _result_cameras()
        if not cams:
            raise CellError("coverage view: no cameras in \"CamPlace Results\"; plan first")
        poses = [pose_from_quaternion(tuple(o.matrix_world.translation), tuple(o.matrix_world.to_quaternion()))
                 for o in cams]
        fn = functools.partial(_coverage_colours, cell, poses, [o.name for o in cams], step)
    return RenderSetup(path, view, tuple(resolution), camera_name or None, cell.grid.centers_of,
                       cell.grid.voxel_size * 0.9, fn)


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
    """Render ``view`` ('importance' | 'coverage') to the PNG ``path`` synchronously; the scene is left as it was."""
    setup = setup_render(context, path, view, resolution, camera_name)
    return render_setup(context, setup, setup.compute(None) if setup.compute else None)


def render_setup(context, setup: RenderSetup, voxels):
    """Render a prepared setup with its computed ``voxels`` (main thread); everything is restored."""
    scene = context.scene
    ws = extract.workspace_object(scene)
    before = {kind: set(getattr(bpy.data, kind).keys()) for kind in ("objects", "meshes", "cameras", "materials")}
    r = scene.render
    saved = {a: getattr(r, a) for a in _RENDER_ATTRS}
    saved_fmt = (r.image_settings.file_format, r.image_settings.color_mode)
    shading = scene.display.shading
    saved_shading = (shading.light, shading.color_type)
    saved_cycles = (scene.cycles.device, scene.cycles.samples) if hasattr(scene, "cycles") else None
    saved_camera, frame = scene.camera, (scene.frame_current, scene.frame_subframe)
    hidden = [o for o in scene.objects if extract.role(o) in HELPER_ROLES and not o.hide_render]
    resolution = setup.resolution
    try:
        temp = []
        if voxels is not None:
            flat, values = voxels
            mesh = scene_build._voxel_cubes("CamPlace Render Voxels", setup.voxel_centres(flat), setup.voxel_size, values)
            temp.append(_coloured_object(scene, "CamPlace Render Voxels", mesh))
        cams = _result_cameras()
        if cams:
            temp.append(_pyramids(scene, cams, 0.04 * float(np.linalg.norm(np.subtract(*extract.world_bounds(ws))))))
        for o in hidden:
            o.hide_render = True
        r.resolution_x, r.resolution_y = resolution
        r.resolution_percentage, r.pixel_aspect_x, r.pixel_aspect_y = 100, 1.0, 1.0
        r.film_transparent, r.use_file_extension = False, False
        r.image_settings.file_format, r.image_settings.color_mode = "PNG", "RGB"
        r.filepath = setup.path
        scene.camera = bpy.data.objects[setup.camera_name] if setup.camera_name else \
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
    return setup.path


class CAMPLACE_OT_render(_Threaded, bpy.types.Operator, ExportHelper):
    """Render a presentation image (importance or coverage voxels and the result cameras) to a PNG (Esc cancels
    the computation)"""
    bl_idname = "camplace.render"
    bl_label = "Render Image"
    # No UNDO: the scene is left exactly as it was (temporary objects are removed, settings restored).
    bl_options = {"REGISTER"}

    filename_ext = ".png"
    check_extension = True
    filter_glob: StringProperty(default="*.png", options={"HIDDEN"})
    view: EnumProperty(name="View", items=(
        ("importance", "Importance", "Importance voxels of the current step"),
        ("coverage", "Coverage", "Voxels seen (green) / unseen (red) by the CamPlace Results cameras")))
    width: IntProperty(name="Width", default=960, min=4, max=8192)
    height: IntProperty(name="Height", default=540, min=4, max=8192)
    camera: StringProperty(name="Camera", description="Render from this camera (empty: frame the workspace)")

    def invoke(self, context, event):
        if not self.filepath:
            self.filepath = default_image_path(self.view)
        # The file browser calls execute, which then runs the computation modal (Esc cancels).
        self._modal_after_browser = True
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def bind(self, context):
        if not self.filepath:
            raise CellError("no output file given; choose a .png file name")
        path = bpy.path.ensure_ext(bpy.path.abspath(self.filepath), self.filename_ext)
        setup = setup_render(context, path, self.view, (self.width, self.height), self.camera or None)
        return functools.partial(_compute_setup, setup)

    def write(self, context, result):
        setup, voxels = result
        path = render_setup(context, setup, voxels)
        self.report({"INFO"}, f"CamPlace: {setup.view} image written to {path}")


def _compute_setup(setup, progress):
    return setup, setup.compute(progress) if setup.compute else None


CLASSES = (CAMPLACE_OT_render,)
