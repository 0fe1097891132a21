"""Config files a careless user or an attacker hands over: both readers refuse each one the same way, with
FILE:LINE: KEY: message and exit 2, at once, and never a traceback, a hang or an abort.

Made here rather than kept in tests/data: FIFOs, devices, folders and files of hundreds of kilobytes.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

from ranged_test import run_ranged

HEAD = '[camera]\nsource = "v4l2:/dev/video0"\nfocal_px = 600\n'
COUNT = '[camera]\nsource = "v4l2:/dev/video0"\n[motion]\nenabled = true\n[[line]]\nname = "door"\n'


def text(body: str | bytes) -> Callable[[Path], Path]:
    def make(p: Path) -> Path:
        p.write_bytes(body if isinstance(body, bytes) else body.encode())
        return p
    return make


def fifo(p: Path) -> Path:
    os.mkfifo(p)
    return p


def folder(p: Path) -> Path:
    p.mkdir()
    return p


def link_to(target: str) -> Callable[[Path], Path]:
    def make(p: Path) -> Path:
        p.symlink_to(target)
        return p
    return make


def garbage_calibration(p: Path) -> Path:
    cal = p.with_name("garbage.yaml")
    cal.write_bytes(bytes(range(256)) * 12)
    p.write_text(f'[camera]\nsource = "v4l2:/dev/video0"\ncalibration = "{cal}"\n')
    return p


# name: (how the file is made, the verdicts expected from both: {(line, key)}, words in every message)
CASES: dict[str, tuple[Callable[[Path], Path], set[tuple[int, str]], str]] = {
    "nan and inf pixels": (text(COUNT + 'from_px = [nan, 0]\nto_px = [10, inf]\n'),
                           {(7, "line.door.from_px"), (8, "line.door.to_px")}, "finite"),
    "1e11 pixels": (text(COUNT + 'from_px = [1e11, 0]\nto_px = [10, 10]\n'), {(7, "line.door.from_px")}, "at most"),
    "/dev/zero": (link_to("/dev/zero"), {(0, "(file)")}, "character device"),
    "a FIFO with no writer": (fifo, {(0, "(file)")}, "FIFO"),
    "a folder": (folder, {(0, "(file)")}, "folder"),
    "over the size limit": (text(HEAD + "# " + "x" * 300_000 + "\n"), {(0, "(file)")}, "at most 262144 bytes"),
    "a 100 kB key": (text(HEAD + "k" * 100_000 + " = 1\n"), {(4, "camera." + "k" * 100_000)}, "unknown key"),
    "nested 257 deep": (text(HEAD + "a = " + "[" * 257 + "]" * 257 + "\n"), {(4, "(syntax)")}, ""),
    "nested 5000 deep": (text(HEAD + "a = " + "[" * 5000 + "]" * 5000 + "\n"), {(4, "(syntax)")}, ""),
    "not UTF-8": (text(HEAD.encode() + b"# caf\xe9\n"), {(4, "(syntax)")}, ""),
    "a garbage calibration file": (garbage_calibration, {(3, "camera.calibration")}, "not a readable calibration"),
}


def verdicts(out: str) -> tuple[set[tuple[int, str]], list[str]]:
    found, messages = set(), []
    for line in out.splitlines():
        # FILE:LINE: KEY: message (the key may hold ": " only if a user wrote one; these do not)
        _, ln, rest = line.split(":", 2)
        key, _, message = rest.strip().partition(": ")
        if message.startswith("warning: "):
            continue  # not a refusal: what start-up runs with as a fault (these name a camera not here)
        found.add((int(ln), key))
        messages.append(message)
    return found, messages


@pytest.mark.parametrize("case", list(CASES))
def test_both_readers_refuse_it_the_same_way(case: str, tmp_path: Path) -> None:
    make, expected, words = CASES[case]
    path = make(tmp_path / "ranged.toml")
    daemon = run_ranged(["--check-config", "-c", str(path)], timeout=60)
    tool = subprocess.run([sys.executable, "-m", "rangecfg.cli", "config", "check", str(path)], capture_output=True,
                          text=True, check=False, timeout=60)
    for name, r in (("ranged", daemon), ("rangecfg", tool)):
        assert r.returncode == 2, (name, r.stdout, r.stderr)
        assert "Traceback" not in r.stderr and "terminate" not in r.stderr, (name, r.stderr)
    d, dm = verdicts(daemon.stdout.replace(str(path), "F"))
    t, tm = verdicts(tool.stdout.replace(str(path), "F"))
    # A long key is shortened alike in both: compare what they print.
    shown = {(ln, k if len(k) <= 80 else f"{k[:60]}... ({len(k)} characters)") for ln, k in expected}
    assert d == t == shown, (daemon.stdout[:400], tool.stdout[:400])
    assert all(words in m for m in dm + tm), (dm, tm)
    assert all(len(line) < 400 for line in (daemon.stdout + tool.stdout).splitlines())


def test_a_utf8_byte_order_mark_is_accepted_by_both(tmp_path: Path) -> None:
    path = tmp_path / "ranged.toml"
    path.write_bytes(b"\xef\xbb\xbf" + HEAD.encode())
    daemon = run_ranged(["--check-config", "-c", str(path)])
    tool = subprocess.run([sys.executable, "-m", "rangecfg.cli", "config", "check", str(path)], capture_output=True,
                          text=True, check=False)
    assert daemon.returncode == tool.returncode == 0, (daemon.stdout, tool.stdout, tool.stderr)


def test_the_daemon_refuses_a_device_as_its_config_at_start(tmp_path: Path) -> None:
    path = tmp_path / "ranged.toml"
    path.symlink_to("/dev/zero")
    r = run_ranged(["-c", str(path)], timeout=60)
    assert r.returncode == 2, r.stderr
    assert f"{path}:0: (file): expected a regular file, found a character device" in r.stderr, r.stderr
