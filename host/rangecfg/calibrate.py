"""Camera calibration: plain numpy + OpenCV functions, no transport code (the CLI and the live capture call in).

The sequence is OpenCV's calibration samples': find the board, refine corners with cornerSubPix, then
calibrateCamera, or stereoCalibrate with each camera's intrinsics fixed, stereoRectify and an epipolar
check. Outlier views are found from the per-view reprojection errors and dropped (and named); the result
with every view is kept beside it for the report.
"""

from __future__ import annotations

import datetime as _dt
import glob
import math
import re
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from rangecfg import markers
from rangecfg.errors import UsageError, file_error
from rangecfg.files import storage_for_writing, write_image

SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 50, 1e-4)


@dataclass(frozen=True)
class Board:
    kind: str  # chess | charuco
    cols: int  # chess: inner corners across; charuco: squares across
    rows: int
    square_m: float
    marker_m: float = 0.0  # charuco only
    dictionary: str = "DICT_5X5_100"

    @property
    def spec(self) -> str:
        return f"{self.kind}:{self.cols}x{self.rows}"

    def object_points(self) -> np.ndarray:
        """Chessboard inner corners in the board's plane, metres."""
        g = np.zeros((self.rows * self.cols, 3), np.float32)
        g[:, :2] = np.mgrid[0:self.cols, 0:self.rows].T.reshape(-1, 2) * self.square_m
        return g

    def charuco(self):  # -> cv2.aruco.CharucoBoard
        d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        return cv2.aruco.CharucoBoard((self.cols, self.rows), self.square_m, self.marker_m, d)


def parse_board(spec: str, square_m: float, marker_m: float | None = None, dictionary: str = "DICT_5X5_100") -> Board:
    m = re.fullmatch(r"(chess|charuco):(\d+)x(\d+)", spec.strip())
    if not m:
        raise UsageError(f"--board: expected chess:COLSxROWS (inner corners) or charuco:COLSxROWS (squares), "
                         f"found '{spec}'")
    kind, cols, rows = m.group(1), int(m.group(2)), int(m.group(3))
    if cols < 2 or rows < 2 or cols * rows < 6:
        raise UsageError(f"--board: {spec} is too small (at least 2x2 and 6 points)")
    if not 0.001 <= square_m <= 1.0:
        raise UsageError(f"--square-m: expected 0.001 to 1 m, found {square_m}")
    if kind == "charuco":
        if not hasattr(cv2.aruco, dictionary):
            raise UsageError(f"--dictionary: unknown ArUco dictionary '{dictionary}'")
        marker = marker_m if marker_m else 0.75 * square_m
        if not 0 < marker < square_m:
            raise UsageError(f"--marker-m: expected above 0 and below the square ({square_m} m), found {marker}")
        return Board(kind, cols, rows, square_m, marker, dictionary)
    return Board(kind, cols, rows, square_m)


@dataclass
class View:
    name: str
    image_points: np.ndarray  # Nx1x2 float32
    object_points: np.ndarray  # Nx3 float32
    ids: np.ndarray | None = None  # charuco corner ids


def detect(gray: np.ndarray, board: Board, name: str = "") -> View | None:
    """Finds the board; corners refined to sub-pixel. None when the board is not (wholly) seen."""
    if board.kind == "chess":
        flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
        ok, corners = cv2.findChessboardCorners(gray, (board.cols, board.rows), flags=flags)
        if not ok:
            return None
        corners = cv2.cornerSubPix(gray, corners, (11, 11), (-1, -1), SUBPIX_CRITERIA)
        return View(name, corners.astype(np.float32), board.object_points())
    cb = board.charuco()
    detector = cv2.aruco.CharucoDetector(cb)
    corners, ids, _, _ = detector.detectBoard(gray)
    if ids is None or len(ids) < 6:
        return None
    corners = cv2.cornerSubPix(gray, corners.astype(np.float32), (5, 5), (-1, -1), SUBPIX_CRITERIA)
    obj = cb.getChessboardCorners()[ids.ravel()].astype(np.float32)
    return View(name, corners, obj, ids.ravel())


def read_gray(path: str) -> np.ndarray:
    return read_image(path, cv2.IMREAD_GRAYSCALE)


def read_image(path: str, flags: int = cv2.IMREAD_COLOR) -> np.ndarray:
    """cv2.imread, whose every failure is None: the reason found again (missing, a folder, not an image)."""
    p = Path(path)
    if p.is_dir():
        raise UsageError(f"{path}: not an image: a folder")
    if not p.exists():
        raise UsageError(f"{path}: not an image: no such file")
    try:
        img = cv2.imread(path, flags)
    except cv2.error:
        img = None
    if img is None:
        raise UsageError(f"{path}: not an image that can be read (PNG, JPEG, ...)")
    return img


def expand(pattern: str, what: str) -> list[str]:
    files = sorted(glob.glob(pattern))
    if not files:
        raise UsageError(f"{what}: no file matches '{pattern}'")
    return files


@dataclass
class MonoResult:
    camera_matrix: np.ndarray
    distortion: np.ndarray
    image_size: tuple[int, int]
    rms: float
    per_view: list[float]
    views: list[str]
    rejected: list[str] = field(default_factory=list)
    rms_all: float = 0.0  # with every view, before outliers were dropped
    per_view_all: list[float] = field(default_factory=list)
    views_all: list[str] = field(default_factory=list)
    camera_matrix_all: np.ndarray | None = None


def per_view_errors(views: list[View], k, d, rvecs, tvecs) -> list[float]:
    out = []
    for v, r, t in zip(views, rvecs, tvecs, strict=True):
        proj, _ = cv2.projectPoints(v.object_points, r, t, k, d)
        e = proj.reshape(-1, 2) - v.image_points.reshape(-1, 2)
        out.append(float(np.sqrt((e**2).sum(axis=1).mean())))
    return out


def _solve(views: list[View], size: tuple[int, int], flags: int = 0):
    rms, k, d, rvecs, tvecs = cv2.calibrateCamera([v.object_points for v in views], [v.image_points for v in views],
                                                  size, None, None, flags=flags)
    return rms, k, d, rvecs, tvecs


def calibrate_mono(views: list[View], size: tuple[int, int], min_views: int = 6, reject: bool = True) -> MonoResult:
    if len(views) < min_views:
        raise UsageError(f"too few views with the board: {len(views)} found, at least {min_views} needed")
    rms, k, d, rv, tv = _solve(views, size)
    errs = per_view_errors(views, k, d, rv, tv)
    result = MonoResult(k, d, size, rms, errs, [v.name for v in views], [], rms, list(errs), [v.name for v in views],
                        k.copy())
    if not reject:
        return result
    kept = list(views)
    # A view is an outlier when its error is far above the rest: more than 2.5x the median and 0.3 px
    # above it (a board that moved, a blurred corner). Drop the worst one at a time and solve again.
    while len(kept) > min_views:
        med = float(np.median(errs))
        worst = int(np.argmax(errs))
        if not (errs[worst] > 2.5 * med and errs[worst] > med + 0.3):
            break
        result.rejected.append(kept[worst].name)
        kept.pop(worst)
        rms, k, d, rv, tv = _solve(kept, size)
        errs = per_view_errors(kept, k, d, rv, tv)
    result.camera_matrix, result.distortion, result.rms = k, d, rms
    result.per_view, result.views = errs, [v.name for v in kept]
    return result


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


def write_mono(path: Path, r: MonoResult, board: Board) -> None:
    fs = storage_for_writing(path, "-o")
    fs.write("calibration_time", _now())
    fs.write("image_width", r.image_size[0])
    fs.write("image_height", r.image_size[1])
    fs.write("board", board.spec)
    fs.write("square_size_m", board.square_m)
    fs.write("camera_matrix", r.camera_matrix)
    fs.write("distortion_coefficients", r.distortion)
    fs.write("avg_reprojection_error", r.rms)
    fs.write("per_view_reprojection_errors", np.array(r.per_view, np.float64).reshape(-1, 1))
    fs.write("views", ",".join(r.views))
    fs.write("views_rejected", ",".join(r.rejected) if r.rejected else "none")
    fs.write("avg_reprojection_error_all_views", r.rms_all)
    if r.camera_matrix_all is not None:
        fs.write("camera_matrix_all_views", r.camera_matrix_all)
    fs.write("focal_only", 0)
    fs.release()


@dataclass
class StereoResult:
    left: MonoResult
    right: MonoResult
    R: np.ndarray
    T: np.ndarray
    E: np.ndarray
    F: np.ndarray
    R1: np.ndarray
    R2: np.ndarray
    P1: np.ndarray
    P2: np.ndarray
    Q: np.ndarray
    rms: float
    epipolar_error_px: float
    row_diff_mean_px: float
    row_diff_max_px: float
    pairs: list[str]
    per_pair: list[float]

    @property
    def baseline_m(self) -> float:
        return float(np.linalg.norm(self.T))


def calibrate_stereo(left: list[View], right: list[View], size: tuple[int, int], min_views: int = 6,
                     reject: bool = True) -> StereoResult:
    if len(left) != len(right):
        raise UsageError(f"left and right views differ in number: {len(left)} and {len(right)}")
    lm = calibrate_mono(left, size, min_views, reject)
    rm = calibrate_mono(right, size, min_views, reject)
    # Pairs where both sides kept the view.
    keep = [i for i, (a, b) in enumerate(zip(left, right, strict=True)) if a.name in lm.views and b.name in rm.views]
    if len(keep) < min_views:
        raise UsageError(f"too few stereo pairs with the board on both sides: {len(keep)}, at least {min_views}")
    obj = [left[i].object_points for i in keep]
    pl = [left[i].image_points for i in keep]
    pr = [right[i].image_points for i in keep]
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-6)
    rms, k1, d1, k2, d2, R, T, E, F = cv2.stereoCalibrate(
        obj, pl, pr, lm.camera_matrix, lm.distortion, rm.camera_matrix, rm.distortion, size,
        criteria=crit, flags=cv2.CALIB_FIX_INTRINSIC)
    R1, R2, P1, P2, Q, _, _ = cv2.stereoRectify(k1, d1, k2, d2, size, R, T, flags=cv2.CALIB_ZERO_DISPARITY, alpha=0)
    # Epipolar check as OpenCV's stereo_calib sample: distance of each point to the epiline of its match.
    epi, rows, per_pair = [], [], []
    for a, b in zip(pl, pr, strict=True):
        ua = cv2.undistortPoints(a, k1, d1, P=k1)
        ub = cv2.undistortPoints(b, k2, d2, P=k2)
        la = cv2.computeCorrespondEpilines(ua, 1, F).reshape(-1, 3)
        lb = cv2.computeCorrespondEpilines(ub, 2, F).reshape(-1, 3)
        ua2, ub2 = ua.reshape(-1, 2), ub.reshape(-1, 2)
        err = np.abs((ua2 * lb[:, :2]).sum(1) + lb[:, 2]) + np.abs((ub2 * la[:, :2]).sum(1) + la[:, 2])
        epi.extend(err / 2)
        per_pair.append(float(np.mean(err / 2)))
        ra = cv2.undistortPoints(a, k1, d1, R=R1, P=P1).reshape(-1, 2)
        rb = cv2.undistortPoints(b, k2, d2, R=R2, P=P2).reshape(-1, 2)
        rows.extend(np.abs(ra[:, 1] - rb[:, 1]))
    return StereoResult(lm, rm, R, T, E, F, R1, R2, P1, P2, Q, float(rms), float(np.mean(epi)),
                        float(np.mean(rows)), float(np.max(rows)), [left[i].name + "|" + right[i].name for i in keep],
                        per_pair)


def write_stereo(path: Path, r: StereoResult, board: Board) -> None:
    fs = storage_for_writing(path, "-o")
    fs.write("calibration_time", _now())
    fs.write("image_width", r.left.image_size[0])
    fs.write("image_height", r.left.image_size[1])
    fs.write("board", board.spec)
    fs.write("square_size_m", board.square_m)
    for name, m in (("M1", r.left.camera_matrix), ("D1", r.left.distortion), ("M2", r.right.camera_matrix),
                    ("D2", r.right.distortion), ("R", r.R), ("T", r.T), ("E", r.E), ("F", r.F), ("R1", r.R1),
                    ("R2", r.R2), ("P1", r.P1), ("P2", r.P2), ("Q", r.Q)):
        fs.write(name, m)
    fs.write("rms", r.rms)
    fs.write("epipolar_error", r.epipolar_error_px)
    fs.write("rectified_row_difference_mean", r.row_diff_mean_px)
    fs.write("rectified_row_difference_max", r.row_diff_max_px)
    fs.write("baseline_m", r.baseline_m)
    fs.write("rms_left", r.left.rms)
    fs.write("rms_right", r.right.rms)
    fs.write("per_pair_epipolar_errors", np.array(r.per_pair, np.float64).reshape(-1, 1))
    fs.write("pairs", ",".join(r.pairs))
    fs.release()


# ---- Live capture (ROS camera_calibration's idea: keep views that add coverage) ----

COVERAGE_TARGETS = {"X": 0.7, "Y": 0.7, "size": 0.4, "skew": 0.5}


def view_params(view: View, size: tuple[int, int]) -> tuple[float, float, float, float]:
    """Where a board is (X, Y in 0..1), how large (0..1) and how skewed (0..1), as ROS camera_calibration."""
    p = view.image_points.reshape(-1, 2)
    w, h = size
    hull = cv2.convexHull(p.astype(np.float32))
    area = float(cv2.contourArea(hull))
    x, y = float(p[:, 0].mean() / w), float(p[:, 1].mean() / h)
    s = math.sqrt(area / (w * h))
    rect = cv2.minAreaRect(hull)
    (_, _), (rw, rh), _ = rect
    fill = area / max(rw * rh, 1e-9)  # 1 for a fronto-parallel board seen square-on, less when skewed
    skew = float(np.clip(1.0 - fill, 0.0, 1.0) * 2.0)
    return x, y, s, min(skew, 1.0)


class Collector:
    """Decides which live frames to keep: a sharp, still board that differs enough from those stored."""

    def __init__(self, board: Board, min_views: int = 12, min_difference: float = 0.15, sharpness: float = 60.0):
        self.board, self.min_views, self.min_difference, self.sharpness = board, min_views, min_difference, sharpness
        self.views: list[View] = []
        self.params: list[tuple[float, float, float, float]] = []
        self._last: np.ndarray | None = None
        self.size: tuple[int, int] | None = None

    def offer(self, gray: np.ndarray, name: str) -> str:
        """Returns what happened: no board, blurred, moving, similar or kept."""
        self.size = (gray.shape[1], gray.shape[0])
        v = detect(gray, self.board, name)
        if v is None:
            self._last = None
            return "no board"
        pts = v.image_points.reshape(-1, 2)
        moving = self._last is not None and self._last.shape == pts.shape and \
            float(np.abs(self._last - pts).max()) > 2.0
        self._last = pts
        x0, y0 = np.floor(pts.min(0)).astype(int)
        x1, y1 = np.ceil(pts.max(0)).astype(int)
        roi = gray[max(0, y0):y1 + 1, max(0, x0):x1 + 1]
        if roi.size == 0 or cv2.Laplacian(roi, cv2.CV_64F).var() < self.sharpness:
            return "blurred"
        if moving:
            return "moving"
        p = view_params(v, self.size)
        if self.params and min(sum(abs(a - b) for a, b in zip(p, q, strict=True)) for q in self.params) \
                < self.min_difference:
            return "similar"
        self.views.append(v)
        self.params.append(p)
        return "kept"

    @property
    def last_corners(self) -> np.ndarray | None:
        """The board's corners (Nx2 pixels) in the frame offered last; None when it had no board."""
        return self._last

    def coverage(self) -> dict[str, float]:
        """Progress of each parameter's range towards its target, 0..1."""
        if not self.params:
            return {k: 0.0 for k in COVERAGE_TARGETS}
        arr = np.array(self.params)
        out = {}
        for i, (k, target) in enumerate(COVERAGE_TARGETS.items()):
            span = float(arr[:, i].max() - arr[:, i].min()) if k != "skew" else float(arr[:, i].max())
            out[k] = min(1.0, span / target)
        return out

    def enough(self) -> bool:
        return len(self.views) >= self.min_views and all(v >= 1.0 for v in self.coverage().values())


# ---- Report ----

def _bars(errors: list[float], names: list[str], width: int, height: int, title: str) -> np.ndarray:
    img = np.full((height, width, 3), 255, np.uint8)
    cv2.putText(img, title, (10, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 1, cv2.LINE_AA)
    if not errors:
        return img
    top = max(errors) * 1.15 or 1.0
    n = len(errors)
    bw = max(4, (width - 60) // n)
    for i, (e, name) in enumerate(zip(errors, names, strict=True)):
        x = 50 + i * bw
        h = int((height - 70) * e / top)
        cv2.rectangle(img, (x, height - 30 - h), (x + bw - 4, height - 30), (60, 120, 200), -1)
        cv2.putText(img, f"{e:.2f}", (x, height - 34 - h), cv2.FONT_HERSHEY_SIMPLEX, 0.33, (0, 0, 0), 1)
        cv2.putText(img, Path(name).stem[-6:], (x, height - 14), cv2.FONT_HERSHEY_SIMPLEX, 0.3, (0, 0, 0), 1)
    cv2.putText(img, "px", (10, height - 30), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
    return img


def _coverage(views: list[View], size: tuple[int, int], title: str) -> np.ndarray:
    w, h = size
    img = np.full((h, w, 3), 255, np.uint8)
    for i, v in enumerate(views):
        colour = tuple(int(c) for c in cv2.applyColorMap(np.array([[int(255 * i / max(1, len(views) - 1))]],
                                                                   np.uint8), cv2.COLORMAP_JET)[0, 0])
        for p in v.image_points.reshape(-1, 2):
            cv2.circle(img, (int(p[0]), int(p[1])), 2, colour, -1)
    cv2.rectangle(img, (0, 0), (w - 1, h - 1), (0, 0, 0), 1)
    cv2.putText(img, title, (10, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 1, cv2.LINE_AA)
    return img


def _fit(img: np.ndarray, width: int) -> np.ndarray:
    return cv2.resize(img, (width, int(img.shape[0] * width / img.shape[1])))


def mono_report(path: Path, r: MonoResult, views: list[View]) -> None:
    cov = _coverage([v for v in views if v.name in r.views], r.image_size,
                    f"coverage: {len(r.views)} views, RMS {r.rms:.3f} px (all views {r.rms_all:.3f} px)")
    rejected = f"; rejected: {', '.join(Path(x).name for x in r.rejected)}" if r.rejected else ""
    bars = _bars(r.per_view_all, r.views_all, cov.shape[1], 260, "per-view reprojection error, all views" + rejected)
    write_image(path, np.vstack([cov, bars]), "--report")


def stereo_report(path: Path, r: StereoResult, left_img: np.ndarray, right_img: np.ndarray,
                  left_views: list[View]) -> None:
    size = r.left.image_size
    m1 = cv2.initUndistortRectifyMap(r.left.camera_matrix, r.left.distortion, r.R1, r.P1, size, cv2.CV_32FC1)
    m2 = cv2.initUndistortRectifyMap(r.right.camera_matrix, r.right.distortion, r.R2, r.P2, size, cv2.CV_32FC1)
    a = cv2.remap(left_img, m1[0], m1[1], cv2.INTER_LINEAR)
    b = cv2.remap(right_img, m2[0], m2[1], cv2.INTER_LINEAR)
    pair = np.hstack([a, b])
    if pair.ndim == 2:
        pair = cv2.cvtColor(pair, cv2.COLOR_GRAY2BGR)
    for y in range(0, pair.shape[0], 24):
        cv2.line(pair, (0, y), (pair.shape[1], y), (0, 200, 0), 1)
    cv2.putText(pair, f"rectified: rows differ {r.row_diff_mean_px:.2f} px mean, {r.row_diff_max_px:.2f} max; "
                      f"RMS {r.rms:.3f} px, epipolar {r.epipolar_error_px:.3f} px, "
                      f"baseline {1000 * r.baseline_m:.1f} mm",
                (10, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 255), 1, cv2.LINE_AA)
    width = pair.shape[1]
    cov = _fit(_coverage([v for v in left_views if v.name in r.left.views], size, "left coverage"), width // 2)
    bars = _bars(r.per_pair, [p.split("|")[0] for p in r.pairs], width // 2, cov.shape[0],
                 "per-pair epipolar error")
    bottom = np.hstack([cov, cv2.resize(bars, (width - cov.shape[1], cov.shape[0]))])
    write_image(path, np.vstack([pair, bottom]), "--report")


# ---- Printable target ----

PATTERN_DPI = 300  # the PNG beside the PDF


def _page(paper: str) -> tuple[float, float]:
    """The paper's portrait size in points."""
    from reportlab.lib.pagesizes import A4, letter

    page = {"a4": A4, "letter": letter}.get(paper.lower())
    if page is None:
        raise UsageError(f"--paper: expected a4 or letter, found '{paper}'")
    return page


def _write_png(path: Path, img: np.ndarray, dpi: int = PATTERN_DPI) -> None:
    """A PNG that says its resolution (a pHYs chunk): a viewer or print dialogue then prints it at its size."""
    ok, data = cv2.imencode(".png", img, [cv2.IMWRITE_PNG_COMPRESSION, 9])
    if not ok:
        raise UsageError(f"-o {path}: cannot encode the PNG")
    raw = data.tobytes()
    body = b"pHYs" + struct.pack(">IIB", round(dpi / 0.0254), round(dpi / 0.0254), 1)  # pixels a metre
    chunk = struct.pack(">I", 9) + body + struct.pack(">I", zlib.crc32(body))
    end_of_ihdr = 8 + 8 + 13 + 4  # signature, then IHDR: length, type, 13 bytes, CRC
    try:
        path.write_bytes(raw[:end_of_ihdr] + chunk + raw[end_of_ihdr:])
    except OSError as e:
        raise file_error(f"-o {path}", e, "write") from e


def pattern(board: Board, paper: str, out: Path) -> list[Path]:
    """A printable target at exact scale (PDF, vector) and a 300 dpi PNG, with a 100 mm scale bar."""
    from reportlab.lib.units import mm
    from reportlab.pdfgen import canvas

    page = _page(paper)
    squares_x = board.cols + 1 if board.kind == "chess" else board.cols
    squares_y = board.rows + 1 if board.kind == "chess" else board.rows
    sq = board.square_m * 1000 * mm
    bw, bh = squares_x * sq, squares_y * sq
    margin, bar = 8 * mm, 26 * mm  # printers leave ~5 mm; the scale bar and its caption need 26 mm
    layout = None
    for pg in (page, (page[1], page[0])):  # portrait, then landscape
        if bw + 2 * margin <= pg[0] and bh + bar + 2 * margin <= pg[1]:
            layout = (pg, "below")
            break
        if bw + bar + 2 * margin <= pg[0] and bh + 2 * margin <= pg[1]:
            layout = (pg, "beside")
            break
    if layout is None:
        raise UsageError(f"a {board.spec} board of {board.square_m * 1000:.1f} mm squares "
                         f"({bw / mm:.0f} x {bh / mm:.0f} mm) does not fit on {paper} with its scale bar; "
                         f"use smaller squares")
    page, where = layout
    if where == "below":
        ox, oy = (page[0] - bw) / 2, (page[1] - bh + bar) / 2
        bar_x, bar_y = ox, oy - 16 * mm
    else:
        ox, oy = (page[0] - bw - bar) / 2, (page[1] - bh) / 2
        bar_x, bar_y = ox + bw + 8 * mm, oy
    pdf = out.with_suffix(".pdf")
    c = canvas.Canvas(str(pdf), pagesize=page)
    c.setTitle(f"ranged calibration target {board.spec}, {board.square_m * 1000:.1f} mm")
    if board.kind == "chess":
        for j in range(squares_y):
            for i in range(squares_x):
                if (i + j) % 2 == 0:
                    c.rect(ox + i * sq, oy + bh - (j + 1) * sq, sq, sq, stroke=0, fill=1)
        png_img = _chess_png(board, squares_x, squares_y)
    else:
        px_per_m = 300 / 0.0254
        png_img = board.charuco().generateImage((int(squares_x * board.square_m * px_per_m),
                                                 int(squares_y * board.square_m * px_per_m)), marginSize=0)
        tmp = out.with_suffix(".board.png")
        write_image(tmp, png_img, "-o")
        c.drawImage(str(tmp), ox, oy, bw, bh)
        tmp.unlink()
    # Scale bar: 100 mm, to check the print with a ruler (print at 100 %, no "fit to page").
    c.setLineWidth(1)
    caption = (f"100 mm scale bar. Board {board.spec}, squares {board.square_m * 1000:.2f} mm. "
               "Print at 100 % (no fit-to-page); measure the bar.")
    c.setFont("Helvetica", 8)
    if where == "below":
        c.rect(bar_x, bar_y, 100 * mm, 4 * mm, stroke=1, fill=0)
        c.rect(bar_x, bar_y, 50 * mm, 4 * mm, stroke=0, fill=1)
        c.drawString(bar_x, bar_y - 5 * mm, caption)
    else:
        c.rect(bar_x, bar_y, 4 * mm, 100 * mm, stroke=1, fill=0)
        c.rect(bar_x, bar_y, 4 * mm, 50 * mm, stroke=0, fill=1)
        c.saveState()
        c.translate(bar_x + 10 * mm, bar_y)
        c.rotate(90)
        c.drawString(0, 0, caption)
        c.restoreState()
    c.showPage()
    c.save()
    png = out.with_suffix(".png")
    _write_png(png, png_img)
    return [pdf, png]


MARKER_MIN_M = 0.005  # a smaller marker's cells are a few printer dots
MARKER_MARGIN_MM = 8.0  # the ink stays this far from the sheet's edge (printers leave about 5 mm)
MARKER_CAPTION_MM = 24.0  # the scale bar, its numbers and the two caption lines, below the quiet zone


@dataclass(frozen=True)
class MarkerSpec:
    dictionary: str  # short name, markers.DICTIONARIES
    marker_id: int
    size_m: float  # the black square's side, its border included

    @property
    def cells(self) -> int:
        """Cells across the black square: the bits and the one-cell border on each side."""
        return int(markers.dictionary(self.dictionary).markerSize) + 2


def _marker_layout(spec: MarkerSpec, page: tuple[float, float]) -> tuple[tuple[float, float], float, float] | None:
    """Page (portrait, else landscape) and the marker's lower left corner, in points; None when it does not fit.
    The quiet zone (one cell of white around the black square) may reach into the printer's margin, since it is
    paper, but the ink may not; the scale bar and caption go below the quiet zone."""
    from reportlab.lib.units import mm

    side = spec.size_m * 1000 * mm
    quiet, margin, caption = side / spec.cells, MARKER_MARGIN_MM * mm, MARKER_CAPTION_MM * mm
    for w, h in (page, (page[1], page[0])):
        if side + 2 * max(quiet, margin) > w:
            continue
        lo = margin + caption + quiet
        hi = h - side - max(quiet, margin)
        if lo <= hi:
            return (w, h), (w - side) / 2, min(max((h - side) / 2, lo), hi)
    return None


def _marker_max_m(spec: MarkerSpec, page: tuple[float, float]) -> float:
    """The largest side that _marker_layout places on this paper, metres (rounded down to the millimetre)."""
    n = spec.cells
    best = 0.0
    for w, h in (page, (page[1], page[0])):
        w_mm, h_mm = w / 72 * 25.4, h / 72 * 25.4
        across = min(w_mm - 2 * MARKER_MARGIN_MM, w_mm * n / (n + 2))
        room = h_mm - MARKER_CAPTION_MM - MARKER_MARGIN_MM
        down = min((room - MARKER_MARGIN_MM) / (1 + 1 / n), room / (1 + 2 / n))
        best = max(best, min(across, down))
    return math.floor(best) / 1000


def marker_pattern(spec: MarkerSpec, paper: str, out: Path) -> list[Path]:
    """One ArUco marker at exact scale, centred on the page (PDF, vector), its quiet zone, a caption and a 100 mm
    scale bar with millimetre ticks; the marker and its quiet zone as a PNG at PATTERN_DPI beside it."""
    from reportlab.lib.units import mm
    from reportlab.pdfgen import canvas

    layout = _marker_layout(spec, _page(paper))
    if layout is None:
        quiet_mm = spec.size_m * 1000 / spec.cells
        raise UsageError(f"--size-m: a {spec.size_m * 1000:.1f} mm marker with its quiet zone ({quiet_mm:.1f} mm of "
                         f"white on each side) and scale bar does not fit on {paper}; at most "
                         f"{_marker_max_m(spec, _page(paper)):.3f} m")
    page, ox, oy = layout
    side = spec.size_m * 1000 * mm
    n = spec.cells
    cell = side / n
    bits = markers.marker_cells(spec.dictionary, spec.marker_id)
    pdf = out.with_suffix(".pdf")
    c = canvas.Canvas(str(pdf), pagesize=page)
    c.setTitle(f"ranged marker {spec.dictionary} id {spec.marker_id}, {spec.size_m * 1000:.1f} mm")
    # The black cells as one path, so that a viewer's anti-aliasing shows no seams between neighbours.
    path = c.beginPath()
    for r in range(n):
        for col in range(n):
            if bits[r, col] < 128:
                path.rect(ox + col * cell, oy + side - (r + 1) * cell, cell, cell)
    c.drawPath(path, stroke=0, fill=1)
    # Scale bar below the quiet zone: 100 mm, ticks every millimetre, longer at 5 and 10, numbered at 10.
    top = oy - cell - 3 * mm
    x0, y0 = (page[0] - 100 * mm) / 2, top - 5 * mm
    c.setLineWidth(0.5)
    c.line(x0, y0, x0 + 100 * mm, y0)
    c.setLineWidth(0.25)
    c.setFont("Helvetica", 6)
    for t in range(101):
        height = 4 * mm if t % 10 == 0 else 2.5 * mm if t % 5 == 0 else 1.5 * mm
        c.line(x0 + t * mm, y0, x0 + t * mm, y0 + height)
        if t % 10 == 0:
            c.drawCentredString(x0 + t * mm, y0 - 3 * mm, f"{t}" + (" mm" if t == 100 else ""))
    lines = [f"ArUco marker {spec.marker_id} of {spec.dictionary}: black square {spec.size_m * 1000:.1f} mm a side "
             f"(its border included). Keep {cell / mm:.0f} mm of white around it.",
             "Print at 100 % / actual size, no fit to page; check the scale bar measures 100 mm with a ruler."]
    size = min(8.0, 8.0 * (page[0] - 2 * MARKER_MARGIN_MM * mm) / max(c.stringWidth(t, "Helvetica", 8) for t in lines))
    c.setFont("Helvetica", size)
    for i, text in enumerate(lines):
        c.drawCentredString(page[0] / 2, y0 - (8 + 4 * i) * mm, text)
    c.showPage()
    c.save()
    # The PNG: the marker at PATTERN_DPI with a quiet zone of one cell; OpenCV draws the cells by nearest neighbour
    # onto the rounded side, so the square's side is exact to a pixel.
    side_px = round(spec.size_m / 0.0254 * PATTERN_DPI)
    img = cv2.aruco.generateImageMarker(markers.dictionary(spec.dictionary), spec.marker_id, side_px, borderBits=1)
    q = round(side_px / n)
    img = cv2.copyMakeBorder(img, q, q, q, q, cv2.BORDER_CONSTANT, value=255)
    png = out.with_suffix(".png")
    _write_png(png, img)
    return [pdf, png]


def _chess_png(board: Board, sx: int, sy: int) -> np.ndarray:
    px = int(round(board.square_m / 0.0254 * 300))
    img = np.full((sy * px, sx * px), 255, np.uint8)
    for j in range(sy):
        for i in range(sx):
            if (i + j) % 2 == 0:
                img[j * px:(j + 1) * px, i * px:(i + 1) * px] = 0
    return img
