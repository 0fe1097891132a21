"""No rangecfg command prints a traceback for a user's situation (issue #25): every command of the parser is
walked through missing files, folders given as files, garbage files, unreachable or garbage Modbus servers,
serial devices that are not there, out-of-range numbers and unwritable outputs, with DISPLAY naming a display
that does not exist. Each must end with exit 1 (could not do its work) or 2 (usage), as rangecfg.errors
defines, and one line on standard error saying why: "rangecfg: ..." (or argparse's usage error)."""

from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
import threading
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import pytest

from rangecfg.cli import build_parser

from conftest import board_views, free_display, mono_config
from ranged_test import free_port


@dataclass(frozen=True)
class Case:
    args: tuple[str, ...]  # with {placeholders} of the `world` fixture
    rc: int  # the exit status expected
    why: str = ""  # a word the one-line reason must hold
    env: dict[str, str] = field(default_factory=dict)
    argparse: bool = False  # argparse's own usage error: usage lines, then "rangecfg ...: error: ..."
    report: bool = False  # config check: the reasons are FILE:LINE lines on standard output
    stdout_closed: bool = False  # standard output is a pipe whose reader has gone


def C(*args: str, rc: int, why: str = "", **kw) -> Case:  # noqa: N802  (a table row, read as one)
    return Case(tuple(args), rc, why, **kw)


BOARD = ("--board", "chess:9x6", "--square-m", "0.025")
MARKER = ("--marker", "7", "--size-m", "0.1")
NO_DAEMON = {"RANGED": "/nonexistent/ranged"}
TEACH = ("--object", "red_box", "--box", "10,10,50,50", "--size-m", "0.2")

# Every leaf command of the parser: the test below fails for one that is missing here.
CASES: dict[str, list[Case]] = {
    "synth": [
        C("synth", "{tmp}/missing.json", "-o", "{tmp}/o", rc=2, why="neither a preset"),
        C("synth", "{dir}", "-o", "{tmp}/o", rc=2, why="folder"),
        C("synth", "{rand}.json", "-o", "{tmp}/o", rc=2, why="not a text file"),
        C("synth", "{rand}.toml", "-o", "{tmp}/o", rc=2, why="not a text file"),
        C("synth", "{empty}.json", "-o", "{tmp}/o", rc=2, why="not valid JSON"),
        C("synth", "{list}.json", "-o", "{tmp}/o", rc=2, why="expected a JSON object"),
        C("synth", "{wrong_types}.json", "-o", "{tmp}/o", rc=2, why="camera"),
        C("synth", "{bad_toml}.toml", "-o", "{tmp}/o", rc=2, why="not valid TOML"),
        C("synth", "approach", "--frames", "1", "-o", "/proc/rangecfg-test", rc=2, why="cannot make the folder"),
        C("synth", "approach", "--frames", "1", "-o", "{file}/o", rc=2, why="is a file"),
        C("synth", "approach", "--frames", "1", "-o", "{file}", rc=2, why="is a file"),
        C("synth", "approach", "--fps", "1000", "-o", "{tmp}/o", rc=2, why="--fps"),
        C("synth", "approach", "--exposure", "0", "-o", "{tmp}/o", rc=2, why="--exposure"),
        C("synth", "approach", "--size", "99999x99999", "-o", "{tmp}/o", rc=2, why="--size"),
        C("synth", "approach", "--seed", "-1", "-o", "{tmp}/o", rc=2, why="--seed"),
        C("synth", "approach", "--baseline-m", "-0.1", "-o", "{tmp}/o", rc=2, why="--baseline-m"),
        C("synth", "approach", "--frames", "ten", "-o", "{tmp}/o", rc=2, argparse=True),
    ],
    "calibrate mono": [
        C("calibrate", "mono", "--images", "{tmp}/none*.png", *BOARD, "-o", "{tmp}/c.yaml", rc=2,
          why="no file matches"),
        C("calibrate", "mono", "--images", "{rand}.jpg", *BOARD, "-o", "{tmp}/c.yaml", rc=2, why="not an image"),
        C("calibrate", "mono", "--images", "{dir}", *BOARD, "-o", "{tmp}/c.yaml", rc=2, why="folder"),
        C("calibrate", "mono", "--images", "{views}", *BOARD, "-o", "{file}/c.yaml", rc=2, why="is a file"),
        C("calibrate", "mono", "--images", "{views}", *BOARD, "-o", "{dir}", rc=2, why="folder"),
        C("calibrate", "mono", "--images", "{views}", *BOARD, "-o", "/proc/rangecfg.yaml", rc=2, why="cannot write"),
        C("calibrate", "mono", "--images", "{views}", *BOARD, "-o", "{tmp}/c.yaml", "--report", "/proc/r.png", rc=2,
          why="cannot write"),
        C("calibrate", "mono", "--images", "{views}", *BOARD, "-o", "{tmp}/c.yaml", "--report", "{tmp}/r.txt", rc=2,
          why="extension"),
        C("calibrate", "mono", "--images", "{views}", *BOARD, "-o", "{tmp}/c.yaml", "--min-views", "0", rc=2,
          why="--min-views"),
        C("calibrate", "mono", "--images", "{views}", "--board", "chess:9x6", "--square-m", "5", "-o", "{tmp}/c.yaml",
          rc=2, why="--square-m"),
        C("calibrate", "mono", "--images", "{views}", "--board", "chess:1x1", "--square-m", "0.025",
          "-o", "{tmp}/c.yaml", rc=2, why="--board"),
        C("calibrate", "mono", "--camera", "/dev/video-rangecfg-none", *BOARD, "-o", "{tmp}/c.yaml", rc=1,
          why="no such device"),
        C("calibrate", "mono", "--camera", "{rand}.mkv", *BOARD, "-o", "{tmp}/c.yaml", rc=2, why="not a video"),
        C("calibrate", "mono", "--camera", "{tmp}/missing.mkv", *BOARD, "-o", "{tmp}/c.yaml", rc=2, why="no such"),
        C("calibrate", "mono", "--camera", "{grey_video}", *BOARD, "-o", "{tmp}/c.yaml", rc=2,
          why="too few views"),
        C("calibrate", "mono", "--camera", "0", "--images", "{views}", *BOARD, "-o", "{tmp}/c.yaml", rc=2,
          why="--camera"),
        C("calibrate", "mono", "--images", "{views}", *BOARD, "-o", "{tmp}/c.yaml", "--timeout-s", "x", rc=2,
          argparse=True),
    ],
    "calibrate stereo": [
        C("calibrate", "stereo", "--left", "{views}", "--right", "{tmp}/none*.png", *BOARD, "-o", "{tmp}/s.yaml",
          rc=2, why="no file matches"),
        C("calibrate", "stereo", "--left", "{views}", "--right", "{rand}.jpg", *BOARD, "-o", "{tmp}/s.yaml", rc=2,
          why="pair up"),
        C("calibrate", "stereo", "--left", "{views}", *BOARD, "-o", "{tmp}/s.yaml", rc=2, why="--right"),
        C("calibrate", "stereo", "--camera", "0", "--camera", "1", "--camera", "2", *BOARD, "-o", "{tmp}/s.yaml",
          rc=2, why="at most two"),
        C("calibrate", "stereo", "--left", "{views}", "--right", "{views}", *BOARD, "-o", "/proc/s.yaml", rc=2,
          why="cannot write"),
        C("calibrate", "stereo", "--camera", "/dev/video-rangecfg-none", *BOARD, "-o", "{tmp}/s.yaml", rc=1,
          why="no such device"),
    ],
    "focal": [
        C("focal", "{tmp}/missing.png", "-c", "{cfg}", "--object", "red_box", "--distance-m", "1", rc=2,
          why="no such file"),
        C("focal", "{rand}.png", "-c", "{cfg}", "--object", "red_box", "--distance-m", "1", rc=2, why="not an image"),
        C("focal", "{dir}", "-c", "{cfg}", "--object", "red_box", "--distance-m", "1", rc=2, why="folder"),
        C("focal", "{grey}", "-c", "{tmp}/missing.toml", "--object", "red_box", "--distance-m", "1", rc=2,
          why="no such file"),
        C("focal", "{grey}", "-c", "{dir}", "--object", "red_box", "--distance-m", "1", rc=2, why="folder"),
        C("focal", "{grey}", "-c", "{rand}.toml", "--object", "red_box", "--distance-m", "1", rc=2,
          why="not a text file"),
        C("focal", "{grey}", "-c", "{bad_toml}.toml", "--object", "red_box", "--distance-m", "1", rc=2,
          why="not valid TOML"),
        C("focal", "{grey}", "-c", "{object_5}.toml", "--object", "red_box", "--distance-m", "1", rc=2,
          why="[[object]]"),
        C("focal", "{grey}", "-c", "{cfg}", "--object", "red_box", "--distance-m", "-1", rc=2, why="--distance-m"),
        C("focal", "{grey}", "-c", "{cfg}", "--object", "red_box", "--distance-m", "1", "-o", "{file}/f.yaml", rc=2,
          why="is a file"),
        C("focal", "{grey}", "-c", "{cfg}", "--object", "red_box", "--distance-m", "1", rc=1,
          why="cannot run the daemon", env=NO_DAEMON),
        C("focal", "{grey}", "-c", "{cfg}", "--object", "red_box", "--distance-m", "1", rc=1, why="no record",
          env={"RANGED": "{fake_daemon}"}),
    ],
    "teach": [
        C("teach", "{tmp}/missing.png", *TEACH, "-c", "{cfg}", rc=2, why="no such file"),
        C("teach", "{rand}.png", *TEACH, "-c", "{cfg}", rc=2, why="not an image"),
        C("teach", "{dir}", *TEACH, "-c", "{cfg}", rc=2, why="not a regular file"),
        C("teach", "{grey}", *TEACH, "-c", "{cfg}", rc=2, why="no object found"),  # a flat grey image
        C("teach", "{grey}", *TEACH, "-c", "{tmp}/missing.toml", rc=2, why="no such config"),
        C("teach", "{grey}", *TEACH, "-c", "{dir}", rc=2, why="folder"),
        C("teach", "{grey}", *TEACH, "-c", "{rand}.toml", rc=2, why="not a text file"),
        C("teach", "{grey}", *TEACH, "-c", "{bad_toml}.toml", rc=2, why="not valid TOML"),
        C("teach", "{grey}", *TEACH, "-c", "{object_5}.toml", rc=2, why="[[object]]"),
        C("teach", "{grey}", "--object", "x", "--box", "1,1,2", "--size-m", "0.2", "-c", "{cfg}", rc=2, why="--box"),
        C("teach", "{grey}", "--object", "x", "--box", "10,10,50,50", "--size-m", "-1", "-c", "{cfg}", rc=2,
          why="--size-m"),
        C("teach", "{grey}", "--object", "a b", "--box", "10,10,50,50", "--size-m", "0.2", "-c", "{cfg}", rc=2,
          why="--name"),
        C("teach", "{grey}", *TEACH, "-c", "{cfg}", "--png", "{file}/t.png", rc=2, why="is a file"),
        C("teach", "{grey}", *TEACH, "-c", "{cfg}", "--png", "{tmp}/t.txt", rc=2, why="--png"),
        C("teach", "{grey}", *TEACH, "-c", "{cfg}", "--distance-m", "1", "-o", "{file}/f.yaml", rc=2,
          why="is a file"),
        C("teach", "{grey}", *TEACH, "-c", "{cfg}", "--distance-m", "-1", rc=2, why="--distance-m"),
        C("teach", "{grey}", *TEACH, "-c", "{cfg}", rc=1, why="cannot run the daemon", env=NO_DAEMON),
        C("teach", "{grey}", *TEACH, "-c", "{cfg}", rc=1, why="no proposal", env={"RANGED": "{fake_daemon}"}),
    ],
    "pattern": [
        C("pattern", *BOARD, "-o", "/proc/board.pdf", rc=2, why="cannot write"),
        C("pattern", *BOARD, "-o", "{file}/board.pdf", rc=2, why="is a file"),
        C("pattern", "--board", "chess:9x6", "--square-m", "0", "-o", "{tmp}/b.pdf", rc=2, why="--square-m"),
        C("pattern", "--board", "chess:9x6", "--square-m", "0.5", "-o", "{tmp}/b.pdf", rc=2, why="does not fit"),
        C("pattern", *BOARD, "--paper", "a0", "-o", "{tmp}/b.pdf", rc=2, why="--paper"),
        C("pattern", "--board", "charuco:5x7", "--square-m", "0.025", "--dictionary", "nope", "-o", "{tmp}/b.pdf",
          rc=2, why="--dictionary"),
        C("pattern", "--square-m", "0.025", "-o", "{tmp}/b.pdf", rc=2, why="--board or --marker"),
        C("pattern", *MARKER, "--board", "chess:9x6", "-o", "{tmp}/m.pdf", rc=2, why="--board"),
        C("pattern", *MARKER, "--square-m", "0.02", "-o", "{tmp}/m.pdf", rc=2, why="--square-m"),
        C("pattern", "--marker", "50", "--size-m", "0.1", "-o", "{tmp}/m.pdf", rc=2, why="--marker"),
        C("pattern", "--marker", "-1", "--size-m", "0.1", "-o", "{tmp}/m.pdf", rc=2, why="--marker"),
        C("pattern", "--marker", "7", "-o", "{tmp}/m.pdf", rc=2, why="--size-m"),
        C("pattern", "--marker", "7", "--size-m", "0", "-o", "{tmp}/m.pdf", rc=2, why="--size-m"),
        C("pattern", "--marker", "7", "--size-m", "-0.1", "-o", "{tmp}/m.pdf", rc=2, why="--size-m"),
        C("pattern", "--marker", "7", "--size-m", "nan", "-o", "{tmp}/m.pdf", rc=2, why="--size-m"),
        C("pattern", "--marker", "7", "--size-m", "0.3", "-o", "{tmp}/m.pdf", rc=2, why="does not fit"),
        C("pattern", "--marker", "7", "--size-m", "inf", "-o", "{tmp}/m.pdf", rc=2, why="does not fit"),
        C("pattern", *MARKER, "--dictionary", "nope", "-o", "{tmp}/m.pdf", rc=2, why="--dictionary"),
        C("pattern", *MARKER, "--paper", "a0", "-o", "{tmp}/m.pdf", rc=2, why="--paper"),
        C("pattern", *MARKER, "-o", "/proc/m.pdf", rc=2, why="cannot write"),
        C("pattern", "--marker", "seven", "--size-m", "0.1", "-o", "{tmp}/m.pdf", rc=2, argparse=True),
        C("pattern", "--board", "chess:9x6", "--size-m", "0.1", "-o", "{tmp}/b.pdf", rc=2, why="--size-m"),
    ],
    "config init": [
        C("config", "init", "--use", "mono", "-o", "/proc/ranged.toml", rc=2, why="cannot write"),
        C("config", "init", "--use", "mono", "-o", "{file}/ranged.toml", rc=2, why="is a file"),
        C("config", "init", "--use", "mono", "-o", "{dir}", "--force", rc=2, why="folder"),
        C("config", "init", "--use", "mono", "-o", "{file}", rc=2, why="exists"),
        C("config", "init", "--use", "radar", rc=2, argparse=True),
    ],
    "config check": [
        C("config", "check", "{tmp}/missing.toml", rc=2, why="cannot open", report=True),
        C("config", "check", "{dir}", rc=2, why="folder", report=True),
        C("config", "check", "{rand}.toml", rc=2, why="not UTF-8", report=True),
        C("config", "check", "{bad_toml}.toml", rc=2, why="(syntax)", report=True),
        C("config", "check", "{zone_5}.toml", rc=2, why="zone", report=True),
        C("config", "check", "{garbage_calibration}", rc=2, why="not a readable calibration file", report=True),
    ],
    "config show": [
        C("config", "show", "{tmp}/missing.toml", rc=2, why="no such file"),
        C("config", "show", "{dir}", rc=2, why="folder"),
        C("config", "show", "{rand}.toml", rc=2, why="not a text file"),
        C("config", "show", "{bad_toml}.toml", rc=2, why="not valid TOML"),
        C("config", "show", "--effective", "{damaged_overrides}", rc=2, why="damaged"),
    ],
    "config set": [
        C("config", "set", "{tmp}/missing.toml", "zone.stop.distance_m", "0.7", rc=2, why="no such file"),
        C("config", "set", "{dir}", "zone.stop.distance_m", "0.7", rc=2, why="folder"),
        C("config", "set", "{rand}.toml", "zone.stop.distance_m", "0.7", rc=2, why="not a text file"),
        C("config", "set", "{zone_5}.toml", "zone.stop.distance_m", "0.7", rc=2, why="[[zone]]"),
        C("config", "set", "{camera_5}.toml", "camera.source", "x", rc=2, why="not a table"),
        C("config", "set", "{cfg}", "zone.stop.distance_m", "1e9", rc=2, why="not changed"),
        C("config", "set", "{cfg}", "camera", "x", rc=2, why="TABLE.KEY"),
        C("config", "set", "{cfg}", "zone.nothere.distance_m", "0.7", rc=2, why="no [[zone]] named"),
    ],
    "config overrides": [
        C("config", "overrides", "{tmp}/missing.toml", rc=2, why="no such file"),
        C("config", "overrides", "{dir}", rc=2, why="folder"),
        C("config", "overrides", "{rand}.toml", rc=2, why="not a text file"),
        C("config", "overrides", "{damaged_overrides}", rc=2, why="damaged"),
        C("config", "overrides", "{cfg}", "--apply", "/proc/ranged.toml", rc=2, why="no such file"),
        C("config", "overrides", "{cfg}", "--apply", "{rand}.toml", rc=2, why="not a text file"),
    ],
    "monitor": [
        C("monitor", "--modbus", "{closed}", "--seconds", "1", rc=1, why="cannot connect"),
        C("monitor", "--modbus", "{garbage_server}", "--seconds", "1", "--json", rc=1, why="no data"),
        C("monitor", "--modbus", "{hangup_server}", "--seconds", "1", rc=1, why="no data"),
        C("monitor", "--modbus", "127.0.0.1:99999", rc=2, why="1 to 65535"),
        C("monitor", "--modbus", "a:b:c", rc=2, why="HOST[:PORT]"),
        C("monitor", "--serial", "/dev/tty-rangecfg-none", rc=1, why="no such device"),
        C("monitor", "--serial", "/dev/null", rc=2, why="not a serial port"),
        C("monitor", "--serial", "{dir}", rc=2, why="folder"),
        C("monitor", "--serial", "{file}", rc=2, why="regular file"),
        C("monitor", "--serial", "/dev/tty-rangecfg-none", "--baud", "0", rc=2, why="--baud"),
        C("monitor", "--modbus", "{closed}", "-c", "{tmp}/missing.toml", rc=2, why="no such file"),
        C("monitor", "--modbus", "{closed}", "-c", "{rand}.toml", rc=2, why="not a text file"),
        C("monitor", "--modbus", "{closed}", "-c", "{bad_toml}.toml", rc=2, why="not valid TOML"),
        C("monitor", "--modbus", "{closed}", "--plot", "{file}/p.png", rc=2, why="is a file"),
        C("monitor", "--mqtt", "mqtt://{closed}", "--seconds", "1", rc=1, why="cannot connect"),
        C("monitor", "--mqtt", "http://host", rc=2, why="mqtt://HOST"),
        C("monitor", "--mqtt", "mqtt://host:99999", rc=2, why="--mqtt"),
        C("monitor", "--mqtt", "mqtt://{closed}", "--modbus", "{closed}", rc=2, why="excludes"),
        C("monitor", "--mqtt", "mqtt://{closed}", "--username", "u", "--password-file", "{tmp}/missing", rc=2,
          why="--password-file"),
        C("monitor", "--modbus", "{closed}", "--plot", "{tmp}/p.txt", rc=2, why="extension"),
        C("monitor", "--modbus", "{garbage_server}", "--seconds", "1", "--plot", "/proc/p.png", rc=2,
          why="cannot write"),
        C("monitor", "--modbus", "{closed}", "--seconds", "-1", rc=2, why="--seconds"),
        C("monitor", "--modbus", "{closed}", "--count", "0", rc=2, why="--count"),
        C("monitor", rc=2, why="--modbus", env={"RANGECFG_MODBUS": ""}),
    ],
    "snapshot": [
        C("snapshot", "--url", "{closed}", "-o", "{tmp}/s.png", rc=1, why="no sensor answers"),
        C("snapshot", "--url", "{garbage_server}", "-o", "{tmp}/s.png", rc=1, why="no answer"),
        C("snapshot", "--url", "{hangup_server}", "-o", "{tmp}/s.png", rc=1, why="no answer"),
        C("snapshot", "--url", "ftp://host", "-o", "{tmp}/s.png", rc=2, why="http://HOST:PORT"),
        C("snapshot", "--url", "{closed}", "-o", "{file}/s.png", rc=2, why="is a file"),
        C("snapshot", "--url", "{closed}", "-o", "{tmp}/s.txt", rc=2, why="OpenCV can write"),
        C("snapshot", "-c", "{tmp}/missing.toml", "-o", "{tmp}/s.png", rc=2, why="no such file"),
        C("snapshot", "-c", "{rand}.toml", "-o", "{tmp}/s.png", rc=2, why="not a text file"),
        C("snapshot", "-c", "{bad_toml}.toml", "-o", "{tmp}/s.png", rc=2, why="not valid TOML"),
        C("snapshot", "-c", "{cfg}", "-o", "{tmp}/s.png", rc=2, why="no [outputs.http]"),
        C("snapshot", "--url", "{closed}", rc=2, argparse=True),
    ],
    "view": [
        C("view", "--url", "{closed}", "--no-browser", rc=1, why="no sensor answers"),
        C("view", "--url", "{garbage_server}", "--no-browser", rc=1, why="no answer"),
        C("view", "-c", "{cfg}", rc=2, why="no [outputs.http]"),
        C("view", "-c", "{dir}", rc=2, why="folder"),
    ],
    "counts": [
        C("counts", "reset", rc=2, why="--modbus", env={"RANGECFG_MODBUS": ""}),
        C("counts", "reset", "--modbus", "{closed}", rc=1, why="cannot connect"),
        C("counts", "reset", "--modbus", "{garbage_server}", rc=1, why="no valid answer"),
        C("counts", "reset", "--modbus", "{hangup_server}", rc=1, why="no valid answer"),
        C("counts", "reset", "--modbus", "{closed}", "--unit", "300", rc=2, why="--unit"),
        C("counts", "reset", "--modbus", "{closed}", "--line", "99", rc=2, why="--line"),
        C("counts", "reset", "--modbus", "127.0.0.1:0", rc=2, why="1 to 65535"),
        C("counts", "zero", rc=2, argparse=True),
    ],
    "cameras": [
        C("cameras", rc=1, why="cannot run", env=NO_DAEMON),
        C("cameras", "--json", rc=1, why="not JSON", env={"RANGED": "{fake_daemon}"}),
        C("cameras", "--xml", rc=2, argparse=True),
    ],
    "registers": [
        C("registers", rc=0, env=NO_DAEMON),  # the package's copy of the map
        C("registers", "--json", rc=0, why="rangecfg's copy", env={"RANGED": "{fake_daemon}"}),
        C("registers", rc=1, stdout_closed=True),  # rangecfg registers | a reader gone: quiet
        C("registers", "--xml", rc=2, argparse=True),
    ],
}


def leaf_commands(parser: argparse.ArgumentParser, prefix: str = "") -> Iterator[str]:
    """"synth", "calibrate mono", "config set", ...: every command a user can run, from the parser itself."""
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]  # noqa: SLF001
    if not subs:
        yield prefix.strip()
        return
    for name, sub in subs[0].choices.items():
        yield from leaf_commands(sub, f"{prefix} {name}")


def test_every_command_is_walked() -> None:
    commands = set(leaf_commands(build_parser()))
    assert len(commands) >= 12
    missing = sorted(commands - set(CASES))
    assert not missing, f"commands with no case in test_no_traceback.CASES: {missing}"
    assert not set(CASES) - commands, "cases of commands the parser no longer has"
    for command, cases in CASES.items():
        assert any(c.rc != 0 for c in cases), f"{command}: no case where it must fail"


def _serve(handle) -> str:
    """A TCP server on 127.0.0.1 that gives each connection to `handle` in a thread; its HOST:PORT."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(16)

    def accept() -> None:
        while True:
            try:
                conn, _ = srv.accept()
            except OSError:
                return
            threading.Thread(target=handle, args=(conn,), daemon=True).start()

    threading.Thread(target=accept, daemon=True).start()
    return f"127.0.0.1:{srv.getsockname()[1]}"


def _garbage(conn: socket.socket) -> None:
    """Answers every request with random bytes: something listens, but it is no Modbus server."""
    rng = np.random.default_rng(7)
    with conn:
        try:
            while conn.recv(1024):
                conn.sendall(rng.integers(0, 256, 64, dtype=np.uint8).tobytes())
        except OSError:
            pass


def _hangup(conn: socket.socket) -> None:
    """Accepts, then closes at once: a port that refuses to talk."""
    conn.close()


@pytest.fixture(scope="module")
def world(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    """The files, servers and names the cases' placeholders stand for."""
    tmp = tmp_path_factory.mktemp("world")
    rng = np.random.default_rng(25)
    w = {"tmp": str(tmp)}

    def file(name: str, data: bytes | str) -> str:
        p = tmp / name
        p.write_bytes(data if isinstance(data, bytes) else data.encode())
        return str(p.with_suffix("")) if p.suffix in (".json", ".toml", ".jpg", ".png", ".mkv") else str(p)

    random_bytes = b"\x86" + rng.integers(0, 256, 4096, dtype=np.uint8).tobytes()  # never UTF-8 at byte 0
    for suffix in (".json", ".toml", ".jpg", ".png", ".mkv"):
        w["rand"] = file("random" + suffix, random_bytes)
    w["empty"] = file("empty.json", b"")
    w["list"] = file("list.json", "[1, 2]")
    w["wrong_types"] = file("wrong_types.json", '{"frames": 2, "camera": 5}')
    w["bad_toml"] = file("bad_toml.toml", "a = [\n")
    w["object_5"] = file("object_5.toml", "object = 5\n")
    w["zone_5"] = file("zone_5.toml", '[camera]\nsource = "v4l2:/dev/video0"\nzone = 5\n')
    w["camera_5"] = file("camera_5.toml", "camera = 5\n")
    (tmp / "folder").mkdir()
    w["dir"] = str(tmp / "folder")
    w["file"] = file("plain.txt", "not a folder\n")
    w["views"] = board_views(tmp / "views")
    grey = np.full((480, 640, 3), 90, np.uint8)
    cv2.imwrite(str(tmp / "grey.png"), grey)
    w["grey"] = str(tmp / "grey.png")
    vw = cv2.VideoWriter(str(tmp / "grey.mkv"), cv2.VideoWriter_fourcc(*"FFV1"), 10, (640, 480))
    for _ in range(5):
        vw.write(grey)
    vw.release()
    w["grey_video"] = str(tmp / "grey.mkv")
    w["cfg"] = str(mono_config(tmp, "file:/nonexistent.mkv", str(tmp / "calib.yaml")))
    (tmp / "garbage.yaml").write_bytes(b"%YAML:1.0\ncamera_matrix: [1, 2\n")
    (tmp / "other").mkdir()
    w["garbage_calibration"] = str(mono_config(tmp / "other", "v4l2:/dev/video0", str(tmp / "garbage.yaml")))
    state = tmp / "state"
    state.mkdir()
    (state / "settings.json").write_bytes(random_bytes)
    damaged = tmp / "damaged.toml"
    damaged.write_text(Path(w["cfg"]).read_text() + f'\n[state]\npath = "{state}"\n')
    w["damaged_overrides"] = str(damaged)
    fake = tmp / "fake-ranged"
    fake.write_text("#!/bin/sh\necho 'not the daemon'\n")
    fake.chmod(0o755)
    w["fake_daemon"] = str(fake)
    w["closed"] = f"127.0.0.1:{free_port()}"
    w["garbage_server"] = _serve(_garbage)
    w["hangup_server"] = _serve(_hangup)
    w["display"] = free_display()
    return w


ALL = [(command, case) for command, cases in CASES.items() for case in cases]


@pytest.mark.parametrize("command, case", ALL, ids=[f"{c}: {' '.join(k.args[len(c.split()):])}"[:90] for c, k in ALL])
def test_a_users_situation_is_one_line_and_an_exit_status(world: dict[str, str], command: str, case: Case) -> None:
    args = [a.format(**world) for a in case.args]
    env = dict(os.environ, DISPLAY=world["display"])
    env.update({k: v.format(**world) for k, v in case.env.items()})
    stdout = subprocess.PIPE
    read_end = None
    if case.stdout_closed:
        read_end, stdout = os.pipe()
        os.close(read_end)  # the reader is gone before the command writes
    r = subprocess.run([sys.executable, "-m", "rangecfg.cli", *args], stdout=stdout, stderr=subprocess.PIPE,
                       text=True, env=env, timeout=120, cwd=world["tmp"])
    if case.stdout_closed:
        os.close(stdout)
    err = r.stderr
    shown = f"rangecfg {' '.join(args)}\nexit {r.returncode}\nstderr: {err}\nstdout: {(r.stdout or '')[:800]}"
    assert "Traceback" not in err and "internal error" not in err, shown
    assert r.returncode == case.rc, shown
    lines = err.strip().splitlines()
    if case.argparse:
        assert lines and lines[-1].startswith("rangecfg") and ": error: " in lines[-1], shown
    elif case.report:
        # config check: FILE:LINE: key: message lines on standard output, as the daemon's --check-config.
        assert not lines, shown
        assert any(case.why in x for x in r.stdout.splitlines() if ":" in x), shown
    elif case.rc == 0 and not case.why:
        assert not lines, shown
    elif case.stdout_closed:
        assert not lines, shown  # nothing to say: the reader went away on purpose
    else:
        assert len(lines) == 1 and lines[0].startswith("rangecfg: "), shown
        assert case.why in lines[0], shown
