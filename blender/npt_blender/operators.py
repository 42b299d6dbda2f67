# SPDX-License-Identifier: Apache-2.0
"""The operators: transfer a pose onto the active mesh, and check the npt executable."""

from __future__ import annotations

import os
import shlex
import shutil
import subprocess
import tempfile
import time

import bpy

from . import exchange, runner
from .properties import preferences
from .runner import NptError

# The one transfer running in the background, if any (a second would fight it for the cores).
_running: Job | None = None


class Job:
    """One transfer: the files exchanged with npt, and npt running on them."""

    def __init__(self, context):
        settings = context.scene.npt
        identity = context.active_object
        if identity is None or identity.type != "MESH":
            raise NptError("select the identity: make a mesh object active")
        if context.mode != "OBJECT":
            # The exporter reads the stored mesh, which Edit Mode changes only when it ends.
            bpy.ops.object.mode_set(mode="OBJECT")
        if not identity.data.polygons:
            raise NptError(f"{identity.name} has no faces")
        pose = settings.pose_object
        if pose is None:
            raise NptError("choose a pose: an armature with an action, or a posed mesh")
        if pose == identity:
            raise NptError(f"{identity.name} is both the identity and the pose")
        action = None
        if pose.type == "ARMATURE":
            action = settings.action or (pose.animation_data and pose.animation_data.action)
            if action is None:
                raise NptError(f"armature {pose.name} has no action: pick one in the panel")
        elif pose.type != "MESH":
            raise NptError(f"{pose.name} is a {pose.type.lower()}, not an armature or a mesh")
        exchange.check_gltf_exporter()
        prefs = preferences(context)
        self.keep_files = bool(prefs and prefs.keep_files)
        exe = runner.find_executable(prefs.executable if prefs else "")

        self.identity_name = identity.name
        self.pose_name = pose.name
        self.dir = tempfile.mkdtemp(prefix="npt-blender-")
        self.identity_glb = os.path.join(self.dir, "identity.glb")
        self.pose_glb = os.path.join(self.dir, "pose.glb")
        self.result_glb = os.path.join(self.dir, "result.glb")
        self.report_json = os.path.join(self.dir, "report.json")
        self.proc: runner.NptProcess | None = None
        try:
            exchange.export_identity(context, identity, self.identity_glb)
            if action is not None:
                self.pose = exchange.export_armature_pose(
                    context, pose, action, self.pose_glb, settings.scene_range
                )
                timing = dict(
                    fps=self.pose.fps,
                    animation=self.pose.animation,
                    start=self.pose.start_s,
                    end=self.pose.end_s,
                )
            else:
                self.pose = None
                exchange.export_mesh_pose(context, pose, self.pose_glb)
                timing = {}
            self.cmd = runner.transfer_command(
                exe,
                pose=self.pose_glb,
                identity=self.identity_glb,
                output=self.result_glb,
                **timing,
                correspondence=settings.correspondence,
                facing=settings.facing,
                backend=prefs.backend if prefs else "auto",
                weights=prefs.weights if prefs else "",
                extra=prefs.extra_args if prefs else "",
                report=self.report_json,
            )
            print("npt:", shlex.join(self.cmd))
            self.proc = runner.NptProcess(self.cmd)
        except BaseException:
            # Whatever stopped the start (an export, npt missing), the folder goes with it.
            self.cleanup()
            raise

    def finish(self, context):
        """npt's result as a new object, made active (an `NptError` if npt failed).

        Returns a short summary for the panel, the full report (with how npt made it, from its
        --report file) and npt's warnings about the result."""
        lines = self.proc.check()
        for line in lines:
            print("npt:", line)
        report = runner.read_report(self.report_json)
        identity = bpy.data.objects.get(self.identity_name)
        if identity is None or identity.type != "MESH":
            raise NptError(f"the identity {self.identity_name} was removed while npt ran")
        copy = exchange.build_result(
            context, identity, self.identity_glb, self.result_glb, self.pose
        )
        layer = context.view_layer
        for o in layer.objects:
            o.select_set(False)
        copy.select_set(True)
        layer.objects.active = copy
        what = f"{self.pose.frames} frames" if self.pose else "1 pose"
        how = runner.report_summary(report)
        summary = f"{copy.name}: {what}"
        message = f"{summary} from {self.pose_name}" + (f"; {how}" if how else "")
        return summary, message, runner.report_warnings(report)

    def cleanup(self):
        if self.proc is not None:
            self.proc.cancel()
        if self.keep_files:
            print("npt: exchange files kept in", self.dir)
        else:
            shutil.rmtree(self.dir, ignore_errors=True)


def _report_done(op, message: str, warnings: list[str]):
    op.report({"INFO"}, message)
    # An implausible result is made all the same; the user decides, told why.
    for w in warnings:
        op.report({"WARNING"}, f"npt: {w}")


def _fail(op, context, message: str):
    op.report({"ERROR"}, message)
    context.scene.npt.last_report = "Failed: " + message
    return {"CANCELLED"}


class NPT_OT_transfer_pose(bpy.types.Operator):
    """Put the active mesh (the identity) into the pose of the chosen armature action or mesh,
    as shape keys on a copy of it"""

    bl_idname = "npt.transfer_pose"
    bl_label = "Transfer Pose"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        if _running is not None:
            cls.poll_message_set("a transfer is already running")
            return False
        obj = context.active_object
        if obj is None or obj.type != "MESH":
            cls.poll_message_set("make the identity mesh the active object")
            return False
        return True

    def execute(self, context):
        """Synchronous: scripts, and Blender in background mode (-b)."""
        try:
            job = Job(context)
        except NptError as e:
            return _fail(self, context, str(e))
        last = [0.0]

        def progress(proc):
            # A line every few seconds is enough for a log; the frame count is in it.
            if time.monotonic() - last[0] >= 2.0:
                last[0] = time.monotonic()
                print(proc.status_text(), flush=True)

        try:
            job.proc.wait(progress)
            summary, message, warnings = job.finish(context)
        except NptError as e:
            return _fail(self, context, str(e))
        finally:
            job.cleanup()
        _report_done(self, message, warnings)
        context.scene.npt.last_report = "Done: " + summary
        return {"FINISHED"}

    def invoke(self, context, event):
        """From the panel: npt runs while Blender stays usable, progress in the status bar."""
        global _running
        if bpy.app.background or context.window is None:
            return self.execute(context)
        try:
            self._job = Job(context)
        except NptError as e:
            return _fail(self, context, str(e))
        _running = self._job
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.25, window=context.window)
        wm.modal_handler_add(self)
        wm.progress_begin(0, 1000)
        self._status(context, "npt: starting  (Esc to cancel)")
        return {"RUNNING_MODAL"}

    def _status(self, context, text):
        if context.workspace is not None:
            context.workspace.status_text_set(text)

    def _end(self, context):
        global _running
        if _running is not self._job:
            return  # already ended
        wm = context.window_manager
        wm.event_timer_remove(self._timer)
        wm.progress_end()
        self._status(context, None)
        self._job.cleanup()
        _running = None

    def cancel(self, context):
        """Blender ends the modal run itself (a file loaded, the window closed): stop npt."""
        self._end(context)

    def modal(self, context, event):
        job = self._job
        if event.type == "ESC":
            self._end(context)
            self.report({"WARNING"}, "pose transfer cancelled")
            context.scene.npt.last_report = "Cancelled"
            return {"CANCELLED"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        if job.proc.poll() is None:
            p = job.proc.progress
            context.window_manager.progress_update(int(1000 * p.fraction) if p else 0)
            self._status(context, job.proc.status_text() + "  (Esc to cancel)")
            # The panel shows the same line; sidebars redraw only when told.
            for area in context.screen.areas if context.screen else ():
                if area.type == "VIEW_3D":
                    area.tag_redraw()
            return {"PASS_THROUGH"}
        try:
            summary, message, warnings = job.finish(context)
        except NptError as e:
            return _fail(self, context, str(e))
        finally:
            self._end(context)
        _report_done(self, message, warnings)
        context.scene.npt.last_report = "Done: " + summary
        return {"FINISHED"}


class NPT_OT_check_executable(bpy.types.Operator):
    """Run the configured npt with --version and show what it says"""

    bl_idname = "npt.check_executable"
    bl_label = "Check npt"

    def execute(self, context):
        prefs = preferences(context)
        try:
            exe = runner.find_executable(prefs.executable if prefs else "")
            out = subprocess.run(
                [exe, "--version"], capture_output=True, text=True, timeout=60, check=False
            )
        except NptError as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        except (OSError, subprocess.TimeoutExpired) as e:
            self.report({"ERROR"}, f"cannot run npt: {e}")
            return {"CANCELLED"}
        if out.returncode != 0:
            self.report({"ERROR"}, runner.error_message(out.returncode, out.stderr, [exe]))
            return {"CANCELLED"}
        self.report({"INFO"}, f"{exe}: {out.stdout.strip()}")
        return {"FINISHED"}


CLASSES = (NPT_OT_transfer_pose, NPT_OT_check_executable)


def register():
    for c in CLASSES:
        bpy.utils.register_class(c)


def unregister():
    global _running
    if _running is not None:
        _running.cleanup()
        _running = None
    for c in reversed(CLASSES):
        bpy.utils.unregister_class(c)
