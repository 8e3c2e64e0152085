# SPDX-License-Identifier: GPL-3.0-or-later
"""Presentation images and animations: the cell, its robot, the cameras and what they see.

Three parts, so the operators can compute in a worker thread and render on the main thread
(Blender renders there only): :func:`setup_render` (main thread: checks the inputs, extracts the
cell, binds the computation), the bound ``compute(progress)`` (any thread: the voxels of each step
to show and the coverage figures, through :mod:`.compute` and the pipeline) and
:func:`render_setup` (main thread: temporary objects, the renders, the overlay, the restore).
:func:`render_image` and :func:`render_animation` run the three in a row (the command line).

What an image shows (views):

- ``importance``: the importance voxels of the step, coloured on the importance ramp
  (:mod:`.colours`), their cube size and opacity rising with importance;
- ``coverage``: the same voxels green where a "CamPlace Results" camera sees them, red where none
  does; the title and legend give the coverage over the cycle, at this step and per camera;
- ``auto``: coverage when there are result cameras, else importance.

Always: the scene's meshes solid (the robot, the table), each result camera as a coloured body
with its view frustum from the near limit to the far limit or the workspace's far corner,
whichever is nearer, and its label; a title, the step, a legend.  Framed from a temporary camera
that shows the whole workspace, the static meshes and the cameras (or from ``camera_name``).
CamPlace's helpers (workspace box, mount volumes, access planes, zones) and its importance display
object are hidden meanwhile; every temporary datablock is removed and the render settings, display
shading, active camera and frame restored, also on errors.

Engine: Workbench; headless (``blender -b``) on Linux only when Mesa's EGL can be opened and
initialised (checked with ctypes first, since Blender aborts — uncatchably — without it), else
Cycles on the CPU (:func:`choose_engine`).

An existing file is replaced only when it is an image CamPlace made (:func:`present.is_camplace_png`),
or another image and the user agreed (``replace``); any other file never.
"""

from __future__ import annotations

import ctypes
import functools
import math
import os
import shutil
import sys
import tempfile
from dataclasses import dataclass, field

import numpy as np

import bpy
from bpy.props import BoolProperty, EnumProperty, IntProperty, StringProperty
from bpy_extras.io_utils import ExportHelper
from mathutils import Matrix, Vector

from ...core.cell.camera import pose_from_quaternion
from ...core.errors import CellError
from .. import compute
from ..scene import extract, build as scene_build, voxels
from . import present
from ..scene.colours import COVERED, UNCOVERED, camera_colour, importance_colours, importance_shade
from ..jobs import JobOperator
from ..ui.base import _Panel

HELPER_ROLES = ("WORKSPACE", "MOUNT_VOLUME", "ACCESS_PLANE", "WORKER_ZONE", "IMPORTANCE")
VIEWS = ("auto", "importance", "coverage")
ENGINES = ("auto", "workbench", "cycles")
_RENDER_ATTRS = ("engine", "resolution_x", "resolution_y", "resolution_percentage", "pixel_aspect_x",
                 "pixel_aspect_y", "filepath", "film_transparent", "use_file_extension", "fps", "fps_base")
_SHADING_ATTRS = ("light", "color_type", "show_object_outline", "show_cavity", "show_shadows")
_KINDS = ("objects", "meshes", "cameras", "materials", "images", "scenes", "worlds", "lights")
EGL_LIBRARY = "libEGL.so.1"
PNG_SIGNATURE = present.PNG_SIGNATURE
TEMP = "CamPlace Render"
ROBOT, STATIC = (0.92, 0.92, 0.95), (0.36, 0.35, 0.33)   # Workbench object colours of hazards / static meshes


# --------------------------------------------------------------------------------------------
# inputs

def parse_resolution(text: str):
    try:
        w, h = (int(v) for v in str(text).lower().split("x"))
    except ValueError:
        raise CellError(f"--resolution {text!r}: give WIDTHxHEIGHT, e.g. 960x540") from None
    if w < 4 or h < 4 or w > 8192 or h > 8192:
        raise CellError(f"--resolution {text!r}: width and height must be 4…8192 pixels")
    return w, h


@functools.lru_cache(maxsize=None)
def egl_available(library: str = EGL_LIBRARY) -> bool:
    """True when ``library`` (libEGL) loads and initialises a surfaceless display, as headless
    Blender needs for Workbench and EEVEE. Without it Blender aborts the process ("Couldn't open
    libEGL.so.1", or an epoxy assertion when no EGL vendor such as Mesa's is installed)."""
    try:
        lib = ctypes.CDLL(library)
        get_display = lib.eglGetPlatformDisplay
    except (OSError, AttributeError):
        return False
    get_display.restype = ctypes.c_void_p
    get_display.argtypes = [ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p]
    display = get_display(0x31DD, None, None)   # EGL_PLATFORM_SURFACELESS_MESA
    if not display:
        return False
    lib.eglInitialize.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
    # Never eglTerminate: the display is the one Blender's own GPU context uses (one per platform),
    # and terminating it made the next render crash.
    return bool(lib.eglInitialize(display, None, None))


NO_EGL = ("headless Blender cannot open Mesa's EGL ({lib}), which Workbench needs (Debian/Ubuntu: "
          "apt-get install libegl1 libegl-mesa0)")


def choose_engine(requested: str = "auto", background=None, platform=None, library: str = EGL_LIBRARY):
    """(Blender engine id, note or "") for ``requested`` ('auto' | 'workbench' | 'cycles').

    With a window (the GUI) Workbench always has its GPU context; headless on Linux it needs EGL
    (:func:`egl_available`): 'auto' then falls back to Cycles on the CPU (the note says why), an
    explicit 'workbench' is refused with one line (CellError) instead of Blender's abort."""
    if requested not in ENGINES:
        raise CellError(f"--engine {requested!r}: use one of {', '.join(ENGINES)}")
    if requested == "cycles":
        return "CYCLES", ""
    background = bpy.app.background if background is None else background
    platform = sys.platform if platform is None else platform
    if not background or not platform.startswith("linux") or egl_available(library):
        return "BLENDER_WORKBENCH", ""
    reason = NO_EGL.format(lib=library)
    if requested == "workbench":
        raise CellError(f"--engine workbench: {reason}; install them or use --engine cycles")
    return "CYCLES", f"{reason}; rendering with Cycles on the CPU instead (slower)"


def check_output(path, replace: bool = False, suffix: str = ".png") -> str:
    """The absolute output path; CellError when it is a folder, its folder is missing, or it is an
    existing file that CamPlace did not make: an image is replaced only with ``replace``, any other
    file (a .blend, say) never."""
    path = os.path.abspath(str(path))
    if os.path.isdir(path):
        raise CellError(f"{path} is a folder; give a {suffix} file name")
    if not os.path.isdir(os.path.dirname(path)):
        raise CellError(f"{path}: the folder {os.path.dirname(path)} does not exist")
    if os.path.exists(path) and not present.is_camplace_file(path):
        if not present.is_image_file(path):
            raise CellError(f"{path} exists and is not an image; refusing to write over it — choose a new {suffix} name")
        if not replace:
            raise CellError(f"{path} is an image CamPlace did not make; choose a new name, or confirm replacing it "
                            "('Replace Existing Image' in the file browser, --replace on the command line)")
    return path


def default_image_path(view: str, ext: str = ".png") -> str:
    """A new ``<blend name>_<view><ext>`` beside the .blend (``untitled_<view><ext>`` when unsaved),
    numbered ``_2``, ``_3``… when that name is taken."""
    blend = bpy.data.filepath
    folder, stem = (os.path.dirname(blend), os.path.splitext(os.path.basename(blend))[0]) if blend else ("", "untitled")
    base = os.path.join(folder, f"{stem}_{view}")
    path, k = base + ext, 2
    while os.path.exists(path):
        path, k = f"{base}_{k}{ext}", k + 1
    return path


def _step_of_frame(scene):
    frames = extract.cycle_frames(scene)[0]
    f = scene.frame_current + scene.frame_subframe
    return int(np.clip(np.searchsorted(frames, f + 1e-9, side="right") - 1, 0, len(frames) - 1))


def _result_cameras():
    coll = bpy.data.collections.get(scene_build.RESULTS)
    if coll is None:
        return []
    return sorted((o for o in coll.objects if o.type == "CAMERA"), key=lambda o: o.name)


# --------------------------------------------------------------------------------------------
# the computation (worker thread: no bpy)

@dataclass
class ViewData:
    """What the renders show: per step (flat voxels, shade 0..1, seen or None), and the figures."""

    steps: dict
    coverage: float | None = None            # c_rel of the cycle
    cameras: list = field(default_factory=list)   # (name, gain, coverage after it)
    step_coverage: dict = field(default_factory=dict)


def _importance_data(cell, steps, progress):
    k = compute.importance(cell, progress).importance
    peak = float(k.max())
    out = {}
    for t in steps:
        flat = np.flatnonzero(k[t].reshape(-1) > 0)
        out[t] = (flat, importance_shade(k[t].reshape(-1)[flat], peak), None)
    return ViewData(out)


def _coverage_data(cell, poses, names, steps, progress):
    run = compute.evaluate(cell, poses, names, progress)
    support = run.prepared.support
    all_weights = support.gather(run.importance.importance)
    peak = float(all_weights.max()) if all_weights.size else 1.0
    out, share = {}, {}
    for t in steps:
        sl = support.step_slice(t)
        w = all_weights[sl]
        keep = w > 0   # voxels that matter at this step
        seen = np.asarray(run.plan.seen[sl][keep], bool)
        out[t] = (support.voxels[sl][keep], importance_shade(w[keep], peak), seen)
        share[t] = float(w[keep][seen].sum() / w[keep].sum()) if keep.any() else 1.0
    cams = [(c.name, float(c.gain), float(c.coverage)) for c in run.plan.cameras]
    return ViewData(out, float(run.plan.coverage), cams, share)


# --------------------------------------------------------------------------------------------
# setup

@dataclass(frozen=True)
class RenderSetup:
    """What a render needs, gathered on the main thread; ``compute(progress)`` gives the ViewData."""

    path: str
    view: str
    resolution: tuple
    camera_name: str | None
    engine: str
    note: str
    steps: tuple
    cell_name: str
    voxel_centres: object       # grid.centers_of
    voxel_size: float
    camera_far: float
    camera_near: float
    fov_deg: tuple
    compute: object
    animation: bool = False


def setup_render(context, path, view="auto", resolution=(960, 540), camera_name=None, engine="auto",
                 animation=False, replace=False) -> RenderSetup:
    """Check the inputs and bind the computation of a render (main thread; the scene is not changed)."""
    if view not in VIEWS:
        raise CellError(f"view {view!r}: use one of {', '.join(VIEWS)}")
    scene = context.scene
    if extract.workspace_object(scene) is None:
        raise CellError("the scene has no CamPlace workspace; add one (CamPlace ▸ Add Workspace)")
    if camera_name and (camera_name not in bpy.data.objects or bpy.data.objects[camera_name].type != "CAMERA"):
        raise CellError(f"--camera {camera_name!r}: no camera object of that name in the scene")
    engine_id, note = choose_engine(engine)
    cams = _result_cameras()
    if view == "auto":
        view = "coverage" if cams else "importance"
    if view == "coverage" and not cams:
        raise CellError("coverage view: no cameras in \"CamPlace Results\"; plan first")
    path = check_output(path, replace, ".mp4" if animation else ".png")
    cell = extract.extract_workcell(context)
    steps = tuple(range(cell.steps)) if animation else (_step_of_frame(scene),)
    if view == "importance":
        fn = functools.partial(_importance_data, cell, steps)
    else:
        poses = [pose_from_quaternion(tuple(o.matrix_world.translation), tuple(o.matrix_world.to_quaternion()))
                 for o in cams]
        fn = functools.partial(_coverage_data, cell, poses, [o.name for o in cams], steps)
    model = cell.camera
    return RenderSetup(path, view, tuple(resolution), camera_name or None, engine_id, note, steps,
                       scene.camplace.cell_name or cell.name, cell.grid.centers_of, cell.grid.voxel_size,
                       float(model.far), float(model.near), (float(model.hfov_deg), float(model.vfov_deg)), fn,
                       animation)


# --------------------------------------------------------------------------------------------
# temporary scene content (main thread)

def _material(name, rgb, alpha=1.0):
    import warnings
    mat = bpy.data.materials.new(f"{TEMP} {name}")
    mat.diffuse_color = (*rgb[:3], alpha)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        mat.use_nodes = True
    bsdf = next((n for n in mat.node_tree.nodes if n.type == "BSDF_PRINCIPLED"), None)
    if bsdf is not None:
        bsdf.inputs["Base Color"].default_value = (*rgb[:3], 1.0)
        bsdf.inputs["Alpha"].default_value = alpha
        bsdf.inputs["Roughness"].default_value = 0.6
    if alpha < 1:
        if hasattr(mat, "surface_render_method"):
            mat.surface_render_method = "BLENDED"
        elif hasattr(mat, "blend_method"):
            mat.blend_method = "BLEND"
    return mat


def _link(scene, name, mesh, materials=()):
    for m in materials:
        mesh.materials.append(m)
    obj = bpy.data.objects.new(f"{TEMP} {name}", mesh)
    scene.collection.objects.link(obj)
    return obj


_CUBE = np.array([(x, y, z) for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
_QUADS = np.array([(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)])


def cube_mesh(name, centres, half, material_index=None):
    """One mesh of axis-aligned cubes (half edge ``half`` (n,) m) at ``centres``, vectorised."""
    centres = np.asarray(centres, float).reshape(-1, 3)
    n = len(centres)
    half = np.broadcast_to(np.asarray(half, float), (n,))
    verts = (centres[:, None, :] + _CUBE[None] * half[:, None, None]).reshape(-1, 3)
    faces = (_QUADS[None] + 8 * np.arange(n)[:, None, None]).reshape(-1, 4)
    mesh = bpy.data.meshes.new(name)
    mesh.vertices.add(len(verts))
    mesh.vertices.foreach_set("co", verts.astype(np.float32).ravel())
    mesh.loops.add(faces.size)
    mesh.loops.foreach_set("vertex_index", faces.astype(np.int32).ravel())
    mesh.polygons.add(len(faces))
    mesh.polygons.foreach_set("loop_start", (4 * np.arange(len(faces))).astype(np.int32))
    mesh.polygons.foreach_set("loop_total", np.full(len(faces), 4, np.int32))
    if material_index is not None:
        mesh.polygons.foreach_set("material_index", np.repeat(np.asarray(material_index, np.int32), 6))
    mesh.update()
    return mesh


class _Voxels:
    """The render's voxels, rebuilt per step: one object per colour (Workbench draws object colours,
    Cycles the same colours as materials), cube edge 20 … 70 % of a voxel rising with importance,
    coloured by view — the importance bands (see-through at low importance) or covered / uncovered
    (covered voxels fainter, so what is missed stands out)."""

    def __init__(self, scene, setup):
        self.scene, self.setup, self.objs = scene, setup, []
        if setup.view == "importance":
            # Bolder than the viewport's bands: a still image has no orbiting to see through the map.
            self.colours = [(tuple(rgba[:3]), 0.35 + 0.65 * float(i) / (voxels.BANDS - 1))
                            for i, rgba in enumerate(voxels.band_colours())]
        else:
            self.colours = [(COVERED, 0.5), (UNCOVERED, 0.9)]
        self.mats = [_material(f"Voxels {i}", rgb, a) for i, (rgb, a) in enumerate(self.colours)]

    def show(self, flat, shade, seen):
        for obj in self.objs:
            mesh = obj.data
            bpy.data.objects.remove(obj)
            bpy.data.meshes.remove(mesh)
        self.objs = []
        shade = np.asarray(shade, float)
        if seen is None:
            index = np.minimum((shade * voxels.BANDS).astype(int), voxels.BANDS - 1)
        else:
            index = np.where(seen, 0, 1)
        centres = self.setup.voxel_centres(flat)
        for i, (rgb, alpha) in enumerate(self.colours):
            pick = index == i
            if not pick.any():
                continue
            # Uncovered cubes a little bigger: what the cameras miss is what the image is about.
            half = self.setup.voxel_size * (0.1 + 0.28 * shade[pick]) * (1.25 if i == 1 and seen is not None else 1.0)
            obj = _link(self.scene, f"Voxels {i}", cube_mesh(f"{TEMP} Voxels {i}", centres[pick], half), [self.mats[i]])
            obj.color = (*rgb, alpha)
            self.objs.append(obj)


def _camera_glyphs(scene, setup, cams, lo, hi):
    """Per result camera: a translucent frustum, its edges and a small body, in the camera's colour."""
    diag = float(np.linalg.norm(np.subtract(hi, lo)))
    for i, cam in enumerate(cams):
        rgb = camera_colour(i)
        mw = cam.matrix_world.normalized()
        depth = scene_build.frustum_depth(mw.translation, lo, hi, setup.camera_near, setup.camera_far)
        verts = scene_build.frustum_vertices(*setup.fov_deg, setup.camera_near, depth)
        for kind, alpha in (("Frustum", 0.03), ("Edges", 1.0)):
            mesh = bpy.data.meshes.new(f"{TEMP} {kind}")
            mesh.from_pydata(verts, [], scene_build.FRUSTUM_FACES)
            mesh.update()
            obj = _link(scene, f"{kind} {i}", mesh, [_material(f"{kind} {i}", rgb, alpha)])
            obj.matrix_world = mw
            obj.color = (*rgb, alpha)
            if kind == "Edges":
                mod = obj.modifiers.new("wire", "WIREFRAME")
                mod.thickness = 0.003 * diag
                mod.use_replace = True
        body = cube_mesh(f"{TEMP} Body", [(0.0, 0.0, 0.02 * diag)], 0.018 * diag)
        obj = _link(scene, f"Body {i}", body, [_material(f"Body {i}", rgb)])
        obj.matrix_world = mw
        obj.color = (*rgb, 1.0)


def _framing_bounds(scene, cams):
    pts = []
    for obj in scene.objects:
        r = extract.role(obj)
        if r in ("WORKSPACE", "STATIC", "HAZARD") and obj.type == "MESH":
            pts.append(np.array(extract.world_bounds(obj)))
    pts += [np.array([tuple(c.matrix_world.translation)] * 2) for c in cams]
    pts = np.concatenate(pts)
    return pts.min(axis=0), pts.max(axis=0)


# Share of the image (x: -1 left … 1 right, y: -1 bottom … 1 top) the cell is fitted into: the
# title takes the top, the legend the right.
_REGION = (-0.97, 0.40, -0.95, 0.72)


def framing_camera(scene, lo, hi, aspect, region=_REGION):
    """A temporary camera (40° wide, seen from the front right, above) fitting the box lo..hi into
    ``region`` of the image; returns the object."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    centre = (lo + hi) / 2
    back = np.array([0.9, -1.5, 1.35])
    back /= np.linalg.norm(back)
    right = np.cross([0.0, 0.0, 1.0], back)
    right /= np.linalg.norm(right)
    up = np.cross(back, right)
    data = bpy.data.cameras.new(f"{TEMP} Camera")
    data.sensor_fit = "HORIZONTAL" if aspect >= 1 else "VERTICAL"
    data.angle = math.radians(40.0)
    tx = math.tan(data.angle / 2) if aspect >= 1 else math.tan(data.angle / 2) * aspect
    ty = tx / aspect
    x0, x1, y0, y1 = region
    cx, cy, hx, hy = (x0 + x1) / 2, (y0 + y1) / 2, (x1 - x0) / 2, (y1 - y0) / 2
    corners = np.array([(x, y, z) for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]) - centre
    px, py, pz = corners @ right, corners @ up, corners @ back
    # With the optical axis shifted to the region's centre, a point fits when its offset from that
    # centre stays within the region's half size: solve for the camera distance D.
    dist = 0.1
    for sgn in (-1, 1):
        dist = max(dist, float(np.max(pz + sgn * px / (tx * hx))), float(np.max(pz + sgn * py / (ty * hy))))
    dist *= 1.03
    obj = bpy.data.objects.new(f"{TEMP} Camera", data)
    obj.matrix_world = Matrix.Translation(Vector(tuple(centre + back * dist))) @ \
        Vector(tuple(-back)).to_track_quat("-Z", "Y").to_matrix().to_4x4()
    # Blender's shift is in units of the larger image side; move the frame so the box sits in the region.
    larger = max(aspect, 1.0)
    data.shift_x = -cx * (aspect / larger) / 2 if aspect >= 1 else -cx * aspect / 2
    data.shift_y = -cy / (2 * larger) if aspect >= 1 else -cy / 2
    data.clip_start, data.clip_end = 0.01, dist + 4 * float(np.linalg.norm(hi - lo))
    scene.collection.objects.link(obj)
    return obj


# --------------------------------------------------------------------------------------------
# overlay

def _read_png(path):
    """(rows, cols, 4) float straight-alpha pixels of a PNG, top row first."""
    img = bpy.data.images.load(path)
    try:
        w, h = img.size
        px = np.empty(w * h * 4, np.float32)
        img.pixels.foreach_get(px)
    finally:
        bpy.data.images.remove(img)
    return px.reshape(h, w, 4)[::-1]


def _project(scene, cam, location):
    from bpy_extras.object_utils import world_to_camera_view
    v = world_to_camera_view(scene, cam, Vector(tuple(location)))
    return v.x, 1.0 - v.y, v.z


def overlay(img, setup, data, step, times, period, names, cams_2d):
    """Title, step, figures, legend and camera labels drawn onto ``img`` (display values);
    ``cams_2d``: (camera index, name, x, y pixels) of the result cameras in view."""
    rows, cols = img.shape[:2]
    unit = rows / 540.0
    big, text, small = max(12, 22 * unit), max(12, 15 * unit), max(12, 12 * unit)
    margin = int(14 * unit)
    if setup.view == "coverage":
        n = len(data.cameras)
        title = (f"{setup.cell_name}: {n} camera{'s cover' if n != 1 else ' covers'} {100 * data.coverage:.1f} % "
                 "of the importance over the cycle")
    else:
        title = f"{setup.cell_name}: where the robot can hit a person (importance)"
    present.fill_rect(img, 0, 0, cols, present.line_height(big, True) + present.line_height(small) + 2 * margin // 2 + 6,
                      (0.0, 0.0, 0.0), 0.45)
    y = margin // 2
    present.draw_text(img, margin, y, title, big, (1, 1, 1), bold=True)
    y += present.line_height(big, True)
    sub = f"step {step + 1} of {len(times)}  (t = {times[step]:.2f} s of the {period:.2f} s cycle)"
    present.draw_text(img, margin, y, sub + "   ·   CamPlace", small, (0.85, 0.85, 0.85))
    if cols < 600 or rows < 300:   # too small for a legend to read: title and labels only
        for i, name, x, y in cams_2d:
            if 0 <= x < cols and 0 <= y < rows:
                present.label(img, int(x), int(y), _short(name), present.srgb(camera_colour(i)), small)
        return
    x_leg = int(cols * 0.70) + margin
    y_leg = int(rows * 0.14) + margin
    width = cols - x_leg - margin
    if setup.view == "coverage":
        rows_ = [(present.srgb(COVERED), "covered: seen by a camera"), (present.srgb(UNCOVERED), "not covered"),
                 (None, "bigger cube = more important")]
        _, y_leg = present.legend_box(img, x_leg, y_leg, f"At this step: {100 * data.step_coverage[step]:.1f} % seen",
                                      rows_, text, width)
        cam_rows = [(present.srgb(camera_colour(i)), f"{_short(name)}: +{100 * gain:.1f} % → {100 * cov:.1f} %")
                    for i, (name, gain, cov) in enumerate(data.cameras)]
        present.legend_box(img, x_leg, y_leg + margin, "Cameras (gain → coverage)", cam_rows, text, width)
    else:
        lh = present.line_height(text)
        h = int(rows * 0.32)
        _, y1 = present.legend_box(img, x_leg, y_leg, "Importance", [(None, "")] * int(h / (lh + 2) + 2)
                                    + [(None, "bigger, darker = more important")], text, width)
        band = np.array([present.srgb(c[:3]) for c in importance_colours(np.linspace(0, 1, 32))])
        present.colour_bar(img, x_leg + lh // 2, y_leg + lh + lh // 2 + 4, int(lh * 1.1), h, band,
                           [(1.0, "peak"), (0.5, "25 % of the peak"), (0.0, "low")], small)
        if names:
            cam_rows = [(present.srgb(camera_colour(i)), _short(name)) for i, name in enumerate(names)]
            present.legend_box(img, x_leg, y1 + margin, "Cameras", cam_rows, text, width)
    for i, name, x, y in cams_2d:
        if 0 <= x < cols and 0 <= y < rows:
            present.label(img, int(x), int(y), _short(name), present.srgb(camera_colour(i)), small)


def _short(name: str) -> str:
    return name[len("CamPlace "):] if name.startswith("CamPlace ") else name


# --------------------------------------------------------------------------------------------
# rendering (main thread)

def render_image(context, path, view="auto", resolution=(960, 540), camera_name=None, engine="auto", replace=False):
    """Render a presentation image to the PNG ``path`` synchronously; the scene is left as it was.
    Returns (path, engine id, note)."""
    setup = setup_render(context, path, view, resolution, camera_name, engine, replace=replace)
    return render_setup(context, setup, setup.compute(None)), setup.engine, setup.note


def render_animation(context, path, view="auto", resolution=(640, 360), camera_name=None, engine="auto", replace=False):
    """Render every step of the cycle; returns (written path, kind, engine id, note): an MP4 (H.264,
    through Blender's FFmpeg) when the build has FFmpeg, else a folder of PNG frames beside ``path``."""
    setup = setup_render(context, path, view, resolution, camera_name, engine, animation=True, replace=replace)
    out = render_setup(context, setup, setup.compute(None))
    return out, ("mp4" if out.endswith(".mp4") else "png frames"), setup.engine, setup.note


def _save_state(scene):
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


def _restore_state(scene, state):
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


def _cycles_lighting(scene, lo, hi):
    """Cycles sees only real lights: a temporary even grey world and a sun from the front right
    above (a cell imported into an empty file has neither; Workbench needs none)."""
    world = bpy.data.worlds.new(f"{TEMP} World")
    world.color = (0.5, 0.5, 0.5)
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        world.use_nodes = True
    bg = next((n for n in world.node_tree.nodes if n.type == "BACKGROUND"), None)
    if bg is not None:
        bg.inputs["Color"].default_value = (0.45, 0.45, 0.47, 1.0)
        bg.inputs["Strength"].default_value = 1.0
    scene.world = world
    sun = bpy.data.lights.new(f"{TEMP} Sun", "SUN")
    sun.energy = 3.0
    obj = bpy.data.objects.new(f"{TEMP} Sun", sun)
    obj.rotation_euler = (math.radians(40), math.radians(15), math.radians(30))
    scene.collection.objects.link(obj)


def _has_denoiser() -> bool:
    try:
        import _cycles
    except ImportError:
        return False
    return bool(getattr(_cycles, "with_openimagedenoise", False))


def _render_still(scene, engine, path):
    r = scene.render
    r.engine = engine
    # "Standard": the colours come out as the legend draws them (AgX/Filmic would darken and shift them).
    v = scene.view_settings
    v.view_transform, v.look, v.exposure, v.gamma = "Standard", "None", 0.0, 1.0
    if engine == "CYCLES":
        scene.cycles.device = "CPU"
        scene.cycles.samples = 16
        # Debian's Blender has no OpenImageDenoise: asking for it fails the whole render.
        scene.cycles.use_denoising = _has_denoiser()
    else:
        shading = scene.display.shading
        shading.light, shading.color_type = "STUDIO", "OBJECT"
        shading.show_object_outline, shading.show_cavity, shading.show_shadows = True, False, False
    r.filepath = path
    bpy.ops.render.render(write_still=True)


def render_setup(context, setup: RenderSetup, data: ViewData, on_frame=None):
    """Render a prepared setup with its computed ``data`` (main thread); everything is restored.
    ``on_frame(done, total)`` is called after each rendered step. Returns the path written (for
    an animation without FFmpeg: the folder of frames)."""
    scene = context.scene
    ws = extract.workspace_object(scene)
    before = {kind: set(getattr(bpy.data, kind).keys()) for kind in _KINDS}
    state = _save_state(scene)
    cams = _result_cameras()
    hidden = [o for o in scene.objects if not o.hide_render and
              (extract.role(o) in HELPER_ROLES or o.get("camplace_frustum") or o.get("camplace_label"))]
    # Workbench draws object colours: the robot in one colour, the static meshes in another (restored after).
    coloured = [(o, ROBOT if extract.role(o) == "HAZARD" else STATIC) for o in scene.objects
                if o.type == "MESH" and extract.role(o) in ("HAZARD", "STATIC")]
    saved_colours = [(o, tuple(o.color)) for o, _ in coloured]
    frames, times, period = extract.cycle_frames(scene)
    tmpdir = tempfile.mkdtemp(prefix="camplace-render-")
    try:
        for o in hidden:
            o.hide_render = True
        r = scene.render
        r.resolution_x, r.resolution_y = setup.resolution
        r.resolution_percentage, r.pixel_aspect_x, r.pixel_aspect_y = 100, 1.0, 1.0
        r.film_transparent, r.use_file_extension = True, False
        r.image_settings.file_format, r.image_settings.color_mode = "PNG", "RGBA"
        for o, rgb in coloured:
            o.color = (*rgb, 1.0)
        lo, hi = extract.world_bounds(ws)
        _camera_glyphs(scene, setup, cams, lo, hi)
        if setup.camera_name:
            scene.camera = bpy.data.objects[setup.camera_name]
        else:
            scene.camera = framing_camera(scene, *_framing_bounds(scene, cams), setup.resolution[0] / setup.resolution[1])
        if setup.engine == "CYCLES":
            _cycles_lighting(scene, lo, hi)
        vox = _Voxels(scene, setup)
        names = [c.name for c in cams]
        written = []
        frame_dir = os.path.splitext(setup.path)[0] + "_frames" if setup.animation else None
        if frame_dir:
            os.makedirs(frame_dir, exist_ok=True)
        for t in setup.steps:
            whole = int(math.floor(frames[t]))
            scene.frame_set(whole, subframe=float(frames[t] - whole))
            vox.show(*data.steps[t])
            raw = os.path.join(tmpdir, "raw.png")
            _render_still(scene, setup.engine, raw)
            rgba = _read_png(raw)
            img = present.over(rgba, present.background(*rgba.shape[:2]))
            rows, cols = img.shape[:2]
            cams_2d = []
            for i, (name, cam) in enumerate(zip(names, cams)):
                x, y, z = _project(scene, scene.camera, cam.matrix_world.translation)
                if z > 0:   # in front of the view camera
                    cams_2d.append((i, name, x * cols, y * rows))
            overlay(img, setup, data, t, times, period, names, cams_2d)
            out = os.path.join(frame_dir, f"frame_{t + 1:04d}.png") if frame_dir else setup.path
            present.write_png(out, img, f"{setup.view}, step {t + 1}")
            written.append(out)
            if on_frame is not None:
                on_frame(len(written), len(setup.steps))
    finally:
        for o in hidden:
            o.hide_render = False
        for o, c in saved_colours:
            o.color = c
        _restore_state(scene, state)
        for kind in _KINDS:
            coll = getattr(bpy.data, kind)
            for name in set(coll.keys()) - before[kind]:
                # Blender's own "Render Result" stays, as after any render (removing it crashes the next one).
                if name in coll and getattr(coll[name], "type", None) != "RENDER_RESULT":
                    coll.remove(coll[name])
        scene.frame_set(state["frame"][0], subframe=state["frame"][1])
        shutil.rmtree(tmpdir, ignore_errors=True)
    if not setup.animation:
        return setup.path
    # Encoded once the scene is restored: Blender 4.3 crashed rendering the sequencer scene while
    # the render's temporary objects were still there.
    fps = max(1.0, min(30.0, len(times) / period))   # the cycle at its real speed, within 1…30 fps
    if bpy.app.build_options.codec_ffmpeg and _encode_mp4(written, setup.path, setup.resolution, fps):
        present.mark_mp4(setup.path)
        shutil.rmtree(frame_dir, ignore_errors=True)
        return setup.path
    return frame_dir


# Run by a second, factory-settings Blender: PNG frames → MP4 through its scene's sequencer.
_ENCODE_SCRIPT = """
import json, os, sys
import bpy
a = json.loads(sys.argv[sys.argv.index("--") + 1])
scene = bpy.context.scene
r = scene.render
r.resolution_x, r.resolution_y, r.resolution_percentage = a["w"], a["h"], 100
r.fps, r.fps_base = a["fps"], 1.0
scene.frame_start, scene.frame_end = 1, len(a["frames"])
sed = scene.sequence_editor_create()
strips = sed.strips if hasattr(sed, "strips") else sed.sequences
strip = strips.new_image("frames", a["frames"][0], 1, 1)
for f in a["frames"][1:]:
    strip.elements.append(os.path.basename(f))
if hasattr(r.image_settings, "media_type"):
    r.image_settings.media_type = "VIDEO"
r.image_settings.file_format = "FFMPEG"
r.ffmpeg.format, r.ffmpeg.codec, r.ffmpeg.constant_rate_factor = "MPEG4", "H264", "HIGH"
r.use_file_extension = False
r.filepath = a["path"]
bpy.ops.render.render(animation=True)
"""


def _encode_mp4(frames, path, resolution, fps):
    """PNG frames → H.264 MP4 with Blender's FFmpeg; False when that fails (the frames are kept then).

    A real Blender encodes in a second Blender process (factory settings, no add-ons): the
    sequencer render crashed Blender 4.3 inside ``--command camplace render --animation``; the
    bpy module (no executable) encodes in a temporary scene of its own."""
    if os.path.exists(path):
        os.remove(path)   # checked by check_output: CamPlace's own output or agreed
    binary = bpy.app.binary_path
    if binary and os.path.isfile(binary) and os.path.basename(binary).lower().startswith("blender"):
        import json
        import subprocess
        args = json.dumps({"frames": frames, "path": path, "w": resolution[0], "h": resolution[1], "fps": int(round(fps))})
        try:
            subprocess.run([binary, "-b", "--factory-startup", "--python-exit-code", "1", "--python-expr",
                            _ENCODE_SCRIPT, "--", args], capture_output=True, timeout=600, check=False)
        except (OSError, subprocess.TimeoutExpired):
            return False
        return os.path.isfile(path) and os.path.getsize(path) > 0
    tmp = bpy.data.scenes.new(f"{TEMP} Animation")
    try:
        r = tmp.render
        r.resolution_x, r.resolution_y, r.resolution_percentage = *resolution, 100
        r.fps, r.fps_base = int(round(fps)), 1.0
        tmp.frame_start, tmp.frame_end = 1, len(frames)
        sed = tmp.sequence_editor_create()
        strips = sed.strips if hasattr(sed, "strips") else sed.sequences
        strip = strips.new_image("frames", frames[0], 1, 1)
        for f in frames[1:]:
            strip.elements.append(os.path.basename(f))
        strip.frame_final_duration = len(frames)
        if hasattr(r.image_settings, "media_type"):
            r.image_settings.media_type = "VIDEO"
        r.image_settings.file_format = "FFMPEG"
        r.ffmpeg.format, r.ffmpeg.codec = "MPEG4", "H264"
        r.ffmpeg.constant_rate_factor = "HIGH"
        r.use_file_extension = False
        r.filepath = path
        bpy.ops.render.render(animation=True, scene=tmp.name)
        return os.path.isfile(path) and os.path.getsize(path) > 0
    except (RuntimeError, TypeError, AttributeError):
        return False
    finally:
        bpy.data.scenes.remove(tmp)


# --------------------------------------------------------------------------------------------
# operators

class _RenderOperator(JobOperator, ExportHelper):
    # No UNDO: the scene is left exactly as it was (temporary objects are removed, settings restored).
    bl_options = {"REGISTER"}
    check_extension = True
    view: EnumProperty(name="View", items=(
        ("auto", "Coverage (or Importance)", "Coverage when there are planned cameras, else importance"),
        ("importance", "Importance", "Importance voxels of the step, on the colour ramp"),
        ("coverage", "Coverage", "Voxels seen (green) / unseen (red) by the CamPlace Results cameras")))
    camera: StringProperty(name="Camera", description="Render from this camera (empty: frame the cell)")
    replace: BoolProperty(name="Replace Existing Image", default=False, options={"SKIP_SAVE"},
                          description="Allow writing over an existing image that CamPlace did not make "
                                      "(other files are never written over)")
    animation = False

    def invoke(self, context, event):
        if not self.filepath:
            self.filepath = default_image_path(self.view, self.filename_ext)
        # The file browser calls execute, which then runs the computation modal (Esc cancels).
        self._modal_after_browser = True
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def bind(self, context):
        if not self.filepath:
            raise CellError(f"no output file given; choose a {self.filename_ext} file name")
        path = bpy.path.ensure_ext(bpy.path.abspath(self.filepath), self.filename_ext)
        setup = setup_render(context, path, self.view, (self.width, self.height), self.camera or None,
                             animation=self.animation, replace=self.replace)
        return functools.partial(_compute_setup, setup)

    def write(self, context, result):
        setup, data = result
        wm = context.window_manager
        wm.progress_begin(0, len(setup.steps))   # the renders run here, on the main thread
        try:
            path = render_setup(context, setup, data, lambda done, total: wm.progress_update(done))
        finally:
            wm.progress_end()
        if setup.note:
            self.report({"WARNING"}, f"CamPlace: {setup.note}")
        self.report({"INFO"}, f"CamPlace: {setup.view} {'animation' if setup.animation else 'image'} written to {path}")


class CAMPLACE_OT_render(_RenderOperator, bpy.types.Operator):
    """Render a presentation image: the cell and robot, each planned camera with its view frustum,
    covered / uncovered (or importance) voxels, title, figures and legend (Esc cancels the computation)"""
    bl_idname = "camplace.render"
    bl_label = "Render Image"
    filename_ext = ".png"
    filter_glob: StringProperty(default="*.png", options={"HIDDEN"})
    width: IntProperty(name="Width", default=1280, min=4, max=8192)
    height: IntProperty(name="Height", default=720, min=4, max=8192)


class CAMPLACE_OT_render_animation(_RenderOperator, bpy.types.Operator):
    """Render the whole cycle as an MP4 (a PNG frame per step; the frames stay in a folder when
    Blender has no FFmpeg). The renders block Blender for a few seconds per step"""
    bl_idname = "camplace.render_animation"
    bl_label = "Render Animation"
    filename_ext = ".mp4"
    filter_glob: StringProperty(default="*.mp4", options={"HIDDEN"})
    width: IntProperty(name="Width", default=640, min=16, max=4096)
    height: IntProperty(name="Height", default=360, min=16, max=4096)
    animation = True


def _compute_setup(setup, progress):
    return setup, setup.compute(progress)


class CAMPLACE_PT_presentation(_Panel, bpy.types.Panel):
    """Sub-panel of Images: the presentation image and the cycle animation."""
    bl_idname = "CAMPLACE_PT_presentation"
    bl_label = "Presentation"
    bl_parent_id = "CAMPLACE_PT_images"

    def draw(self, context):
        col = self.layout.column(align=True)
        col.operator("camplace.render", text="Presentation Image", icon="RENDER_STILL").view = "auto"
        col.operator("camplace.render_animation", text="Cycle Animation (MP4)", icon="RENDER_ANIMATION").view = "auto"


CLASSES = (CAMPLACE_OT_render, CAMPLACE_OT_render_animation, CAMPLACE_PT_presentation)
