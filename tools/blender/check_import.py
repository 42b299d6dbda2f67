# Imports two .glb files with Blender's glTF importer, plays each one's shape-key animation to TIME
# seconds, and prints what the importer built and the largest difference between the two files'
# evaluated vertices: how `npt --compress quantize` was checked against `--compress none` in
# Blender (README, "Output size"). Not part of the test suite (Blender is large).
# Usage: blender -b --python tools/blender/check_import.py -- TIME A.glb B.glb
import bpy, sys, json
import numpy
if not hasattr(numpy, "bool"):
    numpy.bool = bool  # Debian pairs Blender 3.4 with a numpy that dropped this alias
args = sys.argv[sys.argv.index("--") + 1:]
t = float(args[0]); files = args[1:]
out = {}
for f in files:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_scene.gltf(filepath=f)
    obj = [o for o in bpy.context.scene.objects if o.type == "MESH"][0]
    keys = obj.data.shape_keys.key_blocks if obj.data.shape_keys else []
    fps = bpy.context.scene.render.fps / bpy.context.scene.render.fps_base
    frame = t * fps + 1  # the importer puts time 0 at frame 1
    bpy.context.scene.frame_set(int(round(frame)))
    dg = bpy.context.evaluated_depsgraph_get()
    ev = obj.evaluated_get(dg)
    m = ev.to_mesh()
    co = [list(ev.matrix_world @ v.co) for v in m.vertices]
    act = [k.name for k in keys if k.value != 0]
    out[f] = {"vertices": len(m.vertices), "shape_keys": len(keys), "active": act[:4],
              "slider_max": max((k.slider_max for k in keys), default=None),
              "frame": int(round(frame)), "scale": list(obj.scale), "co": co}
    ev.to_mesh_clear()
a, b = [out[f] for f in files]
ca, cb = a["co"], b["co"]
for f in files:
    d = out[f]; d.pop("co"); print(f, json.dumps(d))
print("max |difference| between the two files' evaluated vertices (m):", max(abs(x - y) for p, q in zip(ca, cb) for x, y in zip(p, q)) if len(ca) == len(cb) else "counts differ")
