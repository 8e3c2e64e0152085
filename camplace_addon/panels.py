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
        for name in ("candidate_spacing", "max_cameras", "target_coverage", "visibility"):
            col.prop(s, name)


class CAMPLACE_PT_results(_Panel, bpy.types.Panel):
    bl_idname = "CAMPLACE_PT_results"
    bl_label = "Plan"
    bl_parent_id = "CAMPLACE_PT_main"

    def draw(self, context):
        layout = self.layout
        s = context.scene.camplace
        col = layout.column(align=True)
        col.operator("camplace.compute_importance", icon="LIGHTPROBE_VOLUME")
        col.operator("camplace.plan", icon="VIEW_CAMERA")
        col.operator("camplace.evaluate", icon="CHECKMARK")
        if s.result_kind:
            layout.label(text=f"{s.result_kind.capitalize()}: coverage {100 * s.coverage:.2f}%")
            for r in s.results:
                layout.label(text=f"{r.camera}: +{100 * r.gain:.2f}% → {100 * r.coverage:.2f}%")


CLASSES = (CAMPLACE_PT_main, CAMPLACE_PT_settings, CAMPLACE_PT_results)
