"""The live calibration's preview window, chosen at run time.

The venv installs opencv-python-headless, whose cv2.imshow raises "The function is not implemented". So the
window is shown by a helper process (rangecfg/preview_window.py) run by an interpreter whose OpenCV has a GUI
backend: this one, when its cv2 has one; else Debian's python3-opencv under /usr/bin/python3. A helper also
keeps a display that fails (Qt aborts the process it cannot connect from) from ending the calibration.
The calibration loop never waits for it: a frame the helper has not taken yet is replaced by the next one
(skipped), and a helper that dies is said once and the calibration goes on without it.

Where no preview is possible (no display, a display that cannot be opened, no GUI-capable OpenCV), start()
says why in one line and what to do, and the calibration goes on without one.
"""

from __future__ import annotations

import os
import re
import select
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

HELPER = Path(__file__).with_name("preview_window.py")
HEADER = struct.Struct("!4sIII")  # as preview_window.py reads it
MAGIC = b"RFRM"
# Other interpreters whose OpenCV may have a GUI: Debian's python3-opencv is for the system Python.
SYSTEM_PYTHONS = ("/usr/bin/python3",)
# Frames wider than this are halved before they go down the pipe (a side-by-side pair at 1280 px per side).
MAX_WIDTH_PX = 1280
# How long the helper may take to open its window: an interpreter start, import cv2 and the toolkit's own.
READY_TIMEOUT_S = 20.0
INSTALL_HINT = "apt install python3-opencv"
PROBE = ("import sys, cv2; sys.stdout.write(cv2.getBuildInformation())")


def gui_backend(build_information: str) -> str | None:
    """The GUI backend named in cv2.getBuildInformation() ("QT5", "GTK3", ...); None for NONE (headless)."""
    lines = build_information.splitlines()
    for i, line in enumerate(lines):
        stripped = line.strip()
        if not stripped.startswith("GUI:"):
            continue
        value = stripped[len("GUI:"):].strip()
        if value and value.upper() not in ("NONE", "NO"):
            return value
        # Some builds list the toolkits below an empty "GUI:" line: "GTK+: YES (ver 3.24)".
        for sub in lines[i + 1:]:
            if not sub.startswith("    "):
                break
            name, _, found = sub.strip().partition(":")
            if found.strip().upper().startswith("YES") and name.strip() not in ("OpenGL support", "VTK support"):
                return name.strip()
        return None
    return None


def gui_python() -> tuple[str, str] | None:
    """(interpreter, GUI backend) of an OpenCV that can show windows: this interpreter's, or the system
    Python's (checked in a subprocess: its cv2 is not importable here)."""
    import cv2

    backend = gui_backend(cv2.getBuildInformation())
    if backend:
        return sys.executable, backend
    for python in SYSTEM_PYTHONS:
        if not Path(python).is_file() or Path(python).resolve() == Path(sys.executable).resolve():
            continue
        try:
            # -I: that interpreter's own packages, not this one's PYTHONPATH or user site.
            r = subprocess.run([python, "-I", "-c", PROBE], capture_output=True, text=True, timeout=60, check=False)
        except (OSError, subprocess.TimeoutExpired):
            continue
        backend = gui_backend(r.stdout) if r.returncode == 0 else None
        if backend:
            return python, backend
    return None


def display_problem(display: str | None) -> str | None:
    """Why no window can open on DISPLAY, or None when an X server answers there. Checked by connecting to
    the server's socket: a toolkit that cannot connect may end its process (Qt aborts, GTK exits)."""
    if not display:
        return "no display (DISPLAY is not set; run it from a desktop session, or over ssh -X)"
    m = re.fullmatch(r"(?P<host>[^:]*):(?P<number>\d+)(?:\.\d+)?", display)
    if not m:
        return f"DISPLAY={display} is no display name (expected :0 or HOST:0)"
    host, number = m.group("host"), int(m.group("number"))
    if host in ("", "unix"):
        path = f"/tmp/.X11-unix/X{number}"
        # The server's socket in the file system, or in Linux's abstract namespace (Xorg listens on both).
        for address in (path, "\0" + path):
            with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
                s.settimeout(2)
                try:
                    s.connect(address)
                    return None
                except OSError:
                    continue
        return f"cannot open display {display} (no X server listens on {path})"
    try:
        with socket.create_connection((host, 6000 + number), timeout=2):
            return None
    except OSError as e:
        return f"cannot open display {display} ({e.strerror or e})"


class Preview:
    """A window in a helper process, fed frames by a writer thread through a one-frame slot."""

    def __init__(self, python: str, title: str) -> None:
        self.title = title
        # The helper's standard error (a toolkit's warnings, its reason to fail) goes to a file, read when it
        # fails: a pipe nobody drains could fill and stop it.
        self._log = tempfile.TemporaryFile(mode="w+b")
        self.proc = subprocess.Popen([python, "-I", str(HELPER), title], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, stderr=self._log)
        self._slot: np.ndarray | None = None
        self._cond = threading.Condition()
        self._closing = False
        self.dead = False
        self.said_dead = False
        self.frames_sent = 0
        self.frames_skipped = 0
        self._thread = threading.Thread(target=self._writer, name="preview-writer", daemon=True)

    def wait_ready(self, timeout_s: float = READY_TIMEOUT_S) -> str | None:
        """None once the window is open; else why it did not open (the helper's own last words)."""
        assert self.proc.stdout is not None
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            ready, _, _ = select.select([self.proc.stdout], [], [], 0.1)
            if ready:
                line = self.proc.stdout.readline()
                if line.strip() == b"ready":
                    self._thread.start()
                    return None
                break  # the helper ended (an empty line) or said something else
            if self.proc.poll() is not None:
                break
        self.close()
        return f"the preview window could not be opened ({self.last_words(starting=True)})"

    def last_words(self, starting: bool = False) -> str:
        """The helper's reason: the last line of its standard error that says something. Starting, that is the
        reason even when it was killed (Qt aborts when it cannot connect to the display)."""
        try:
            self._log.seek(0)
            lines = [x.strip() for x in self._log.read().decode("utf-8", "replace").splitlines() if x.strip()]
        except (OSError, ValueError):
            lines = []
        status = self.proc.poll()
        if status is not None and status < 0 and not starting:
            # Killed after it had started: what it wrote before (a toolkit's warnings) is not why.
            try:
                return f"killed by {signal.Signals(-status).name}"
            except ValueError:
                return f"killed by signal {-status}"
        end = "still starting" if status is None else f"exit status {status}" if status >= 0 else \
            f"signal {-status}"
        return f"{lines[-1][:200]}; {end}" if lines else end

    def show(self, img: np.ndarray) -> None:
        """Hands a frame over without waiting: one the helper has not taken yet is replaced (skipped)."""
        if self.dead:
            return
        if img.shape[1] > MAX_WIDTH_PX:
            img = img[::2, ::2]
        with self._cond:
            if self._slot is not None:
                self.frames_skipped += 1
            self._slot = np.ascontiguousarray(img)
            self._cond.notify()

    def _writer(self) -> None:
        assert self.proc.stdin is not None
        while True:
            with self._cond:
                while self._slot is None and not self._closing:
                    self._cond.wait()
                if self._slot is None:
                    return
                img, self._slot = self._slot, None
            h, w = img.shape[:2]
            c = 1 if img.ndim == 2 else img.shape[2]
            try:
                self.proc.stdin.write(HEADER.pack(MAGIC, h, w, c))
                self.proc.stdin.write(img.tobytes())
                self.proc.stdin.flush()
                self.frames_sent += 1
            except (BrokenPipeError, OSError, ValueError):
                self.dead = True  # the window was closed, or the display went away
                return

    def problem(self) -> str | None:
        """Once, when the helper has died: what to tell the user."""
        if self.said_dead or not (self.dead or self.proc.poll() is not None):
            return None
        self.dead = self.said_dead = True
        return f"the preview window closed ({self.last_words()}); calibrating without it"

    def close(self) -> None:
        with self._cond:
            self._closing = True
            self._cond.notify()
        if self._thread.is_alive():
            self._thread.join(timeout=5)
        try:
            if self.proc.stdin:
                self.proc.stdin.close()
        except OSError:
            pass
        try:
            self.proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        if self.proc.stdout:
            self.proc.stdout.close()


def start(title: str) -> tuple[Preview | None, str | None]:
    """The preview, or None and the one-line reason there is none (with what to do about it)."""
    problem = display_problem(os.environ.get("DISPLAY"))
    if problem:
        return None, f"{problem}: calibrating without the preview"
    found = gui_python()
    if found is None:
        return None, (f"this OpenCV has no GUI (opencv-python-headless) and {' or '.join(SYSTEM_PYTHONS)} has no "
                      f"OpenCV with one: calibrating without the preview ({INSTALL_HINT})")
    python, _backend = found
    try:
        p = Preview(python, title)
    except OSError as e:
        return None, f"cannot start {python} for the preview window ({e.strerror}): calibrating without it"
    why = p.wait_ready()
    if why:
        return None, f"{why}: calibrating without it"
    return p, None
