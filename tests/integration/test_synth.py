"""rangecfg synth: recordings with ground truth from a camera model."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np

from rangecfg import synth


def rangecfg(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "rangecfg.cli", *args], capture_output=True, text=True, timeout=300)


def test_truth_matches_the_camera_model(tmp_path: Path) -> None:
    scene = synth.load_scene("distances")
    scene.frames = 5
    info = synth.render_scene(scene, tmp_path)
    truth = [json.loads(x) for x in Path(info["truth"]).read_text().splitlines()]
    assert len(truth) == 5
    o = truth[0]["objects"][0]
    # The projected width of a 0.2 m box at z with f = 600 px is about 120 / z px (distortion aside).
    assert abs(o["bbox"][2] - 600 * 0.2 / o["distance_m"]) < 3
    fs = cv2.FileStorage(info["calibration"], cv2.FILE_STORAGE_READ)
    assert fs.getNode("camera_matrix").mat()[0, 0] == 600.0
    assert fs.getNode("image_width").real() == 640


def test_exposure_gain_scales_the_image(tmp_path: Path) -> None:
    means = []
    for gain in (0.25, 1.0, 4.0):
        scene = synth.load_scene("empty")
        scene.frames = 1
        scene.camera.exposure_gain = gain
        info = synth.render_scene(scene, tmp_path / str(gain))
        cap = cv2.VideoCapture(info["source"][5:])
        ok, img = cap.read()
        assert ok
        means.append(float(img.mean()))
    assert means[0] < means[1] < means[2]
    assert abs(means[0] * 4 - means[1]) / means[1] < 0.1


def test_stereo_pair_is_side_by_side_with_a_stereo_calibration(tmp_path: Path) -> None:
    r = rangecfg("synth", "stereo-approach", "-o", str(tmp_path), "--frames", "2")
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    assert info["source"].startswith("sbs:file:")
    cap = cv2.VideoCapture(info["source"][9:])
    ok, img = cap.read()
    assert ok and img.shape == (480, 1280, 3)
    fs = cv2.FileStorage(info["calibration"], cv2.FILE_STORAGE_READ)
    t = fs.getNode("T").mat()
    assert abs(t[0, 0] + 0.06) < 1e-12
    assert fs.getNode("Q").mat().shape == (4, 4)


def test_crossings_in_truth(tmp_path: Path) -> None:
    info = synth.render_scene(synth.load_scene("crossing"), tmp_path)
    truth = [json.loads(x) for x in Path(info["truth"]).read_text().splitlines()]
    crossings = [c for t in truth for c in t["crossings"]]
    assert [(c["id"], c["direction"]) for c in crossings] == [(1, "in"), (2, "out"), (3, "in")]


def test_png_format_and_noise_is_seeded(tmp_path: Path) -> None:
    for d in ("a", "b"):
        scene = synth.load_scene("multi")
        scene.frames = 2
        synth.render_scene(scene, tmp_path / d, fmt="png")
    a = cv2.imread(str(tmp_path / "a/frames/frame_000001.png"))
    b = cv2.imread(str(tmp_path / "b/frames/frame_000001.png"))
    assert np.array_equal(a, b)


def test_bad_scene_is_a_clear_error(tmp_path: Path) -> None:
    bad = tmp_path / "scene.json"
    bad.write_text(json.dumps({"frames": 10, "objects": [{"class": "red", "size_m": 0.2}]}))
    r = rangecfg("synth", str(bad), "-o", str(tmp_path / "out"))
    assert r.returncode == 2
    assert "objects[0]: missing key 'keyframes'" in r.stderr
    assert "Traceback" not in r.stderr
    r = rangecfg("synth", "no-such-preset", "-o", str(tmp_path / "out"))
    assert r.returncode == 2 and "neither a preset" in r.stderr
    r = rangecfg("synth", "approach", "-o", str(tmp_path / "out"), "--size", "big")
    assert r.returncode == 2 and "--size" in r.stderr


def test_fps_resamples_the_same_motion(tmp_path: Path) -> None:
    r = rangecfg("synth", "approach", "--fps", "15", "-o", str(tmp_path))
    assert r.returncode == 0, r.stderr
    truth = [json.loads(x) for x in (tmp_path / "truth.jsonl").read_text().splitlines()]
    assert len(truth) == 180  # 12 s at 15 fps, not 360 frames
    assert abs(truth[-1]["time_s"] - 179 / 15) < 1e-6
    r = rangecfg("synth", "approach", "--fps", "0", "-o", str(tmp_path))
    assert r.returncode == 2 and "--fps: expected 1 to 240, found 0" in r.stderr
