# SPDX-License-Identifier: Apache-2.0
"""The add-on inside a real Blender, headless: runs blender/tests/run_in_blender.py once and
turns each of its tests into a pytest test.

Skipped, with the reason printed, when `blender` is not on PATH (Debian/Ubuntu:
`apt-get install blender python3-numpy`). The tests that run npt use, first found: $NPT_BIN,
target/debug/npt (what `cargo test` builds; under $CARGO_TARGET_DIR when set),
target/release/npt, `npt` on PATH; without one they are skipped and the others (error reports,
registration) still run.

With NPT_REQUIRE_BLENDER=1 (CI sets it, .ci/run) nothing here may skip: a missing Blender,
Xvfb or npt fails the test that needs it, so a change that breaks the add-on cannot land green.
"""

import os
import re
import shutil
import subprocess
import time

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
SCRIPT = os.path.join(HERE, "run_in_blender.py")

# The tests run_in_blender.py defines, in its order (checked against what it reports).
TESTS = [
    "armature_action",
    "armature_scene_range",
    "static_mesh_pose",
    "wrong_npt_path",
    "npt_fails",
    "real_npt_rejects_arguments",
    "no_action",
    "registered",
]
LINE = re.compile(r"^(PASS|FAIL|SKIP) (\w+)(.*)$")
# CI's promise that every test here runs (see the module's docstring).
REQUIRED = os.environ.get("NPT_REQUIRE_BLENDER") == "1"


def skip_unless_required(reason):
    """Skips the test, or fails it where every test must run (NPT_REQUIRE_BLENDER=1)."""
    if REQUIRED:
        pytest.fail(f"{reason}, and NPT_REQUIRE_BLENDER=1 says every Blender test must run")
    pytest.skip(reason)


def find_npt():
    # Cargo's build folder: $CARGO_TARGET_DIR when set (one folder shared by several checkouts).
    target = os.environ.get("CARGO_TARGET_DIR") or os.path.join(REPO, "target")
    candidates = [
        os.environ.get("NPT_BIN"),
        os.path.join(target, "debug", "npt"),
        os.path.join(target, "release", "npt"),
        shutil.which("npt"),
    ]
    return next((c for c in candidates if c and os.access(c, os.X_OK)), None)


@pytest.fixture(scope="module")
def blender_run(tmp_path_factory):
    blender = shutil.which("blender")
    if blender is None:
        reason = "blender is not on PATH (Debian/Ubuntu: apt-get install blender python3-numpy)"
        print(f"\nSKIP blender add-on tests: {reason}")
        skip_unless_required(reason)
    home = tmp_path_factory.mktemp("blender-home")
    # A private configuration: the run neither reads nor changes the user's Blender settings.
    env = dict(os.environ, BLENDER_USER_CONFIG=str(home / "config"))
    env["BLENDER_USER_SCRIPTS"] = str(home / "scripts")
    cmd = [blender, "-b", "--factory-startup", "--python-exit-code", "1", "--python", SCRIPT]
    npt = find_npt()
    if npt:
        cmd += ["--", "--npt", npt]
    t = time.monotonic()
    out = subprocess.run(
        cmd, capture_output=True, text=True, timeout=1800, env=env, cwd=REPO, check=False
    )
    elapsed = time.monotonic() - t
    text = out.stdout + out.stderr
    results = {}
    for line in out.stdout.splitlines():
        m = LINE.match(line)
        if m:
            results[m.group(2)] = (m.group(1), m.group(3).lstrip(": "))
    print(f"\nblender run: exit status {out.returncode}, {elapsed:.0f} s, npt {npt or 'not found'}")
    return out.returncode, results, text, npt


def test_blender_ran_every_test(blender_run):
    code, results, text, _ = blender_run
    assert list(results) == TESTS, f"run_in_blender.py reported {list(results)}\n{text[-4000:]}"
    failed = [n for n, (status, _) in results.items() if status == "FAIL"]
    assert (code != 0) == bool(failed), f"exit status {code} with failures {failed}\n{text[-4000:]}"


@pytest.mark.parametrize("name", TESTS)
def test_in_blender(blender_run, name):
    _, results, text, npt = blender_run
    status, detail = results.get(name, ("FAIL", "not reported"))
    if status == "SKIP":
        if npt is None:
            detail = "no npt binary ($NPT_BIN, target/debug/npt, target/release/npt, PATH)"
        skip_unless_required(detail)
    assert status == "PASS", f"{name}: {detail}\n--- blender output (tail) ---\n{text[-6000:]}"


def test_modal_operator_in_a_window(tmp_path):
    """The panel's button runs the modal operator (npt in the background, progress in the
    status bar); that needs a window, so this runs Blender under Xvfb with screenshot.py."""
    blender, xvfb, npt = shutil.which("blender"), shutil.which("xvfb-run"), find_npt()
    if blender is None or xvfb is None or npt is None:
        missing = [n for n, p in (("blender", blender), ("xvfb-run", xvfb), ("npt", npt)) if not p]
        skip_unless_required(f"needs {', '.join(missing)} (Debian: apt-get install blender xvfb)")
    shot = tmp_path / "panel.png"
    env = dict(os.environ, BLENDER_USER_CONFIG=str(tmp_path / "config"))
    cmd = [xvfb, "-a", "-s", "-screen 0 1280x800x24", blender, "--factory-startup"]
    cmd += ["--enable-event-simulate", "--python", os.path.join(HERE, "screenshot.py"), "--"]
    # Vertex order: 3 s of npt for the 97 frames in a debug build, where the default route (the
    # body model's fit) takes 45 s; what this tests, the modal run, does not depend on the route.
    cmd += ["--npt", npt, "--out", str(shot), "--identity", "identity.obj", "--at", "0.1"]
    cmd += ["--correspondence", "index"]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=900, env=env, check=False)
    text = out.stdout + out.stderr
    assert out.returncode == 0, text[-6000:]
    assert "transfer ended: Done: Character_npt: 97 frames" in text, text[-6000:]
    assert shot.stat().st_size > 10_000, "no screenshot"
