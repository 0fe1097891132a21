#!/usr/bin/env python3
"""Ground truth for mono ranging of OpenCV's sample chessboard photos (tests/data/chessboard-views/).

The photos are ../shared/data/opencv-stereo-calib/{left,right}NN.jpg: a printed board of 9x6 inner corners and
25 mm squares, i.e. 10 x 7 squares, 250 x 175 mm, whose outer edge is that of its outermost black squares. Per
view: the inner corners (cv2.findChessboardCorners + cornerSubPix), the board's pose (cv2.solvePnP with the
camera's reference intrinsics and distortion) and from it the depth of the board's centre, its tilt and roll, and
the board's outer rectangle as it appears in the photo. Writes truth.csv:

  tools/chessboard_truth.py                 # writes tests/data/chessboard-views/truth.csv
  tools/chessboard_truth.py --accuracy      # also prints how far the truth itself can be trusted

--accuracy compares the reference intrinsics with the script's own cv2.calibrateCamera of the same views (all of
them, leave-one-out, other distortion models), propagates the corners' reprojection residuals into the depth, and
checks that the left and right poses of each stereo pair agree with one fixed stereo rig.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import sys
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("RANGED_SHARED_DATA", ROOT.parent / "shared" / "data")) / "opencv-stereo-calib"
OUT = ROOT / "tests" / "data" / "chessboard-views" / "truth.csv"

PATTERN = (9, 6)  # inner corners per row, rows
SQUARE_M = 0.025
BOARD_W_M = (PATTERN[0] + 1) * SQUARE_M  # 0.250: the long side, along the rows
BOARD_H_M = (PATTERN[1] + 1) * SQUARE_M  # 0.175
IMAGE_SIZE = (640, 480)
# The board's coordinates: inner corner (i, j) at (i, j, 0) squares, i along the long side; z into the board.
OBJECT = np.array([(i * SQUARE_M, j * SQUARE_M, 0.0) for j in range(PATTERN[1]) for i in range(PATTERN[0])])
# The centre of the inner-corner grid, which is the centre of the 10 x 7 board.
CENTRE = np.array([(PATTERN[0] - 1) * SQUARE_M / 2, (PATTERN[1] - 1) * SQUARE_M / 2, 0.0])
# The outer rectangle: one square beyond the outer inner corners on every side.
OUTER = np.array([(-SQUARE_M, -SQUARE_M, 0.0), (PATTERN[0] * SQUARE_M, -SQUARE_M, 0.0),
                  (PATTERN[0] * SQUARE_M, PATTERN[1] * SQUARE_M, 0.0), (-SQUARE_M, PATTERN[1] * SQUARE_M, 0.0)])
# The midpoints of the board's two short sides: the long side's chord through the centre joins them.
SHORT_MIDS = np.array([(-SQUARE_M, CENTRE[1], 0.0), (PATTERN[0] * SQUARE_M, CENTRE[1], 0.0)])
# As OpenCV's calibration sample (which made left_intrinsics.yml).
SUBPIX_WIN = (11, 11)
SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.001)
CALIB_FLAGS = cv2.CALIB_FIX_ASPECT_RATIO  # left_intrinsics.yml's flags: 2

COLUMNS = ["file", "camera", "z_m", "range_m", "tilt_deg", "tilt_to_ray_deg", "roll_deg", "rms_px",
           "outer_x0", "outer_y0", "outer_x1", "outer_y1", "outer_x2", "outer_y2", "outer_x3", "outer_y3",
           "bbox_x", "bbox_y", "bbox_w", "bbox_h", "width_px", "width_ideal_px", "inside"]


@dataclass(frozen=True)
class Camera:
    name: str
    matrix: np.ndarray
    dist: np.ndarray

    @property
    def f(self) -> float:
        return float(self.matrix[0, 0])


@dataclass(frozen=True)
class View:
    file: str
    camera: str
    z_m: float
    range_m: float
    tilt_deg: float
    tilt_to_ray_deg: float
    roll_deg: float
    rms_px: float
    outer: np.ndarray  # 4 x 2, image order (see outer_in_image_order)
    bbox: tuple[float, float, float, float]
    width_px: float
    width_ideal_px: float
    inside: bool  # the whole outer edge is within the image

    def row(self) -> list[str]:
        return ([self.file, self.camera, f"{self.z_m:.4f}", f"{self.range_m:.4f}", f"{self.tilt_deg:.2f}",
                 f"{self.tilt_to_ray_deg:.2f}", f"{self.roll_deg:.2f}", f"{self.rms_px:.3f}"]
                + [f"{v:.1f}" for v in self.outer.ravel()] + [f"{v:.1f}" for v in self.bbox]
                + [f"{self.width_px:.2f}", f"{self.width_ideal_px:.2f}", "1" if self.inside else "0"])


def read_camera(path: Path, matrix_key: str, dist_key: str, name: str) -> Camera:
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    try:
        k, d = fs.getNode(matrix_key).mat(), fs.getNode(dist_key).mat()
    finally:
        fs.release()
    if k is None or d is None:
        raise SystemExit(f"{path}: no {matrix_key}/{dist_key}")
    return Camera(name, k.astype(np.float64), d.astype(np.float64).reshape(-1, 1))


def left_camera(data: Path) -> Camera:
    return read_camera(data / "left_intrinsics.yml", "camera_matrix", "distortion_coefficients", "left")


def right_camera(data: Path) -> Camera:
    return read_camera(data / "intrinsics.yml", "M2", "D2", "right")


def views(data: Path, side: str) -> list[Path]:
    return sorted(data.glob(f"{side}[0-9][0-9].jpg"))


def find_corners(image: Path) -> np.ndarray:
    grey = cv2.imread(str(image), cv2.IMREAD_GRAYSCALE)
    if grey is None:
        raise SystemExit(f"{image}: cannot read")
    found, corners = cv2.findChessboardCorners(grey, PATTERN,
                                               flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
    if not found:
        raise SystemExit(f"{image}: no {PATTERN[0]}x{PATTERN[1]} chessboard found")
    return cv2.cornerSubPix(grey, corners, SUBPIX_WIN, (-1, -1), SUBPIX_CRITERIA)


def solve_pose(corners: np.ndarray, cam: Camera) -> tuple[np.ndarray, np.ndarray]:
    ok, rvec, tvec = cv2.solvePnP(OBJECT, corners, cam.matrix, cam.dist, flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok:
        raise SystemExit("solvePnP failed")
    return rvec, tvec


def project(points: np.ndarray, rvec: np.ndarray, tvec: np.ndarray, cam: Camera, distort: bool = True) -> np.ndarray:
    dist = cam.dist if distort else np.zeros(5)
    return cv2.projectPoints(points, rvec, tvec, cam.matrix, dist)[0].reshape(-1, 2)


def reprojection_rms(corners: np.ndarray, rvec: np.ndarray, tvec: np.ndarray, cam: Camera) -> float:
    d = project(OBJECT, rvec, tvec, cam) - corners.reshape(-1, 2)
    return float(np.sqrt(np.mean(np.sum(d * d, axis=1))))


def centre_in_camera(rvec: np.ndarray, tvec: np.ndarray) -> np.ndarray:
    r, _ = cv2.Rodrigues(rvec)
    return r @ CENTRE + tvec.ravel()


def outer_in_image_order(quad: np.ndarray) -> np.ndarray:
    """The projected corners from the one with the least x + y, then on clockwise as seen in the image (y down)."""
    c = quad.mean(axis=0)
    ang = np.arctan2(quad[:, 1] - c[1], quad[:, 0] - c[0])  # y down: increasing angle is clockwise on screen
    order = list(np.argsort(ang))
    start = order.index(int(np.argmin(quad.sum(axis=1))))
    return quad[order[start:] + order[:start]]


def outline(samples_per_side: int = 64) -> np.ndarray:
    """Points along the board's outer edge, whose distorted images bound the board in the photo."""
    pts = []
    for a, b in zip(OUTER, np.roll(OUTER, -1, axis=0), strict=True):
        for s in np.linspace(0.0, 1.0, samples_per_side, endpoint=False):
            pts.append(a + s * (b - a))
    return np.array(pts)


def fold_deg(a: float) -> float:
    """An undirected line's angle in (-90, 90]."""
    while a > 90.0:
        a -= 180.0
    while a <= -90.0:
        a += 180.0
    return a


def measure(image: Path, cam: Camera) -> View:
    corners = find_corners(image)
    rvec, tvec = solve_pose(corners, cam)
    r, _ = cv2.Rodrigues(rvec)
    c = centre_in_camera(rvec, tvec)
    normal = r[:, 2]
    tilt = math.degrees(math.acos(min(1.0, abs(float(normal[2])))))
    to_ray = math.degrees(math.acos(min(1.0, abs(float(normal @ c)) / float(np.linalg.norm(c)))))
    mids = project(SHORT_MIDS, rvec, tvec, cam)
    dx, dy = mids[1] - mids[0]
    ideal = project(SHORT_MIDS, rvec, tvec, cam, distort=False)
    edge = project(outline(), rvec, tvec, cam)
    lo, hi = edge.min(axis=0), edge.max(axis=0)
    # Pixel centres are whole numbers, so the image spans -0.5 .. size - 0.5.
    inside = bool(np.all(lo >= -0.5) and hi[0] <= IMAGE_SIZE[0] - 0.5 and hi[1] <= IMAGE_SIZE[1] - 0.5)
    return View(file=image.name, camera=cam.name, z_m=float(c[2]), range_m=float(np.linalg.norm(c)),
                tilt_deg=tilt, tilt_to_ray_deg=to_ray, roll_deg=fold_deg(math.degrees(math.atan2(dy, dx))),
                rms_px=reprojection_rms(corners, rvec, tvec, cam),
                outer=outer_in_image_order(project(OUTER, rvec, tvec, cam)),
                bbox=(float(lo[0]), float(lo[1]), float(hi[0] - lo[0]), float(hi[1] - lo[1])),
                width_px=float(math.hypot(dx, dy)), width_ideal_px=float(np.linalg.norm(ideal[1] - ideal[0])),
                inside=inside)


def write_truth(rows: Sequence[View], out: Path) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    with out.open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(COLUMNS)
        for v in rows:
            w.writerow(v.row())


# --- how far the truth itself can be trusted -----------------------------------------------------------------------

def calibrate(corners: Sequence[np.ndarray], flags: int = CALIB_FLAGS) -> tuple[float, Camera]:
    rms, k, d, _, _ = cv2.calibrateCamera([OBJECT.astype(np.float32)] * len(corners), list(corners), IMAGE_SIZE,
                                          np.eye(3), None, flags=flags)
    return float(rms), Camera("calibrated", k, d.reshape(-1, 1))


def centre_z(corners: np.ndarray, cam: Camera) -> float:
    return float(centre_in_camera(*solve_pose(corners, cam))[2])


def tilt_deg(corners: np.ndarray, cam: Camera) -> float:
    r, _ = cv2.Rodrigues(solve_pose(corners, cam)[0])
    return math.degrees(math.acos(min(1.0, abs(float(r[2, 2])))))


def z_sigma_from_residuals(corners: np.ndarray, cam: Camera) -> float:
    """The centre depth's standard deviation from the pose's covariance, s^2 (J^T J)^-1 with s from the residuals."""
    rvec, tvec = solve_pose(corners, cam)
    proj, jac = cv2.projectPoints(OBJECT, rvec, tvec, cam.matrix, cam.dist)
    res = (proj - corners).ravel()
    j = jac[:, :6]
    s2 = float(res @ res) / (res.size - 6)
    cov = s2 * np.linalg.inv(j.T @ j)
    p0 = np.concatenate([rvec.ravel(), tvec.ravel()])
    grad = np.zeros(6)
    for i in range(6):
        h = 1e-6
        p = p0.copy()
        p[i] += h
        grad[i] = (centre_in_camera(p[:3], p[3:])[2] - centre_in_camera(p0[:3], p0[3:])[2]) / h
    return float(math.sqrt(grad @ cov @ grad))


def relative_pose(rl: np.ndarray, tl: np.ndarray, rr: np.ndarray, tr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The right camera's pose in the left camera's frame from one board seen by both: x_r = R x_l + T."""
    ml, _ = cv2.Rodrigues(rl)
    mr, _ = cv2.Rodrigues(rr)
    m = mr @ ml.T
    return m, tr.ravel() - m @ tl.ravel()


def accuracy(data: Path, ref: Camera, right_ref: Camera) -> None:
    left_files = views(data, "left")
    names = [p.name for p in left_files]
    lc = [find_corners(p) for p in left_files]
    z_ref = np.array([centre_z(c, ref) for c in lc])
    t_ref = np.array([tilt_deg(c, ref) for c in lc])

    def pct(z: np.ndarray) -> np.ndarray:
        return 100 * (z / z_ref - 1)

    fs_ref = cv2.FileStorage(str(data / "left_intrinsics.yml"), cv2.FILE_STORAGE_READ)
    stored = fs_ref.getNode("extrinsic_parameters").mat()
    fs_ref.release()
    if stored is not None and stored.shape == (len(lc), 6):
        ours = np.array([np.concatenate([x.ravel() for x in solve_pose(c, ref)]) for c in lc])
        print(f"poses vs left_intrinsics.yml's extrinsic_parameters: translation within "
              f"{1000 * np.max(np.abs(ours[:, 3:] - stored[:, 3:])):.2f} mm, rotation vector within "
              f"{math.degrees(np.max(np.abs(ours[:, :3] - stored[:, :3]))):.3f} deg")
    print(f"reference {ref.name}: f {ref.f:.2f}, c ({ref.matrix[0, 2]:.2f}, {ref.matrix[1, 2]:.2f}), "
          f"dist {np.round(ref.dist.ravel(), 4).tolist()}")
    zs: dict[str, np.ndarray] = {}
    tilts: dict[str, np.ndarray] = {}
    for label, flags in [("recalibrated, same flags", CALIB_FLAGS), ("recalibrated, free aspect", 0),
                         ("recalibrated, k3 = 0", CALIB_FLAGS | cv2.CALIB_FIX_K3),
                         ("recalibrated, no tangential", CALIB_FLAGS | cv2.CALIB_ZERO_TANGENT_DIST),
                         ("recalibrated, rational", CALIB_FLAGS | cv2.CALIB_RATIONAL_MODEL)]:
        rms, cam = calibrate(lc, flags)
        zs[label] = np.array([centre_z(c, cam) for c in lc])
        tilts[label] = np.array([tilt_deg(c, cam) for c in lc])
        print(f"{label:30s} rms {rms:.3f} px, f {cam.f:.2f} ({100 * (cam.f / ref.f - 1):+.2f} %), "
              f"c ({cam.matrix[0, 2]:.1f}, {cam.matrix[1, 2]:.1f}); z vs reference {np.min(pct(zs[label])):+.3f} "
              f".. {np.max(pct(zs[label])):+.3f} %")

    # Leave one out: each view's depth with intrinsics calibrated without it, and the jackknife over calibrations.
    n = len(lc)
    loo = np.zeros((n, n))  # [calibration without k, view v]
    loo_tilt = np.zeros((n, n))
    fs = np.zeros(n)
    for k in range(n):
        rms, cam = calibrate([c for i, c in enumerate(lc) if i != k])
        fs[k] = cam.f
        loo[k] = [centre_z(c, cam) for c in lc]
        loo_tilt[k] = [tilt_deg(c, cam) for c in lc]
        print(f"calibrated without {names[k]}: rms {rms:.3f} px, f {cam.f:.2f} ({100 * (cam.f / ref.f - 1):+.2f} %)"
              f", z vs reference {np.min(pct(loo[k])):+.3f} .. {np.max(pct(loo[k])):+.3f} %")
    held_out = np.array([loo[v, v] for v in range(n)])
    jack = np.sqrt((n - 1) / n * np.sum((loo - loo.mean(axis=0)) ** 2, axis=0))
    f_jack = math.sqrt((n - 1) / n * np.sum((fs - fs.mean()) ** 2))
    print(f"jackknife sigma(f) {f_jack:.2f} px ({100 * f_jack / ref.f:.2f} %)")
    sig_res = np.array([z_sigma_from_residuals(c, ref) for c in lc])
    all_tilts = np.vstack([*tilts.values(), loo_tilt])

    print("\nz differences from the reference truth, %; sigma = one standard deviation, %; tilt spread, deg")
    print("view        z_ref m  recal   held-out  jackknife  residuals  worst-model  tilt_ref  tilt-spread")
    for v in range(n):
        model = max(abs(pct(zs[k])[v]) for k in zs)
        spread = max(abs(all_tilts[:, v] - t_ref[v]))
        print(f"{names[v]:11s} {z_ref[v]:.4f}  {pct(zs['recalibrated, same flags'])[v]:+.3f}  "
              f"{pct(held_out)[v]:+.3f}    {100 * jack[v] / z_ref[v]:.3f}      {100 * sig_res[v] / z_ref[v]:.3f}"
              f"      {model:.3f}        {t_ref[v]:5.2f}     {spread:.2f}")

    # Stereo: one rigid rig, so every pair's relative pose should be the same; its scatter is the poses' noise.
    right_files = [data / n.replace("left", "right") for n in names]
    rc = [find_corners(p) for p in right_files]
    rms_cal, right_cal = calibrate(rc)
    print(f"\nright recalibrated here: rms {rms_cal:.3f} px, f {right_cal.f:.2f}, "
          f"c ({right_cal.matrix[0, 2]:.1f}, {right_cal.matrix[1, 2]:.1f})")
    for label, rcam in [("right M2/D2 of intrinsics.yml", right_ref), ("right recalibrated", right_cal)]:
        rms = [reprojection_rms(c, *solve_pose(c, rcam), rcam) for c in rc]
        rels = [relative_pose(*solve_pose(a, ref), *solve_pose(b, rcam)) for a, b in zip(lc, rc, strict=True)]
        t = np.array([tr for _, tr in rels])
        m0 = rels[0][0]
        angles = [math.degrees(float(np.linalg.norm(cv2.Rodrigues(m @ m0.T)[0]))) for m, _ in rels]
        print(f"{label}: per-view rms {min(rms):.3f} .. {max(rms):.3f} px (median {np.median(rms):.3f}); "
              f"left-to-right T mean {np.round(t.mean(axis=0) * 1000, 2).tolist()} mm, scatter (std) "
              f"{np.round(t.std(axis=0, ddof=1) * 1000, 2).tolist()} mm; rotation scatter up to {max(angles):.2f} deg")
    zr = np.array([centre_z(c, right_ref) for c in rc])
    zc = np.array([centre_z(c, right_cal) for c in rc])
    print("right z with M2/D2 vs recalibrated: " + ", ".join(
        f"{p.name} {100 * (a / b - 1):+.2f} %" for p, a, b in zip(right_files, zr, zc, strict=True)))


def _border_profiles(image: Path, cam: Camera, u: np.ndarray) -> Iterator[tuple[str, np.ndarray]]:
    """For each border square of the board that is wholly in the photo, (side, grey levels): the grey on a profile
    along the board's own axes through the square's middle, at `u` squares (negative: outward) from the outer
    inner-corner line, from outside in."""
    img = cv2.imread(str(image), cv2.IMREAD_GRAYSCALE).astype(np.float32)
    rvec, tvec = solve_pose(find_corners(image), cam)
    nx, ny = PATTERN[0] - 1, PATTERN[1] - 1
    sides = {"left": lambda m: np.stack([u, np.full_like(u, m)], 1),
             "right": lambda m: np.stack([nx - u, np.full_like(u, m)], 1),
             "top": lambda m: np.stack([np.full_like(u, m), u], 1),
             "bottom": lambda m: np.stack([np.full_like(u, m), ny - u], 1)}
    for side, path in sides.items():
        across = range(-1, ny + 1) if side in ("left", "right") else range(-1, nx + 1)
        for r in across:
            board = path(r + 0.5) * SQUARE_M
            pts = project(np.hstack([board, np.zeros((len(u), 1))]), rvec, tvec, cam).reshape(-1, 2).astype(np.float32)
            if not ((pts[:, 0] >= 0) & (pts[:, 0] < img.shape[1] - 1) & (pts[:, 1] >= 0) &
                    (pts[:, 1] < img.shape[0] - 1)).all():
                continue
            yield side, cv2.remap(img, pts[:, :1].copy(), pts[:, 1:].copy(), cv2.INTER_LINEAR).ravel()


def _medians(found: dict[str, list[float]]) -> dict[str, float | None]:
    return {side: float(np.median(v)) if v else None for side, v in found.items()}


def visible_extent(image: Path, cam: Camera) -> dict[str, float | None]:
    """Where the photographed pattern's outer edge lies, per side, in squares beyond the outer inner-corner line
    (1.0 for a whole border square): on profiles along the board's own axes through the middle of each border
    square that is black (the grey at the inner-corner line is dark), the edge is where the grey, going outward,
    first rises above halfway to the level beyond. The median over a side's black border squares."""
    u = np.linspace(-1.3, -0.1, 481)  # squares outward (-) of the inner-corner line
    found: dict[str, list[float]] = {s: [] for s in ("left", "right", "top", "bottom")}
    for side, v in _border_profiles(image, cam, u):
        inner, outer = float(v[-40:].mean()), float(v[:20].mean())
        if inner > 100 or outer - inner < 40:  # a white border square, or nothing bright beyond
            continue
        mid = (inner + outer) / 2
        above = np.where(v[::-1] > mid)[0]
        if not len(above):
            continue
        k = len(v) - 1 - int(above[0])
        found[side].append(-(u[k] + (mid - v[k]) / (v[k + 1] - v[k]) * (u[k + 1] - u[k])))
    return _medians(found)


def paper_extent(image: Path, cam: Camera) -> dict[str, float | None]:
    """Where the white paper inside the card's grey frame ends, per side, in squares beyond the outer inner-corner
    line: on profiles along the board's own axes through the middle of each border square that is white, going
    outward, where the grey first falls below halfway to the darkest level beyond (the frame, or what lies behind
    the card). The median over a side's white border squares. The outline an edge or colour method finds."""
    u = np.linspace(-1.6, -0.1, 601)  # squares outward (-) of the inner-corner line
    found: dict[str, list[float]] = {s: [] for s in ("left", "right", "top", "bottom")}
    for side, v in _border_profiles(image, cam, u):
        inner = float(v[-40:].mean())
        if inner < 150:  # a black border square
            continue
        outward = v[::-1]
        mid = (inner + float(outward.min())) / 2
        below = np.where(outward < mid)[0]
        if not len(below) or below[0] == 0:  # none, or already below at the profile's outer end
            continue
        k = len(v) - 1 - int(below[0])
        frac = (mid - v[k]) / (v[k + 1] - v[k]) if v[k + 1] != v[k] else 0.0
        found[side].append(-(u[k] + frac * (u[k + 1] - u[k])))
    return _medians(found)


def _report_extent(title: str, extent: Callable[[Path, Camera], dict[str, float | None]], data: Path,
                   cam: Camera, note: str = "") -> tuple[float, float] | None:
    """Prints an extent per view and its medians over the views; the size they make, metres, or None when a side
    was never measured."""
    print(f"\n{title}, squares beyond the outer inner-corner line{note}")
    sides: dict[str, list[float]] = {}
    for p in views(data, "left"):
        e = extent(p, cam)
        print(p.name, " ".join(f"{k} {v:.3f}" if v is not None else f"{k} -" for k, v in e.items()))
        for k, v in e.items():
            if v is not None:
                sides.setdefault(k, []).append(v)
    med = {k: float(np.median(v)) for k, v in sides.items()}
    print("median", " ".join(f"{k} {med[k]:.3f} (sd {float(np.std(sides[k])):.3f})" for k in med))
    if len(med) < 4:
        print(f"{title}: not every side was measured")
        return None
    return ((PATTERN[0] - 1 + med["left"] + med["right"]) * SQUARE_M,
            (PATTERN[1] - 1 + med["top"] + med["bottom"]) * SQUARE_M)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=DATA, help=f"the photos and intrinsics (default {DATA})")
    ap.add_argument("-o", "--out", type=Path, default=OUT, help=f"the truth file (default {OUT})")
    ap.add_argument("--right", action="store_true",
                    help="also the right views with intrinsics.yml's M2/D2 (not in the committed truth: see README)")
    ap.add_argument("--accuracy", action="store_true", help="print the truth's own accuracy estimate")
    ap.add_argument("--visible", action="store_true",
                    help="print where the photographed pattern's outer edges lie (the mount hides part of the border)")
    ap.add_argument("--paper", action="store_true",
                    help="print where the white paper inside the card's frame ends (the outline methods see)")
    args = ap.parse_args(argv)
    ref = left_camera(args.data)
    rows = [measure(p, ref) for p in views(args.data, "left")]
    if args.right:
        rcam = right_camera(args.data)
        rows += [measure(p, rcam) for p in views(args.data, "right")]
    write_truth(rows, args.out)
    print(f"{args.out}: {len(rows)} views")
    for v in rows:
        print(" ".join(v.row()[:8]))
    if args.accuracy:
        print()
        accuracy(args.data, ref, right_camera(args.data))
    if args.visible:
        size = _report_extent("visible pattern edge", visible_extent, args.data, ref, " (1.0: a whole border square)")
        if size:
            print(f"the visible pattern: {1000 * size[0]:.1f} x {1000 * size[1]:.1f} mm (a whole board: "
                  f"{1000 * BOARD_W_M:.0f} x {1000 * BOARD_H_M:.0f} mm)")
    if args.paper:
        size = _report_extent("white paper edge", paper_extent, args.data, ref)
        if size:
            print(f"the white paper: {1000 * size[0]:.1f} x {1000 * size[1]:.1f} mm")
    return 0


if __name__ == "__main__":
    sys.exit(main())
