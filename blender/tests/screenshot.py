# SPDX-License-Identifier: Apache-2.0
"""A real screenshot of the add-on at work: the panel, and npt's progress in the status bar.

Needs a display; on a machine without one, Xvfb gives it (Debian: apt-get install xvfb):

    xvfb-run -a -s "-screen 0 1280x800x24" blender --factory-startup --enable-event-simulate \
        --python blender/tests/screenshot.py -- --npt target/debug/npt --out docs/blender_panel.png

It loads the samples, opens the sidebar's npt tab (a simulated Ctrl+wheel over the sidebar, the
only way a script can switch tabs in Blender 3.4), starts the operator as the panel's button
does (INVOKE: modal, npt in the background), takes the screenshot once npt reports frames, and
quits when the transfer has ended and its result is there (a copy with 97 frame shape keys).
Exits with status 1 when something on the way failed. test_blender_addon.py runs it too, on
a fast pair, as the test of the modal operator (the one a click on the panel's button runs).
"""

import os
import sys
import time
import traceback

import addon_utils
import bpy

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
SAMPLES = os.path.join(REPO, "assets", "samples")
sys.path.insert(0, os.path.dirname(HERE))

argv = sys.argv[sys.argv.index("--") + 1 :] if "--" in sys.argv else []
args = dict(zip(argv[::2], argv[1::2]))
OUT = os.path.abspath(args.get("--out", "blender_panel.png"))
# Optional: a second picture, of the result on one frame, once the transfer has ended.
RESULT_OUT = args.get("--result-out")
# The picture's identity; the test takes identity.obj, whose shared topology with the pose is
# fast with `--correspondence index` (vertex order), the README's picture the stylized body (the
# network route).
IDENTITY = args.get("--identity", "identity_stylized.obj")
# The panel's Correspondence menu (npt's --correspondence); auto unless given.
CORRESPONDENCE = args.get("--correspondence", "auto")
NPT = args.get("--npt", "")
# Take the picture once npt has done this share of the frames.
AT = float(args.get("--at", "0.3"))

state = {"phase": "setup", "since": time.monotonic()}


def fail(message):
    print("screenshot.py FAILED:", message, flush=True)
    os._exit(1)


def view3d():
    win = bpy.context.window_manager.windows[0]
    area = next(a for a in win.screen.areas if a.type == "VIEW_3D")
    region = next(r for r in area.regions if r.type == "WINDOW")
    return win, area, region


def setup():
    addon_utils.enable("npt_blender", default_set=True, handle_error=lambda e: fail(repr(e)))
    prefs = bpy.context.preferences.addons["npt_blender"].preferences
    prefs.executable = NPT
    # The default scene's cube, camera and light are not part of the picture.
    for o in list(bpy.data.objects):
        bpy.data.objects.remove(o)
    bpy.ops.wm.obj_import(
        filepath=os.path.join(SAMPLES, IDENTITY), up_axis="Z", forward_axis="Y"
    )
    identity = bpy.context.selected_objects[0]
    identity.name = "Character"
    identity.location = (0.8, 0, 0)
    bpy.ops.import_scene.gltf(
        filepath=os.path.join(SAMPLES, "pose_animation.glb"), import_shading="SMOOTH"
    )
    rig = next(o for o in bpy.data.objects if o.type == "ARMATURE")
    rig.location = (-0.8, 0, 0)
    scene = bpy.context.scene
    scene.render.fps = 24
    scene.frame_end = 96
    scene.npt.pose_object = rig
    scene.npt.correspondence = CORRESPONDENCE
    layer = bpy.context.view_layer
    for o in layer.objects:
        o.select_set(False)
    identity.select_set(True)
    layer.objects.active = identity

    win, area, region = view3d()
    space = area.spaces.active
    space.show_region_ui = True
    space.shading.type = "SOLID"
    with bpy.context.temp_override(window=win, area=area, region=region):
        bpy.ops.view3d.view_axis(type="FRONT")
        bpy.ops.view3d.view_all()


def show_npt_tab():
    win, area, _ = view3d()
    ui = next(r for r in area.regions if r.type == "UI")
    x, y = ui.x + ui.width // 2, ui.y + ui.height // 2
    win.event_simulate(type="MOUSEMOVE", value="NOTHING", x=x, y=y)
    # Item, Tool, View, npt: three steps down the tabs.
    for _ in range(3):
        win.event_simulate(type="WHEELDOWNMOUSE", value="PRESS", x=x, y=y, ctrl=True)


def start():
    win, area, region = view3d()
    with bpy.context.temp_override(window=win, area=area, region=region):
        result = bpy.ops.npt.transfer_pose("INVOKE_DEFAULT")
    if result != {"RUNNING_MODAL"}:
        fail(f"the operator returned {result}: {bpy.context.scene.npt.last_report}")


def shoot(path):
    win = bpy.context.window_manager.windows[0]
    with bpy.context.temp_override(window=win):
        bpy.ops.screen.screenshot(filepath=path)
    print("screenshot.py: wrote", path, flush=True)


def step():
    from npt_blender import operators

    try:
        phase = state["phase"]
        if phase == "setup":
            setup()
            state["phase"] = "tab"
            return 1.0
        if phase == "tab":
            show_npt_tab()
            state["phase"] = "start"
            return 1.0
        if phase == "start":
            start()
            state["phase"] = "running"
            return 0.5
        if phase == "running":
            job = operators._running
            if job is None:
                # A fast machine can finish between two looks; the picture then shows the end.
                print("screenshot.py: npt ended before --at, picture taken after", flush=True)
                shoot(OUT)
                state["phase"] = "finishing"
                return 0.5
            p = job.proc.progress
            if p is not None and p.fraction >= AT:
                shoot(OUT)
                state["phase"] = "finishing"
            return 0.5
        if phase == "finishing":
            if operators._running is not None:
                return 0.5
            report = bpy.context.scene.npt.last_report
            print("screenshot.py: transfer ended:", report, flush=True)
            copy = bpy.data.objects.get("Character_npt")
            keys = copy.data.shape_keys.key_blocks if copy and copy.data.shape_keys else []
            if len(keys) != 1 + 97:
                fail(f"the result has {len(keys)} shape keys, not a Basis and 97 frames")
            if not RESULT_OUT:
                os._exit(0)
            # The copy stands where the identity does: hide the identity, go to a posed frame.
            bpy.data.objects["Character"].hide_set(True)
            bpy.context.scene.frame_set(30)
            state["phase"] = "result"
            return 1.0
        if phase == "result":
            shoot(os.path.abspath(RESULT_OUT))
            os._exit(0)
    except Exception:  # noqa: BLE001 - any failure ends the run with its traceback and status 1
        traceback.print_exc()
        fail("exception")
    return None


bpy.context.preferences.view.show_splash = False
bpy.app.timers.register(step, first_interval=1.0)
