# SPDX-License-Identifier: GPL-3.0-or-later
"""The render engine and its settings: Workbench, or Cycles on the CPU where Workbench cannot run.

Headless (``blender -b``) on Linux, Workbench needs Mesa's EGL; :func:`egl_available` checks it
with ctypes first, since Blender aborts (uncatchably) without it, and :func:`choose_engine` falls
back to Cycles.  Cycles sees only real lights: :func:`cycles_lighting` adds a temporary world and
sun.
"""

from __future__ import annotations

import ctypes
import functools
import math
import sys

import bpy

from ...core.errors import CellError
from .objects import TEMP

ENGINES = ("auto", "workbench", "cycles")
EGL_LIBRARY = "libEGL.so.1"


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
    # and terminating it makes the next render crash.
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



def cycles_lighting(scene, lo, hi):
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


def has_denoiser() -> bool:
    try:
        import _cycles
    except ImportError:
        return False
    return bool(getattr(_cycles, "with_openimagedenoise", False))


def render_still(scene, engine, path):
    r = scene.render
    r.engine = engine
    # "Standard": the colours come out as the legend draws them (AgX/Filmic would darken and shift them).
    v = scene.view_settings
    v.view_transform, v.look, v.exposure, v.gamma = "Standard", "None", 0.0, 1.0
    if engine == "CYCLES":
        scene.cycles.device = "CPU"
        scene.cycles.samples = 16
        # Debian's Blender has no OpenImageDenoise: asking for it fails the whole render.
        scene.cycles.use_denoising = has_denoiser()
    else:
        shading = scene.display.shading
        shading.light, shading.color_type = "STUDIO", "OBJECT"
        shading.show_object_outline, shading.show_cavity, shading.show_shadows = True, False, False
    r.filepath = path
    bpy.ops.render.render(write_still=True)

