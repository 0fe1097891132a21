"""Helpers shared by the integration tests (tests/integration) and the VM tests (tests/vm).

Importable as `ranged_test`: each suite's conftest.py puts this folder on sys.path.

The waits here are for scripting a running daemon by what it has done, not by the wall clock: a test that
means "after frame 300" waits until the daemon's JSON-lines record (or the simulated GPIO chip's log)
shows frame 300, with a deadline generous enough for a loaded machine, and fails with a message saying
what it waited for. A fixed sleep instead assumes a frame rate the machine may not keep.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

ROOT = Path(__file__).resolve().parents[2]
# The daemon under test: RANGED names another build (a reference binary, the libgpiod 2 build).
RANGED = Path(os.environ.get("RANGED", ROOT / "build" / "ranged"))

# Long enough for a few hundred frames at the recorded rate on a machine whose cores are all busy; a
# wait that passes returns as soon as its condition holds, so only a failing test pays for it.
DEADLINE_S = 120.0

T = TypeVar("T")


def write_config(path: Path, text: str, faults: str | None = None) -> Path:
    """Writes a config; `faults` ("[faults]\\nkey = value\\n") is merged into its [faults] table, or appended."""
    if faults is not None:
        if "[faults]" in text:
            text = text.replace("[faults]\n", faults)
        else:
            text += "\n" + faults
    path.write_text(text, encoding="utf-8")
    return path


def run_ranged(args: list[str], timeout: float = 120, **kw: Any) -> subprocess.CompletedProcess:
    return subprocess.run([str(RANGED), *args], capture_output=True, text=True, timeout=timeout, check=False, **kw)


def read_jsonl(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines() if line.strip()]


def read_jsonl_so_far(path: Path) -> list[dict]:
    """The complete records of a file another process is still writing: none while it does not exist yet,
    and not a last line caught half-written."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return []
    lines = text.split("\n")[:-1]  # what follows the last newline is not a whole record yet
    return [json.loads(line) for line in lines if line.strip()]


def wait_for(predicate: Callable[[], T], timeout_s: float, what: str,
             proc: subprocess.Popen | None = None) -> T:
    """Polls predicate until it returns something true, and returns that. Fails after timeout_s saying what
    it waited for, or at once when proc (the daemon whose work it waits for) has exited without it."""
    deadline = time.monotonic() + timeout_s
    while True:
        exited = proc is not None and proc.poll() is not None
        value = predicate()  # after the poll: what the process wrote before it exited counts
        if value:
            return value
        if exited:
            raise AssertionError(f"ranged exited (status {proc.returncode}) before {what}")
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
        time.sleep(0.02)


def wait_for_record(path: Path, predicate: Callable[[dict], bool], what: str, timeout_s: float = DEADLINE_S,
                    proc: subprocess.Popen | None = None) -> dict:
    """Waits until the JSON-lines file at path (--jsonl records, the simulated GPIO chip's log) has a record
    for which predicate holds; returns the first such record."""
    def found() -> dict | None:
        return next((r for r in read_jsonl_so_far(path) if predicate(r)), None)

    return wait_for(found, timeout_s, f"{what} in {path.name}", proc)


def wait_for_frame(path: Path, frame: int, timeout_s: float = DEADLINE_S,
                   proc: subprocess.Popen | None = None) -> dict:
    """Waits until the JSON-lines file at path has a record of frame `frame` or later; returns it."""
    return wait_for_record(path, lambda r: r["frame"] >= frame, f"a record of frame {frame} or later",
                           timeout_s, proc)


def wait_for_text(path: Path, text: str, timeout_s: float = DEADLINE_S, proc: subprocess.Popen | None = None,
                  count: int = 1) -> str:
    """Waits until the file at path (a daemon's stderr sent to a file) holds text `count` times; returns the file."""
    def found() -> str | None:
        content = path.read_text(encoding="utf-8", errors="replace") if path.exists() else ""
        return content if content.count(text) >= count else None

    return wait_for(found, timeout_s, f"{text!r} in {path.name}", proc)


def start_ranged(args: list[str], stderr: Path) -> subprocess.Popen:
    """The daemon in the background with its stderr going to a file, for wait_for_text while it runs."""
    with stderr.open("w", encoding="utf-8") as f:
        return subprocess.Popen([str(RANGED), *args], stdout=subprocess.DEVNULL, stderr=f, text=True)


def press_sim_input(chip_log: Path, line: int, stderr: Path, answer: str, proc: subprocess.Popen) -> None:
    """Presses input `line` of the simulated GPIO chip whose log is chip_log (it reads FILE.inputs) and holds it
    until the daemon's stderr says `answer`: the daemon reads inputs once a frame and acts on a press it has
    seen for debounce_ms, so a hold of fixed length is too short when frames are slow. Then releases it."""
    inputs = Path(str(chip_log) + ".inputs")
    inputs.write_text(f"{line} 1\n", encoding="utf-8")
    wait_for_text(stderr, answer, proc=proc)
    inputs.write_text(f"{line} 0\n", encoding="utf-8")


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on now (the daemon binds it next)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def read_all(port: str, stop: threading.Event, sink: list[bytes]) -> None:
    """Reads a serial port (a pty's end) into sink until stop is set, then what is left."""
    import serial

    with serial.Serial(port, 115200, timeout=0.2) as s:
        while not stop.is_set():
            data = s.read(4096)
            if data:
                sink.append(data)
        sink.append(s.read(65536))
