# SPDX-License-Identifier: Apache-2.0
"""Blender's side of a transfer: glTF files out through Blender's own exporter, and npt's result
back in as shape keys on a copy of the identity object."""

from __future__ import annotations

import os
from contextlib import contextmanager
from dataclasses import dataclass

import bpy
import numpy as np
from mathutils import kdtree

from . import gltf_read
from .runner import NptError

# Settings every export shares: only geometry travels. npt recomputes normals and the add-on
# keeps the identity's own materials and UVs on its copy, so leaving normals, UVs and
# materials out of the files also keeps Blender from splitting vertices at seams.
EXPORT_COMMON = dict(
    export_format="GLB",
    use_selection=True,
    export_yup=True,
    export_materials="NONE",
    export_texcoords=False,
    export_normals=False,
    export_colors=False,
    export_cameras=False,
    export_lights=False,
    export_extras=False,
    export_morph=False,
)

# The name asked of the exporter for the one animation it writes with NLA grouping off.
ANIMATION_NAME = "npt_pose"
SHAPE_KEY_PREFIX = "npt_"
STATIC_SHAPE_KEY = "npt_pose"


def check_gltf_exporter() -> None:
    """Blender's glTF add-on must be enabled (it is by default, but can be switched off)."""
    if not hasattr(bpy.ops.export_scene, "gltf"):
        raise NptError(
            "Blender's glTF 2.0 add-on is not enabled: enable 'Import-Export: glTF 2.0 format' "
            "in Edit > Preferences > Add-ons"
        )


@contextmanager
def only_selected(context, objects):
    """Select exactly `objects` for an export, and give the user's selection back afterwards."""
    layer = context.view_layer
    before = [o for o in layer.objects if o.select_get()]
    active = layer.objects.active
    try:
        for o in before:
            o.select_set(False)
        for o in objects:
            if not o.visible_get():
                raise NptError(f"{o.name} is hidden: the glTF exporter only writes visible objects")
            o.select_set(True)
        layer.objects.active = objects[0]
        yield
    finally:
        for o in layer.objects:
            o.select_set(False)
        for o in before:
            if o.name in layer.objects:
                o.select_set(True)
        layer.objects.active = active


def _export(path: str, **settings) -> None:
    # Exporter options come and go between Blender versions (an unknown one is an error), so
    # only those this Blender's exporter has are passed.
    known = bpy.ops.export_scene.gltf.get_rna_type().properties.keys()
    options = {k: v for k, v in {**EXPORT_COMMON, **settings}.items() if k in known}
    # The exporter reports its own failures as exceptions; keep Blender's message for the user.
    try:
        result = bpy.ops.export_scene.gltf(filepath=path, **options)
    except RuntimeError as e:
        raise NptError(f"Blender's glTF exporter failed: {e}") from e
    if "FINISHED" not in result or not os.path.isfile(path):
        raise NptError(f"Blender's glTF exporter wrote nothing to {path}")


def export_identity(context, identity, path: str) -> None:
    """The identity as it is stored (no modifiers, no shape keys): the vertices its copy keeps."""
    with only_selected(context, [identity]):
        _export(path, export_animations=False, export_skins=False, export_apply=False)


def skinned_meshes(context, armature) -> list:
    """Visible mesh objects an armature deforms (through an Armature modifier)."""
    return [
        o
        for o in context.view_layer.objects
        if o.type == "MESH"
        and o.visible_get()
        and any(m.type == "ARMATURE" and m.object == armature for m in o.modifiers)
    ]


@dataclass
class PoseExport:
    """What npt is to sample from the exported animation: one result per Blender frame."""

    first_frame: int
    frames: int
    fps: int
    # The glTF animation, by name or index, and the stretch to sample, in seconds.
    animation: str
    start_s: float
    end_s: float


def action_frames(action, scene, scene_range: bool) -> tuple[int, int]:
    """The first and last frame of an action, clipped to the scene's range when asked."""
    start, end = (int(round(f)) for f in action.frame_range)
    if scene_range:
        start, end = max(start, scene.frame_start), min(end, scene.frame_end)
        if end < start:
            raise NptError(
                f"action {action.name} ({action.frame_range[0]:g}-{action.frame_range[1]:g}) "
                f"lies outside the scene's range {scene.frame_start}-{scene.frame_end}"
            )
    return start, end


def _exported_animation(path: str, action_name: str) -> tuple[str, float, float]:
    """The animation Blender's exporter wrote for the action, and the times its keys span."""
    g = gltf_read.Glb(path)
    anims = g.doc.get("animations", [])
    names = [a.get("name", "") for a in anims]
    # npt takes an animation by name or by index.
    for wanted in (ANIMATION_NAME, action_name):
        if wanted in names:
            index, key = names.index(wanted), wanted
            break
    else:
        if len(anims) != 1:
            raise NptError(
                f"Blender's exporter wrote {len(anims)} animations ({', '.join(names) or 'none'}), "
                f"none of them named {ANIMATION_NAME} or {action_name}"
            )
        index, key = 0, "0"
    times = np.concatenate([g.accessor(s["input"])[:, 0] for s in anims[index]["samplers"]])
    return key, float(times.min()), float(times.max())


def export_armature_pose(context, armature, action, path: str, scene_range: bool) -> PoseExport:
    """The armature, the meshes it deforms and one action, as one skinned, animated glTF."""
    meshes = skinned_meshes(context, armature)
    if not meshes:
        raise NptError(
            f"armature {armature.name} deforms no visible mesh (an Armature modifier pointing at "
            "it): npt needs the skinned body to read the pose from"
        )
    scene = context.scene
    start, end = action_frames(action, scene, scene_range)
    had_data = armature.animation_data is not None
    anim = armature.animation_data_create()
    previous = anim.action
    try:
        # The exporter writes the armature's active action; lend it the chosen one.
        anim.action = action
        with only_selected(context, [armature] + meshes):
            _export(
                path,
                export_animations=True,
                export_skins=True,
                # npt reads every JOINTS_n/WEIGHTS_n set; four influences would bend the pose.
                export_all_influences=True,
                export_apply=False,
                # The whole action is written; npt's --start/--end pick the frames. (Blender 3.4
                # ignores this option; later exporters clip to the scene's range with it on.)
                export_frame_range=False,
                export_force_sampling=True,
                export_nla_strips=False,
                export_nla_strips_merged_animation_name=ANIMATION_NAME,
                export_anim_single_armature=False,
                export_optimize_animation_size=False,
                export_current_frame=False,
                export_def_bones=False,
            )
    finally:
        anim.action = previous
        if not had_data:
            armature.animation_data_clear()
    # The exporter writes frame f at f / fps seconds (scene.render.fps, without fps_base), so
    # npt sampling at that rate from start / fps gives one result per Blender frame.
    fps = scene.render.fps
    animation, t0, t1 = _exported_animation(path, action.name)
    start_s, end_s = start / fps, end / fps
    slack = 0.25 / fps
    if start_s < t0 - slack or end_s > t1 + slack:
        raise NptError(
            f"Blender's exporter wrote frames {t0 * fps:.0f}-{t1 * fps:.0f} of {action.name}, "
            f"not the frames {start}-{end} to transfer"
        )
    return PoseExport(
        first_frame=start,
        frames=end - start + 1,
        fps=fps,
        animation=animation,
        start_s=max(start_s, t0),
        end_s=min(end_s, t1),
    )


def export_mesh_pose(context, pose, path: str) -> None:
    """A mesh as it shows in the viewport (modifiers, an armature's current pose included)."""
    with only_selected(context, [pose]):
        _export(path, export_animations=False, export_skins=False, export_apply=True)


def _blender_to_gltf(co: np.ndarray) -> np.ndarray:
    """Blender's Z-up axes to glTF's Y-up ones, as the exporter converts them."""
    return np.stack([co[:, 0], co[:, 2], -co[:, 1]], axis=1)


def _gltf_to_blender(co: np.ndarray) -> np.ndarray:
    return np.stack([co[:, 0], -co[:, 2], co[:, 1]], axis=1)


def _vertices(mesh) -> np.ndarray:
    co = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    mesh.vertices.foreach_get("co", co)
    return co.reshape(-1, 3)


def match_vertices(mesh, exported_path: str) -> tuple[np.ndarray, np.ndarray]:
    """For each Blender vertex, the row of the exported identity (npt's order) it became.

    The exporter reorders and, at material borders, duplicates vertices; each copy sits at its
    vertex's position, and npt gives coincident vertices one result (it welds them), so the
    nearest exported vertex is the right one. Returns (rows, used): vertices in no face are not
    exported and keep their rest position (`used` is False for them).
    """
    exported = gltf_read.Glb(exported_path).positions()
    local = _blender_to_gltf(_vertices(mesh))
    used = np.zeros(len(local), dtype=bool)
    loops = np.empty(len(mesh.loops), dtype=np.int32)
    mesh.loops.foreach_get("vertex_index", loops)
    used[loops] = True
    tree = kdtree.KDTree(len(exported))
    for i, p in enumerate(exported):
        tree.insert(p, i)
    tree.balance()
    rows = np.zeros(len(local), dtype=np.int64)
    size = float(np.ptp(local, axis=0).max()) if len(local) else 1.0
    tolerance = 1e-5 * max(size, 1e-3)
    worst = 0.0
    for i in np.flatnonzero(used):
        _, j, d = tree.find(local[i])
        rows[i] = j
        worst = max(worst, d)
    if worst > tolerance:
        raise NptError(
            f"Blender's exporter wrote other positions than {mesh.name} stores (off by "
            f"{worst:.3g}), so npt's result cannot be put back on its vertices"
        )
    return rows, used


def _to_local(world_gltf: np.ndarray, obj) -> np.ndarray:
    world = _gltf_to_blender(world_gltf)
    m = np.array(obj.matrix_world.inverted(), dtype=np.float64)
    return (world @ m[:3, :3].T + m[:3, 3]).astype(np.float32)


def make_copy(context, identity, suffix: str = "_npt"):
    """A copy of the identity (its materials, UVs and modifiers) that no armature moves."""
    copy = identity.copy()
    copy.data = identity.data.copy()
    copy.name = identity.name + suffix
    collections = list(identity.users_collection) or [context.scene.collection]
    for c in collections:
        c.objects.link(copy)
    world = identity.matrix_world.copy()
    copy.parent = None
    copy.matrix_world = world
    # The motion is in the shape keys now: an Armature modifier would move the body twice.
    for m in [m for m in copy.modifiers if m.type == "ARMATURE"]:
        copy.modifiers.remove(m)
    return copy


def _set_shape(key_block, rest: np.ndarray, posed: np.ndarray, used: np.ndarray) -> None:
    co = np.where(used[:, None], posed, rest).astype(np.float32)
    key_block.data.foreach_set("co", co.ravel())


def build_result(context, identity, identity_glb: str, result_glb: str, pose: PoseExport | None):
    """The copy of the identity with npt's result as shape keys; the new object.

    An animation gives one shape key per frame (`npt_0012` for frame 12), each keyed to 1 on its
    frame and 0 on the frames beside it, with constant interpolation, so one shows at a time. A
    single pose gives one shape key, `npt_pose`, at value 1, over the identity's rest shape (the
    Basis): the copy shows the pose, and the slider blends back to the rest shape.
    """
    rows, used = match_vertices(identity.data, identity_glb)
    try:
        base, frames, _ = gltf_read.read_result(result_glb)
    except gltf_read.GltfError as e:
        raise NptError(f"cannot read npt's result: {e}") from e
    exported_count = len(gltf_read.Glb(identity_glb).positions())
    if len(base) != exported_count:
        raise NptError(
            f"npt's result has {len(base)} vertices, the identity it was given {exported_count}"
        )
    if pose is not None and not frames:
        raise NptError("npt returned a single pose for an animation: its result has no frames")
    if pose is None and frames:
        raise NptError(f"npt returned {len(frames)} frames for a single pose mesh")
    if pose is not None and len(frames) != pose.frames:
        raise NptError(
            f"npt returned {len(frames)} frames, the action has {pose.frames} "
            f"(frames {pose.first_frame}-{pose.first_frame + pose.frames - 1} at {pose.fps} fps)"
        )

    copy = make_copy(context, identity)
    rest = _vertices(copy.data)
    if copy.data.shape_keys is None:
        copy.shape_key_add(name="Basis", from_mix=False)
    if pose is None:
        kb = copy.shape_key_add(name=STATIC_SHAPE_KEY, from_mix=False)
        _set_shape(kb, rest, _to_local(base, copy)[rows], used)
        kb.value = 1.0
        return copy

    key = copy.data.shape_keys
    names = []
    for k, frame in enumerate(frames):
        f = pose.first_frame + k
        kb = copy.shape_key_add(name=f"{SHAPE_KEY_PREFIX}{f:04d}", from_mix=False)
        _set_shape(kb, rest, _to_local(frame, copy)[rows], used)
        names.append((kb.name, f))
    anim = key.animation_data_create()
    anim.action = bpy.data.actions.new(copy.name + "_shapes")
    last = pose.first_frame + len(frames) - 1
    for name, f in names:
        fc = anim.action.fcurves.new(data_path=f'key_blocks["{name}"].value')
        points = [(f, 1.0)]
        if f > pose.first_frame:
            points.insert(0, (f - 1, 0.0))
        if f < last:
            points.append((f + 1, 0.0))
        fc.keyframe_points.add(len(points))
        fc.keyframe_points.foreach_set("co", [c for p in points for c in p])
        for kp in fc.keyframe_points:
            kp.interpolation = "CONSTANT"
        fc.update()
    return copy
