# SPDX-License-Identifier: GPL-3.0-or-later
"""Operators: thin — gather inputs (main thread), call the core (worker thread), write results.

A bad input is reported with ``self.report({'ERROR'}, <CellError's one-line message>)`` and the
scene is left as it was (results are written only after a successful run).
"""

from __future__ import annotations

import traceback

import bpy
from bpy.props import StringProperty
from mathutils import Vector

from . import compute, extract, scene_build
from ._core import core


def _cursor(context):
    return Vector(context.scene.cursor.location)


class _AddBox:
    bl_options = {"REGISTER", "UNDO"}
    role = ""
    label = ""
    half = (0.5, 0.5, 0.5)

    def execute(self, context):
        c = _cursor(context)
        h = Vector(self.half)
        obj = scene_build.box_object(context.scene, self.label, self.role, c - h, c + h)
        for o in context.selected_objects:
            o.select_set(False)
        obj.select_set(True)
        context.view_layer.objects.active = obj
        return {"FINISHED"}


class CAMPLACE_OT_add_workspace(_AddBox, bpy.types.Operator):
    """Add the workspace box: its world bounding box is the voxel grid"""
    bl_idname = "camplace.add_workspace"
    bl_label = "Add Workspace"
    role, label, half = "workspace", "Workspace", (1.0, 1.0, 1.0)


class CAMPLACE_OT_add_mount_volume(_AddBox, bpy.types.Operator):
    """Add a box where cameras may be mounted"""
    bl_idname = "camplace.add_mount_volume"
    bl_label = "Add Mount Volume"
    role, label, half = "mount", "Mount", (0.3, 0.05, 0.1)


class CAMPLACE_OT_add_worker_zone(_AddBox, bpy.types.Operator):
    """Add a box where the worker often stands"""
    bl_idname = "camplace.add_worker_zone"
    bl_label = "Add Worker Zone"
    role, label, half = "worker_zone", "Zone", (0.3, 0.3, 0.9)


class CAMPLACE_OT_add_access_plane(bpy.types.Operator):
    """Add an access plane (normal = local +Z) where the worker enters"""
    bl_idname = "camplace.add_access_plane"
    bl_label = "Add Access Plane"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        obj = scene_build.plane_object(context.scene, "Access", _cursor(context), (0.0, 1.0, 0.0), size=1.0)
        context.view_layer.objects.active = obj
        return {"FINISHED"}


class _Mark:
    bl_options = {"REGISTER", "UNDO"}
    role = ""

    @classmethod
    def poll(cls, context):
        return any(o.type == "MESH" for o in context.selected_objects)

    def execute(self, context):
        n = 0
        for obj in context.selected_objects:
            if obj.type == "MESH":
                obj["camplace_role"] = self.role
                n += 1
        self.report({"INFO"}, f"{n} object(s) marked as {self.role}")
        return {"FINISHED"}


class CAMPLACE_OT_mark_hazard(_Mark, bpy.types.Operator):
    """Mark the selected meshes as hazards (they move through the cycle)"""
    bl_idname = "camplace.mark_hazard"
    bl_label = "Mark Hazard"
    role = "hazard"


class CAMPLACE_OT_mark_static(_Mark, bpy.types.Operator):
    """Mark the selected meshes as static obstacles"""
    bl_idname = "camplace.mark_static"
    bl_label = "Mark Static"
    role = "static"


def _message(exc) -> str:
    CellError = core("errors").CellError
    if isinstance(exc, CellError):
        return str(exc)
    traceback.print_exception(type(exc), exc, exc.__traceback__)
    return f"internal error ({type(exc).__name__}: {exc}); see the console"


class _Threaded:
    """Extract on the main thread, compute in a worker thread (Esc cancels), write on the main thread.

    Every subclass defines ``work(cell, progress)`` (no bpy there) and ``write(context, cell, result)``.
    In background mode (no window) the same runs synchronously from ``execute``.
    """

    _job = None
    _timer = None
    _cell = None
    _frames = None

    def _extract(self, context):
        try:
            self._cell = extract.extract_workcell(context)
            self._frames = extract.cycle_frames(context.scene)[0]
            return True
        except Exception as exc:
            self.report({"ERROR"}, _message(exc))
            return False

    def _job_for(self):
        cell = self._cell
        return compute.Job(lambda progress: self.work(cell, progress))

    def _finish(self, context, job):
        if isinstance(job.error, core("errors").Cancelled):
            self.report({"WARNING"}, "CamPlace: cancelled; the scene is unchanged")
            return {"CANCELLED"}
        if job.error is not None:
            self.report({"ERROR"}, _message(job.error))
            return {"CANCELLED"}
        try:
            self.write(context, self._cell, job.result)
        except Exception as exc:
            self.report({"ERROR"}, _message(exc))
            return {"CANCELLED"}
        return {"FINISHED"}

    def execute(self, context):   # synchronous (background mode, scripts)
        if not self._extract(context):
            return {"CANCELLED"}
        return self._finish(context, self._job_for().start().join())

    def invoke(self, context, event):
        if bpy.app.background or context.window is None:
            return self.execute(context)
        if not self._extract(context):
            return {"CANCELLED"}
        self._job = self._job_for().start()
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.1, window=context.window)
        wm.progress_begin(0, 100)
        wm.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def _stop_ui(self, context):
        wm = context.window_manager
        if self._timer is not None:
            wm.event_timer_remove(self._timer)
            self._timer = None
        wm.progress_end()
        if context.area is not None:
            context.area.header_text_set(None)

    def modal(self, context, event):
        job = self._job
        if event.type == "ESC":
            job.cancel()
            return {"RUNNING_MODAL"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        if not job.done:
            context.window_manager.progress_update(int(100 * job.fraction))
            if context.area is not None:
                context.area.header_text_set(f"CamPlace: {job.stage} {100 * job.fraction:.0f}%  (Esc: cancel)")
            return {"RUNNING_MODAL"}
        self._stop_ui(context)
        return self._finish(context, job)

    def cancel(self, context):
        if self._job is not None:
            self._job.cancel()
            self._job.join()
        self._stop_ui(context)


class CAMPLACE_OT_plan(_Threaded, bpy.types.Operator):
    """Plan cameras for the scene's cycle (Esc cancels); results go to the "CamPlace Results" collection"""
    bl_idname = "camplace.plan"
    bl_label = "Plan Cameras"
    bl_options = {"REGISTER"}

    def work(self, cell, progress):
        return compute.run_plan(cell, progress)

    def write(self, context, cell, result):
        _, _, plan = result
        scene_build.write_plan(context.scene, cell, plan)
        self.report({"INFO"}, f"CamPlace: {len(plan.cameras)} camera(s), coverage {100 * plan.coverage:.2f}% "
                              f"(stop: {plan.stop_reason})")


class CAMPLACE_OT_compute_importance(_Threaded, bpy.types.Operator):
    """Compute the importance voxel map and show it: one object per cycle step, visible during its frames"""
    bl_idname = "camplace.compute_importance"
    bl_label = "Compute Importance"
    bl_options = {"REGISTER"}

    def work(self, cell, progress):
        prepared = compute.prepared_for(cell, progress)
        return core("planner").importance_for(prepared)

    def write(self, context, cell, imp):
        objs = scene_build.write_importance(context.scene, cell, imp, self._frames)
        voxels = int((imp.importance > 0).sum())
        self.report({"INFO"}, f"CamPlace: importance over {len(objs)} steps ({voxels} voxel-steps > 0)")


def _camera_poses(objs):
    camera = core("camera")
    poses, names = [], []
    for obj in objs:
        loc, rot, _ = obj.matrix_world.decompose()
        poses.append(camera.pose_from_quaternion(tuple(loc), tuple(rot)))
        names.append(obj.name)
    return poses, names


class CAMPLACE_OT_evaluate(bpy.types.Operator):
    """Coverage of the selected camera objects"""
    bl_idname = "camplace.evaluate"
    bl_label = "Evaluate Selected Cameras"
    bl_options = {"REGISTER"}

    @classmethod
    def poll(cls, context):
        return any(o.type == "CAMERA" for o in context.selected_objects)

    def execute(self, context):
        cams = sorted((o for o in context.selected_objects if o.type == "CAMERA"), key=lambda o: o.name)
        try:
            cell = extract.extract_workcell(context)
            poses, names = _camera_poses(cams)
            _, result = compute.run_evaluate(cell, poses, names)
        except Exception as exc:
            self.report({"ERROR"}, _message(exc))
            return {"CANCELLED"}
        scene_build.write_results(context.scene, result, names, "evaluation")
        self.report({"INFO"}, f"CamPlace: {len(cams)} camera(s) cover {100 * result.coverage:.2f}%")
        return {"FINISHED"}


class CAMPLACE_OT_import_cell(bpy.types.Operator):
    """Create the objects of a CamPlace cell.toml in this scene and copy its settings"""
    bl_idname = "camplace.import_cell"
    bl_label = "Import Cell (.toml)"
    bl_options = {"REGISTER", "UNDO"}

    filepath: StringProperty(subtype="FILE_PATH")
    filter_glob: StringProperty(default="*.toml", options={"HIDDEN"})

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def execute(self, context):
        try:
            cell = scene_build.import_cell(context, self.filepath)
        except Exception as exc:
            self.report({"ERROR"}, _message(exc))
            return {"CANCELLED"}
        self.report({"INFO"}, f"CamPlace: imported {cell.name} ({len(cell.hazards)} hazard bodies, {cell.steps} steps)")
        return {"FINISHED"}


class CAMPLACE_OT_function_add(bpy.types.Operator):
    """Add a further classification function (eq. 4) from the core's registry"""
    bl_idname = "camplace.function_add"
    bl_label = "Add Classification Function"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        context.scene.camplace.functions.add()
        return {"FINISHED"}


class CAMPLACE_OT_function_remove(bpy.types.Operator):
    """Remove a further classification function"""
    bl_idname = "camplace.function_remove"
    bl_label = "Remove Classification Function"
    bl_options = {"REGISTER", "UNDO"}
    index: bpy.props.IntProperty()

    def execute(self, context):
        functions = context.scene.camplace.functions
        if not 0 <= self.index < len(functions):
            self.report({"ERROR"}, f"no classification function #{self.index + 1}")
            return {"CANCELLED"}
        functions.remove(self.index)
        return {"FINISHED"}


CLASSES = (CAMPLACE_OT_function_add, CAMPLACE_OT_function_remove, CAMPLACE_OT_add_workspace, CAMPLACE_OT_add_mount_volume, CAMPLACE_OT_add_access_plane,
           CAMPLACE_OT_add_worker_zone, CAMPLACE_OT_mark_hazard, CAMPLACE_OT_mark_static, CAMPLACE_OT_plan,
           CAMPLACE_OT_compute_importance,
           CAMPLACE_OT_evaluate, CAMPLACE_OT_import_cell)
