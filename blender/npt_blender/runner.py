# SPDX-License-Identifier: Apache-2.0
"""Run the `npt` command line: its arguments, its progress and its errors.

Nothing here imports `bpy`, so the tests can check this module with a plain Python and a fake
`npt`. The operator starts an `NptProcess`, polls it from a timer (or waits for it in background
mode) and turns an `NptError` into a Blender error report.
"""

from __future__ import annotations

import errno
import os
import re
import shlex
import shutil
import subprocess
import sys
import threading
import time
from dataclasses import dataclass

# `npt transfer` draws an indicatif bar, "{bar} 12/97 frames  {rate}  eta {eta}", on stderr.
PROGRESS_RE = re.compile(r"(\d+)/(\d+) frames")
# Colour and cursor sequences the bar is drawn with; they are not part of any message.
ANSI_RE = re.compile(r"\x1b\[[0-9;?]*[ -/]*[@-~]")

CORRESPONDENCE_MODES = ("auto", "index", "learned", "best", "none")
FACINGS = ("auto", "+z", "-z", "+x", "-x")
BACKENDS = ("auto", "gpu", "cpu", "reference")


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
) -> list[str]:
    """The `npt transfer` command line for one pose source onto one identity.

    The output is always float32 (`--compress none`): the add-on maps the result back onto
    Blender's vertices by position, and quantized positions would blur that match.
    """
    if correspondence not in CORRESPONDENCE_MODES:
        raise NptError(f"correspondence {correspondence!r} is not one of {CORRESPONDENCE_MODES}")
    if facing not in FACINGS:
        raise NptError(f"facing {facing!r} is not one of {FACINGS}")
    if backend not in BACKENDS:
        raise NptError(f"backend {backend!r} is not one of {BACKENDS}")
    cmd = [exe, "transfer", "--pose", pose, "--identity", identity, "-o", output]
    cmd += ["--compress", "none", "--correspondence", correspondence]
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
    try:
        cmd += shlex.split(extra)
    except ValueError as e:
        raise NptError(f"extra npt arguments {extra!r} cannot be split into words: {e}") from e
    return cmd


@dataclass
class Progress:
    done: int
    total: int

    @property
    def fraction(self) -> float:
        return self.done / self.total if self.total > 0 else 0.0


def parse_progress(text: str) -> Progress | None:
    """The last `N/M frames` in a stretch of npt's stderr, if any."""
    found = None
    for m in PROGRESS_RE.finditer(ANSI_RE.sub("", text)):
        found = Progress(int(m.group(1)), int(m.group(2)))
    return found


def clean_lines(text: str) -> list[str]:
    """Messages from terminal output: bar redraws (carriage returns) and escapes removed."""
    lines = []
    for raw in ANSI_RE.sub("", text).replace("\r\n", "\n").split("\n"):
        # A bar redrawn in place leaves "bar\rbar\rmessage": only the last draw is on screen.
        line = raw.split("\r")[-1].strip()
        if line and not PROGRESS_RE.search(line):
            lines.append(line)
    return lines


def error_message(returncode: int, stderr: str, cmd: list[str]) -> str:
    """What to tell the user about a failed run: npt's own `error:` lines, else its last words."""
    lines = clean_lines(stderr)
    errors = [ln for ln in lines if ln.startswith("error:")]
    said = errors if errors else lines[-3:]
    head = f"npt failed (exit status {returncode})"
    if returncode < 0:
        head = f"npt was stopped by signal {-returncode}"
    if not said:
        return f"{head} without a message; command: {shlex.join(cmd)}"
    return f"{head}: " + " | ".join(said)


class NptProcess:
    """npt running in the background, read by two threads so its pipes never fill up.

    On POSIX systems stderr is a pseudo-terminal: indicatif draws npt's progress bar only on a
    terminal, and the bar is where the frame count comes from. Elsewhere stderr is a pipe and
    the progress is the elapsed time only.
    """

    def __init__(self, cmd: list[str], *, use_pty: bool | None = None):
        self.cmd = cmd
        self.started = time.monotonic()
        self._lock = threading.Lock()
        self._stdout: list[str] = []
        self._stderr: list[str] = []
        self.progress: Progress | None = None
        if use_pty is None:
            use_pty = os.name == "posix"
        master = slave = None
        if use_pty:
            master, slave = _open_pty()
        try:
            self.proc = subprocess.Popen(
                cmd,
                stdin=subprocess.DEVNULL,
                stdout=subprocess.PIPE,
                stderr=slave if use_pty else subprocess.PIPE,
                close_fds=True,
            )
        except OSError as e:
            if master is not None:
                os.close(master)
                os.close(slave)
            raise NptError(f"cannot start {cmd[0]}: {e.strerror or e}") from e
        threads = [threading.Thread(target=self._read_pipe, args=(self.proc.stdout, self._stdout))]
        if use_pty:
            # The child holds its own copy; ours would keep the terminal open after it exits.
            os.close(slave)
            threads.append(threading.Thread(target=self._read_pty, args=(master,)))
        else:
            threads.append(threading.Thread(target=self._read_pipe, args=(self.proc.stderr, None)))
        self._threads = threads
        for t in threads:
            t.daemon = True
            t.start()

    def _add_stderr(self, chunk: str) -> None:
        with self._lock:
            self._stderr.append(chunk)
            p = parse_progress(chunk)
            if p is not None:
                self.progress = p

    def _read_pipe(self, pipe, sink: list[str] | None) -> None:
        with pipe:
            for raw in iter(lambda: pipe.read1(65536), b""):
                text = raw.decode("utf-8", "replace")
                if sink is None:
                    self._add_stderr(text)
                else:
                    with self._lock:
                        sink.append(text)

    def _read_pty(self, master: int) -> None:
        try:
            while True:
                try:
                    raw = os.read(master, 65536)
                except OSError as e:
                    # Linux reports the closed far end of a pseudo-terminal as EIO.
                    if e.errno == errno.EIO:
                        break
                    raise
                if not raw:
                    break
                self._add_stderr(raw.decode("utf-8", "replace"))
        finally:
            os.close(master)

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
        p = self.progress
        if p is None:
            return f"npt: preparing ({self.elapsed:.0f} s)"
        return f"npt: frame {p.done}/{p.total} ({100 * p.fraction:.0f}%, {self.elapsed:.0f} s)"

    def check(self) -> list[str]:
        """After the end: npt's report lines, or an `NptError` with its error message."""
        code = self.poll()
        if code is None:
            raise RuntimeError("NptProcess.check called while npt is still running")
        if code != 0:
            raise NptError(error_message(code, self.stderr, self.cmd))
        return clean_lines(self.stdout) + [
            ln for ln in clean_lines(self.stderr) if ln.startswith("warning:")
        ]


def _open_pty() -> tuple[int, int]:
    import fcntl
    import pty
    import struct
    import termios

    master, slave = pty.openpty()
    # A wide terminal, so the bar and its "N/M frames" are never cut to fit.
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 240, 0, 0))
    return master, slave


def run_to_end(cmd: list[str], on_progress=None) -> list[str]:
    """Run npt synchronously (background mode, scripts); its report lines or an `NptError`."""
    proc = NptProcess(cmd)
    proc.wait(on_progress)
    return proc.check()


if __name__ == "__main__":  # pragma: no cover - a manual check: python runner.py npt transfer ...
    print("\n".join(run_to_end(sys.argv[1:], lambda p: print(p.status_text(), flush=True))))
