# SPDX-License-Identifier: Apache-2.0
"""The sidebar panel (View3D > Sidebar > npt)."""

import bpy

from . import exchange, operators


class NPT_PT_pose_transfer(bpy.types.Panel):
    bl_label = "Pose Transfer"
    bl_idname = "NPT_PT_pose_transfer"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "npt"

    def draw(self, context):
        layout = self.layout
        settings = context.scene.npt
        obj = context.active_object

        box = layout.box()
        if obj is not None and obj.type == "MESH":
            box.label(text=f"Identity: {obj.name}", icon="MESH_DATA")
        else:
            box.label(text="Identity: make a mesh active", icon="ERROR")

        layout.prop(settings, "pose_object")
        pose = settings.pose_object
        if pose is not None and pose.type == "ARMATURE":
            layout.prop(settings, "action")
            action = settings.action or (pose.animation_data and pose.animation_data.action)
            if action is not None and settings.action is None:
                # The armature's own action, used while the field above is empty.
                layout.label(text=action.name, icon="ACTION")
            if action is not None:
                try:
                    start, end = exchange.action_frames(action, context.scene, settings.scene_range)
                    layout.label(text=f"Frames {start}-{end} ({end - start + 1})", icon="TIME")
                except exchange.NptError as e:
                    layout.label(text=str(e), icon="ERROR")
            else:
                layout.label(text="The armature has no action", icon="ERROR")
            layout.prop(settings, "scene_range")
        elif pose is not None:
            layout.label(text="Static pose: one shape key", icon="SHAPEKEY_DATA")

        # Labels above the menus: "Correspondence" does not fit beside one in the sidebar.
        col = layout.column(align=True)
        col.label(text="Correspondence:")
        col.prop(settings, "correspondence", text="")
        col = layout.column(align=True)
        col.label(text="Facing:")
        col.prop(settings, "facing", text="")

        running = operators._running
        row = layout.row()
        row.scale_y = 1.4
        row.operator("npt.transfer_pose", icon="ARMATURE_DATA")
        if running is not None and running.proc is not None:
            # The sidebar is narrow: the line without the status bar's "npt: ".
            layout.label(text=running.proc.status_text().removeprefix("npt: "), icon="SORTTIME")
        elif settings.last_report:
            layout.label(text=settings.last_report, icon="INFO")


CLASSES = (NPT_PT_pose_transfer,)


def register():
    for c in CLASSES:
        bpy.utils.register_class(c)


def unregister():
    for c in reversed(CLASSES):
        bpy.utils.unregister_class(c)
