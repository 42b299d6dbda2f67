# SPDX-License-Identifier: Apache-2.0
"""Run the `npt` command line: its arguments, its progress and its errors.

Nothing here imports `bpy`, so the tests can check this module with a plain Python and a fake
`npt`. The operator starts an `NptProcess`, polls it from a timer (or waits for it in background
mode) and turns an `NptError` into a Blender error report.

npt tells the add-on how far it is with `--progress json`: one JSON object per line on stderr
(docs/REPORTS.md in npt's repository has the schema), which a plain pipe carries on every system.
What the transfer did (route, facings, figures) comes from its `--report` file.
"""

from __future__ import annotations

import json
import os
import shlex
import shutil
import subprocess
import sys
import threading
import time
from dataclasses import dataclass

# Every progress line has this key, the schema's version; other stderr lines are npt's messages.
PROGRESS_KEY = "npt_progress"
PROGRESS_VERSION = 1
# The `--report` schema version the add-on reads (the file's "npt_report").
REPORT_VERSION = 1

CORRESPONDENCE_MODES = ("auto", "index", "learned", "best", "none")
FACINGS = ("auto", "+z", "-z", "+x", "-x")
BACKENDS = ("auto", "gpu", "cpu", "reference")

# What the status bar says in the stages other than the frames' transfer.
STAGE_WORDS = {
    "read": "reading the pose",
    "open": "loading the identity, model and backend",
    "write": "writing the result",
    "end": "done",
}


class NptError(Exception):
    """A failure to show the user as it is: the message says what went wrong and what to do."""


def find_executable(configured: str) -> str:
    """The npt executable: the configured path, else `npt` on PATH."""
    configured = configured.strip()
    if configured:
        path = os.path.abspath(os.path.expanduser(configured))
        if not os.path.isfile(path):
            raise NptError(
                f"npt executable not found at {path}: set its path in Edit > Preferences > "
                "Add-ons > npt pose transfer"
            )
        if not os.access(path, os.X_OK):
            raise NptError(f"{path} is not executable (npt executable in the add-on's preferences)")
        return path
    found = shutil.which("npt")
    if found is None:
        raise NptError(
            "npt is not on PATH: install it (cargo install --path crates/npt-cli) or set its "
            "path in Edit > Preferences > Add-ons > npt pose transfer"
        )
    return found


def transfer_command(
    exe: str,
    *,
    pose: str,
    identity: str,
    output: str,
    fps: float | None = None,
    animation: str | None = None,
    start: float | None = None,
    end: float | None = None,
    correspondence: str = "auto",
    facing: str = "auto",
    backend: str = "auto",
    weights: str = "",
    extra: str = "",
    report: str | None = None,
) -> list[str]:
    """The `npt transfer` command line for one pose source onto one identity.

    The output is always float32 (`--compress none`): the add-on maps the result back onto
    Blender's vertices by position, and quantized positions would blur that match. Progress
    comes as JSON lines (`--progress json`); `report`, when given, is where npt writes what it
    did (`--report`).
    """
    if correspondence not in CORRESPONDENCE_MODES:
        raise NptError(f"correspondence {correspondence!r} is not one of {CORRESPONDENCE_MODES}")
    if facing not in FACINGS:
        raise NptError(f"facing {facing!r} is not one of {FACINGS}")
    if backend not in BACKENDS:
        raise NptError(f"backend {backend!r} is not one of {BACKENDS}")
    cmd = [exe, "transfer", "--pose", pose, "--identity", identity, "-o", output]
    cmd += ["--compress", "none", "--progress", "json", "--correspondence", correspondence]
    # `--facing=-z`: the value starts with a dash, so it travels glued to its flag.
    cmd += [f"--facing={facing}", "--backend", backend]
    if fps is not None:
        cmd += ["--fps", f"{fps:g}"]
    if animation:
        cmd += ["--animation", animation]
    if start is not None:
        cmd += ["--start", f"{start:.9g}"]
    if end is not None:
        cmd += ["--end", f"{end:.9g}"]
    if weights.strip():
        cmd += ["--weights", os.path.abspath(os.path.expanduser(weights.strip()))]
    if report:
        cmd += ["--report", report]
    try:
        cmd += shlex.split(extra)
    except ValueError as e:
        raise NptError(f"extra npt arguments {extra!r} cannot be split into words: {e}") from e
    return cmd


@dataclass
class Progress:
    """Frames of the transfer done, of all."""

    done: int
    total: int

    @property
    def fraction(self) -> float:
        return self.done / self.total if self.total > 0 else 0.0


def parse_progress_line(line: str) -> dict | None:
    """The progress object on one line of npt's stderr, or None for any other line (npt's
    messages: warnings, errors)."""
    line = line.strip()
    if not line.startswith("{"):
        return None
    try:
        obj = json.loads(line)
    except ValueError:
        return None
    if not isinstance(obj, dict) or PROGRESS_KEY not in obj:
        return None
    return obj


class ProgressState:
    """What npt's progress lines have said so far: its stage, the frames done, how it ended."""

    def __init__(self):
        self.stage: str | None = None
        self.progress: Progress | None = None
        self.status: str | None = None  # "ok" or "failed" once the `end` line has come
        self.error: str | None = None
        self.newer_schema = False
        self._partial = ""

    def feed(self, obj: dict) -> None:
        """Takes one progress object (from `parse_progress_line`)."""
        version = obj.get(PROGRESS_KEY)
        if isinstance(version, int) and version > PROGRESS_VERSION:
            # A newer schema may have changed what a field means: say so beside the count.
            self.newer_schema = True
        stage = obj.get("stage")
        if isinstance(stage, str):
            self.stage = stage
        frame, frames = obj.get("frame"), obj.get("frames")
        if isinstance(frame, int) and isinstance(frames, int):
            self.progress = Progress(frame, frames)
        if stage == "end":
            self.status = obj.get("status")
            self.error = obj.get("error")

    def feed_text(self, text: str) -> list[str]:
        """Takes a stretch of stderr (lines may be split across stretches); returns the whole
        lines in it that are not progress (npt's messages)."""
        text = self._partial + text
        lines = text.split("\n")
        self._partial = lines.pop()
        messages = []
        for line in lines:
            obj = parse_progress_line(line)
            if obj is None:
                messages.append(line.rstrip("\r"))
            else:
                self.feed(obj)
        return messages

    def status_text(self, elapsed: float) -> str:
        """One line for Blender's status bar."""
        p = self.progress
        newer = " [npt is newer than the add-on]" if self.newer_schema else ""
        if self.stage == "transfer" and p is not None:
            return (
                f"npt: frame {p.done}/{p.total} ({100 * p.fraction:.0f}%, {elapsed:.0f} s){newer}"
            )
        words = STAGE_WORDS.get(self.stage or "", "preparing")
        return f"npt: {words} ({elapsed:.0f} s){newer}"


def clean_lines(text: str) -> list[str]:
    """npt's messages in its output: progress lines and blank lines left out."""
    lines = []
    for raw in text.replace("\r\n", "\n").split("\n"):
        line = raw.strip()
        if line and parse_progress_line(line) is None:
            lines.append(line)
    return lines


def error_message(returncode: int, stderr: str, cmd: list[str], error: str | None = None) -> str:
    """What to tell the user about a failed run: the error of npt's last progress line
    (`error`, from its `end` line), else npt's own `error:` lines, else its last words.

    The `end` line comes first because it is npt's verdict alone: libraries npt loads (a
    graphics driver probing for a display) may print `error:` lines of their own."""
    lines = clean_lines(stderr)
    errors = [f"error: {error}"] if error else [ln for ln in lines if ln.startswith("error:")]
    said = errors if errors else lines[-3:]
    head = f"npt failed (exit status {returncode})"
    if returncode < 0:
        head = f"npt was stopped by signal {-returncode}"
    if not said:
        return f"{head} without a message; command: {shlex.join(cmd)}"
    return f"{head}: " + " | ".join(said)


def read_report(path: str) -> dict:
    """npt's `--report` file, checked to be of a schema the add-on reads."""
    try:
        with open(path, encoding="utf-8") as f:
            report = json.load(f)
    except (OSError, ValueError) as e:
        raise NptError(f"cannot read npt's report {path}: {e}") from e
    version = report.get("npt_report") if isinstance(report, dict) else None
    if not isinstance(version, int):
        raise NptError(f"{path} is not an npt report (it has no npt_report version)")
    if version > REPORT_VERSION:
        raise NptError(
            f"{path} is an npt report of schema {version}, this add-on reads {REPORT_VERSION}: "
            "use the add-on that comes with this npt"
        )
    return report


def report_summary(report: dict) -> str:
    """One line on how npt made the result: the route, the facings and the written result's
    edge distortion (the raw network's labelled as such, where the result is its refinement)."""
    t = report.get("transfer") or {}
    parts = []
    route = (t.get("route") or {}).get("description")
    if route:
        parts.append(f"correspondence: {route}")
    facing = t.get("facing") or {}
    if facing.get("identity") and facing.get("pose"):
        parts.append(f"facing identity {facing['identity']} pose {facing['pose']}")
    figures = t.get("edge_distortion") or {}
    result, raw = figures.get("result"), figures.get("raw_network")
    if isinstance(result, (int, float)):
        text = f"edge distortion {result:.3f}"
        if isinstance(raw, (int, float)):
            text += f" (raw network {raw:.3f})"
        parts.append(text)
    return "; ".join(parts)


def report_warnings(report: dict) -> list[str]:
    """The warnings npt printed for the transfer, from its report."""
    warnings = (report.get("transfer") or {}).get("warnings") or []
    return [w for w in warnings if isinstance(w, str)]


class NptProcess:
    """npt running in the background, read by two threads so its pipes never fill up; the
    progress lines on its stderr update `state` as they come."""

    def __init__(self, cmd: list[str]):
        self.cmd = cmd
        self.started = time.monotonic()
        self._lock = threading.Lock()
        self._stdout: list[str] = []
        self._stderr: list[str] = []
        self.state = ProgressState()
        try:
            self.proc = subprocess.Popen(
                cmd,
                stdin=subprocess.DEVNULL,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                close_fds=True,
            )
        except OSError as e:
            raise NptError(f"cannot start {cmd[0]}: {e.strerror or e}") from e
        self._threads = [
            threading.Thread(target=self._read, args=(self.proc.stdout, self._stdout, False)),
            threading.Thread(target=self._read, args=(self.proc.stderr, self._stderr, True)),
        ]
        for t in self._threads:
            t.daemon = True
            t.start()

    def _read(self, pipe, sink: list[str], progress: bool) -> None:
        with pipe:
            for raw in iter(lambda: pipe.read1(65536), b""):
                text = raw.decode("utf-8", "replace")
                with self._lock:
                    sink.append(text)
                    if progress:
                        self.state.feed_text(text)

    @property
    def progress(self) -> Progress | None:
        with self._lock:
            return self.state.progress

    @property
    def elapsed(self) -> float:
        return time.monotonic() - self.started

    def poll(self) -> int | None:
        """The exit status once npt has ended and all its output is read, else None."""
        code = self.proc.poll()
        if code is None:
            return None
        for t in self._threads:
            t.join(timeout=5)
        return code

    def wait(self, on_progress=None, interval: float = 0.2) -> int:
        """Block until npt ends, calling `on_progress(self)` every `interval` seconds."""
        while True:
            code = self.poll()
            if code is not None:
                return code
            if on_progress is not None:
                on_progress(self)
            time.sleep(interval)

    def cancel(self) -> None:
        """Stop npt (it writes its output atomically, so nothing half-written is left)."""
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.poll()

    @property
    def stdout(self) -> str:
        with self._lock:
            return "".join(self._stdout)

    @property
    def stderr(self) -> str:
        with self._lock:
            return "".join(self._stderr)

    def status_text(self) -> str:
        """One line for Blender's status bar."""
        with self._lock:
            return self.state.status_text(self.elapsed)

    def check(self) -> list[str]:
        """After the end: npt's report lines, or an `NptError` with its error message."""
        code = self.poll()
        if code is None:
            raise RuntimeError("NptProcess.check called while npt is still running")
        if code != 0:
            with self._lock:
                error = self.state.error
            raise NptError(error_message(code, self.stderr, self.cmd, error))
        return clean_lines(self.stdout) + [
            ln for ln in clean_lines(self.stderr) if ln.startswith("warning:")
        ]


def run_to_end(cmd: list[str], on_progress=None) -> list[str]:
    """Run npt synchronously (background mode, scripts); its report lines or an `NptError`."""
    proc = NptProcess(cmd)
    proc.wait(on_progress)
    return proc.check()


if __name__ == "__main__":  # pragma: no cover - a manual check: python runner.py npt transfer ...
    print("\n".join(run_to_end(sys.argv[1:], lambda p: print(p.status_text(), flush=True))))
