"""rangecfg calibrate / focal / pattern: the actions behind the CLI, one function each."""

from __future__ import annotations

import contextlib
import json
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

import cv2
import numpy as np

from rangecfg import calibrate as cal
from rangecfg import markers, preview, progress
from rangecfg.errors import Failure, UsageError, file_error, one_line
from rangecfg.files import opencv_quiet, output_file, output_image, read_text, storage_for_writing

# The preview window's title (the tests find the window by it).
PREVIEW_TITLE = "rangecfg calibrate"


def _board(args) -> cal.Board:
    name = getattr(args, "dictionary", None) or "DICT_5X5_100"
    # The short names (5x5_100) of --marker and the config's marker_dictionary work here too.
    short = markers.dictionary_name(name)
    return cal.parse_board(args.board, args.square_m, getattr(args, "marker_m", None),
                           "DICT_" + short.upper() if short else name)


def _out(path: str, option: str = "-o") -> Path:
    return output_file(path, option)


def _check_limits(args) -> None:
    """The numbers of the calibrate options, in range before any work starts."""
    if not 1 <= args.min_views <= 1000:
        raise UsageError(f"--min-views: expected 1 to 1000, found {args.min_views}")
    if args.max_frames < 0:
        raise UsageError(f"--max-frames: expected 0 (no limit) or more, found {args.max_frames}")
    if not 0 < args.timeout_s <= 86400:
        raise UsageError(f"--timeout-s: expected above 0 and up to 86400 s, found {args.timeout_s}")


def _views_from_images(files: list[str], board: cal.Board, what: str = "images"
                       ) -> tuple[list[cal.View | None], tuple[int, int]]:
    views, size = [], None
    # Finding a board takes up to a second an image where it is not found: a bar for a folder of them.
    with progress.bar(f"finding the {board.spec} board", len(files), what) as advance:
        for f in files:
            g = cal.read_gray(f)
            s = (g.shape[1], g.shape[0])
            if size and s != size:
                raise UsageError(f"{f}: {s[0]}x{s[1]}, but the other images are {size[0]}x{size[1]}")
            size = s
            views.append(cal.detect(g, board, f))
            advance(1)
    assert size is not None
    return views, size


def _open_camera(dev: str) -> cv2.VideoCapture:
    # An index (0) or a device path (/dev/video0); a recorded stream file plays through the same path.
    # A camera that is not there or will not open is the machine's state (exit 1); a recording that is
    # missing or no video is the user's input (exit 2).
    is_device = dev.isdigit() or dev.startswith("/dev/")
    if not is_device:
        if Path(dev).is_dir():
            raise UsageError(f"--camera {dev}: is a folder; expected a camera (/dev/video0, 0) or a video file")
        if not Path(dev).exists():
            raise UsageError(f"--camera {dev}: no such camera or video file")
    elif not dev.isdigit() and not Path(dev).exists():
        raise Failure(f"--camera {dev}: no such device (is the camera connected?)")
    try:
        with opencv_quiet():
            cap = cv2.VideoCapture(int(dev)) if dev.isdigit() else cv2.VideoCapture(dev)
        opened = cap.isOpened()
    except cv2.error:
        opened = False
    if not opened:
        if is_device:
            raise Failure(f"--camera {dev}: cannot open the camera (busy, or not a video capture device)")
        raise UsageError(f"--camera {dev}: not a video OpenCV can read")
    return cap


def _live(devs: list[str], board: cal.Board, args, sbs: bool) -> tuple[list[list[cal.View]], tuple[int, int],
                                                                        list[np.ndarray]]:
    """Collects views from live cameras until coverage is complete (or --timeout-s / --max-frames)."""
    from rich.console import Console
    from rich.live import Live
    from rich.table import Table

    caps = [_open_camera(d) for d in devs]
    collectors = [cal.Collector(board, min_views=args.min_views) for _ in range(2 if (sbs or len(caps) == 2) else 1)]
    kept_pairs: list[list[cal.View]] = [[] for _ in collectors]
    last_imgs: list[np.ndarray] = []
    window: preview.Preview | None = None
    if args.preview:
        window, why_not = preview.start(PREVIEW_TITLE)
        if why_not:
            print(f"rangecfg: --preview: {why_not}", file=sys.stderr, flush=True)
    console = Console(stderr=True)
    t0, frames = time.monotonic(), 0

    def table() -> Table:
        t = Table(title=f"rangecfg calibrate: {sum(len(c.views) for c in collectors[:1])} views kept, "
                        f"frame {frames}")
        t.add_column("camera")
        for k in cal.COVERAGE_TARGETS:
            t.add_column(k)
        for i, c in enumerate(collectors):
            cov = c.coverage()
            t.add_row(str(i), *[("#" * int(20 * v)).ljust(20, ".") + f" {100 * v:3.0f}%" for v in cov.values()])
        t.caption = "enough: calibrating" if all(c.enough() for c in collectors) else \
            "move the board: across the image, nearer and farther, tilted"
        return t

    # The coverage table is for a person at a terminal; a log or a pipe gets none of it.
    live_view = Live(table(), console=console, refresh_per_second=5) if console.is_terminal else None
    with live_view or contextlib.nullcontext():
        while True:
            imgs = []
            for cap in caps:
                ok, img = cap.read()
                if not ok:
                    imgs = []
                    break
                imgs.append(img)
            if not imgs:
                break  # the stream ended (or the camera went away)
            frames += 1
            if sbs:
                w = imgs[0].shape[1] // 2
                imgs = [imgs[0][:, :w], imgs[0][:, w:]]
            grays = [cv2.cvtColor(i, cv2.COLOR_BGR2GRAY) for i in imgs]
            name = f"frame{frames:05d}"
            if len(collectors) == 1:
                results = [collectors[0].offer(grays[0], name)]
            else:
                # A stereo view is kept only when both sides keep it.
                before = [len(c.views) for c in collectors]
                results = [c.offer(g, name) for c, g in zip(collectors, grays, strict=True)]
                if not all(r == "kept" for r in results):
                    for c, b in zip(collectors, before, strict=True):
                        del c.views[b:], c.params[b:]
            last_imgs = imgs
            if window is not None:
                window.show(_annotated(imgs, collectors, results, board))
                lost = window.problem()
                if lost:
                    print(f"rangecfg: --preview: {lost}", file=sys.stderr, flush=True)
                    window = None
            if live_view is not None:
                live_view.update(table())
            if all(c.enough() for c in collectors):
                break
            if args.max_frames and frames >= args.max_frames:
                break
            if time.monotonic() - t0 > args.timeout_s:
                break
    for c in caps:
        c.release()
    if window is not None:
        window.close()
    if not collectors[0].size:
        raise UsageError("--camera: no frame could be read")
    kept_pairs = [c.views for c in collectors]
    return kept_pairs, collectors[0].size, last_imgs


def _annotated(imgs: list[np.ndarray], collectors: list[cal.Collector], results: list[str],
               board: cal.Board) -> np.ndarray:
    """The preview's frame: the camera's images side by side, the corners found drawn on them, and a strip below
    saying what became of the frame (kept, moving, blurred, similar, no board) and how many views are kept."""
    sides = []
    for img, c in zip(imgs, collectors, strict=False):
        side = img if img.ndim == 3 else cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
        corners = c.last_corners
        if corners is not None:
            side = side.copy()
            if board.kind == "chess" and len(corners) == board.cols * board.rows:
                cv2.drawChessboardCorners(side, (board.cols, board.rows), corners.reshape(-1, 1, 2), True)
            else:
                for x, y in corners:
                    cv2.circle(side, (int(x), int(y)), 3, (0, 255, 0), -1)
        sides.append(side)
    frame = np.hstack(sides)
    strip = np.full((28, frame.shape[1], 3), 32, np.uint8)
    text = f"{len(collectors[0].views)} views kept; this frame: {', '.join(results)}"
    cv2.putText(strip, text, (8, 19), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (230, 230, 230), 1, cv2.LINE_AA)
    return np.vstack([frame, strip])


def cmd_calibrate(args) -> int:
    board = _board(args)
    _check_limits(args)
    out = _out(args.output)
    report = output_image(args.report, "--report") if args.report else None
    if args.kind == "mono":
        if bool(args.camera) == bool(args.images):
            raise UsageError("give --camera DEV or --images GLOB")
        if args.camera:
            views_l, size, _ = _live(args.camera[:1], board, args, sbs=False)
            views = views_l[0]
        else:
            found, size = _views_from_images(cal.expand(args.images, "--images"), board)
            views = [v for v in found if v]
            if not views:
                raise UsageError(f"no {board.spec} board found in any image of '{args.images}' "
                                 "(check --board: chess counts inner corners)")
            for f, v in zip(cal.expand(args.images, "--images"), found, strict=True):
                if v is None:
                    print(f"rangecfg: {f}: no board found, skipped", file=sys.stderr)
        with progress.status(f"calibrating from {len(views)} views"):
            r = cal.calibrate_mono(views, size, args.min_views, not args.no_reject)
        cal.write_mono(out, r, board)
        if report:
            cal.mono_report(report, r, views)
        print(json.dumps({"file": str(out), "views": len(r.views), "rejected": r.rejected, "rms_px": round(r.rms, 4),
                          "rms_all_views_px": round(r.rms_all, 4), "fx_px": round(float(r.camera_matrix[0, 0]), 2),
                          "fy_px": round(float(r.camera_matrix[1, 1]), 2),
                          "fx_all_views_px": round(float(r.camera_matrix_all[0, 0]), 2),
                          "image_size": list(size)}))
        return 0
    # stereo
    if args.camera and (args.left or args.right):
        raise UsageError("give --camera DEV [--camera DEV2], or --left GLOB --right GLOB, not both")
    if args.camera:
        if len(args.camera) > 2:
            raise UsageError("--camera: at most two (left, right); one is a side-by-side camera")
        pairs, size, imgs = _live(args.camera, board, args, sbs=len(args.camera) == 1)
        lv, rv = pairs
        names = None
    else:
        if not (args.left and args.right):
            raise UsageError("stereo needs --left GLOB and --right GLOB (or --camera)")
        lf, rf = cal.expand(args.left, "--left"), cal.expand(args.right, "--right")
        if len(lf) != len(rf):
            raise UsageError(f"--left matches {len(lf)} images but --right matches {len(rf)}; they must pair up")
        la, size = _views_from_images(lf, board, "left images")
        ra, size_r = _views_from_images(rf, board, "right images")
        if size != size_r:
            raise UsageError(f"left images are {size[0]}x{size[1]} but right images are {size_r[0]}x{size_r[1]}")
        both = [(a, b) for a, b in zip(la, ra, strict=True) if a and b]
        if not both:
            raise UsageError(f"no pair with the {board.spec} board on both sides (check --board)")
        lv, rv = [a for a, _ in both], [b for _, b in both]
        names = (lf, rf)
        imgs = [cal.read_image(lf[0]), cal.read_image(rf[0])]
    with progress.status(f"calibrating the pair from {len(lv)} views"):
        r = cal.calibrate_stereo(lv, rv, size, args.min_views, not args.no_reject)
    cal.write_stereo(out, r, board)
    if report:
        cal.stereo_report(report, r, imgs[0], imgs[1], lv)
    del names
    print(json.dumps({"file": str(out), "pairs": len(r.pairs), "rms_px": round(r.rms, 4),
                      "epipolar_error_px": round(r.epipolar_error_px, 4),
                      "row_difference_mean_px": round(r.row_diff_mean_px, 4),
                      "row_difference_max_px": round(r.row_diff_max_px, 4),
                      "baseline_mm": round(1000 * r.baseline_m, 2),
                      "left_rms_px": round(r.left.rms, 4), "right_rms_px": round(r.right.rms, 4),
                      "rejected": r.left.rejected + r.right.rejected}))
    return 0


def cmd_focal(args, ranged: str) -> int:
    """F = W * D / L (the first paper), W measured by the daemon's own sub-pixel edges."""
    if args.distance_m <= 0:
        raise UsageError(f"--distance-m: expected a positive distance, found {args.distance_m}")
    cfg_path = Path(args.config)
    try:
        cfg = tomllib.loads(read_text(cfg_path, "a ranged config (TOML)"))
    except tomllib.TOMLDecodeError as e:
        raise UsageError(f"{cfg_path}: not valid TOML: {e}") from e
    objects = cfg.get("object", [])
    if not isinstance(objects, list) or not all(isinstance(o, dict) for o in objects):
        raise UsageError(f"{cfg_path}: object: expected [[object]] tables (rangecfg config check {cfg_path} "
                         "says more)")
    classes = {o.get("name"): o for o in objects}
    if args.object not in classes:
        raise UsageError(f"--object: {cfg_path} has no [[object]] named '{args.object}' "
                         f"(it has: {', '.join(map(str, classes)) or 'none'})")
    return focal_from_class(args.image, classes[args.object], args.distance_m, args.output, ranged)


def focal_from_class(image: str, cls: dict, distance_m: float, output: str | None, ranged: str) -> int:
    """The focal length from an image of the class's object at distance_m (rangecfg focal, rangecfg teach)."""
    name = cls.get("name")
    img = cal.read_image(image)
    h, w = img.shape[:2]
    out = _out(output) if output else None
    obj = dict(cls)
    obj["filter_frames"] = 1
    f0 = 1000.0  # any focal length: with no distortion, extent_px is the width in pixels whatever f is
    with tempfile.TemporaryDirectory() as t:
        tp = Path(t) / "focal.toml"
        lines = ["[camera]", f'source = "file:{Path(image).resolve()}"', f"focal_px = {f0}", "", "[[object]]"]
        for k, v in obj.items():
            lines.append(f"{k} = {json.dumps(v)}")
        tp.write_text("\n".join(lines) + "\n")
        try:
            r = subprocess.run([ranged, "-c", str(tp), "--fast", "--jsonl", "-"], capture_output=True, text=True,
                               check=False)
        except OSError as e:
            raise Failure(f"cannot run the daemon {ranged}: {e.strerror} (set RANGED=/path/to/ranged)") from e
    if r.returncode != 0:
        raise Failure(f"ranged could not measure the image: {one_line(r.stderr) or f'exit status {r.returncode}'}")
    try:
        rec = json.loads(r.stdout.splitlines()[0])
        rec["objects"]
    except (IndexError, ValueError, KeyError, TypeError) as e:
        raise Failure(f"{ranged} gave no record for the image (is it the ranged daemon?)") from e
    found = [o for o in rec["objects"] if o["class"] == name and o.get("extent_px")]
    if not found:
        raise UsageError(f"{image}: no '{name}' object found by its colour class")
    o = max(found, key=lambda x: x["extent_px"])
    if o.get("cut_off"):
        raise UsageError(f"{image}: the object touches the image border; its full size is not visible")
    size_m = float(obj["size_m"])
    width_px, sd_px = float(o["extent_px"]), float(o.get("extent_sd_px", 0.0))
    focal = width_px * distance_m / size_m
    # Uncertainty from the edge error: the standard error of the measured width, plus a floor of 0.05 px
    # per edge for what averaging over rows cannot remove (a slightly tilted object, blur asymmetry).
    sd_w = float(np.hypot(sd_px, 0.05 * np.sqrt(2)))
    sd_f = focal * sd_w / width_px
    result = {"focal_px": round(focal, 2), "uncertainty_px": round(sd_f, 2), "width_px": round(width_px, 3),
              "image_size": [w, h], "distance_m": distance_m, "size_m": size_m}
    if out is not None:
        fs = storage_for_writing(out, "-o")
        fs.write("calibration_time", time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()))
        fs.write("image_width", w)
        fs.write("image_height", h)
        fs.write("camera_matrix", np.array([[focal, 0, (w - 1) / 2], [0, focal, (h - 1) / 2], [0, 0, 1]]))
        fs.write("distortion_coefficients", np.zeros((1, 5)))
        fs.write("avg_reprojection_error", 0.0)
        fs.write("focal_only", 1)
        fs.write("focal_uncertainty_px", sd_f)
        fs.write("board", f"none (rangecfg focal: {name} of {size_m} m at {distance_m} m)")
        fs.release()
        result["file"] = str(out)
    print(json.dumps(result))
    return 0


def _marker_spec(args) -> cal.MarkerSpec:
    """--marker ID --size-m S [--dictionary D], checked: one marker, not with the board's options."""
    for given, option in ((args.board, "--board"), (args.square_m, "--square-m"), (args.marker_m, "--marker-m")):
        if given is not None:
            raise UsageError(f"{option}: not with --marker (one marker is printed, its side given by --size-m)")
    name = args.dictionary or "4x4_50"
    short = markers.dictionary_name(name)
    if short is None:
        raise UsageError(f"--dictionary: unknown ArUco dictionary '{name}'; expected one of "
                         f"{', '.join(markers.DICTIONARIES)}")
    count = markers.marker_count(short)
    if not 0 <= args.marker < count:
        raise UsageError(f"--marker: {args.marker} is not a marker of {short} (ids 0 to {count - 1})")
    if args.size_m is None:
        raise UsageError("--size-m: needed with --marker (the side of the marker's black square, metres)")
    if not args.size_m > 0:  # NaN too
        raise UsageError(f"--size-m: expected the black square's side in metres, above 0, found {args.size_m}")
    if args.size_m < cal.MARKER_MIN_M:
        raise UsageError(f"--size-m: at least {cal.MARKER_MIN_M} m ({cal.MARKER_MIN_M * 1000:g} mm) to print, "
                         f"found {args.size_m}")
    return cal.MarkerSpec(short, args.marker, args.size_m)


def cmd_pattern(args) -> int:
    if args.marker is not None:
        target: cal.Board | cal.MarkerSpec = _marker_spec(args)
    else:
        if args.size_m is not None:
            raise UsageError("--size-m: only with --marker (a board's squares are --square-m)")
        if args.board is None:
            raise UsageError("--board or --marker: one of them is needed (a calibration board, or one ArUco marker)")
        if args.square_m is None:
            raise UsageError("--square-m: needed with --board (the side of a square, metres)")
        target = _board(args)
    out = Path(args.output)
    for written in (out.with_suffix(".pdf"), out.with_suffix(".png")):  # what -o names is these two
        _out(str(written))
    try:
        if isinstance(target, cal.MarkerSpec):
            files = cal.marker_pattern(target, args.paper, out)
        else:
            files = cal.pattern(target, args.paper, out)
    except OSError as e:  # reportlab writing the PDF
        raise file_error(f"-o {out.with_suffix('.pdf')}", e, "write") from e
    info: dict[str, object] = {"files": [str(f) for f in files]}
    if isinstance(target, cal.MarkerSpec):
        info["png_dpi"] = cal.PATTERN_DPI
    print(json.dumps(info))
    return 0
