# SPDX-License-Identifier: Apache-2.0
"""The add-on's Blender-free parts, in a plain Python: the npt command line, progress from npt's
`--progress json` lines (a stream recorded from the real npt, tests/data/), the report, error
messages, and the .glb reader. A fake `npt` (a Python script) stands in for npt."""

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

DATA = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data")
# Recorded from the real npt (how: tests/data/README.md); npt's own tests check they still
# match what it writes (crates/npt-cli/tests/progress.rs).
RECORDED_STREAM = os.path.join(DATA, "progress_transfer.jsonl")
RECORDED_FAILURE = os.path.join(DATA, "progress_failed.jsonl")
RECORDED_REPORT = os.path.join(DATA, "report_transfer.json")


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
        report="/tmp/x/report.json",
    )
    assert cmd == [
        "/bin/npt", "transfer", "--pose", "p.glb", "--identity", "i.glb", "-o", "o.glb",
        "--compress", "none", "--progress", "json", "--correspondence", "best", "--facing=-z",
        "--backend", "cpu", "--fps", "24", "--animation", "npt_pose", "--start", "0.416666667",
        "--end", "4", "--report", "/tmp/x/report.json", "--no-refine", "--up", "z",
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


def read_lines(path):
    with open(path, encoding="utf-8") as f:
        return f.read().splitlines()


def test_recorded_stream_drives_the_status_bar():
    """The add-on's parser on a real npt's `--progress json` stream (an animation, 97 frames):
    every line is progress, the frames only go up, each stage shows its words, and the end is
    seen."""
    lines = read_lines(RECORDED_STREAM)
    state = runner.ProgressState()
    shown, frames = [], []
    for line in lines:
        obj = runner.parse_progress_line(line)
        assert obj is not None, f"not a progress line: {line!r}"
        state.feed(obj)
        shown.append(state.status_text(obj["elapsed_s"]))
        if state.stage == "transfer":
            frames.append(state.progress.done)
    assert [runner.parse_progress_line(ln)["stage"] for ln in lines[:2]] == ["read", "open"]
    assert frames[0] == 0 and frames == sorted(frames) and len(set(frames)) > 2, frames
    assert state.progress == runner.Progress(97, 97)
    assert (state.status, state.error) == ("ok", None)
    assert shown[0].startswith("npt: reading the pose (")
    assert shown[1].startswith("npt: loading the identity, model and backend (")
    middle = [t for t in shown if t.startswith("npt: frame ") and "/97 (" in t][1:-1]
    assert middle and all(" 0/97" not in t and " 97/97" not in t for t in middle), shown
    assert "npt: writing the result" in "".join(shown)
    assert not state.newer_schema


def test_recorded_stream_in_pieces_through_a_pipe(tmp_path):
    """The same stream from a fake npt, written in odd-sized pieces that split lines, among
    npt's other messages: the process reads the same progress and keeps the messages."""
    stream = "".join(ln + "\n" for ln in read_lines(RECORDED_STREAM))
    exe = fake_npt(
        tmp_path,
        f"""
        stream = {stream!r}
        sys.stderr.write("warning: big edges\\n")
        for i in range(0, len(stream), 37):
            sys.stderr.write(stream[i : i + 37])
            sys.stderr.flush()
            time.sleep(0.002)
        print("identity.glb -> out.glb: 10 vertices")
        """,
    )
    proc = runner.NptProcess([exe])
    seen = []
    proc.wait(lambda p: seen.append(p.progress), interval=0.01)
    assert proc.check() == ["identity.glb -> out.glb: 10 vertices", "warning: big edges"]
    assert proc.progress == runner.Progress(97, 97)
    assert proc.state.status == "ok"
    assert "done" in proc.status_text()


def test_a_line_split_across_reads_is_read_once_whole():
    state = runner.ProgressState()
    line = '{"npt_progress":1,"command":"transfer","stage":"transfer","elapsed_s":1,'
    assert state.feed_text(line) == []
    assert state.feed_text('"frame":3,"frames":9}\nwarning: x\n{"npt') == ["warning: x"]
    assert state.progress == runner.Progress(3, 9)
    assert runner.parse_progress_line("{not json") is None
    assert runner.parse_progress_line('{"stage": "transfer"}') is None, "no npt_progress key"
    newer = runner.ProgressState()
    newer.feed({"npt_progress": 2, "stage": "open"})
    assert newer.newer_schema and "newer" in newer.status_text(0)


def test_recorded_failure_gives_npt_error():
    """A real npt that failed (a missing pose file): its `end` line's error is the message, also
    where other `error:` lines (a graphics driver's) came before npt's own."""
    lines = read_lines(RECORDED_FAILURE)
    state = runner.ProgressState()
    messages = state.feed_text("".join(ln + "\n" for ln in lines))
    assert state.status == "failed" and "cannot read the pose source" in state.error
    assert f"error: {state.error}" in messages, "npt prints its error line too"
    noisy = "error: XDG_RUNTIME_DIR is invalid or not set in the environment.\n" + "\n".join(lines)
    msg = runner.error_message(1, noisy, ["npt"], state.error)
    assert msg == f"npt failed (exit status 1): error: {state.error}"
    # Without an `end` line (npt refused its arguments before starting): the `error:` lines.
    assert runner.error_message(2, noisy, ["npt"]).startswith("npt failed (exit status 2): error: XDG")


def test_recorded_report_summary():
    report = runner.read_report(RECORDED_REPORT)
    t = report["transfer"]
    summary = runner.report_summary(report)
    assert summary.startswith(f"correspondence: {t['route']['description']}; facing identity ")
    ed = t["edge_distortion"]
    assert f"edge distortion {ed['result']:.3f}" in summary
    if ed["raw_network"] is not None:
        assert summary.endswith(f"(raw network {ed['raw_network']:.3f})")
    assert runner.report_warnings(report) == t["warnings"]


def test_report_of_another_schema_is_refused(tmp_path):
    path = tmp_path / "r.json"
    path.write_text(json.dumps({"npt_report": runner.REPORT_VERSION + 1}))
    with pytest.raises(NptError, match="schema"):
        runner.read_report(str(path))
    path.write_text("{}")
    with pytest.raises(NptError, match="not an npt report"):
        runner.read_report(str(path))
    with pytest.raises(NptError, match="cannot read"):
        runner.read_report(str(tmp_path / "missing.json"))


def test_error_message_takes_npt_error_lines():
    err = '{"npt_progress":1,"stage":"read"}\nwarning: odd\nerror: cannot read the pose source: x.glb\n'
    msg = runner.error_message(1, err, ["npt"])
    assert msg == "npt failed (exit status 1): error: cannot read the pose source: x.glb"
    assert "signal 9" in runner.error_message(-9, "", ["npt", "transfer"])
    assert "npt transfer" in runner.error_message(-9, "", ["npt", "transfer"])
    assert runner.error_message(2, "a\nb\nc\nd\n", ["npt"]).endswith("b | c | d")


def test_process_progress_and_result(tmp_path):
    exe = fake_npt(
        tmp_path,
        """
        import json
        for i in range(0, 6):
            line = {"npt_progress": 1, "command": "transfer", "stage": "transfer",
                    "elapsed_s": i / 10, "item": 1, "items": 1, "frame": i, "frames": 5}
            sys.stderr.write(json.dumps(line) + "\\n")
            sys.stderr.flush()
            time.sleep(0.05)
        print("identity.glb -> out.glb: 10 vertices")
        print("correspondence: vertex order")
        sys.stderr.write("warning: big edges\\n")
        """,
    )
    proc = runner.NptProcess([exe])
    seen = []
    proc.wait(lambda p: seen.append(p.progress), interval=0.02)
    lines = proc.check()
    assert lines == [
        "identity.glb -> out.glb: 10 vertices",
        "correspondence: vertex order",
        "warning: big edges",
    ]
    assert proc.progress == runner.Progress(5, 5)
    assert any(p is not None and p.total == 5 and p.done < 5 for p in seen), seen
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
