"""Synthesized recordings with ground truth, rendered through a real camera model.

A scene is flat rectangles (the objects: painted boxes, or printed ArUco markers on white paper), each
facing the camera or turned out of the image plane, in front of a textured background plane, seen by a
pinhole camera with lens distortion. Each pixel's value is the object's coverage of that
pixel, found by supersampling rays that are undistorted exactly (so the truth is exact), blended
with the background, integrated over the exposure (motion blur), scaled by the exposure gain,
given shot and read noise, clipped and quantized. Ground truth (distance along the optical axis,
bounding box, line crossings) comes from the same geometry, one JSON line per frame.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from rangecfg import markers
from rangecfg.demo_object import PAINT, RED_BOX

# Linear radiance of the object colours, BGR in [0, 1] (saturated paints under normal light).
COLOURS: dict[str, tuple[float, float, float]] = {
    "red": (0.08, 0.08, 0.78),
    "green": (0.12, 0.62, 0.10),
    "blue": (0.75, 0.22, 0.06),
    "yellow": (0.06, 0.72, 0.80),
    "white": (0.86, 0.86, 0.86),
    "black": (0.03, 0.03, 0.03),
}

# A printed marker: matte paper and black ink (reflectance), and the paper's white margin around the black
# square (the quiet zone a detector needs), a quarter of the square's side on each side.
MARKER_PAPER = 0.85
MARKER_INK = 0.04
MARKER_QUIET = 0.25
MAX_YAW_DEG = 80.0  # beyond, a marker is a sliver no detector reads and the rays graze the plane


@dataclass
class CameraModel:
    width_px: int = 640
    height_px: int = 480
    focal_px: float = 600.0
    distortion: tuple[float, ...] = (-0.12, 0.05, 0.0005, -0.0003, 0.0)
    read_noise: float = 1.5  # grey levels, 1 sigma
    shot_noise: float = 0.35  # sigma = sqrt(shot_noise * level)
    exposure_gain: float = 1.0
    shutter_fraction: float = 0.5  # exposure time / frame period (motion blur)

    def matrix(self) -> np.ndarray:
        # Principal point a little off centre, as real lenses are.
        cx = (self.width_px - 1) / 2 + 3.5
        cy = (self.height_px - 1) / 2 - 2.25
        return np.array([[self.focal_px, 0, cx], [0, self.focal_px, cy], [0, 0, 1]], dtype=np.float64)

    def dist(self) -> np.ndarray:
        return np.array(self.distortion, dtype=np.float64).reshape(1, -1)


@dataclass
class SceneObject:
    id: int
    cls: str
    size_m: tuple[float, float]  # width, height
    keyframes: list[tuple[float, float, float, float]]  # (t_s, x_m, y_m, z_m) of the centre
    colour: tuple[float, float, float] | None = None
    textured: bool = False
    angle_deg: float = 0.0  # turned about the camera's axis: the width side's angle from the image's horizontal
    printed: bool = False  # a dark label band and a white logo inside, as print on a real box
    # A printed ArUco marker: size_m is its black square's side (OpenCV's marker length, border included); the
    # object is that square on white paper with a quiet zone of MARKER_QUIET of the side around it.
    marker_id: int | None = None
    marker_dictionary: str = "4x4_50"
    # Turned out of the image plane about the vertical axis through its centre (after angle_deg): positive
    # brings its right side nearer the camera.
    yaw_deg: float = 0.0

    def half_extent(self, paper: bool = False) -> tuple[float, float]:
        """Half its width and height; with paper, a marker's quiet zone included (what is drawn)."""
        w, h = self.size_m
        if paper and self.marker_id is not None:
            w, h = w * (1 + 2 * MARKER_QUIET), h * (1 + 2 * MARKER_QUIET)
        return w / 2, h / 2

    def to_object(self, px: np.ndarray, py: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Offsets from the centre in the camera's x, y (metres, on the object's plane) to the object's own axes."""
        if not self.angle_deg:
            return px, py
        a = math.radians(self.angle_deg)
        return math.cos(a) * px + math.sin(a) * py, -math.sin(a) * px + math.cos(a) * py

    def position(self, t_s: float) -> tuple[float, float, float]:
        kf = self.keyframes
        if t_s <= kf[0][0]:
            return kf[0][1:]
        for a, b in zip(kf, kf[1:], strict=False):
            if t_s <= b[0]:
                u = (t_s - a[0]) / max(b[0] - a[0], 1e-12)
                return tuple(a[i] + u * (b[i] - a[i]) for i in (1, 2, 3))  # type: ignore[return-value]
        return kf[-1][1:]


@dataclass
class Scene:
    name: str
    frames: int
    fps: float = 30.0
    camera: CameraModel = field(default_factory=CameraModel)
    baseline_m: float | None = None  # stereo when set
    background: str = "office"  # office | plain
    background_m: float = 6.0
    objects: list[SceneObject] = field(default_factory=list)
    lines: list[dict[str, Any]] = field(default_factory=list)
    flicker: float = 0.0  # relative amplitude of a 100 Hz lighting flicker sampled at the frame rate
    seed: int = 1


# The largest image rendered: the renderer keeps the exact rays of 16 sub-pixel samples per pixel (float64),
# about 0.6 GB at this size.
MAX_PIXELS = 1920 * 1080


class SceneError(ValueError):
    """A scene file or preset that cannot be rendered; the message names the field."""


def _texture(rng: np.random.Generator, size: int, cell: int) -> np.ndarray:
    """Smooth random texture in [0, 1]: noise at a few scales, upsampled bilinearly."""
    out = np.zeros((size, size), np.float32)
    amp = 1.0
    for s in (cell * 8, cell * 2, cell):
        n = max(2, size // s)
        g = rng.random((n, n), dtype=np.float32)
        out += amp * cv2.resize(g, (size, size), interpolation=cv2.INTER_CUBIC)
        amp *= 0.6
    out -= out.min()
    out /= max(float(out.max()), 1e-6)
    return out


class Renderer:
    """Renders one camera of a scene. Stereo uses two renderers, the right one shifted by the baseline."""

    SUPERSAMPLE = 4

    def __init__(self, scene: Scene, x_offset_m: float = 0.0) -> None:
        self.scene = scene
        self.cam = scene.camera
        self.k = self.cam.matrix()
        self.d = self.cam.dist()
        self.x_offset_m = x_offset_m
        rng = np.random.default_rng(scene.seed)
        self.tex_size = 2048
        self.bg_tex_m = 12.0  # the texture spans 12 m x 12 m of the background plane
        grey = _texture(rng, self.tex_size, 8)
        tint = np.stack([_texture(rng, self.tex_size, 64) for _ in range(3)], axis=-1)
        if scene.background == "plain":
            self.bg_tex = np.full((self.tex_size, self.tex_size, 3), 0.35, np.float32)
            self.bg_tex += 0.04 * (grey[..., None] - 0.5)
        else:
            # An office: grey surfaces with mild, low-saturation tints (saturated colours are the objects').
            base = 0.18 + 0.35 * grey[..., None]
            self.bg_tex = (base * (0.85 + 0.3 * tint)).astype(np.float32)
        self.obj_tex = _texture(np.random.default_rng(scene.seed + 7), 512, 4)
        self._marker_cells: dict[tuple[str, int], np.ndarray] = {}
        w, h = self.cam.width_px, self.cam.height_px
        # Exact rays of every sub-pixel sample, computed once (about 1.5 s at 640x480): frames then only slice.
        ss = self.SUPERSAMPLE
        offs = (np.arange(ss) + 0.5) / ss - 0.5
        us = (np.arange(w)[:, None] + offs[None, :]).ravel()
        vs = (np.arange(h)[:, None] + offs[None, :]).ravel()
        uu, vv = np.meshgrid(us, vs)
        xn, yn = self._undistort(uu.ravel(), vv.ravel())
        self.xn_ss = xn.reshape(h * ss, w * ss)
        self.yn_ss = yn.reshape(h * ss, w * ss)
        u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
        xc, yc = self._undistort(u.ravel(), v.ravel())
        self.background = self._sample_bg(xc.reshape(h, w), yc.reshape(h, w))

    def _undistort(self, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        pts = np.stack([u, v], axis=-1).reshape(-1, 1, 2).astype(np.float64)
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-10)
        und = cv2.undistortPointsIter(pts, self.k, self.d, None, None, crit).reshape(-1, 2)
        return und[:, 0], und[:, 1]

    def _sample_bg(self, xn: np.ndarray, yn: np.ndarray) -> np.ndarray:
        z = self.scene.background_m
        scale = self.tex_size / self.bg_tex_m
        mx = ((xn * z + self.x_offset_m) + self.bg_tex_m / 2) * scale
        my = (yn * z + self.bg_tex_m / 2) * scale
        return cv2.remap(self.bg_tex, mx.astype(np.float32), my.astype(np.float32), cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_REFLECT)

    def project_box(self, obj: SceneObject, t_s: float, paper: bool = False) -> tuple[int, int, int, int] | None:
        """Bounding box in the (distorted) image, x, y, w, h in pixels, clipped; None when not in view. A marker's
        is its black square's; with paper, its quiet zone's (what render draws)."""
        x, y, z = obj.position(t_s)
        if z <= 0.05:
            return None
        hw, hh = obj.half_extent(paper)
        s = np.linspace(-1, 1, 41)
        edge = np.concatenate([
            np.stack([hw * s, np.full_like(s, -hh)], 1), np.stack([hw * s, np.full_like(s, hh)], 1),
            np.stack([np.full_like(s, -hw), hh * s], 1), np.stack([np.full_like(s, hw), hh * s], 1)])
        if obj.angle_deg:
            a = math.radians(obj.angle_deg)
            edge = edge @ np.array([[math.cos(a), math.sin(a)], [-math.sin(a), math.cos(a)]])
        if obj.yaw_deg:
            b = math.radians(obj.yaw_deg)
            pts3 = np.concatenate([math.cos(b) * edge[:, :1] + x - self.x_offset_m, edge[:, 1:] + y,
                                   -math.sin(b) * edge[:, :1] + z], 1)
            if pts3[:, 2].min() <= 0.05:
                return None
        else:
            pts3 = np.concatenate([edge[:, :1] + x - self.x_offset_m, edge[:, 1:] + y,
                                   np.full((len(edge), 1), z)], 1)
        img, _ = cv2.projectPoints(pts3, np.zeros(3), np.zeros(3), self.k, self.d)
        img = img.reshape(-1, 2)
        x0, y0 = img.min(0)
        x1, y1 = img.max(0)
        # Pixel i spans [i - 0.5, i + 0.5]: a pixel is in the box when the object covers any of it.
        xa, ya = max(0, math.floor(x0 + 0.5)), max(0, math.floor(y0 + 0.5))
        xb = min(self.cam.width_px - 1, math.ceil(x1 - 0.5))
        yb = min(self.cam.height_px - 1, math.ceil(y1 - 0.5))
        if xb < xa or yb < ya:
            return None
        return int(xa), int(ya), int(xb - xa + 1), int(yb - ya + 1)

    def _on_plane(self, obj: SceneObject, xn: np.ndarray, yn: np.ndarray, x: float, y: float, z: float
                  ) -> tuple[np.ndarray, np.ndarray]:
        """Where the rays (xn, yn, 1) meet the object's plane, in the object's own axes from its centre (metres).
        A ray that misses the plane (parallel, or meeting it behind the camera) gets infinity."""
        if not obj.yaw_deg:
            # Facing the camera: the plane z = const (kept exactly so, for the truths already recorded).
            return obj.to_object(xn * z + self.x_offset_m - x, yn * z - y)
        b = math.radians(obj.yaw_deg)
        cb, sb = math.cos(b), math.sin(b)
        ox, oy, oz = x - self.x_offset_m, y, z  # the centre from this camera
        # The plane's normal is the camera's z axis turned by yaw about its y axis: (sin b, 0, cos b).
        denom = sb * xn + cb
        s = (sb * ox + cb * oz) / np.where(denom > 1e-9, denom, 1.0)
        hit = (denom > 1e-9) & (s > 0)
        # The hit point from the centre, turned back by -yaw into the plane's axes (before angle_deg).
        qx = cb * (s * xn - ox) - sb * (s - oz)
        qy = s * yn - oy
        qx = np.where(hit, qx, np.inf)
        qy = np.where(hit, qy, np.inf)
        return obj.to_object(qx, qy)

    def _marker(self, obj: SceneObject, px: np.ndarray, py: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Coverage (the paper) and reflectance of a printed marker at the object coordinates: the bit pattern
        sampled by nearest neighbour, one sample a sub-pixel (the supersampling anti-aliases the edges)."""
        key = (obj.marker_dictionary, int(obj.marker_id or 0))
        cells = self._marker_cells.get(key)
        if cells is None:
            cells = self._marker_cells[key] = markers.marker_cells(*key)
        n = cells.shape[0]
        side = obj.size_m[0]
        hw, hh = obj.half_extent(paper=True)
        paper = (np.abs(px) <= hw) & (np.abs(py) <= hh)
        # Clipped first so that a ray off the plane (infinity) indexes nothing.
        ci = np.floor(np.clip((px / side + 0.5) * n, -1, n)).astype(np.int64)
        ri = np.floor(np.clip((py / side + 0.5) * n, -1, n)).astype(np.int64)
        in_square = (ci >= 0) & (ci < n) & (ri >= 0) & (ri < n)
        ink = np.zeros(px.shape, bool)
        ink[in_square] = cells[ri[in_square], ci[in_square]] < 128
        refl = np.where(ink, MARKER_INK, MARKER_PAPER).astype(np.float32)
        return paper.astype(np.float32), refl * paper

    @staticmethod
    def _print(obj: SceneObject, px: np.ndarray, py: np.ndarray, cov: np.ndarray, col: np.ndarray) -> np.ndarray:
        """Print on the object, clear of its outline by a tenth of its short side: a dark label band across its
        width (it cuts every row of a colour mask) and a white logo, as on a real box."""
        w, h = obj.size_m
        m = 0.1 * min(w, h)
        band = (np.abs(px) <= w / 2 - m) & (np.abs(py - 0.1 * h) <= 0.12 * h)
        logo = (px - 0.2 * w) ** 2 + (py + 0.22 * h) ** 2 <= (0.15 * min(w, h)) ** 2
        col = col.copy()
        col[band & (cov > 0)] = (0.03, 0.03, 0.04)
        col[logo & (cov > 0)] = (0.85, 0.85, 0.85)
        return col

    def render(self, t_s: float, frame_period_s: float) -> np.ndarray:
        """Linear radiance image (float32 BGR) integrated over the exposure."""
        img = self.background.copy()
        cam = self.cam
        exposure_s = cam.shutter_fraction * frame_period_s
        # Far objects first, so a nearer one occludes.
        order = sorted(self.scene.objects, key=lambda o: -o.position(t_s)[2])
        ss = self.SUPERSAMPLE
        for obj in order:
            ends = [self.project_box(obj, t_s - exposure_s / 2, paper=True),
                    self.project_box(obj, t_s + exposure_s / 2, paper=True)]
            # Enough time samples that the object moves at most about half a pixel between them.
            if ends[0] and ends[1]:
                move_px = max(abs(a - b) for a, b in zip(ends[0], ends[1], strict=False))
                n_t = int(min(16, max(1, math.ceil(move_px / 0.5))))
            else:
                n_t = 8 if exposure_s > 0 else 1
            times = [t_s + exposure_s * ((i + 0.5) / n_t - 0.5) for i in range(n_t)] if exposure_s > 0 else [t_s]
            boxes = [b for b in (self.project_box(obj, t, paper=True) for t in times) if b]
            if not boxes:
                continue
            xa = max(0, min(b[0] for b in boxes) - 2)
            ya = max(0, min(b[1] for b in boxes) - 2)
            xb = min(cam.width_px, max(b[0] + b[2] for b in boxes) + 2)
            yb = min(cam.height_px, max(b[1] + b[3] for b in boxes) + 2)
            xn = self.xn_ss[ya * ss:yb * ss, xa * ss:xb * ss]
            yn = self.yn_ss[ya * ss:yb * ss, xa * ss:xb * ss]
            colour = np.array(obj.colour or COLOURS.get(obj.cls, (0.5, 0.5, 0.5)), np.float32)
            acc_cov = np.zeros((yb - ya, xb - xa), np.float32)
            acc_col = np.zeros((yb - ya, xb - xa, 3), np.float32)
            for t in times:
                x, y, z = obj.position(t)
                px, py = self._on_plane(obj, xn, yn, x, y, z)
                if obj.marker_id is not None:
                    cov, refl = self._marker(obj, px, py)
                    acc_cov += cov.reshape(yb - ya, ss, xb - xa, ss).mean(axis=(1, 3))
                    acc_col += refl.reshape(yb - ya, ss, xb - xa, ss).mean(axis=(1, 3))[..., None]
                    continue
                inside = (np.abs(px) <= obj.size_m[0] / 2) & (np.abs(py) <= obj.size_m[1] / 2)
                cov = inside.astype(np.float32)
                if obj.textured:
                    tx = ((px / obj.size_m[0] + 0.5) * 511).clip(0, 511).astype(np.float32)
                    ty = ((py / obj.size_m[1] + 0.5) * 511).clip(0, 511).astype(np.float32)
                    shade = 0.55 + 0.9 * cv2.remap(self.obj_tex, tx, ty, cv2.INTER_LINEAR)
                else:
                    shade = np.ones_like(cov)
                col = cov[..., None] * shade[..., None] * colour[None, None, :]
                if obj.printed:
                    col = self._print(obj, px, py, cov, col)
                acc_cov += cov.reshape(yb - ya, ss, xb - xa, ss).mean(axis=(1, 3))
                acc_col += col.reshape(yb - ya, ss, xb - xa, ss, 3).mean(axis=(1, 3))
            acc_cov /= n_t
            acc_col /= n_t
            region = img[ya:yb, xa:xb]
            img[ya:yb, xa:xb] = region * (1 - acc_cov[..., None]) + acc_col
        return img


def expose(radiance: np.ndarray, cam: CameraModel, light: float, rng: np.random.Generator) -> np.ndarray:
    """Sensor: gain, shot and read noise, clipping, 8-bit quantization."""
    level = radiance * (255.0 * cam.exposure_gain * light)
    sigma = np.sqrt(cam.read_noise**2 + cam.shot_noise * np.clip(level, 0, None))
    level = level + rng.standard_normal(level.shape, dtype=np.float32) * sigma
    return np.clip(np.rint(level), 0, 255).astype(np.uint8)


def _cross(ax: float, ay: float, bx: float, by: float) -> float:
    return ax * by - ay * bx


def _intersects(p1, p2, q1, q2) -> bool:
    d1 = _cross(q2[0] - q1[0], q2[1] - q1[1], p1[0] - q1[0], p1[1] - q1[1])
    d2 = _cross(q2[0] - q1[0], q2[1] - q1[1], p2[0] - q1[0], p2[1] - q1[1])
    d3 = _cross(p2[0] - p1[0], p2[1] - p1[1], q1[0] - p1[0], q1[1] - p1[1])
    d4 = _cross(p2[0] - p1[0], p2[1] - p1[1], q2[0] - p1[0], q2[1] - p1[1])
    return (d1 * d2 < 0) and (d3 * d4 < 0)


def write_mono_calibration(path: Path, cam: CameraModel) -> None:
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("calibration_time", "synthesized (exact camera model)")
    fs.write("image_width", cam.width_px)
    fs.write("image_height", cam.height_px)
    fs.write("camera_matrix", cam.matrix())
    fs.write("distortion_coefficients", cam.dist())
    fs.write("avg_reprojection_error", 0.0)
    fs.write("board", "none (synthesized)")
    fs.release()


def write_stereo_calibration(path: Path, cam: CameraModel, baseline_m: float) -> None:
    k, d = cam.matrix(), cam.dist()
    size = (cam.width_px, cam.height_px)
    r = np.eye(3)
    t = np.array([[-baseline_m], [0.0], [0.0]])
    r1, r2, p1, p2, q, _, _ = cv2.stereoRectify(k, d, k, d, size, r, t, flags=cv2.CALIB_ZERO_DISPARITY, alpha=0)
    tx = np.array([[0, -t[2, 0], t[1, 0]], [t[2, 0], 0, -t[0, 0]], [-t[1, 0], t[0, 0], 0]])
    e = tx @ r
    kinv = np.linalg.inv(k)
    f = kinv.T @ e @ kinv
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("calibration_time", "synthesized (exact camera model)")
    fs.write("image_width", cam.width_px)
    fs.write("image_height", cam.height_px)
    for name, m in (("M1", k), ("D1", d), ("M2", k), ("D2", d), ("R", r), ("T", t), ("E", e), ("F", f),
                    ("R1", r1), ("R2", r2), ("P1", p1), ("P2", p2), ("Q", q)):
        fs.write(name, m)
    fs.write("rms", 0.0)
    fs.write("epipolar_error", 0.0)
    fs.release()


def render_scene(scene: Scene, out_dir: Path, fmt: str = "video",
                 on_frame: Callable[[int], None] | None = None) -> dict[str, Any]:
    """Renders every frame; writes video.mkv (or frames/*.png), truth.jsonl, calib.yaml and scene.json.
    on_frame(1) is called after each frame (the CLI's progress bar)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    period = 1.0 / scene.fps
    left = Renderer(scene)
    right = Renderer(scene, x_offset_m=scene.baseline_m) if scene.baseline_m else None
    rng = np.random.default_rng(scene.seed + 1000)
    cam = scene.camera
    width = cam.width_px * (2 if right else 1)
    writer = None
    frames_dir = out_dir / "frames"
    if fmt == "video":
        writer = cv2.VideoWriter(str(out_dir / "video.mkv"), cv2.VideoWriter_fourcc(*"FFV1"), scene.fps,
                                 (width, cam.height_px))
        if not writer.isOpened():
            raise SceneError("cannot open an FFV1 video writer (opencv-python-headless without FFmpeg?)")
    else:
        frames_dir.mkdir(exist_ok=True)
    # Per object and line: the last side (-1/+1) and position strictly off the line; a crossing is a change
    # of side along a path that meets the segment (an anchor exactly on the line decides nothing).
    last_side: dict[tuple[int, str], tuple[int, tuple[float, float]]] = {}
    with open(out_dir / "truth.jsonl", "w", encoding="utf-8") as truth:
        for i in range(scene.frames):
            t = i * period
            light = 1.0 + scene.flicker * math.sin(2 * math.pi * 100.0 * t)
            img = expose(left.render(t, period), cam, light, rng)
            if right:
                img = np.concatenate([img, expose(right.render(t, period), cam, light, rng)], axis=1)
            if writer:
                writer.write(img)
            else:
                cv2.imwrite(str(frames_dir / f"frame_{i:06d}.png"), img)
            objs = []
            crossings = []
            for o in scene.objects:
                box = left.project_box(o, t)
                x, y, z = o.position(t)
                if box is None:
                    for ln in scene.lines:
                        last_side.pop((o.id, ln["name"]), None)
                    continue
                bx, by, bw, bh = box
                full = (bx > 0 and by > 0 and bx + bw < cam.width_px and by + bh < cam.height_px)
                entry = {"id": o.id, "class": o.cls, "distance_m": round(z, 6), "bbox": list(box),
                         "in_full_view": full}
                if o.marker_id is not None:
                    entry["marker_id"] = o.marker_id
                objs.append(entry)
                anchor = (bx + bw / 2, by + bh / 2)
                for ln in scene.lines:
                    a, b = ln["from_px"], ln["to_px"]
                    c = _cross(b[0] - a[0], b[1] - a[1], anchor[0] - a[0], anchor[1] - a[1])
                    if c == 0:
                        continue
                    side = 1 if c > 0 else -1
                    key = (o.id, ln["name"])
                    if key in last_side and last_side[key][0] != side and _intersects(last_side[key][1], anchor, a, b):
                        crossings.append({"line": ln["name"], "id": o.id, "direction": "in" if side > 0 else "out"})
                    last_side[key] = (side, anchor)
            truth.write(json.dumps({"frame": i, "time_s": round(t, 6), "objects": objs, "crossings": crossings}) + "\n")
            if on_frame:
                on_frame(1)
    if writer:
        writer.release()
    if right:
        write_stereo_calibration(out_dir / "calib.yaml", cam, scene.baseline_m or 0.0)
    else:
        write_mono_calibration(out_dir / "calib.yaml", cam)
    meta = scene_to_dict(scene)
    (out_dir / "scene.json").write_text(json.dumps(meta, indent=2) + "\n", encoding="utf-8")
    source = f"file:{out_dir / 'video.mkv'}" if fmt == "video" else f"file:{frames_dir}/frame_*.png"
    if right:
        source = "sbs:" + source
    return {"source": source, "frames": scene.frames, "truth": str(out_dir / "truth.jsonl"),
            "calibration": str(out_dir / "calib.yaml")}


def scene_to_dict(scene: Scene) -> dict[str, Any]:
    cam = scene.camera
    return {
        "name": scene.name, "frames": scene.frames, "fps": scene.fps, "seed": scene.seed,
        "camera": {"width_px": cam.width_px, "height_px": cam.height_px, "focal_px": cam.focal_px,
                   "distortion": list(cam.distortion), "read_noise": cam.read_noise, "shot_noise": cam.shot_noise,
                   "exposure_gain": cam.exposure_gain, "shutter_fraction": cam.shutter_fraction},
        "baseline_m": scene.baseline_m, "background": scene.background, "background_m": scene.background_m,
        "flicker": scene.flicker,
        "objects": [_object_to_dict(o) for o in scene.objects],
        "lines": scene.lines,
    }


def _object_to_dict(o: SceneObject) -> dict[str, Any]:
    d: dict[str, Any] = {"id": o.id, "class": o.cls, "size_m": list(o.size_m),
                         "keyframes": [list(k) for k in o.keyframes], "textured": o.textured}
    if o.colour:
        d["colour"] = list(o.colour)
    # The rest only when set: a scene written before them reads back the same, byte for byte.
    if o.angle_deg:
        d["angle_deg"] = o.angle_deg
    if o.printed:
        d["printed"] = True
    if o.marker_id is not None:
        d["marker_id"] = o.marker_id
        d["marker_dictionary"] = o.marker_dictionary
    if o.yaw_deg:
        d["yaw_deg"] = o.yaw_deg
    return d


OBJECT_KEYS = {"id", "class", "size_m", "keyframes", "colour", "textured", "angle_deg", "printed", "marker_id",
               "marker_dictionary", "yaw_deg"}


def _marker_fields(o: dict[str, Any], w: str, size: tuple[float, float]) -> tuple[int | None, str]:
    """A marker object's id and dictionary, checked; (None, default) for any other object."""
    if "marker_id" not in o:
        if "marker_dictionary" in o:
            raise SceneError(f"{w}.marker_dictionary: only with marker_id")
        return None, "4x4_50"
    name = o.get("marker_dictionary", "4x4_50")
    short = markers.dictionary_name(name) if isinstance(name, str) else None
    if short is None:
        raise SceneError(f"{w}.marker_dictionary: unknown ArUco dictionary {name!r}; expected one of "
                         f"{', '.join(markers.DICTIONARIES)}")
    mid = o["marker_id"]
    count = markers.marker_count(short)
    if isinstance(mid, bool) or not isinstance(mid, int) or not 0 <= mid < count:
        raise SceneError(f"{w}.marker_id: expected a whole number 0 to {count - 1} (the markers of {short}), "
                         f"found {mid!r}")
    if size[0] != size[1]:
        raise SceneError(f"{w}.size_m: a marker is square (its black square's side), found {list(size)}")
    for key in ("textured", "printed", "colour"):
        if o.get(key):
            raise SceneError(f"{w}.{key}: not with marker_id (a marker is black ink on white paper)")
    return mid, short


def resize_scene(scene: Scene, width_px: int, height_px: int) -> None:
    """Renders the same scene at another size: the focal length and the lines scale with the image."""
    sx, sy = width_px / scene.camera.width_px, height_px / scene.camera.height_px
    scene.camera.width_px, scene.camera.height_px = width_px, height_px
    scene.camera.focal_px *= sx
    for ln in scene.lines:
        ln["from_px"] = [ln["from_px"][0] * sx, ln["from_px"][1] * sy]
        ln["to_px"] = [ln["to_px"][0] * sx, ln["to_px"][1] * sy]


def _require(d: dict[str, Any], key: str, where: str) -> Any:
    if key not in d:
        raise SceneError(f"{where}: missing key '{key}'")
    return d[key]


def _table(v: Any, where: str) -> dict[str, Any]:
    if not isinstance(v, dict):
        raise SceneError(f"{where}: expected a table of keys, found {type(v).__name__}")
    return v


def _list(v: Any, where: str) -> list[Any]:
    if not isinstance(v, list):
        raise SceneError(f"{where}: expected a list, found {type(v).__name__}")
    return v


def scene_from_dict(d: dict[str, Any], where: str = "scene") -> Scene:
    known = {"name", "frames", "fps", "seed", "camera", "baseline_m", "background", "background_m", "flicker",
             "objects", "lines"}
    for k in d:
        if k not in known:
            raise SceneError(f"{where}: unknown key '{k}'")
    cam_d = dict(_table(d.get("camera", {}), f"{where}: camera"))
    cam_known = {"width_px", "height_px", "focal_px", "distortion", "read_noise", "shot_noise", "exposure_gain",
                 "shutter_fraction"}
    for k in cam_d:
        if k not in cam_known:
            raise SceneError(f"{where}: camera: unknown key '{k}'")
    if "distortion" in cam_d:
        dist = cam_d["distortion"]
        # OpenCV's models: k1 k2 p1 p2 [k3 [k4 k5 k6]].
        if not (isinstance(dist, list) and len(dist) in (4, 5, 8) and all(isinstance(v, (int, float)) for v in dist)):
            raise SceneError(f"{where}: camera.distortion: expected 4, 5 or 8 numbers (k1, k2, p1, p2, k3, ...)")
        cam_d["distortion"] = tuple(float(v) for v in dist)
    for k in ("width_px", "height_px"):
        if k in cam_d and not isinstance(cam_d[k], int):
            raise SceneError(f"{where}: camera.{k}: expected a whole number of pixels, found {cam_d[k]!r}")
    cam = CameraModel(**cam_d)
    if cam.width_px < 16 or cam.height_px < 16 or cam.focal_px <= 0:
        raise SceneError(f"{where}: camera: width_px, height_px must be at least 16 and focal_px positive")
    if cam.width_px * cam.height_px > MAX_PIXELS:
        raise SceneError(f"{where}: camera: {cam.width_px}x{cam.height_px} is above {MAX_PIXELS} pixels "
                         "(1920x1080): the renderer keeps 16 rays per pixel in memory")
    if not 0.01 <= cam.exposure_gain <= 100:
        raise SceneError(f"{where}: camera.exposure_gain: expected 0.01 to 100, found {cam.exposure_gain}")
    objs = []
    for i, o in enumerate(_list(d.get("objects", []), f"{where}: objects")):
        w = f"{where}: objects[{i}]"
        o = _table(o, w)
        for k in o:
            if k not in OBJECT_KEYS:
                raise SceneError(f"{w}: unknown key '{k}'")
        kfs = [tuple(float(v) for v in k) for k in _require(o, "keyframes", w)]
        if not kfs or any(len(k) != 4 for k in kfs):
            raise SceneError(f"{w}.keyframes: expected [[t_s, x_m, y_m, z_m], ...]")
        size = _require(o, "size_m", w)
        size_t = (float(size), float(size)) if isinstance(size, (int, float)) else (float(size[0]), float(size[1]))
        cls = str(_require(o, "class", w))
        marker_id, marker_dict = _marker_fields(o, w, size_t)
        if cls not in COLOURS and "colour" not in o and marker_id is None:
            raise SceneError(f"{w}.class: '{cls}' has no built-in colour ({', '.join(COLOURS)}); give 'colour'")
        colour = o.get("colour")
        if colour is not None and not (isinstance(colour, list) and len(colour) == 3
                                       and all(isinstance(v, (int, float)) for v in colour)):
            raise SceneError(f"{w}.colour: expected [B, G, R] linear radiance, 0 to 1")
        angle = o.get("angle_deg", 0.0)
        if not isinstance(angle, (int, float)) or not -180 <= angle <= 180:
            raise SceneError(f"{w}.angle_deg: expected -180 to 180 degrees, found {angle!r}")
        yaw = o.get("yaw_deg", 0.0)
        if isinstance(yaw, bool) or not isinstance(yaw, (int, float)) or not -MAX_YAW_DEG <= yaw <= MAX_YAW_DEG:
            raise SceneError(f"{w}.yaw_deg: expected -{MAX_YAW_DEG:g} to {MAX_YAW_DEG:g} degrees, found {yaw!r}")
        objs.append(SceneObject(id=int(o.get("id", i + 1)), cls=cls, size_m=size_t, keyframes=kfs,  # type: ignore[arg-type]
                                colour=tuple(o["colour"]) if "colour" in o else None,  # type: ignore[arg-type]
                                textured=bool(o.get("textured", False)), angle_deg=float(angle),
                                printed=bool(o.get("printed", False)), marker_id=marker_id,
                                marker_dictionary=marker_dict, yaw_deg=float(yaw)))
    frames = int(_require(d, "frames", where))
    if frames < 1:
        raise SceneError(f"{where}: frames: expected at least 1")
    fps = float(d.get("fps", 30.0))
    if not 1 <= fps <= 240:
        raise SceneError(f"{where}: fps: expected 1 to 240, found {fps}")
    background = str(d.get("background", "office"))
    if background not in ("office", "plain"):
        raise SceneError(f"{where}: background: expected office or plain, found '{background}'")
    baseline = d.get("baseline_m")
    if baseline is not None and not (isinstance(baseline, (int, float)) and 0 < baseline <= 1):
        raise SceneError(f"{where}: baseline_m: expected above 0 and up to 1 m, found {baseline!r}")
    lines = _list(d.get("lines", []), f"{where}: lines")
    for i, ln in enumerate(lines):
        ln = _table(ln, f"{where}: lines[{i}]")
        for key in ("from_px", "to_px"):
            pt = _require(ln, key, f"{where}: lines[{i}]")
            if not (isinstance(pt, list) and len(pt) == 2 and all(isinstance(v, (int, float)) for v in pt)):
                raise SceneError(f"{where}: lines[{i}].{key}: expected [x, y] in pixels")
        ln.setdefault("name", f"line{i}")
    return Scene(name=str(d.get("name", "scene")), frames=frames, fps=fps, camera=cam,
                 baseline_m=baseline, background=background,
                 background_m=float(d.get("background_m", 6.0)), objects=objs, lines=lines,
                 flicker=float(d.get("flicker", 0.0)), seed=_seed(d.get("seed", 1), f"{where}: seed"))


def _seed(v: Any, where: str) -> int:
    """numpy's generators take a seed of 0 or more."""
    if not isinstance(v, int) or v < 0:
        raise SceneError(f"{where}: expected a whole number, 0 or more, found {v!r}")
    return v


def _red_box(keyframes: list[list[float]], **more: Any) -> dict[str, Any]:
    """The box of the demo object class (rangecfg.demo_object): its paint and size, so that the class finds it."""
    return {"id": 1, "class": PAINT, "size_m": RED_BOX["size_m"], "keyframes": keyframes, **more}


def _approach(fps: float = 30.0) -> dict[str, Any]:
    # 0.2 m red box: 3.0 m -> 0.5 m in 5 s, holds, then back out to 3.0 m.
    return {"name": "approach", "frames": int(12 * fps), "fps": fps,
            "objects": [_red_box([[0, 0.05, 0.02, 3.0], [5, 0.02, 0.0, 0.5], [7, 0.02, 0.0, 0.5],
                                  [12, 0.05, 0.02, 3.0]])]}


def _demo() -> dict[str, Any]:
    # The make demo recording: a red 0.2 m box approaches from 3 m to 0.6 m, crosses the door line
    # to the left (in), comes back to the right (out), then recedes to 3 m.
    kfs = [[0, 0.10, 0.0, 3.0], [4, 0.10, 0.0, 0.6], [5, -0.12, 0.0, 0.6], [6, 0.10, 0.0, 0.6],
           [10, 0.10, 0.0, 3.0], [12, 0.10, 0.0, 3.0]]
    return {"name": "demo", "frames": 360, "fps": 30.0,
            # Textured like a real surface: a uniform box moving slowly shows background subtraction only
            # its rims, since its inside looks unchanged.
            "objects": [_red_box(kfs, textured=True)],
            "lines": [{"name": "door", "from_px": [320, 0], "to_px": [320, 479]}]}


def _distances() -> dict[str, Any]:
    # Holds at fixed distances (accuracy): 15 frames each, moved between holds off-camera time.
    dists = [0.5, 0.75, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0]
    kfs: list[list[float]] = []
    hold = 15
    for j, z in enumerate(dists):
        t0 = j * hold / 30.0
        x = 0.25 * z * math.sin(j * 1.7) * 0.6
        y = 0.2 * z * math.cos(j * 2.3) * 0.5
        kfs.append([t0, x, y, z])
        kfs.append([t0 + (hold - 0.5) / 30.0, x, y, z])
    return {"name": "distances", "frames": hold * len(dists), "fps": 30.0, "objects": [_red_box(kfs)]}


# The outline preset's box: a printed 0.30 x 0.18 m box in the demo class's paint.
OUTLINE_BOX_M = (0.30, 0.18)


def _outline() -> dict[str, Any]:
    # Holds of a printed rectangular box turned about the camera's axis (0, 25 and -40 degrees) at 0.6 to 3 m:
    # the print cuts the colour mask's rows, the turn defeats a measure along image rows.
    kfs: list[list[float]] = []
    angles: list[float] = []
    hold = 15
    j = 0
    for z in (0.6, 1.0, 1.5, 2.0, 3.0):
        for angle in (0.0, 25.0, -40.0):
            t0 = j * hold / 30.0
            x = 0.15 * z * math.sin(j * 1.7) * 0.6
            y = 0.12 * z * math.cos(j * 2.3) * 0.5
            kfs += [[t0, x, y, z], [t0 + (hold - 0.5) / 30.0, x, y, z]]
            angles.append(angle)
            j += 1
    # One object per turn, each present only during its own holds (elsewhere far behind the camera's back).
    objs = []
    for k, angle in enumerate((0.0, 25.0, -40.0)):
        mine: list[list[float]] = []
        for h in range(len(angles)):
            t0, t1 = kfs[2 * h][0], kfs[2 * h + 1][0]
            if angles[h] == angle:
                mine += [kfs[2 * h], kfs[2 * h + 1]]
            else:
                mine += [[t0, 0.0, 0.0, -1.0], [t1, 0.0, 0.0, -1.0]]
        objs.append(_red_box(mine, id=k + 1, size_m=list(OUTLINE_BOX_M), angle_deg=angle, printed=True))
    return {"name": "outline", "frames": hold * len(angles), "fps": 30.0, "objects": objs}


# The marker preset's marker: ArUco 4x4_50 id 7, a 0.15 m black square.
MARKER_PRESET = {"marker_id": 7, "marker_dictionary": "4x4_50", "size_m": 0.15}
MARKER_FACING_M = (0.5, 0.75, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0)
MARKER_TURNED_M = (0.5, 0.75, 1.0, 1.5, 2.0, 2.5, 3.0)
MARKER_YAW_DEG = 45.0


def _marker(hold: int = 10) -> dict[str, Any]:
    # Holds of a printed marker off the image's centre: facing the camera at 0.5 to 5 m, then turned 45 degrees
    # away at 0.5 to 3 m. It moves between two exposures (0.3 of a frame after one, 0.3 before the next; the
    # shutter is open for the middle half), so every frame of a hold is still.
    fps = 30.0
    holds = [(z, 0.0) for z in MARKER_FACING_M] + [(z, MARKER_YAW_DEG) for z in MARKER_TURNED_M]
    kfs: list[list[float]] = []
    for j, (z, _) in enumerate(holds):
        t0 = j * hold / fps
        x = 0.15 * z * math.sin(j * 1.7) * 0.6
        y = 0.12 * z * math.cos(j * 2.3) * 0.5
        kfs += [[t0 - 0.3 / fps, x, y, z], [t0 + (hold - 0.7) / fps, x, y, z]]
    # One object per turn, each present only during its own holds (elsewhere behind the camera).
    objs = []
    for k, yaw in enumerate((0.0, MARKER_YAW_DEG)):
        mine: list[list[float]] = []
        for h, (_, hold_yaw) in enumerate(holds):
            if hold_yaw == yaw:
                mine += kfs[2 * h:2 * h + 2]
            else:
                mine += [[kfs[2 * h][0], 0.0, 0.0, -1.0], [kfs[2 * h + 1][0], 0.0, 0.0, -1.0]]
        objs.append({"id": k + 1, "class": "marker", **MARKER_PRESET, "yaw_deg": yaw, "keyframes": mine})
    return {"name": "marker", "frames": hold * len(holds), "fps": fps, "objects": objs}


def _multi() -> dict[str, Any]:
    spec = [("red", -0.6, 2.0), ("green", -0.2, 1.2), ("blue", 0.25, 2.8), ("yellow", 0.7, 1.6), ("white", 0.0, 3.5),
            ("black", 0.45, 2.2)]
    objs = []
    for i, (c, x, z) in enumerate(spec):
        objs.append({"id": i + 1, "class": c, "size_m": 0.2,
                     "keyframes": [[0, x * z / 2.0, 0.1 * (i - 2), z],
                                   [3, x * z / 2.0 + 0.05, 0.1 * (i - 2), z * 0.9]]})
    return {"name": "multi", "frames": 90, "fps": 30.0, "background": "office", "objects": objs}


def _empty() -> dict[str, Any]:
    return {"name": "empty", "frames": 1000, "fps": 30.0, "flicker": 0.03, "objects": []}


def _crossing() -> dict[str, Any]:
    # Three objects cross a vertical line at x = 320 px, two "in" (right to left), one "out".
    objs = [
        {"id": 1, "class": "red", "size_m": 0.3, "keyframes": [[0.5, 1.2, 0.0, 3.0], [2.5, -1.2, 0.0, 3.0]]},
        {"id": 2, "class": "green", "size_m": 0.3, "keyframes": [[3.0, -1.3, 0.2, 3.2], [4.5, 1.3, 0.2, 3.2]]},
        {"id": 3, "class": "blue", "size_m": 0.3, "keyframes": [[5.0, 1.3, -0.2, 2.8], [6.0, -1.3, -0.2, 2.8]]},
    ]
    for o in objs:  # out of view before and after
        kf = o["keyframes"]
        kf.insert(0, [0.0] + kf[0][1:])
    return {"name": "crossing", "frames": 210, "fps": 30.0, "objects": objs,
            "lines": [{"name": "door", "from_px": [320, 0], "to_px": [320, 479]}]}


def _crossers(specs: list[tuple[float, float, float, float, float, str]], frames: int, size: float = 0.35,
              start_gap: float = 0.4) -> list[dict[str, Any]]:
    """Objects crossing the view horizontally: (t_start, speed_px_per_frame, z_m, y_m, direction, class).
    direction +1 moves left to right. Each is out of view before t_start and after it has crossed."""
    f, fps, half_w = 600.0, 30.0, 320.0
    objs = []
    for i, (t0, speed_px, z, y, direction, cls) in enumerate(specs):
        speed_mps = speed_px * fps * z / f
        x_edge = (half_w + 80) * z / f + size  # beyond the image border
        x0, x1 = -direction * x_edge, direction * x_edge
        t1 = t0 + abs(x1 - x0) / speed_mps
        hidden = -direction * (x_edge + 5)  # parked out of view, a long way off
        objs.append({"id": i + 1, "class": cls, "size_m": size,
                     "keyframes": [[0, hidden, y, z], [max(0.0, t0 - 0.001), x0, y, z], [t0, x0, y, z],
                                   [t1, x1, y, z], [t1 + 0.001, -hidden, y, z], [frames / fps + 1, -hidden, y, z]]})
    return objs


def _fast() -> dict[str, Any]:
    # Crossings at 1/16, 1/8, 1/5 and 1/4 of the frame width per frame (40 to 160 px/frame, up to 27 m/s
    # at 4 m), alternating directions; the paper lost objects above 1.5 m/s.
    specs = [(0.5, 40, 4.0, 0.0, 1, "red"), (2.0, 80, 4.0, 0.1, -1, "green"), (3.5, 128, 4.0, -0.1, 1, "blue"),
             (5.0, 160, 4.0, 0.0, -1, "yellow")]
    return {"name": "fast", "frames": 195, "fps": 30.0, "objects": _crossers(specs, 195, size=0.4),
            "lines": [{"name": "door", "from_px": [320, 0], "to_px": [320, 479]}]}


def _crowd() -> dict[str, Any]:
    # Ten objects, both directions, overlapping in the image while they cross (near ones occlude far ones).
    specs = [(0.3, 12, 3.0, 0.25, 1, "red"), (0.6, 10, 5.0, 0.3, -1, "green"), (1.2, 14, 2.5, -0.2, -1, "blue"),
             (1.5, 9, 4.0, -0.25, 1, "yellow"), (2.4, 16, 3.5, 0.05, 1, "white"), (2.6, 11, 3.0, 0.1, -1, "red"),
             (3.4, 13, 4.5, -0.05, -1, "green"), (3.8, 15, 2.8, 0.2, 1, "blue"), (4.5, 10, 3.2, -0.3, 1, "yellow"),
             (4.9, 12, 3.6, 0.28, -1, "white")]
    return {"name": "crowd", "frames": 330, "fps": 30.0, "objects": _crossers(specs, 330, size=0.3),
            "lines": [{"name": "door", "from_px": [320, 0], "to_px": [320, 479]}]}


def _flicker() -> dict[str, Any]:
    # A static scene: three objects that never move, 5 % lighting flicker and sensor noise. No count is right.
    objs = [{"id": 1, "class": "red", "size_m": 0.3, "keyframes": [[0, -0.4, 0.0, 3.0]]},
            {"id": 2, "class": "white", "size_m": 0.3, "keyframes": [[0, 0.0, 0.1, 2.5]]},
            {"id": 3, "class": "blue", "size_m": 0.3, "keyframes": [[0, 0.5, -0.1, 3.5]]}]
    return {"name": "flicker", "frames": 300, "fps": 30.0, "flicker": 0.05, "objects": objs,
            "lines": [{"name": "door", "from_px": [320, 0], "to_px": [320, 479]}]}


def _intruder() -> dict[str, Any]:
    # An object appears suddenly at 0.6 m (inside a 0.8 m zone) for 20 frames, then vanishes for 20, eight
    # times: the response-time benchmark's scene. Keyframes jump between two exposures.
    kfs: list[list[float]] = [[0, 9.0, 0.0, 0.6]]
    for k in range(8):
        t_in, t_out = (30 + 40 * k) / 30.0, (50 + 40 * k) / 30.0
        kfs += [[t_in - 0.02, 9.0, 0.0, 0.6], [t_in - 0.01, 0.05, 0.0, 0.6], [t_out - 0.02, 0.05, 0.0, 0.6],
                [t_out - 0.01, 9.0, 0.0, 0.6]]
    return {"name": "intruder", "frames": 360, "fps": 30.0,
            "camera": {"shutter_fraction": 0.2},
            "objects": [_red_box(kfs)]}


def _stereo_approach() -> dict[str, Any]:
    d = _approach()
    d["name"] = "stereo-approach"
    d["camera"] = {"focal_px": 700.0}
    d["baseline_m"] = 0.06
    d["objects"][0]["textured"] = True
    return d


PRESETS = {"demo": _demo, "approach": _approach, "fast": _fast, "crowd": _crowd, "flicker": _flicker,
           "intruder": _intruder,
           "distances": _distances, "multi": _multi, "empty": _empty,
           "crossing": _crossing, "stereo-approach": _stereo_approach, "outline": _outline, "marker": _marker}


def load_scene(spec: str) -> Scene:
    """A preset name, or a JSON or TOML scene file."""
    if spec in PRESETS:
        return scene_from_dict(PRESETS[spec](), where=spec)
    path = Path(spec)
    if path.is_dir():
        raise SceneError(f"{spec}: is a folder; expected a preset ({', '.join(PRESETS)}) or a scene file")
    if not path.is_file():
        raise SceneError(f"{spec}: neither a preset ({', '.join(PRESETS)}) nor a scene file")
    kind = "TOML" if path.suffix == ".toml" else "JSON"
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as e:
        raise SceneError(f"{spec}: cannot read: {e.strerror}") from e
    except UnicodeDecodeError as e:
        raise SceneError(f"{spec}: not a text file (not UTF-8 at byte {e.start}); expected a {kind} scene") from e
    try:
        if kind == "TOML":
            import tomllib

            data = tomllib.loads(text)
        else:
            data = json.loads(text)
    except ValueError as e:  # json.JSONDecodeError and tomllib.TOMLDecodeError are ValueErrors
        raise SceneError(f"{spec}: not valid {kind}: {e}") from e
    if not isinstance(data, dict):
        raise SceneError(f"{spec}: expected a {kind} object of scene keys (frames, objects, ...), found "
                         f"{type(data).__name__}")
    try:
        return scene_from_dict(data, where=str(path))
    except (TypeError, ValueError, KeyError, IndexError, AttributeError) as e:
        if isinstance(e, SceneError):
            raise
        # A value of the wrong shape somewhere below the checks (a number where a list belongs): the
        # conversion's own words, with the file.
        raise SceneError(f"{spec}: a value of the wrong type or shape: {e}") from e
