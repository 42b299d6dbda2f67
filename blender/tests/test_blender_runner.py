# SPDX-License-Identifier: Apache-2.0
"""The add-on's Blender-free parts, in a plain Python: the npt command line, progress from npt's
bar, error messages, and the .glb reader. A fake `npt` (a Python script) stands in for npt."""

import json
import os
import stat
import struct
import sys
import textwrap

import numpy as np
import pytest

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from npt_blender import gltf_read, runner  # noqa: E402
from npt_blender.runner import NptError  # noqa: E402


def fake_npt(tmp_path, body: str) -> str:
    path = tmp_path / "npt"
    path.write_text(f"#!{sys.executable}\nimport sys, time\n" + textwrap.dedent(body))
    path.chmod(path.stat().st_mode | stat.S_IXUSR)
    return str(path)


def test_command_line():
    cmd = runner.transfer_command(
        "/bin/npt",
        pose="p.glb",
        identity="i.glb",
        output="o.glb",
        fps=24,
        animation="npt_pose",
        start=10 / 24,
        end=4.0,
        correspondence="best",
        facing="-z",
        backend="cpu",
        extra="--no-refine --up 'z'",
    )
    assert cmd == [
        "/bin/npt", "transfer", "--pose", "p.glb", "--identity", "i.glb", "-o", "o.glb",
        "--compress", "none", "--correspondence", "best", "--facing=-z", "--backend", "cpu",
        "--fps", "24", "--animation", "npt_pose", "--start", "0.416666667", "--end", "4",
        "--no-refine", "--up", "z",
    ]  # fmt: skip


def test_command_line_rejects_unknown_choices():
    with pytest.raises(NptError, match="correspondence 'nearest'"):
        runner.transfer_command("npt", pose="p", identity="i", output="o", correspondence="nearest")
    with pytest.raises(NptError, match="cannot be split"):
        runner.transfer_command("npt", pose="p", identity="i", output="o", extra="--up 'z")


def test_find_executable(tmp_path, monkeypatch):
    with pytest.raises(NptError, match="not found at"):
        runner.find_executable(str(tmp_path / "missing"))
    plain = tmp_path / "plain"
    plain.write_text("")
    plain.chmod(0o644)
    with pytest.raises(NptError, match="not executable"):
        runner.find_executable(str(plain))
    exe = fake_npt(tmp_path, "")
    assert runner.find_executable(exe) == exe
    monkeypatch.setenv("PATH", str(tmp_path))
    assert runner.find_executable("  ") == exe
    monkeypatch.setenv("PATH", "/nonexistent")
    with pytest.raises(NptError, match="not on PATH"):
        runner.find_executable("")


def test_progress_from_a_bar():
    bar = "\r\x1b[2K\x1b[32m████\x1b[0m░░░░ 12/97 frames  3.1/s  eta 27s"
    assert runner.parse_progress(bar) == runner.Progress(12, 97)
    assert runner.parse_progress("\r 3/97 frames\r\x1b[2K 4/97 frames") == runner.Progress(4, 97)
    assert runner.parse_progress("loading the identity") is None
    assert runner.clean_lines("\x1b[2K 4/97 frames\rerror: bad\r\n") == ["error: bad"]


def test_error_message_takes_npt_error_lines():
    err = "\x1b[2K 2/9 frames\r\nwarning: odd\r\nerror: cannot read the pose source: x.glb\n"
    msg = runner.error_message(1, err, ["npt"])
    assert msg == "npt failed (exit status 1): error: cannot read the pose source: x.glb"
    assert "signal 9" in runner.error_message(-9, "", ["npt", "transfer"])
    assert "npt transfer" in runner.error_message(-9, "", ["npt", "transfer"])
    assert runner.error_message(2, "a\nb\nc\nd\n", ["npt"]).endswith("b | c | d")


@pytest.mark.parametrize("use_pty", [True, False] if os.name == "posix" else [False])
def test_process_progress_and_result(tmp_path, use_pty):
    exe = fake_npt(
        tmp_path,
        """
        for i in range(1, 6):
            sys.stderr.write(f"\\r\\x1b[2K#### {i}/5 frames  eta 0s")
            sys.stderr.flush()
            time.sleep(0.05)
        sys.stderr.write("\\r\\x1b[2K")
        print("identity.glb -> out.glb: 10 vertices")
        print("correspondence: vertex order")
        sys.stderr.write("warning: big edges\\n")
        """,
    )
    proc = runner.NptProcess([exe], use_pty=use_pty)
    seen = []
    proc.wait(lambda p: seen.append(p.progress), interval=0.02)
    lines = proc.check()
    assert lines == [
        "identity.glb -> out.glb: 10 vertices",
        "correspondence: vertex order",
        "warning: big edges",
    ]
    # Real npt draws its bar on a terminal only; the fake writes it either way, so both parse.
    assert proc.progress == runner.Progress(5, 5)
    assert any(p is not None and p.total == 5 for p in seen)
    assert "frame 5/5 (100%" in proc.status_text()


def test_process_failure_and_cancel(tmp_path):
    exe = fake_npt(tmp_path, 'sys.stderr.write("error: no such file\\n")\nsys.exit(1)\n')
    proc = runner.NptProcess([exe])
    proc.wait(interval=0.02)
    with pytest.raises(NptError, match=r"exit status 1\): error: no such file"):
        proc.check()
    (tmp_path / "slow").mkdir()
    slow = fake_npt(tmp_path / "slow", "time.sleep(60)\n")
    proc = runner.NptProcess([slow])
    proc.cancel()
    assert proc.poll() is not None
    with pytest.raises(NptError, match="signal"):
        proc.check()


def test_start_failure_is_an_npt_error(tmp_path):
    with pytest.raises(NptError, match="cannot start"):
        runner.NptProcess([str(tmp_path / "missing")])


def write_glb(path, doc, blob: bytes):
    j = json.dumps(doc).encode()
    j += b" " * (-len(j) % 4)
    blob += b"\0" * (-len(blob) % 4)
    out = struct.pack("<III", 0x46546C67, 2, 12 + 8 + len(j) + 8 + len(blob))
    out += struct.pack("<II", len(j), 0x4E4F534A) + j
    out += struct.pack("<II", len(blob), 0x004E4942) + blob
    path.write_bytes(out)


def test_read_result_animation(tmp_path):
    base = np.arange(12, dtype=np.float32).reshape(4, 3)
    d0 = np.full((4, 3), 0.5, np.float32)
    d1 = -np.ones((4, 3), np.float32)
    times = np.array([0.0, 1 / 24], np.float32)
    blob = base.tobytes() + d0.tobytes() + d1.tobytes() + d0.tobytes() + times.tobytes()
    views = [{"buffer": 0, "byteOffset": 48 * i, "byteLength": 48} for i in range(4)]
    views.append({"buffer": 0, "byteOffset": 192, "byteLength": 8})
    acc = [{"bufferView": i, "componentType": 5126, "count": 4, "type": "VEC3"} for i in range(4)]
    acc.append({"bufferView": 4, "componentType": 5126, "count": 2, "type": "SCALAR"})
    # A target order other than the frame order, and a normal-only companion, as npt may write.
    doc = {
        "buffers": [{"byteLength": len(blob)}],
        "bufferViews": views,
        "accessors": acc,
        "nodes": [{"mesh": 0}],
        "meshes": [
            {
                "primitives": [
                    {
                        "attributes": {"POSITION": 0},
                        "targets": [{"POSITION": 2}, {"POSITION": 1}, {"POSITION": 3}],
                    },
                    {"attributes": {"POSITION": 0}},
                ],
                "extras": {"targetNames": ["frame_00001", "frame_00000", "frame_00000_normals"]},
            }
        ],
        "animations": [{"samplers": [{"input": 4, "output": 4}], "channels": []}],
    }
    path = tmp_path / "r.glb"
    write_glb(path, doc, blob)
    got_base, frames, got_times = gltf_read.read_result(str(path))
    assert np.array_equal(got_base, base)
    assert len(frames) == 2
    assert np.array_equal(frames[0], base + d0) and np.array_equal(frames[1], base + d1)
    assert np.allclose(got_times, times)


def test_reader_refuses_what_it_cannot_map(tmp_path):
    q = np.zeros((2, 3), np.int16).tobytes()
    doc = {
        "buffers": [{"byteLength": len(q)}],
        "bufferViews": [{"buffer": 0, "byteLength": len(q)}],
        "accessors": [{"bufferView": 0, "componentType": 5122, "count": 2, "type": "VEC3"}],
        "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
    }
    path = tmp_path / "q.glb"
    write_glb(path, doc, q)
    with pytest.raises(gltf_read.GltfError, match="not float32"):
        gltf_read.read_result(str(path))
    doc["nodes"][0]["scale"] = [2, 2, 2]
    write_glb(path, doc, q)
    with pytest.raises(NptError, match="--compress none"):
        gltf_read.read_result(str(path))
    (tmp_path / "x.glb").write_bytes(b"not a glb at all, really")
    with pytest.raises(NptError, match="not a binary glTF"):
        gltf_read.Glb(str(tmp_path / "x.glb"))


def test_positions_follow_npt_merge_order(tmp_path):
    """Distinct POSITION accessors stack in first-use order; a shared one counts once."""
    a = np.zeros((2, 3), np.float32)
    b = np.ones((3, 3), np.float32)
    blob = a.tobytes() + b.tobytes()
    doc = {
        "buffers": [{"byteLength": len(blob)}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 24},
            {"buffer": 0, "byteOffset": 24, "byteLength": 36},
        ],
        "accessors": [
            {"bufferView": 1, "componentType": 5126, "count": 3, "type": "VEC3"},
            {"bufferView": 0, "componentType": 5126, "count": 2, "type": "VEC3"},
        ],
        "meshes": [
            {
                "primitives": [
                    {"attributes": {"POSITION": 0}},
                    {"attributes": {"POSITION": 1}},
                    {"attributes": {"POSITION": 0}},
                    {"attributes": {"POSITION": 1}, "mode": 1},  # lines: not merged
                ]
            }
        ],
    }
    path = tmp_path / "m.glb"
    write_glb(path, doc, blob)
    got = gltf_read.Glb(str(path)).positions()
    assert np.array_equal(got, np.concatenate([b, a]))


def test_strided_accessor(tmp_path):
    rows = np.arange(8, dtype=np.float32).reshape(2, 4)  # xyz plus one padding float per vertex
    doc = {
        "buffers": [{"byteLength": 32}],
        "bufferViews": [{"buffer": 0, "byteLength": 32, "byteStride": 16}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": 2, "type": "VEC3"}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
    }
    path = tmp_path / "s.glb"
    write_glb(path, doc, rows.tobytes())
    assert np.array_equal(gltf_read.Glb(str(path)).positions(), rows[:, :3])
