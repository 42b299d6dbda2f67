# SPDX-License-Identifier: Apache-2.0
"""The add-on's tests, run inside Blender:

    blender -b --factory-startup --python-exit-code 1 --python blender/tests/run_in_blender.py \
        -- [--npt PATH] [--only NAME]

Each test starts from an empty scene, imports the sample meshes, runs the operator and looks at
what it made. Prints one line per test, `PASS name (seconds)`, `FAIL name: why` or
`SKIP name: why`, then a summary; raises at the end when a test failed, so Blender exits with
status 1. blender/tests/test_blender_addon.py runs this under pytest.
"""

import math
import os
import sys
import tempfile
import time
import traceback

import addon_utils
import bpy
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
SAMPLES = os.path.join(REPO, "assets", "samples")
sys.path.insert(0, os.path.dirname(HERE))  # blender/, where the npt_blender package is

TESTS = []


class Skip(Exception):
    pass


def test(fn):
    TESTS.append(fn)
    return fn


def options():
    argv = sys.argv[sys.argv.index("--") + 1 :] if "--" in sys.argv else []
    opts = {"npt": None, "only": None}
    i = 0
    while i < len(argv):
        if argv[i] in ("--npt", "--only") and i + 1 < len(argv):
            opts[argv[i][2:]] = argv[i + 1]
            i += 2
        else:
            raise SystemExit(f"run_in_blender.py: unknown argument {argv[i]!r}")
    return opts


OPTS = options()


def prefs():
    return bpy.context.preferences.addons["npt_blender"].preferences


def need_npt():
    if not OPTS["npt"]:
        raise Skip("no npt binary given (--npt PATH)")


def fresh_scene():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    # read_factory_settings resets the preferences too: enable the add-on again.
    addon_utils.enable("npt_blender", default_set=True, handle_error=_raise)
    p = prefs()
    p.executable = os.path.abspath(OPTS["npt"]) if OPTS["npt"] else ""
    p.extra_args = ""
    p.backend = "auto"
    scene = bpy.context.scene
    scene.render.fps = 24


def _raise(e):
    raise e


def import_identity(name="identity.obj"):
    """An identity as an artist has it: a material and a UV map, and not at the origin."""
    before = set(bpy.data.objects)
    # npt's sample OBJ files are Z up, Blender's OBJ importer assumes Y up unless told.
    bpy.ops.wm.obj_import(
        filepath=os.path.join(SAMPLES, name), up_axis="Z", forward_axis="Y"
    )
    (obj,) = set(bpy.data.objects) - before
    mat = bpy.data.materials.new("Skin")
    obj.data.materials.clear()
    obj.data.materials.append(mat)
    uv = obj.data.uv_layers.new(name="BodyUV")
    co = np.empty(len(obj.data.vertices) * 3, dtype=np.float32)
    obj.data.vertices.foreach_get("co", co)
    co = co.reshape(-1, 3)
    loops = np.empty(len(obj.data.loops), dtype=np.int32)
    obj.data.loops.foreach_get("vertex_index", loops)
    # Recognisable UVs (a front projection), so the test can tell they were kept.
    uv.data.foreach_set("uv", co[loops][:, [0, 2]].ravel())
    # Placed, turned a quarter and scaled in the scene, as a character may be: npt sees the
    # body as the scene shows it, and the shape keys are in the object's own space.
    obj.location = (1.5, 0.0, 0.0)
    obj.rotation_euler = (0.0, 0.0, math.radians(90))
    obj.scale = (1.2, 1.2, 1.2)
    bpy.context.view_layer.update()
    return obj


def import_animated_pose():
    before = set(bpy.data.objects)
    # Shading "SMOOTH": the default ("NORMALS") fails in Debian's Blender 3.4.1 with NumPy 1.24
    # (np.bool); the add-on does not import glTF, only this test does.
    bpy.ops.import_scene.gltf(
        filepath=os.path.join(SAMPLES, "pose_animation.glb"), import_shading="SMOOTH"
    )
    new = set(bpy.data.objects) - before
    (rig,) = [o for o in new if o.type == "ARMATURE"]
    return rig


def make_active(obj):
    layer = bpy.context.view_layer
    for o in layer.objects:
        o.select_set(False)
    obj.select_set(True)
    layer.objects.active = obj


def positions(mesh):
    co = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    mesh.vertices.foreach_get("co", co)
    return co.reshape(-1, 3)


def evaluated_positions(obj):
    deps = bpy.context.evaluated_depsgraph_get()
    ev = obj.evaluated_get(deps)
    mesh = ev.to_mesh()
    try:
        return positions(mesh)
    finally:
        ev.to_mesh_clear()


def world_positions(obj):
    m = np.array(obj.matrix_world)
    return evaluated_positions(obj) @ m[:3, :3].T + m[:3, 3]


def mean_gap(a, b):
    """Mean distance between two vertex-aligned shapes, each centred on its mean."""
    return float(np.linalg.norm((a - a.mean(0)) - (b - b.mean(0)), axis=1).mean())


def uvs(mesh, name):
    layer = mesh.uv_layers[name]
    out = np.empty(len(layer.data) * 2, dtype=np.float32)
    layer.data.foreach_get("uv", out)
    return out


def run_operator():
    """The operator as a script runs it (execute: synchronous)."""
    return bpy.ops.npt.transfer_pose()


def check_copy(identity, copy, rest_before, uv_before):
    assert copy is not None, "no result object"
    assert copy != identity and copy.data != identity.data, "the result is not a copy"
    assert identity.data.shape_keys is None, "the identity got shape keys"
    assert np.array_equal(positions(identity.data), rest_before), "the identity's vertices moved"
    assert [s.material for s in copy.material_slots] == [
        s.material for s in identity.material_slots
    ], "material slots differ"
    assert copy.material_slots[0].material.name == "Skin"
    assert [u.name for u in copy.data.uv_layers] == ["BodyUV"], "UV layers differ"
    assert np.array_equal(uvs(copy.data, "BodyUV"), uv_before), "UVs changed"
    assert np.allclose(np.array(copy.matrix_world), np.array(identity.matrix_world))


@test
def armature_action():
    need_npt()
    fresh_scene()
    identity = import_identity()
    rig = import_animated_pose()
    action = rig.animation_data.action
    start, end = (int(round(f)) for f in action.frame_range)
    frames = end - start + 1
    rest_before = positions(identity.data).copy()
    uv_before = uvs(identity.data, "BodyUV").copy()
    bpy.context.scene.npt.pose_object = rig
    make_active(identity)
    t = time.monotonic()
    assert run_operator() == {"FINISHED"}
    print(f"  operator took {time.monotonic() - t:.1f} s for {frames} frames")
    copy = bpy.data.objects.get(identity.name + "_npt")
    check_copy(identity, copy, rest_before, uv_before)
    assert bpy.context.active_object == copy, "the result is not the active object"

    key = copy.data.shape_keys
    names = [kb.name for kb in key.key_blocks]
    assert names[0] == "Basis" and len(names) == 1 + frames, (len(names), frames)
    assert names[1] == f"npt_{start:04d}" and names[-1] == f"npt_{end:04d}", names[1:3]
    fcurves = key.animation_data.action.fcurves
    assert len(fcurves) == frames, (len(fcurves), frames)
    paths = {fc.data_path for fc in fcurves}
    assert paths == {f'key_blocks["{n}"].value' for n in names[1:]}
    keyed = [kp.co[0] for fc in fcurves for kp in fc.keyframe_points if kp.co[1] == 1.0]
    assert sorted(keyed) == list(range(start, end + 1)), "each frame is keyed once, on its frame"

    scene = bpy.context.scene
    mid = (start + end) // 2
    for f in (start, mid, end):
        scene.frame_set(f)
        on = [kb.name for kb in key.key_blocks[1:] if kb.value > 0.5]
        assert on == [f"npt_{f:04d}"], (f, on)
    scene.frame_set(mid)
    posed = evaluated_positions(copy)
    moved = np.linalg.norm(posed - rest_before, axis=1)
    assert moved.max() > 0.05, f"frame {mid} barely differs from the rest shape ({moved.max()})"
    # The body keeps its size: a pose, not a different or broken mesh.
    rest_h = np.ptp(rest_before, axis=0)
    posed_h = np.ptp(posed, axis=0)
    assert np.all(np.isfinite(posed)) and posed_h.max() < 1.5 * rest_h.max(), (rest_h, posed_h)
    scene.frame_set(start)
    first = evaluated_positions(copy)
    assert not np.allclose(first, posed), "frames start and mid are the same shape"

    # Each frame follows the pose of its own frame: centred, the result on frame f (in the
    # copy's own space, where the identity stands unturned and unscaled) lies closer to the
    # skinned pose body on frame f than on the other frames looked at (frames that differ from
    # each other: the sample's first and last poses are the same).
    (body,) = [o for o in bpy.data.objects if o.type == "MESH" and o.parent == rig]
    assert len(body.data.vertices) == len(copy.data.vertices)  # one template: vertex order
    looked = [start + (end - start) * q // 4 for q in (1, 2, 3)]
    result, pose = {}, {}
    for f in looked:
        scene.frame_set(f)
        result[f], pose[f] = evaluated_positions(copy), world_positions(body)
    for f in looked:
        gaps = [mean_gap(result[f], pose[g]) for g in looked]
        assert int(np.argmin(gaps)) == looked.index(f), (f, looked, gaps)
        assert min(gaps) < 0.5 * mean_gap(rest_before, pose[f]), (f, gaps)


@test
def armature_scene_range():
    """Only the scene's frames of the action: fewer shape keys, same numbering."""
    need_npt()
    fresh_scene()
    identity = import_identity()
    rig = import_animated_pose()
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 10, 14
    settings = scene.npt
    settings.pose_object = rig
    settings.scene_range = True
    settings.correspondence = "none"  # the network route, not only vertex order
    make_active(identity)
    assert run_operator() == {"FINISHED"}
    copy = bpy.data.objects[identity.name + "_npt"]
    names = [kb.name for kb in copy.data.shape_keys.key_blocks[1:]]
    assert names == [f"npt_{f:04d}" for f in range(10, 15)], names
    assert settings.last_report == f"Done: {copy.name}: 5 frames", settings.last_report


@test
def static_mesh_pose():
    need_npt()
    fresh_scene()
    identity = import_identity("identity_stylized.obj")
    before = set(bpy.data.objects)
    bpy.ops.wm.obj_import(
        filepath=os.path.join(SAMPLES, "pose.obj"), up_axis="Z", forward_axis="Y"
    )
    (pose,) = set(bpy.data.objects) - before
    rest_before = positions(identity.data).copy()
    uv_before = uvs(identity.data, "BodyUV").copy()
    bpy.context.scene.npt.pose_object = pose
    make_active(identity)
    assert run_operator() == {"FINISHED"}
    copy = bpy.data.objects.get(identity.name + "_npt")
    check_copy(identity, copy, rest_before, uv_before)
    key = copy.data.shape_keys
    assert [kb.name for kb in key.key_blocks] == ["Basis", "npt_pose"]
    assert key.key_blocks["npt_pose"].value == 1.0
    assert key.animation_data is None or key.animation_data.action is None
    posed = evaluated_positions(copy)
    moved = np.linalg.norm(posed - rest_before, axis=1)
    assert moved.max() > 0.05, f"the pose barely differs from the rest shape ({moved.max()})"
    assert np.array_equal(positions(copy.data), rest_before), "the Basis is not the rest shape"


def expect_error(fragment):
    """The operator must fail with an ERROR report (bpy.ops raises it as a RuntimeError whose
    text is the report), not with a Python traceback, and must leave nothing behind."""
    objects = set(bpy.data.objects)
    try:
        result = run_operator()
    except RuntimeError as e:
        text = str(e)
        assert text.startswith("Error:"), text
        assert "Traceback" not in text, f"the operator raised instead of reporting: {text}"
        assert fragment in text, f"{fragment!r} not in {text!r}"
        assert set(bpy.data.objects) == objects, "a failed transfer left objects behind"
        assert bpy.context.scene.npt.last_report.startswith("Failed:")
        return text
    raise AssertionError(f"the operator returned {result} instead of an error report")


def setup_pair():
    fresh_scene()
    identity = import_identity()
    rig = import_animated_pose()
    bpy.context.scene.npt.pose_object = rig
    make_active(identity)
    return identity


@test
def wrong_npt_path():
    setup_pair()
    prefs().executable = "/nonexistent/bin/npt"
    expect_error("npt executable not found at /nonexistent/bin/npt")


@test
def npt_fails():
    """A program that fails as npt does (an `error:` line, exit status 1): its words reach the
    user."""
    setup_pair()
    with tempfile.TemporaryDirectory() as d:
        fake = os.path.join(d, "npt")
        message = "error: cannot read the pose source: test failure"
        with open(fake, "w") as f:
            f.write(f"#!/bin/sh\necho '{message}' >&2\nexit 1\n")
        os.chmod(fake, 0o755)
        prefs().executable = fake
        left = set(os.listdir(tempfile.gettempdir()))
        expect_error(f"npt failed (exit status 1): {message}")
        new = set(os.listdir(tempfile.gettempdir())) - left
        new = {n for n in new if n.startswith("npt-blender-")}
        assert not new, f"exchange files left behind: {new}"


@test
def real_npt_rejects_arguments():
    """npt itself failing (a bad option from the preferences) is reported with npt's message."""
    need_npt()
    setup_pair()
    prefs().extra_args = "--scale sideways"
    expect_error("sideways")


@test
def no_action():
    setup_pair()
    rig = bpy.context.scene.npt.pose_object
    rig.animation_data.action = None
    prefs().executable = sys.executable  # never run: the check comes first
    expect_error(f"armature {rig.name} has no action")


@test
def registered():
    """The panel and operators are there once the add-on is enabled (the screenshot script,
    blender/tests/screenshot.py, draws the panel in a real window)."""
    setup_pair()
    assert hasattr(bpy.types, "NPT_PT_pose_transfer")
    assert hasattr(bpy.types, "NPT_OT_transfer_pose")
    assert bpy.ops.npt.transfer_pose.poll()
    make_active(bpy.context.scene.npt.pose_object)
    assert not bpy.ops.npt.transfer_pose.poll(), "an armature cannot be the identity"


def main():
    passed = failed = skipped = 0
    for fn in TESTS:
        name = fn.__name__
        if OPTS["only"] and name != OPTS["only"]:
            continue
        t = time.monotonic()
        try:
            fn()
        except Skip as e:
            skipped += 1
            print(f"SKIP {name}: {e}", flush=True)
        except Exception as e:  # noqa: BLE001 - every failure is reported, then the next test runs
            failed += 1
            print(f"FAIL {name}: {type(e).__name__}: {e}", flush=True)
            traceback.print_exc()
        else:
            passed += 1
            print(f"PASS {name} ({time.monotonic() - t:.1f} s)", flush=True)
    print(f"npt_blender: {passed} passed, {failed} failed, {skipped} skipped", flush=True)
    if failed:
        raise SystemExit(1)


main()
