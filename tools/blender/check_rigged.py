# Imports a rigged .glb (`npt transfer --rigged`) with Blender's glTF importer and prints one JSON
# line: the armatures, bones and actions it built, the mesh's armature modifier and vertex groups,
# and the evaluated (armature-deformed) world positions of chosen vertices at each chosen frame,
# in glTF's axes (Y up) so they compare with npt's own reading. Used by
# crates/npt-cli/tests/rigged.rs when `blender` is on PATH.
# Usage: blender -b --factory-startup --python tools/blender/check_rigged.py -- FILE TIMES VERTICES
#   TIMES (seconds) and VERTICES are comma-separated. Blender 3.4's importer keys glTF time t at
#   frame t * fps from the action's first key (frame 0 here, not 1), so the script reads the
#   first key's frame from the action rather than assuming one.
import bpy, sys, json
import numpy
if not hasattr(numpy, "bool"):
    numpy.bool = bool  # Debian pairs Blender 3.4 with a numpy that dropped this alias
args = sys.argv[sys.argv.index("--") + 1:]
path, times, vertices = args[0], [float(t) for t in args[1].split(",")], [int(v) for v in args[2].split(",")]
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.import_scene.gltf(filepath=path)
scene = bpy.context.scene
arms = [o for o in scene.objects if o.type == "ARMATURE"]
meshes = [o for o in scene.objects if o.type == "MESH"]
out = {
    "armatures": len(arms),
    "bones": len(arms[0].data.bones) if arms else 0,
    "actions": [a.name for a in bpy.data.actions],
    "fcurves": sum(len(a.fcurves) for a in bpy.data.actions),
    "active_action": arms[0].animation_data.action.name
    if arms and arms[0].animation_data and arms[0].animation_data.action
    else None,
    "fps": scene.render.fps / scene.render.fps_base,
    "meshes": len(meshes),
    "modifiers": [m.type for m in meshes[0].modifiers] if meshes else [],
    "vertex_groups": len(meshes[0].vertex_groups) if meshes else 0,
    "points": [],
}
obj = meshes[0]
action = arms[0].animation_data.action
start = min(fc.keyframe_points[0].co[0] for fc in action.fcurves if fc.keyframe_points)
out["first_key_frame"] = start
for t in times:
    f = start + t * out["fps"]
    whole = int(f // 1)
    scene.frame_set(whole, subframe=f - whole)
    dg = bpy.context.evaluated_depsgraph_get()
    ev = obj.evaluated_get(dg)
    m = ev.to_mesh()
    pts = []
    for v in vertices:
        p = ev.matrix_world @ m.vertices[v].co
        pts.append([p.x, p.z, -p.y])  # Blender's Z up back to glTF's Y up
    out["points"].append(pts)  # in the order of TIMES
    ev.to_mesh_clear()
print("NPT_RIGGED " + json.dumps(out))
