"""rangecfg calibrate / focal / pattern on OpenCV's sample calibration set and on synthesized images."""

from __future__ import annotations

import base64
import json
import re
import subprocess
import sys
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest

from conftest import mono_config, shared_data
from ranged_test import read_jsonl, run_ranged

REF_FX = 535.91573396163199  # left_intrinsics.yml
REF_RMS = 0.39259098975581364


def rangecfg(*args: str, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "rangecfg.cli", *args], capture_output=True, text=True,
                          timeout=300, **kw)


def calib_set() -> Path:
    return shared_data("opencv-stereo-calib")


def test_mono_from_the_opencv_set_matches_its_reference(tmp_path: Path) -> None:
    d = calib_set()
    out, rep = tmp_path / "mono.yaml", tmp_path / "mono.png"
    r = rangecfg("calibrate", "mono", "--images", f"{d}/left*.jpg", "--board", "chess:9x6", "--square-m", "0.025",
                 "-o", str(out), "--report", str(rep))
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    print("mono:", info)
    # All 13 views: fx within 1 % of OpenCV's reference and RMS no more than 5 % above its 0.3926 px.
    assert abs(info["fx_all_views_px"] - REF_FX) / REF_FX < 0.01
    assert info["rms_all_views_px"] <= REF_RMS * 1.05
    # Outlier rejection names what it dropped and lowers the RMS.
    assert info["rejected"] and all(Path(x).name.startswith("left") for x in info["rejected"])
    assert info["rms_px"] < info["rms_all_views_px"]
    assert abs(info["fx_px"] - REF_FX) / REF_FX < 0.01
    fs = cv2.FileStorage(str(out), cv2.FILE_STORAGE_READ)
    for key in ("camera_matrix", "distortion_coefficients", "image_width", "image_height", "avg_reprojection_error",
                "calibration_time", "board", "square_size_m", "per_view_reprojection_errors", "views_rejected"):
        assert not fs.getNode(key).empty(), key
    assert fs.getNode("image_width").real() == 640 and fs.getNode("board").string() == "chess:9x6"
    assert cv2.imread(str(rep)) is not None


def test_stereo_from_the_opencv_set(tmp_path: Path) -> None:
    d = calib_set()
    out, rep = tmp_path / "stereo.yaml", tmp_path / "stereo.png"
    r = rangecfg("calibrate", "stereo", "--left", f"{d}/left*.jpg", "--right", f"{d}/right*.jpg", "--board",
                 "chess:9x6", "--square-m", "0.025", "-o", str(out), "--report", str(rep))
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    print("stereo:", info)
    assert info["rms_px"] < 0.5 and info["epipolar_error_px"] < 0.5
    assert info["row_difference_mean_px"] < 0.5
    assert 50 < info["baseline_mm"] < 120
    fs = cv2.FileStorage(str(out), cv2.FILE_STORAGE_READ)
    for key in ("M1", "D1", "M2", "D2", "R", "T", "E", "F", "R1", "R2", "P1", "P2", "Q", "image_width",
                "image_height", "rms", "epipolar_error"):
        assert not fs.getNode(key).empty(), key
    assert fs.getNode("Q").mat().shape == (4, 4)
    assert cv2.imread(str(rep)) is not None


def test_calibration_feeds_the_daemon(recordings, tmp_path: Path) -> None:
    d = calib_set()
    out = tmp_path / "mono.yaml"
    assert rangecfg("calibrate", "mono", "--images", f"{d}/left*.jpg", "--board", "chess:9x6", "--square-m",
                    "0.025", "-o", str(out)).returncode == 0
    rec = recordings("approach", frames=10)  # 640x480 like the calibration
    cfg = mono_config(tmp_path, rec["source"], str(out))
    assert run_ranged(["--check-config", "-c", str(cfg)]).returncode == 0
    r = run_ranged(["-c", str(cfg), "--fast", "--jsonl", str(tmp_path / "o.jsonl")])
    assert r.returncode == 0, r.stderr
    assert f"calibration {out}" in r.stderr
    recs = read_jsonl(tmp_path / "o.jsonl")
    assert all("no_calibration" not in x["faults"] for x in recs)
    assert all(x["objects"] and x["objects"][0]["distance_m"] for x in recs)


def test_live_capture_from_a_recorded_camera_stream(tmp_path: Path) -> None:
    """The live path (VideoCapture, the view collector, coverage) fed by a recorded stream, not a camera."""
    d = calib_set()
    video = tmp_path / "stream.mkv"
    w = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"FFV1"), 10, (640, 480))
    for p in sorted(d.glob("left*.jpg")):
        img = cv2.imread(str(p))
        for _ in range(3):  # the board holds still for a moment, as a technician would hold it
            w.write(img)
    w.release()
    out = tmp_path / "live.yaml"
    r = rangecfg("calibrate", "mono", "--camera", str(video), "--board", "chess:9x6", "--square-m", "0.025",
                 "-o", str(out), "--timeout-s", "120")
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    assert info["views"] + len(info["rejected"]) >= 6
    assert abs(info["fx_px"] - REF_FX) / REF_FX < 0.02


def _charuco_views(tmp: Path) -> list[Path]:
    """Synthesized ChArUco views: the printed board warped by known poses through a known camera."""
    board = cv2.aruco.CharucoBoard((7, 5), 0.04, 0.03, cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_5X5_100))
    px_per_m = 4000
    tex = board.generateImage((int(7 * 0.04 * px_per_m), int(5 * 0.04 * px_per_m)), marginSize=0)
    k = np.array([[700.0, 0, 319.5], [0, 700.0, 239.5], [0, 0, 1]])
    rng = np.random.default_rng(3)
    files = []
    for i in range(10):
        rvec = rng.uniform(-0.35, 0.35, 3)
        r, _ = cv2.Rodrigues(rvec)
        t = np.array([rng.uniform(-0.08, 0.0), rng.uniform(-0.06, 0.0), rng.uniform(0.45, 0.7)])
        # Board pixels -> metres on the board plane -> camera -> image.
        s = np.diag([1 / px_per_m, 1 / px_per_m, 1.0])
        h = k @ np.column_stack([r[:, 0], r[:, 1], t]) @ s
        img = cv2.warpPerspective(tex, h, (640, 480), borderValue=200)
        img = cv2.GaussianBlur(img, (3, 3), 0.6)
        f = tmp / f"charuco{i:02d}.png"
        cv2.imwrite(str(f), img)
        files.append(f)
    return files


def test_charuco_board(tmp_path: Path) -> None:
    _charuco_views(tmp_path)
    out = tmp_path / "c.yaml"
    r = rangecfg("calibrate", "mono", "--images", f"{tmp_path}/charuco*.png", "--board", "charuco:7x5",
                 "--square-m", "0.04", "--marker-m", "0.03", "-o", str(out))
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    assert abs(info["fx_px"] - 700) / 700 < 0.02, info


def test_pattern_is_at_exact_scale(tmp_path: Path) -> None:
    r = rangecfg("pattern", "--board", "chess:9x6", "--square-m", "0.025", "--paper", "a4", "-o",
                 str(tmp_path / "board.pdf"))
    assert r.returncode == 0, r.stderr
    pdf = (tmp_path / "board.pdf").read_bytes()
    assert pdf.startswith(b"%PDF") and b"/MediaBox [ 0 0 841.8898 595.2756 ]" in pdf  # A4 landscape, in points
    png = cv2.imread(str(tmp_path / "board.png"), cv2.IMREAD_GRAYSCALE)
    # 10 x 7 squares of 25 mm at 300 dpi: 295 px a square.
    assert png.shape == (7 * 295, 10 * 295)
    r = rangecfg("pattern", "--board", "chess:9x6", "--square-m", "0.05", "--paper", "a4", "-o",
                 str(tmp_path / "big.pdf"))
    assert r.returncode == 2 and "does not fit" in r.stderr


def _pdf_page_ops(pdf: bytes) -> str:
    """The page's content stream, as reportlab writes it (ASCII85 over Flate)."""
    m = re.search(rb"stream\r?\n(.*?)endstream", pdf, re.S)
    assert m
    data = m.group(1).strip().removesuffix(b"~>")
    return zlib.decompress(base64.a85decode(data)).decode("latin-1")


@pytest.mark.parametrize("paper, media_box", [("a4", "0 0 595.2756 841.8898"), ("letter", "0 0 612 792")])
def test_marker_pattern_is_at_exact_scale(tmp_path: Path, paper: str, media_box: str) -> None:
    r = rangecfg("pattern", "--marker", "7", "--size-m", "0.05", "--paper", paper, "-o", str(tmp_path / "m7.pdf"))
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    assert info["files"] == [str(tmp_path / "m7.pdf"), str(tmp_path / "m7.png")] and info["png_dpi"] == 300
    pdf = (tmp_path / "m7.pdf").read_bytes()
    assert pdf.startswith(b"%PDF") and f"/MediaBox [ {media_box} ]".encode() in pdf  # portrait
    ops = _pdf_page_ops(pdf)
    # The black cells (the page's only rectangles) span the 50 mm square, centred across the page.
    rects = [[float(v) for v in m] for m in re.findall(r"([-\d.]+) ([-\d.]+) ([-\d.]+) ([-\d.]+) re", ops)]
    x0, x1 = min(r[0] for r in rects), max(r[0] + r[2] for r in rects)
    y0, y1 = min(r[1] for r in rects), max(r[1] + r[3] for r in rects)
    side_pt = 50 / 25.4 * 72
    assert abs(x1 - x0 - side_pt) < 1e-3 and abs(y1 - y0 - side_pt) < 1e-3
    assert abs((x0 + x1) / 2 - float(media_box.split()[2]) / 2) < 1e-3
    assert "4x4_50" in ops and "50.0 mm" in ops and "no fit to page" in ops and "(100 mm)" in ops
    assert len(re.findall(r" m [-\d.]+ [-\d.]+ l S", ops)) >= 101  # the bar's line and its 101 mm ticks
    png = cv2.imread(str(tmp_path / "m7.png"), cv2.IMREAD_GRAYSCALE)
    assert png is not None and b"pHYs" in (tmp_path / "m7.png").read_bytes()[:64]
    detector = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50),
                                       cv2.aruco.DetectorParameters())
    params = detector.getDetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    detector.setDetectorParameters(params)
    corners, ids, _ = detector.detectMarkers(png)
    assert ids is not None and ids.ravel().tolist() == [7]
    c = corners[0].reshape(4, 2)
    sides = np.linalg.norm(c - np.roll(c, 1, axis=0), axis=1)
    assert np.all(np.abs(sides - 0.05 * 300 / 0.0254) < 1.0), sides


def test_marker_pattern_other_dictionary_and_largest_size(tmp_path: Path) -> None:
    r = rangecfg("pattern", "--marker", "586", "--dictionary", "apriltag_36h11", "--size-m", "0.03", "-o",
                 str(tmp_path / "tag.pdf"))
    assert r.returncode == 0, r.stderr
    png = cv2.imread(str(tmp_path / "tag.png"), cv2.IMREAD_GRAYSCALE)
    detector = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11),
                                       cv2.aruco.DetectorParameters())
    _, ids, _ = detector.detectMarkers(png)
    assert ids is not None and ids.ravel().tolist() == [586]
    # A4 takes a 4x4 marker of 157 mm (a 26 mm quiet zone each side of 210 mm); 158 mm is refused, naming the limit.
    r = rangecfg("pattern", "--marker", "7", "--size-m", "0.157", "-o", str(tmp_path / "big.pdf"))
    assert r.returncode == 0, r.stderr
    r = rangecfg("pattern", "--marker", "7", "--size-m", "0.158", "-o", str(tmp_path / "big.pdf"))
    assert r.returncode == 2 and "--size-m" in r.stderr and "at most 0.157 m" in r.stderr


@pytest.mark.parametrize("args, message", [
    (["--images", "{tmp}/nothing*.jpg"], "no file matches"),
    (["--images", "{synth}/*.png"], "no chess:9x6 board found in any image"),
    (["--images", "{calib}/left*.jpg", "--board", "chess:9x5"], "no chess:9x5 board found"),
    (["--images", "{calib}/left*.jpg", "--min-views", "20"], "too few views"),
    (["--images", "{tmp}/broken*.jpg"], "not an image that can be read"),
    (["--images", "{calib}/left*.jpg", "--board", "chess:9by6"], "--board: expected chess:COLSxROWS"),
])
def test_bad_mono_inputs_exit_2_and_write_nothing(tmp_path: Path, recordings, args: list[str], message: str) -> None:
    calib = calib_set()
    synth_dir = Path(recordings("empty", frames=3, fmt="png")["dir"]) / "frames"
    (tmp_path / "broken1.jpg").write_bytes(b"\xff\xd8 not really")
    filled = [a.format(tmp=tmp_path, synth=synth_dir, calib=calib) for a in args]
    if "--board" not in filled:
        filled += ["--board", "chess:9x6"]
    out = tmp_path / "out.yaml"
    r = rangecfg("calibrate", "mono", *filled, "--square-m", "0.025", "-o", str(out))
    assert r.returncode == 2, r.stdout + r.stderr
    assert message in r.stderr
    assert "Traceback" not in r.stderr
    assert not out.exists()


def test_unequal_left_and_right(tmp_path: Path) -> None:
    d = calib_set()
    out = tmp_path / "s.yaml"
    r = rangecfg("calibrate", "stereo", "--left", f"{d}/left*.jpg", "--right", f"{d}/right0*.jpg", "--board",
                 "chess:9x6", "--square-m", "0.025", "-o", str(out))
    assert r.returncode == 2 and "they must pair up" in r.stderr and not out.exists()


def test_focal_then_ranged_on_the_same_scene(tmp_path: Path) -> None:
    """rangecfg focal on one image at 1.0 m, then the daemon ranges the same object at other distances."""
    from rangecfg import synth

    def scene(z_list: list[float]) -> synth.Scene:
        sc = synth.load_scene("distances")
        sc.camera.distortion = (0.0, 0.0, 0.0, 0.0, 0.0)  # focal-only assumes no distortion
        kfs = []
        for j, z in enumerate(z_list):
            kfs += [[j * 0.5, 0.0, 0.0, z], [j * 0.5 + 0.45, 0.0, 0.0, z]]
        sc.objects[0].keyframes = [tuple(k) for k in kfs]
        sc.frames = 15 * len(z_list)
        return sc

    synth.render_scene(scene([1.0]), tmp_path / "one", fmt="png")
    cfg = mono_config(tmp_path, "file:/unused.mkv", str(tmp_path / "unused.yaml"))
    image = sorted((tmp_path / "one" / "frames").glob("*.png"))[7]
    focal_file = tmp_path / "focal.yaml"
    r = rangecfg("focal", str(image), "-c", str(cfg), "--object", "red_box", "--distance-m", "1.0",
                 "-o", str(focal_file))
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    print("focal:", info)
    assert abs(info["focal_px"] - 600) / 600 < 0.005
    assert 0 < info["uncertainty_px"] < 3
    fs = cv2.FileStorage(str(focal_file), cv2.FILE_STORAGE_READ)
    assert fs.getNode("focal_only").real() == 1
    rec = synth.render_scene(scene([0.6, 1.5, 2.5]), tmp_path / "many")
    cfg2 = mono_config(tmp_path, rec["source"], str(focal_file))
    out = tmp_path / "o.jsonl"
    assert run_ranged(["-c", str(cfg2), "--fast", "--jsonl", str(out)]).returncode == 0
    truth = [json.loads(x) for x in Path(rec["truth"]).read_text().splitlines()]
    errs = [abs(x["objects"][0]["distance_m"] - t["objects"][0]["distance_m"]) / t["objects"][0]["distance_m"]
            for x, t in zip(read_jsonl(out), truth, strict=True)
            if x["objects"] and x["objects"][0]["distance_m"] and x["frame"] % 15 > 3]
    assert len(errs) > 20 and float(np.median(errs)) < 0.01


def test_focal_bad_inputs(tmp_path: Path) -> None:
    cfg = mono_config(tmp_path, "file:/x.mkv", str(tmp_path / "c.yaml"))
    r = rangecfg("focal", str(tmp_path / "missing.png"), "-c", str(cfg), "--object", "red_box", "--distance-m", "1")
    assert r.returncode == 2 and "not an image" in r.stderr
    img = tmp_path / "grey.png"
    cv2.imwrite(str(img), np.full((480, 640, 3), 90, np.uint8))
    r = rangecfg("focal", str(img), "-c", str(cfg), "--object", "green", "--distance-m", "1")
    assert r.returncode == 2 and "no [[object]] named 'green'" in r.stderr
    r = rangecfg("focal", str(img), "-c", str(cfg), "--object", "red_box", "--distance-m", "1")
    assert r.returncode == 2 and "no 'red_box' object found" in r.stderr
    r = rangecfg("focal", str(img), "-c", str(cfg), "--object", "red_box", "--distance-m", "-1")
    assert r.returncode == 2 and "--distance-m" in r.stderr
