# SPDX-License-Identifier: Apache-2.0
"""What the add-on remembers: per machine (preferences) and per scene (the panel's settings)."""

import bpy

from .runner import BACKENDS, CORRESPONDENCE_MODES, FACINGS

ADDON_ID = __package__

CORRESPONDENCE_ITEMS = [
    ("auto", "Auto", "Vertex order when both meshes share a topology, else the network"),
    ("index", "Vertex order", "Same vertex count and triangles: vertex order is the match"),
    ("learned", "Learned", "Match any two meshes with the correspondence network"),
    ("best", "Best fit", "Network or learned match, whichever lies closer to the pose mesh"),
    ("none", "Network", "Always the pose-transfer network"),
]
FACING_ITEMS = [
    ("auto", "Auto", "Read each body's facing from its shape, or try the quarter turns"),
    ("+z", "+Z (glTF front)", "Bodies face glTF's +Z, which is Blender's -Y"),
    ("-z", "-Z", "Bodies face glTF's -Z (Blender's +Y)"),
    ("+x", "+X", "Bodies face +X"),
    ("-x", "-X", "Bodies face -X"),
]
BACKEND_ITEMS = [
    ("auto", "Auto", "A real GPU when there is one, else the native CPU engine"),
    ("gpu", "GPU", "wgpu on the best adapter"),
    ("cpu", "CPU", "The native CPU engine"),
    ("reference", "Reference", "The f64 reference (slow; for checking)"),
]
# The menus above must offer exactly what runner.py passes on to npt.
assert [i[0] for i in CORRESPONDENCE_ITEMS] == list(CORRESPONDENCE_MODES)
assert [i[0] for i in FACING_ITEMS] == list(FACINGS)
assert [i[0] for i in BACKEND_ITEMS] == list(BACKENDS)


class NptPreferences(bpy.types.AddonPreferences):
    bl_idname = ADDON_ID

    executable: bpy.props.StringProperty(
        name="npt executable",
        description="Path of the npt program; empty: npt on PATH",
        subtype="FILE_PATH",
    )
    weights: bpy.props.StringProperty(
        name="Weights",
        description="Pose-transfer model (.safetensors); empty: the model built into npt",
        subtype="FILE_PATH",
    )
    backend: bpy.props.EnumProperty(name="Backend", items=BACKEND_ITEMS, default="auto")
    extra_args: bpy.props.StringProperty(
        name="Extra arguments",
        description="More npt transfer options, as on a command line (e.g. --no-refine --up z)",
    )
    keep_files: bpy.props.BoolProperty(
        name="Keep exchange files",
        description="Leave the exported glTF files and npt's result in the temporary folder "
        "(its path is printed to the console), to look into a failed transfer",
    )

    def draw(self, context):
        layout = self.layout
        layout.prop(self, "executable")
        layout.operator("npt.check_executable", icon="CHECKMARK")
        layout.prop(self, "weights")
        layout.prop(self, "backend")
        layout.prop(self, "extra_args")
        layout.prop(self, "keep_files")


def preferences(context):
    """The add-on's preferences, or None when it was registered without being enabled as an
    add-on (a script calling register() directly): the defaults then apply."""
    addon = context.preferences.addons.get(ADDON_ID)
    return addon.preferences if addon is not None else None


def _pose_candidate(self, obj):
    return obj.type in {"MESH", "ARMATURE"}


class NptSettings(bpy.types.PropertyGroup):
    pose_object: bpy.props.PointerProperty(
        name="Pose",
        description="An armature (its action is the motion) or a mesh (its shape as shown is "
        "the pose)",
        type=bpy.types.Object,
        poll=_pose_candidate,
    )
    action: bpy.props.PointerProperty(
        name="Action",
        description="The armature's motion to transfer; empty: its current action",
        type=bpy.types.Action,
    )
    scene_range: bpy.props.BoolProperty(
        name="Scene frame range",
        description="Only the frames of the action inside the scene's start and end frames",
        default=False,
    )
    correspondence: bpy.props.EnumProperty(
        name="Correspondence", items=CORRESPONDENCE_ITEMS, default="auto"
    )
    facing: bpy.props.EnumProperty(name="Facing", items=FACING_ITEMS, default="auto")
    last_report: bpy.props.StringProperty(name="Last result", options={"SKIP_SAVE"})


CLASSES = (NptPreferences, NptSettings)


def register():
    for c in CLASSES:
        bpy.utils.register_class(c)
    bpy.types.Scene.npt = bpy.props.PointerProperty(type=NptSettings)


def unregister():
    del bpy.types.Scene.npt
    for c in reversed(CLASSES):
        bpy.utils.unregister_class(c)
