"""rangecfg calibrate --camera ... --preview (issue #25 item 3): the venv's OpenCV is headless, so the window is
a helper process run by an interpreter whose OpenCV has a GUI (Debian's python3-opencv for /usr/bin/python3).
Without a display, or with one that does not answer, one line says why and the calibration goes on; under
Xvfb the window appears, shows the camera's frames, and the calibration completes."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from rangecfg.calib_cmds import PREVIEW_TITLE
from rangecfg.preview import gui_python

from conftest import board_views, free_display
from ranged_test import wait_for

BOARD = ["--board", "chess:9x6", "--square-m", "0.025"]
# How many frames of a gradient come before the board in the recording the window test plays: the time it
# has to see one in the window, after the window is up (the calibration starts then). Looking for a board in
# one takes about 70 ms on one core here, so about 10 s, against a screenshot's 0.3 s.
LEAD_FRAMES = 150


def gradient() -> np.ndarray:
    """A frame the screenshot can be compared with: smooth (no board is looked for long in it), and unlike the
    helper's "waiting for frames" placeholder."""
    x = np.linspace(0, 255, 640, dtype=np.float32)[None, :].repeat(480, 0)
    y = np.linspace(0, 255, 480, dtype=np.float32)[:, None].repeat(640, 1)
    return np.dstack([x, y, 255 - x]).astype(np.uint8)


def record(video: Path, frames: list[np.ndarray]) -> Path:
    w = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"FFV1"), 30, (640, 480))
    for img in frames:
        w.write(img)
    w.release()
    return video


@pytest.fixture(scope="module")
def views(tmp_path_factory: pytest.TempPathFactory) -> list[np.ndarray]:
    """Each board view held still for four frames, as a technician holds it."""
    folder = tmp_path_factory.mktemp("views")
    board_views(folder)
    return [img for f in sorted(folder.glob("view*.png")) for img in [cv2.imread(str(f))] * 4]


@pytest.fixture(scope="module")
def stream(tmp_path_factory: pytest.TempPathFactory, views: list[np.ndarray]) -> Path:
    """A recorded camera showing the board: enough views to calibrate."""
    return record(tmp_path_factory.mktemp("stream") / "board.mkv", views)


@pytest.fixture(scope="module")
def lead_stream(tmp_path_factory: pytest.TempPathFactory, views: list[np.ndarray]) -> Path:
    """LEAD_FRAMES of a gradient, then the board."""
    return record(tmp_path_factory.mktemp("stream") / "lead.mkv", [gradient()] * LEAD_FRAMES + views)


def calibrate(stream: Path, out: Path, display: str | None, **kw) -> subprocess.Popen:
    env = dict(os.environ)
    env.pop("DISPLAY", None)
    if display is not None:
        env["DISPLAY"] = display
    return subprocess.Popen([sys.executable, "-m", "rangecfg.cli", "calibrate", "mono", "--camera", str(stream), *BOARD,
                             "-o", str(out), "--preview"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env, **kw)


def finished(p: subprocess.Popen) -> tuple[int, str, str]:
    out, err = p.communicate(timeout=300)
    return p.returncode, out, err


def test_no_display_says_why_and_calibrates(stream: Path, tmp_path: Path) -> None:
    rc, out, err = finished(calibrate(stream, tmp_path / "c.yaml", None))
    assert rc == 0, err
    assert json.loads(out)["views"] >= 6
    assert err.strip() == "rangecfg: --preview: no display (DISPLAY is not set; run it from a desktop session, or " \
                          "over ssh -X): calibrating without the preview", err


def test_a_display_that_does_not_answer_says_why_and_calibrates(stream: Path, tmp_path: Path) -> None:
    display = free_display()
    rc, out, err = finished(calibrate(stream, tmp_path / "c.yaml", display))
    assert rc == 0, err
    assert json.loads(out)["views"] >= 6
    assert err.strip().splitlines() == [f"rangecfg: --preview: cannot open display {display} (no X server listens on "
                                        f"/tmp/.X11-unix/X{display[1:]}): calibrating without the preview"], err
    assert "Traceback" not in err


@pytest.fixture
def xvfb(tmp_path: Path):
    """An X server of our own (Xvfb) on a free display, once its socket is there."""
    for tool in ("Xvfb", "xwininfo", "import"):
        if not shutil.which(tool):
            pytest.skip(f"{tool} is not installed (make deps installs xvfb, x11-utils and imagemagick)")
    display = free_display(150)
    log = (tmp_path / "xvfb.log").open("w")
    proc = subprocess.Popen(["Xvfb", display, "-screen", "0", "1024x768x24", "-nolisten", "tcp"], stdout=log,
                            stderr=log)
    try:
        wait_for(lambda: Path(f"/tmp/.X11-unix/X{display[1:]}").exists(), 60, f"Xvfb's socket for {display}", proc)
        yield display
    finally:
        proc.terminate()
        proc.wait(timeout=20)
        log.close()


def window_geometry(display: str) -> tuple[int, int, int, int] | None:
    """x, y, width, height of the preview window, from xwininfo's tree of the root window; None until it is
    mapped at its frames' size (640x480 and the status strip below)."""
    r = subprocess.run(["xwininfo", "-root", "-tree"], capture_output=True, text=True, check=False,
                       env=dict(os.environ, DISPLAY=display))
    for line in r.stdout.splitlines():
        if f'"{PREVIEW_TITLE}"' in line:
            # 0x400006 "rangecfg calibrate": ()  640x480+0+0  +0+0
            size, _, pos = line.split(")")[-1].split()[0].partition("+")
            w, h = (int(v) for v in size.split("x"))
            x, y = (int(v) for v in pos.split("+"))
            return (x, y, w, h) if w == 640 and 480 < h < 520 else None
    return None


def screenshot(display: str, path: Path) -> np.ndarray | None:
    r = subprocess.run(["import", "-window", "root", str(path)], capture_output=True, check=False,
                       env=dict(os.environ, DISPLAY=display))
    return cv2.imread(str(path)) if r.returncode == 0 else None


def test_the_preview_window_shows_the_frames_under_xvfb(lead_stream: Path, tmp_path: Path, xvfb: str) -> None:
    if gui_python() is None:
        pytest.skip("no OpenCV with a GUI here or for /usr/bin/python3 (make deps installs python3-opencv)")
    p = calibrate(lead_stream, tmp_path / "c.yaml", xvfb)
    try:
        x, y, w, h = wait_for(lambda: window_geometry(xvfb), 120, "the preview window at the frames' size")
        expected = gradient()
        shot_path = tmp_path / "shot.png"

        def showing_the_frame() -> bool:
            shot = screenshot(xvfb, shot_path)
            if shot is None:
                return False
            region = shot[y:y + 480, x:x + 640].astype(np.int16)  # the frame, above the status strip
            return region.shape == expected.shape and float(np.abs(region - expected).mean()) < 8

        wait_for(showing_the_frame, 120, "the screenshot to show the camera's frame in the window")
        print("screenshot:", shot_path)
        # The window goes away while the calibration runs (its helper killed, as a display that closes would):
        # said once, and the calibration goes on.
        helper = wait_for(lambda: children(p.pid), 30, "the preview helper process")[0]
        os.kill(helper, signal.SIGKILL)
    finally:
        rc, out, err = finished(p)
    assert rc == 0, err
    assert json.loads(out)["views"] >= 6
    assert "Traceback" not in err, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rangecfg: --preview: the preview window closed (") and \
        lines[0].endswith("calibrating without it"), err


def children(pid: int) -> list[int]:
    """The processes pid started (Linux lists them per thread)."""
    found = []
    for f in Path(f"/proc/{pid}/task").glob("*/children"):
        try:
            found += [int(x) for x in f.read_text().split()]
        except OSError:
            pass
    return found
