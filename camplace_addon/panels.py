# SPDX-License-Identifier: GPL-3.0-or-later
"""User interface: the "CamPlace" tab of the 3D View sidebar (N panel)."""

import bpy


class _Panel:
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "CamPlace"


class CAMPLACE_PT_main(_Panel, bpy.types.Panel):
    bl_idname = "CAMPLACE_PT_main"
    bl_label = "CamPlace"

    def draw(self, context: bpy.types.Context) -> None:
        layout = self.layout
        col = layout.column(align=True)
        col.operator("camplace.import_cell", icon="IMPORT")
        col.separator()
        col.operator("camplace.add_workspace", icon="MESH_CUBE")
        col.operator("camplace.add_mount_volume", icon="CUBE")
        col.operator("camplace.add_access_plane", icon="MESH_PLANE")
        col.operator("camplace.add_worker_zone", icon="USER")
        row = col.row(align=True)
        row.operator("camplace.mark_hazard")
        row.operator("camplace.mark_static")
        obj = context.active_object
        if obj is not None:
            box = layout.box()
            box.label(text=obj.name, icon="OBJECT_DATA")
            box.prop(obj.camplace, "role", text="Role")
            if obj.camplace.role == "MOUNT_VOLUME":
                box.prop(obj.camplace, "spacing")
            elif obj.camplace.role in ("ACCESS_PLANE", "WORKER_ZONE"):
                box.prop(obj.camplace, "l_max")


class CAMPLACE_PT_settings(_Panel, bpy.types.Panel):
    bl_idname = "CAMPLACE_PT_settings"
    bl_label = "Settings"
    bl_parent_id = "CAMPLACE_PT_main"

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        s = context.scene.camplace
        col = layout.column()
        for name in ("voxel_size", "steps", "l_d", "l_v", "w_d", "w_v", "access_l_max", "camera_preset"):
            col.prop(s, name)
        if s.camera_preset == "custom":
            for name in ("hfov", "vfov", "width", "height", "near", "far"):
                col.prop(s, name)
        for name in ("candidate_spacing", "max_cameras", "target_coverage", "visibility", "memory_limit_gb", "threads"):
            col.prop(s, name)
        box = layout.box()
        box.label(text="Further classification functions")
        for i, f in enumerate(s.functions):
            row = box.row(align=True)
            row.prop(f, "name", text="")
            row.prop(f, "weight", text="w")
            row.prop(f, "params", text="")
            row.operator("camplace.function_remove", text="", icon="X").index = i
        box.operator("camplace.function_add", icon="ADD")


class CAMPLACE_PT_results(_Panel, bpy.types.Panel):
    bl_idname = "CAMPLACE_PT_results"
    bl_label = "Plan"
    bl_parent_id = "CAMPLACE_PT_main"

    def draw(self, context):
        layout = self.layout
        s = context.scene.camplace
        layout.prop(s, "optimizer")
        col = layout.column(align=True)
        col.operator("camplace.compute_importance", icon="LIGHTPROBE_VOLUME")
        col.operator("camplace.plan", icon="VIEW_CAMERA")
        col.operator("camplace.evaluate", icon="CHECKMARK")
        if s.result_kind:
            layout.label(text=f"{s.result_kind.capitalize()}: coverage {100 * s.coverage:.2f}%")
            for r in s.results:
                layout.label(text=f"{r.camera}: +{100 * r.gain:.2f}% → {100 * r.coverage:.2f}%")


class CAMPLACE_PT_robot(_Panel, bpy.types.Panel):
    bl_idname = "CAMPLACE_PT_robot"
    bl_label = "Robot"
    bl_parent_id = "CAMPLACE_PT_main"

    def draw(self, context):
        from . import robot
        layout = self.layout
        layout.operator("camplace.import_urdf", icon="IMPORT")
        root = robot.active_root(context)
        if root is None:
            layout.label(text="No CamPlace robot in the scene")
            return
        layout.label(text=root.name, icon="ARMATURE_DATA")
        col = layout.column(align=True)
        for name in root.get("camplace_joints", []):
            col.prop(root, f'["{name}"]', text=f"{name} (°)")
        col = layout.column(align=True)
        col.operator("camplace.apply_joints", icon="POSE_HLT")
        col.operator("camplace.add_waypoint", icon="KEYFRAME")
        col.operator("camplace.animate_cycle", icon="PLAY")
        for w in sorted((w for w in context.scene.camplace.waypoints if w.robot == root.name), key=lambda w: w.frame):
            values = ", ".join(f"{j.value:.1f}" for j in w.joints)
            layout.label(text=f"frame {w.frame}: {values}")


class CAMPLACE_PT_images(_Panel, bpy.types.Panel):
    bl_idname = "CAMPLACE_PT_images"
    bl_label = "Images"
    bl_parent_id = "CAMPLACE_PT_main"

    def draw(self, context):
        col = self.layout.column(align=True)
        col.operator("camplace.render", text="Render Importance", icon="RENDER_STILL").view = "importance"
        col.operator("camplace.render", text="Render Coverage", icon="RENDER_STILL").view = "coverage"


CLASSES = (CAMPLACE_PT_main, CAMPLACE_PT_settings, CAMPLACE_PT_results, CAMPLACE_PT_robot, CAMPLACE_PT_images)
