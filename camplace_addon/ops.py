# SPDX-License-Identifier: GPL-3.0-or-later
"""Operators: thin — gather inputs (main thread), call the pipeline (worker thread), write results.

A bad input is reported with ``self.report({'ERROR'}, <CellError's one-line message>)`` and the
scene is left as it was: results are written only after a successful run, on the main thread.
Operators that change the scene are one undo step (``'UNDO'``; a modal one pushes it when it
finishes, so a cancelled run leaves no step).
"""

from __future__ import annotations

import functools
import traceback

import bpy
from bpy.props import StringProperty
from bpy_extras.io_utils import ImportHelper
from mathutils import Vector

from ..core.camera import pose_from_quaternion
from ..core.errors import Cancelled, CellError
from . import compute, extract, scene_build
from .props import set_role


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
    role, label, half = "WORKSPACE", "Workspace", (1.0, 1.0, 1.0)


class CAMPLACE_OT_add_mount_volume(_AddBox, bpy.types.Operator):
    """Add a box where cameras may be mounted"""
    bl_idname = "camplace.add_mount_volume"
    bl_label = "Add Mount Volume"
    role, label, half = "MOUNT_VOLUME", "Mount", (0.3, 0.05, 0.1)


class CAMPLACE_OT_add_worker_zone(_AddBox, bpy.types.Operator):
    """Add a box where the worker often stands"""
    bl_idname = "camplace.add_worker_zone"
    bl_label = "Add Worker Zone"
    role, label, half = "WORKER_ZONE", "Zone", (0.3, 0.3, 0.9)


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
                set_role(obj, self.role)
                n += 1
        self.report({"INFO"}, f"{n} object(s) marked as {self.role.lower()}")
        return {"FINISHED"}


class CAMPLACE_OT_mark_hazard(_Mark, bpy.types.Operator):
    """Mark the selected meshes as hazards (they move through the cycle)"""
    bl_idname = "camplace.mark_hazard"
    bl_label = "Mark Hazard"
    role = "HAZARD"


class CAMPLACE_OT_mark_static(_Mark, bpy.types.Operator):
    """Mark the selected meshes as static obstacles"""
    bl_idname = "camplace.mark_static"
    bl_label = "Mark Static"
    role = "STATIC"


def _message(exc) -> str:
    if isinstance(exc, CellError):
        return str(exc)
    traceback.print_exception(type(exc), exc, exc.__traceback__)
    return f"internal error ({type(exc).__name__}: {exc}); see the console"


class _Threaded:
    """Gather inputs on the main thread, compute in a worker thread (Esc cancels), write on the main thread.

    Every subclass defines ``bind(context)`` — main thread: reads the scene and returns
    ``fn(progress)`` with the computation and all its inputs bound (no ``self``, no bpy: the worker
    thread never touches the operator or Blender's data) — and ``write(context, result)`` (main
    thread, after a successful run). ``invoke`` runs it modal with a progress bar and header text;
    ``execute`` runs it synchronously (background mode, scripts, redo), or modal when ``invoke``
    handed over to a file browser first (``self._modal_after_browser``).
    """

    _job = None
    _timer = None
    _modal_after_browser = False

    def _bound_job(self, context):
        try:
            return compute.Job(self.bind(context))
        except Exception as exc:
            self.report({"ERROR"}, _message(exc))
            return None

    def _finish(self, context, job):
        if isinstance(job.error, Cancelled):
            self.report({"WARNING"}, "CamPlace: cancelled; the scene is unchanged")
            return {"CANCELLED"}
        if job.error is not None:
            self.report({"ERROR"}, _message(job.error))
            return {"CANCELLED"}
        try:
            self.write(context, job.result)
        except Exception as exc:
            self.report({"ERROR"}, _message(exc))
            return {"CANCELLED"}
        return {"FINISHED"}

    def _can_run_modal(self, context):
        return not bpy.app.background and context.window is not None

    def execute(self, context):
        job = self._bound_job(context)
        if job is None:
            return {"CANCELLED"}
        if self._modal_after_browser and self._can_run_modal(context):
            return self._start_modal(context, job)
        return self._finish(context, job.start().join())

    def invoke(self, context, event):
        if not self._can_run_modal(context):
            return self.execute(context)
        job = self._bound_job(context)
        if job is None:
            return {"CANCELLED"}
        return self._start_modal(context, job)

    def _start_modal(self, context, job):
        self._job = job.start()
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
        if context.workspace is not None:
            context.workspace.status_text_set(None)

    def modal(self, context, event):
        job = self._job
        if event.type == "ESC":
            job.cancel()
            return {"RUNNING_MODAL"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        if not job.done:
            text = f"CamPlace: {job.stage} {100 * job.fraction:.0f}%  (Esc: cancel)"
            if job.cancelled:
                text = "CamPlace: cancelling…"
            context.window_manager.progress_update(int(100 * job.fraction))
            if context.workspace is not None:
                context.workspace.status_text_set(text)
            if context.area is not None:
                context.area.header_text_set(text)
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
    bl_options = {"REGISTER", "UNDO"}

    def bind(self, context):
        cell = extract.extract_workcell(context)
        return functools.partial(compute.plan, cell, context.scene.camplace.optimizer)

    def write(self, context, run):
        plan = run.plan
        scene_build.write_plan(context.scene, run.cell, plan)   # CellError (nothing changed) without cameras
        self.report({"INFO"}, f"CamPlace: {len(plan.cameras)} camera(s), coverage {100 * plan.coverage:.2f}% "
                              f"(stop: {plan.stop_reason})")


class CAMPLACE_OT_compute_importance(_Threaded, bpy.types.Operator):
    """Compute the importance voxel map and show it: one object per cycle step, visible during its frames"""
    bl_idname = "camplace.compute_importance"
    bl_label = "Compute Importance"
    bl_options = {"REGISTER", "UNDO"}

    def bind(self, context):
        cell = extract.extract_workcell(context)
        frames = extract.cycle_frames(context.scene)[0]
        return functools.partial(_importance_job, cell, frames)

    def write(self, context, result):
        cell, imp, frames = result
        scene_build.write_importance(context.scene, cell, imp, frames)   # one object for the cycle
        voxels = int((imp.importance > 0).sum())
        self.report({"INFO"}, f"CamPlace: importance over {imp.importance.shape[0]} steps ({voxels} voxel-steps > 0)")


def _importance_job(cell, frames, progress):
    return cell, compute.importance(cell, progress), frames


def camera_poses(objs):
    """(poses, names) of camera objects from their world location and rotation."""
    poses, names = [], []
    for obj in objs:
        loc, rot, _ = obj.matrix_world.decompose()
        poses.append(pose_from_quaternion(tuple(loc), tuple(rot)))
        names.append(obj.name)
    return poses, names


class CAMPLACE_OT_evaluate(_Threaded, bpy.types.Operator):
    """Coverage of the selected camera objects (Esc cancels); the results list is updated"""
    bl_idname = "camplace.evaluate"
    bl_label = "Evaluate Selected Cameras"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return any(o.type == "CAMERA" for o in context.selected_objects)

    def bind(self, context):
        cams = sorted((o for o in context.selected_objects if o.type == "CAMERA"), key=lambda o: o.name)
        cell = extract.extract_workcell(context)
        poses, names = camera_poses(cams)
        return functools.partial(compute.evaluate, cell, poses, names)

    def write(self, context, run):
        names = [c.name for c in run.plan.cameras]
        scene_build.write_results(context.scene, run.plan, names, "evaluation")
        self.report({"INFO"}, f"CamPlace: {len(names)} camera(s) cover {100 * run.plan.coverage:.2f}%")


class CAMPLACE_OT_import_cell(bpy.types.Operator, ImportHelper):
    """Create the objects of a CamPlace cell.toml in this scene and copy its settings"""
    bl_idname = "camplace.import_cell"
    bl_label = "Import Cell (.toml)"
    bl_options = {"REGISTER", "UNDO"}

    filename_ext = ".toml"
    filter_glob: StringProperty(default="*.toml", options={"HIDDEN"})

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
