"""rangecfg synth: recordings with ground truth from a camera model."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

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


# ---- ArUco markers (the marker preset) ----

MARKER_SIDE_M = synth.MARKER_PRESET["size_m"]
# OpenCV's marker corners for SOLVEPNP_IPPE_SQUARE, in the detector's order (top left, top right, bottom right,
# bottom left).
MARKER_OBJECT_POINTS = np.array([[-1, 1, 0], [1, 1, 0], [1, -1, 0], [-1, -1, 0]], np.float64) * MARKER_SIDE_M / 2


def _aruco_detector() -> cv2.aruco.ArucoDetector:
    detector = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50),
                                       cv2.aruco.DetectorParameters())
    params = detector.getDetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    detector.setDetectorParameters(params)
    return detector


def _edge_fit_corners(gray: np.ndarray, corners: np.ndarray, k: np.ndarray, d: np.ndarray) -> np.ndarray:
    """The black square's corners as the meeting points of its four sides, each side a straight line fitted to
    its edge points in undistorted (normalized) coordinates. An edge point is found across the edge from the
    area under the profile between ink and paper, which is exact for any blur that keeps the light (the
    pixels' own area here). Corner detectors refine an L corner towards its inside; the sides do not."""
    g = gray.astype(np.float32)
    centre = corners.mean(axis=0)
    cell = np.linalg.norm(corners - np.roll(corners, 1, axis=0), axis=1).min() / 6  # 4x4 bits and the border
    step = 0.1
    ts = np.arange(-0.6 * cell, 0.6 * cell + 1e-9, step)  # inside the one-cell border, out into the quiet zone
    lines = []
    for i in range(4):
        a, b = corners[i], corners[(i + 1) % 4]
        u = (b - a) / np.linalg.norm(b - a)
        n = np.array([u[1], -u[0]])
        if np.dot(n, (a + b) / 2 - centre) < 0:
            n = -n  # outwards
        pts = a + np.linspace(0.25, 0.75, 25)[:, None] * (b - a)  # clear of the corners
        at = pts[:, None, :] + ts[None, :, None] * n
        prof = cv2.remap(g, at[..., 0].astype(np.float32), at[..., 1].astype(np.float32), cv2.INTER_LINEAR)
        q = max(2, len(ts) // 6)
        ink, paper = prof[:, :q].mean(axis=1, keepdims=True), prof[:, -q:].mean(axis=1, keepdims=True)
        whiteness = (prof - ink) / (paper - ink)  # not clipped: clipping the noise would bias the area
        # The area under a step at t_e from ts[0] to ts[-1] is ts[-1] - t_e (trapezoids).
        t_edge = ts[-1] - (whiteness.sum(axis=1) - (whiteness[:, 0] + whiteness[:, -1]) / 2) * step
        edge = (pts + t_edge[:, None] * n).reshape(-1, 1, 2)
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-12)
        und = cv2.undistortPointsIter(edge, k, d, None, None, crit).reshape(-1, 2)
        mean = und.mean(axis=0)
        normal = np.linalg.svd(und - mean)[2][1]
        lines.append((normal, float(normal @ mean)))
    return np.array([np.linalg.solve(np.array([lines[i - 1][0], lines[i][0]]), [lines[i - 1][1], lines[i][1]])
                     for i in range(4)])


@pytest.fixture(scope="module")
def marker_holds(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The marker preset with one frame a hold (the same positions, turns and camera): 16 PNG frames, rendered by
    the command line from a scene file."""
    tmp = tmp_path_factory.mktemp("marker")
    scene = tmp / "marker-holds.json"
    scene.write_text(json.dumps(synth._marker(hold=1)))
    r = rangecfg("synth", str(scene), "-o", str(tmp / "rec"), "--format", "png")
    assert r.returncode == 0, r.stderr
    return tmp / "rec"


def test_marker_preset_holds_at_the_distances() -> None:
    scene = synth.load_scene("marker")
    holds = [(z, 0.0) for z in synth.MARKER_FACING_M] + [(z, 45.0) for z in synth.MARKER_TURNED_M]
    assert scene.frames == 10 * len(holds) and (scene.camera.width_px, scene.camera.focal_px) == (640, 600.0)
    one = synth.scene_from_dict(synth._marker(hold=1))
    for h, (z, yaw) in enumerate(holds):
        for f in range(10 * h, 10 * h + 10):
            seen = [(o, o.position(f / scene.fps)) for o in scene.objects if o.position(f / scene.fps)[2] > 0]
            assert len(seen) == 1, f
            o, pos = seen[0]
            assert (o.marker_id, o.marker_dictionary, o.size_m, o.yaw_deg) == (7, "4x4_50", (0.15, 0.15), yaw)
            assert pos[2] == z
            # The fixture's scene holds each position for one frame: the same places.
            assert [p.position(h / one.fps) for p in one.objects if p.yaw_deg == yaw][0] == pos


def test_marker_truth_names_the_marker_and_its_distance(marker_holds: Path) -> None:
    truth = [json.loads(x) for x in (marker_holds / "truth.jsonl").read_text().splitlines()]
    dists = list(synth.MARKER_FACING_M) + list(synth.MARKER_TURNED_M)
    assert len(truth) == len(dists)
    for t, z in zip(truth, dists, strict=True):
        (o,) = t["objects"]
        assert o["class"] == "marker" and o["marker_id"] == 7 and o["distance_m"] == z and o["in_full_view"]
        # The paper around the square (a quarter of its side each way) is in view too, even at 0.5 m.
        x, y, w, h = o["bbox"]
        assert x - 0.3 * w > 0 and y - 0.3 * h > 0 and x + 1.3 * w < 640 and y + 1.3 * h < 480, o
    assert 170 <= truth[0]["objects"][0]["bbox"][2] <= 200  # 0.15 m at 0.5 m, f 600 px: about 180 px


def test_marker_pose_from_opencv_matches_the_truth(marker_holds: Path) -> None:
    """OpenCV's detector reads id 7 at every hold; the pose from IPPE_SQUARE with calib.yaml's camera gives the
    truth's distance within 0.5 % at every hold to 3 m, facing and turned 45 degrees, from the corners where the
    marker's sides meet. From the detector's own sub-pixel corners it reads long where the marker is small
    (cornerSubPix moves an L corner inwards: about 0.3 px, 1.5 % at 3 m, with these sharp edges)."""
    fs = cv2.FileStorage(str(marker_holds / "calib.yaml"), cv2.FILE_STORAGE_READ)
    k, d = fs.getNode("camera_matrix").mat(), fs.getNode("distortion_coefficients").mat()
    truth = [json.loads(x) for x in (marker_holds / "truth.jsonl").read_text().splitlines()]
    yaws = [0.0] * len(synth.MARKER_FACING_M) + [synth.MARKER_YAW_DEG] * len(synth.MARKER_TURNED_M)
    detector = _aruco_detector()
    rows = []
    for i, (t, yaw) in enumerate(zip(truth, yaws, strict=True)):
        z = t["objects"][0]["distance_m"]
        img = cv2.imread(str(marker_holds / "frames" / f"frame_{i:06d}.png"), cv2.IMREAD_GRAYSCALE)
        corners, ids, _ = detector.detectMarkers(img)
        assert ids is not None and ids.ravel().tolist() == [7], (i, z)
        c = corners[0].reshape(4, 2).astype(np.float64)
        ok, _, tvec = cv2.solvePnP(MARKER_OBJECT_POINTS, c, k, d, flags=cv2.SOLVEPNP_IPPE_SQUARE)
        assert ok
        ok, _, tvec_sides = cv2.solvePnP(MARKER_OBJECT_POINTS, _edge_fit_corners(img, c, k, d), np.eye(3), None,
                                         flags=cv2.SOLVEPNP_IPPE_SQUARE)
        assert ok
        rows.append((z, yaw, 100 * (tvec[2, 0] - z) / z, 100 * (tvec_sides[2, 0] - z) / z))
    print("\n  z m  yaw  subpix %  sides %")
    for z, yaw, e_sub, e_sides in rows:
        print(f"{z:5.2f} {yaw:4.0f} {e_sub:+9.3f} {e_sides:+8.3f}")
    for z, yaw, e_sub, e_sides in rows:
        if z <= 3.0:
            assert abs(e_sides) < 0.5, (z, yaw, e_sides)
            assert -0.5 < e_sub < 3.0, (z, yaw, e_sub)
        if z <= 1.0:
            assert abs(e_sub) < 0.5, (z, yaw, e_sub)


@pytest.mark.parametrize("exposure", ["0.25", "4"])
def test_marker_preset_takes_the_exposure(tmp_path: Path, exposure: str) -> None:
    r = rangecfg("synth", "marker", "-o", str(tmp_path), "--frames", "1", "--exposure", exposure, "--size",
                 "320x240", "--format", "png")
    assert r.returncode == 0, r.stderr
    img = cv2.imread(str(tmp_path / "frames" / "frame_000000.png"), cv2.IMREAD_GRAYSCALE)
    corners, ids, _ = _aruco_detector().detectMarkers(img)
    assert ids is not None and ids.ravel().tolist() == [7]
    fs = cv2.FileStorage(str(tmp_path / "calib.yaml"), cv2.FILE_STORAGE_READ)
    ok, _, tvec = cv2.solvePnP(MARKER_OBJECT_POINTS, corners[0].reshape(4, 2).astype(np.float64),
                               fs.getNode("camera_matrix").mat(), fs.getNode("distortion_coefficients").mat(),
                               flags=cv2.SOLVEPNP_IPPE_SQUARE)
    assert ok and abs(tvec[2, 0] - 0.5) / 0.5 < 0.01
    paper = np.percentile(img, 99)
    # Paper is 0.85 of full scale at gain 1: about 54 at 0.25x, clipped white at 4x.
    assert (40 < paper < 70) if exposure == "0.25" else paper == 255


def test_marker_and_yaw_scene_keys_are_checked() -> None:
    def obj(**more) -> dict:
        return {"frames": 1, "objects": [{"class": "marker", "size_m": 0.1, "keyframes": [[0, 0, 0, 1]], **more}]}

    bad = [(obj(marker_id=7, marker_dictionary="9x9_1"), "objects[0].marker_dictionary: unknown ArUco dictionary"),
           (obj(marker_id=50), "objects[0].marker_id: expected a whole number 0 to 49"),
           (obj(marker_id=-1), "objects[0].marker_id"),
           (obj(marker_id="7"), "objects[0].marker_id"),
           (obj(marker_id=587, marker_dictionary="apriltag_36h11"), "0 to 586"),
           (obj(marker_dictionary="4x4_50"), "objects[0].marker_dictionary: only with marker_id"),
           (obj(marker_id=7, yaw_deg=81), "objects[0].yaw_deg: expected -80 to 80 degrees, found 81"),
           (obj(marker_id=7, yaw_deg="45"), "objects[0].yaw_deg"),
           (obj(marker_id=7, printed=True), "objects[0].printed: not with marker_id"),
           (obj(marker_id=7, size_m=[0.1, 0.2]), "objects[0].size_m: a marker is square"),
           (obj(marker_idd=7), "objects[0]: unknown key 'marker_idd'"),
           (obj(), "objects[0].class: 'marker' has no built-in colour")]
    for d, message in bad:
        with pytest.raises(synth.SceneError) as e:
            synth.scene_from_dict(d)
        assert message in str(e.value), (d, str(e.value))
    s = synth.scene_from_dict(obj(marker_id=3, marker_dictionary="DICT_6X6_250", yaw_deg=-30))
    assert (s.objects[0].marker_id, s.objects[0].marker_dictionary, s.objects[0].yaw_deg) == (3, "6x6_250", -30.0)


def test_scene_file_round_trip_keeps_markers_turns_and_print() -> None:
    for preset in ("marker", "outline"):
        scene = synth.load_scene(preset)
        again = synth.scene_from_dict(json.loads(json.dumps(synth.scene_to_dict(scene))))
        assert again.objects == scene.objects, preset
