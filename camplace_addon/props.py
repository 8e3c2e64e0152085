# SPDX-License-Identifier: GPL-3.0-or-later
"""Scene settings of CamPlace, stored in the .blend file as ``scene.camplace``.

Angles use ``subtype='ANGLE'``: Blender shows degrees but stores radians; :mod:`.extract`
converts to the core's degrees.
"""

import math

import bpy
from bpy.props import (CollectionProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty,
                       StringProperty)

CAMERA_PRESETS = (
    ("d435-depth", "D435 Depth", "Intel RealSense D435 depth stream: 87° × 58°, 640 × 480, 0.105–10 m"),
    ("d435-rgb", "D435 RGB", "Intel RealSense D435 colour stream: 69° × 42°, 1280 × 720, 0.105–10 m"),
    ("custom", "Custom", "Fields of view, resolution and depth range given below"),
)


def _length(name, description, default, **kw):
    return FloatProperty(name=name, description=description, default=default, subtype="DISTANCE", unit="LENGTH",
                         precision=3, step=1, **kw)


class CamPlaceResult(bpy.types.PropertyGroup):
    """One planned (or evaluated) camera: its object's name, marginal gain and cumulative coverage."""

    camera: StringProperty(name="Camera", description="Name of the camera object")
    gain: FloatProperty(name="Gain", description="Fraction of the total importance this camera adds", subtype="FACTOR")
    coverage: FloatProperty(name="Coverage", description="Cumulative coverage c_rel after this camera", subtype="FACTOR")


class CamPlaceJointValue(bpy.types.PropertyGroup):
    """One joint value of a waypoint (``name`` = the URDF joint name)."""

    value: FloatProperty(name="Value", description="Joint value in degrees")


class CamPlaceWaypoint(bpy.types.PropertyGroup):
    """A stored robot configuration at a frame (CamPlace ▸ Robot ▸ Add Waypoint)."""

    robot: StringProperty(name="Robot", description="Name of the robot root empty")
    frame: IntProperty(name="Frame")
    joints: CollectionProperty(type=CamPlaceJointValue)


class CamPlaceFunction(bpy.types.PropertyGroup):
    """A further classification function of eq. 4, by its name in the core's registry."""

    name: StringProperty(name="Function", description="Registered classification function, e.g. impact_energy",
                         default="impact_energy")
    weight: FloatProperty(name="Weight", description="w_i of eq. 4", default=1.0, min=0.0)
    params: StringProperty(name="Parameters", description='JSON object of the function\'s parameters, e.g. {"l_max": 0.3}',
                           default="{}")


class CamPlaceSettings(bpy.types.PropertyGroup):
    """Planner settings of one scene (``bpy.context.scene.camplace``)."""

    voxel_size: _length("Voxel Size", "Edge length of the voxels of the importance map", 0.05, min=0.005, soft_max=0.5)
    steps: IntProperty(name="Steps", description="Samples of the work cycle between the scene's start and end frame",
                       default=24, min=1, soft_max=200)
    l_d: _length("L^d", "Distance threshold of the position classification (eq. 1)", 0.2, min=1e-4)
    l_v: _length("L^v", "Distance threshold of the velocity classification (eq. 2)", 0.4, min=1e-4)
    w_d: FloatProperty(name="w_d", description="Weight of the position classification", default=1.0, min=0.0)
    w_v: FloatProperty(name="w_v", description="Weight of the velocity classification", default=1.0, min=0.0)
    access_l_max: _length("Access l_max", "Default reach of access planes and worker zones (weight 0 beyond); an "
                          "object's custom property 'camplace_l_max' overrides it", 1.5, min=1e-4)
    camera_preset: EnumProperty(name="Camera", items=CAMERA_PRESETS, default="d435-depth")
    hfov: FloatProperty(name="Horizontal FOV", subtype="ANGLE", default=math.radians(87.0),
                        min=math.radians(1.0), max=math.radians(179.0))
    vfov: FloatProperty(name="Vertical FOV", subtype="ANGLE", default=math.radians(58.0),
                        min=math.radians(1.0), max=math.radians(179.0))
    width: IntProperty(name="Width", description="Horizontal resolution (pixels)", default=640, min=1)
    height: IntProperty(name="Height", description="Vertical resolution (pixels)", default=480, min=1)
    near: _length("Near", "Minimum measured depth", 0.105, min=0.0)
    far: _length("Far", "Maximum measured depth", 10.0, min=1e-3)
    candidate_spacing: _length("Candidate Spacing", "Default spacing of candidate positions in mount volumes (an "
                               "object's custom property 'camplace_spacing' overrides it)", 0.05, min=1e-3)
    max_cameras: IntProperty(name="Max Cameras", description="Largest number of cameras the planner may place",
                             default=3, min=1, soft_max=16, max=64)
    target_coverage: FloatProperty(name="Target Coverage", description="Stop once this fraction of importance is seen",
                                   default=0.999, min=0.001, max=1.0, subtype="FACTOR", precision=3)
    functions: CollectionProperty(type=CamPlaceFunction)
    memory_limit_gb: FloatProperty(name="Memory Limit (GB)", description="A plan that would need more memory (GB) refuses "
                                   "with the estimate instead of running", default=8.0, min=0.001, soft_max=64.0, precision=3)
    threads: IntProperty(name="Threads", description="Worker threads for the sight lines (0: one per CPU core)",
                         default=0, min=0, soft_max=64)
    visibility: EnumProperty(name="Visibility", items=(
        ("embree", "Embree", "Fast sight-line table against the real meshes (default)"),
        ("voxel", "Voxel", "Fast sight-line table against obstacle voxels, the paper's obstacle model"),
        ("paper", "Paper", "Per-pixel traversal of the paper (slow reference)")), default="embree")
    results: CollectionProperty(type=CamPlaceResult)
    coverage: FloatProperty(name="Coverage", description="Coverage c_rel of the last plan or evaluation",
                            subtype="FACTOR", default=0.0)
    result_kind: StringProperty(name="Result", description="'plan' or 'evaluation' (empty: none yet)")
    waypoints: CollectionProperty(type=CamPlaceWaypoint)


CLASSES = (CamPlaceResult, CamPlaceJointValue, CamPlaceWaypoint, CamPlaceFunction, CamPlaceSettings)


def register_extra() -> None:
    bpy.types.Scene.camplace = PointerProperty(type=CamPlaceSettings)


def unregister_extra() -> None:
    del bpy.types.Scene.camplace
