"""Fixtures for integration tests: the built daemon, synthesized recordings (rendered once per session)."""

from __future__ import annotations

import contextlib
import fcntl
import itertools
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from rangecfg import synth
from rangecfg.demo_object import object_toml

# The helpers shared with the VM tests (tests/support/ranged_test.py), importable from here and from the
# test modules however pytest is started.
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "support"))
from ranged_test import RANGED, ROOT, read_jsonl, write_config  # noqa: E402

SHARED_DATA = Path(os.environ.get("RANGED_SHARED_DATA", ROOT.parent / "shared" / "data"))


def pytest_configure(config: pytest.Config) -> None:
    if not RANGED.is_file():
        raise pytest.UsageError(f"{RANGED} is not built: run make first")


def shared_data(*parts: str) -> Path:
    """A file of ../shared/data (real recordings and images); skips loudly where the folder is absent."""
    p = SHARED_DATA.joinpath(*parts)
    if not p.exists():
        pytest.skip(f"{p} not found: the shared data folder is expected beside the repository "
                    "(or set RANGED_SHARED_DATA)")
    return p


@pytest.fixture(scope="session")
def ranged_bin() -> Path:
    return RANGED


# Scenes up to this length are rendered whole once, and shorter lengths cut from them.
WHOLE_RENDER_FRAMES = 400


def _shared_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder all workers of this run share (pytest-xdist gives each worker its own basetemp under the
    run's folder), so that a scene is rendered once per run, not once per worker."""
    base = tmp_path_factory.getbasetemp()
    root = (base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base) / "recordings"
    root.mkdir(parents=True, exist_ok=True)
    return root


@contextlib.contextmanager
def _locked(path: Path):
    with open(path, "a+") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def _first_frames(full: dict, out: Path, frames: int) -> dict:
    """The first `frames` frames of a rendered scene, as if rendered with that length: a scene's motion is
    in seconds and its noise drawn frame by frame, so a shorter render is exactly a prefix of a longer one
    (pixel for pixel, truth line for truth line). Saves rendering the same frames again for each length."""
    src = Path(full["dir"])
    tmp = out.with_name(out.name + ".part")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    shutil.copy(src / "calib.yaml", tmp / "calib.yaml")
    lines = (src / "truth.jsonl").read_text(encoding="utf-8").splitlines(keepends=True)
    (tmp / "truth.jsonl").write_text("".join(lines[:frames]), encoding="utf-8")
    meta = json.loads((src / "scene.json").read_text(encoding="utf-8"))
    meta["frames"] = frames
    (tmp / "scene.json").write_text(json.dumps(meta, indent=2) + "\n", encoding="utf-8")
    # Re-encoded in the lossless FFV1 of synth: the copy has the same pixels.
    cap = cv2.VideoCapture(str(src / "video.mkv"))
    writer = None
    for _ in range(frames):
        ok, img = cap.read()
        assert ok, f"{src / 'video.mkv'} has fewer than {frames} frames"
        if writer is None:
            writer = cv2.VideoWriter(str(tmp / "video.mkv"), cv2.VideoWriter_fourcc(*"FFV1"), meta["fps"],
                                     (img.shape[1], img.shape[0]))
        writer.write(img)
    assert writer is not None
    writer.release()
    tmp.rename(out)
    replaced = str(src)
    return {k: (v.replace(replaced, str(out)) if isinstance(v, str) else v) for k, v in full.items()} | {
        "frames": frames, "dir": out}


@pytest.fixture(scope="session")
def recordings(tmp_path_factory: pytest.TempPathFactory):
    """Renders a scene on first use and keeps it for the run, shared by the workers: recordings("approach",
    frames=90). A length under the scene's own is cut from the scene's whole render."""
    root = _shared_root(tmp_path_factory)
    cache: dict[tuple, dict] = {}

    def render(preset: str, frames: int | None, exposure: float | None, fmt: str) -> dict:
        out = root / f"{preset}-{frames}-{exposure}-{fmt}"
        info_file = out / "info.json"
        with _locked(root / f"{out.name}.lock"):
            if info_file.exists():
                info = json.loads(info_file.read_text(encoding="utf-8"))
                info["dir"] = Path(info["dir"])
                return info
            scene = synth.load_scene(preset)
            whole = scene.frames
            # Cut from the whole render where it is short (or the cut is most of it); a few PNG frames of a
            # long scene are rendered alone.
            if frames and frames < whole and fmt == "video" and (whole <= WHOLE_RENDER_FRAMES or 4 * frames >= whole):
                info = _first_frames(render(preset, None, exposure, fmt), out, frames)
            else:
                if frames:
                    scene.frames = frames
                if exposure:
                    scene.camera.exposure_gain = exposure
                info = synth.render_scene(scene, out, fmt=fmt)
                info["dir"] = out
            info_file.write_text(json.dumps({**info, "dir": str(out)}), encoding="utf-8")
            return info

    def get(preset: str, frames: int | None = None, exposure: float | None = None, fmt: str = "video") -> dict:
        key = (preset, frames, exposure, fmt)
        if key not in cache:
            cache[key] = render(preset, frames, exposure, fmt)
        return cache[key]

    return get


def mono_config(tmp: Path, source: str, calibration: str, extra: str = "") -> Path:
    return write_config(tmp / "ranged.toml", f"""
[camera]
source = "{source}"
calibration = "{calibration}"

{object_toml()}
[[zone]]
name = "stop"
kind = "stop"
distance_m = 0.80
{extra}
""")


def hallway_config(path: Path, extra: str = "") -> Path:
    """Motion counting on the real hallway recording (shared data), its one line across the middle, with
    defaults: the config several suites run the real video with."""
    video = shared_data("video", "hallway.mpg")
    return write_config(path, f"""[camera]
source = "file:{video}"
[motion]
enabled = true
[[line]]
name = "middle"
from_px = [0, 144]
to_px = [383, 144]
{extra}
""")


def calibration_1280x720(path: Path) -> Path:
    """A mono calibration made for 1280x720: the synthesized recordings are 640x480."""
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", 1280)
    fs.write("image_height", 720)
    fs.write("camera_matrix", np.array([[900.0, 0, 640], [0, 900, 360], [0, 0, 1]]))
    fs.release()
    return path


def board_views(folder: Path) -> str:
    """Eight views of a chess:9x6 board of 25 mm squares through a 600 px camera, 640x480: the board left and
    right, up and down, near and far, a little tilted; different enough that the live collector keeps each."""
    sq = 40  # texture pixels per square; the board has a one-square white margin
    tex = np.full((9 * sq, 12 * sq), 255, np.uint8)
    for j in range(7):
        for i in range(10):
            if (i + j) % 2 == 0:
                tex[sq + j * sq:sq + (j + 1) * sq, sq + i * sq:sq + (i + 1) * sq] = 0
    k = np.array([[600.0, 0, 319.5], [0, 600.0, 239.5], [0, 0, 1]])
    to_m = np.diag([0.025 / sq, 0.025 / sq, 1.0])
    half_m = np.array([6 * sq, 4.5 * sq]) * 0.025 / sq  # the texture's centre
    rng = np.random.default_rng(5)
    folder.mkdir(parents=True, exist_ok=True)
    for v, (x_m, y_m, z_m) in enumerate(itertools.product((-0.07, 0.07), (-0.05, 0.05), (0.5, 0.7))):
        rvec = rng.uniform(-0.25, 0.25, 3) * (1, 1, 0.5)
        r, _ = cv2.Rodrigues(rvec)
        t = np.array([x_m, y_m, z_m]) - r[:, :2] @ half_m  # the board's centre at (x, y, z)
        h = k @ np.column_stack([r[:, 0], r[:, 1], t]) @ to_m
        img = cv2.warpPerspective(tex, h, (640, 480), borderValue=128)
        cv2.imwrite(str(folder / f"view{v:02d}.png"), cv2.GaussianBlur(img, (3, 3), 0.7))
    return f"{folder}/view*.png"


def free_display(first: int = 99) -> str:
    """A display number no X server has, from `first` on: for a DISPLAY that names no display, or one for an
    Xvfb to start on (the tests take those from 150 on, so that the two never meet)."""
    n = first
    while Path(f"/tmp/.X11-unix/X{n}").exists() or Path(f"/tmp/.X{n}-lock").exists():
        n += 1
    return f":{n}"


def read_truth(info: dict) -> list[dict]:
    return read_jsonl(Path(info["truth"]))


class PtyPair:
    """Two linked pseudo-terminals made by socat: what is written to one end is read at the other."""

    def __init__(self, folder: Path) -> None:
        if not shutil.which("socat"):
            pytest.skip("socat is not installed (make deps installs it)")
        self.a = folder / "tty-a"
        self.b = folder / "tty-b"
        self.proc = subprocess.Popen(
            ["socat", "-d", "-d", f"pty,raw,echo=0,link={self.a}", f"pty,raw,echo=0,link={self.b}"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        deadline = time.monotonic() + 5
        while not (self.a.exists() and self.b.exists()):
            if time.monotonic() > deadline:
                self.close()
                raise RuntimeError("socat did not create the pty pair")
            time.sleep(0.02)
        # socat ends the pair when the last opener of a side closes it (the master then reads EIO), so this
        # keeps side b open for the pair's life: clients can open and close it in turn. It never reads.
        self._hold = os.open(self.b, os.O_RDWR | os.O_NOCTTY)

    def close(self) -> None:
        if getattr(self, "_hold", None) is not None:
            os.close(self._hold)
        self.proc.terminate()
        self.proc.wait(timeout=5)


@pytest.fixture
def pty_pair(tmp_path: Path):
    pair = PtyPair(tmp_path)
    yield pair
    pair.close()
