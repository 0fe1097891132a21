"""Mono ranging on OpenCV's real chessboard photos (tests/data/chessboard-views): the daemon ranges the board as
an object of known size, by method edges and by a colour class, and each view is compared with its truth.

The object either method sees is the board's white paper inside its grey card frame: its outline is the one
closed strong edge round the pattern. Measured on all 13 views along the board's own axes from the PnP pose
(the white's edge found going outward from the middle of each white border square), the paper inside the frame
is 9.296 x 7.180 squares, i.e. 232.4 x 179.5 mm (sd 0.006 to 0.033 squares per side, view to view;
tools/chessboard_truth.py --paper). The photographed black pattern is smaller (224.1 x 171.6 mm, the truth's
README).

D = f L / w assumes the object faces the camera; a board tilted by t is foreshortened, so even a perfect
measurement of the paper's width reads long by up to 1 / cos t. `pinhole_m` is what a perfect pinhole
measurement reads: f x 0.25 m / width_ideal_px (the board's long side through its centre in the undistorted
image, scaled to the paper, the same factor). Each view is reported against both: z_m (the truth) and
pinhole_m (the measurement's own error).
"""
from __future__ import annotations

import csv
import json
import subprocess
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TRUTH = ROOT / "tests" / "data" / "chessboard-views" / "truth.csv"
PAPER_M = (0.2324, 0.1795)  # the white paper inside the card's frame, long x short side
BOARD_LONG_M = 0.25  # width_ideal_px is the board's 10-square side
FRONTAL_DEG = 20.0

# The two classes a user would write for the board. Edges: the paper's outline, a 232.4 x 179.5 mm rectangle.
# Colour: the white paper (every pixel is grey in these photos, so V and S are all there is); the black squares
# are print inside it.
CLASSES: dict[str, dict[str, object]] = {
    "edges": {"name": "board", "method": "edges", "size_m": PAPER_M[0], "other_size_m": PAPER_M[1],
              "shape": "rectangle", "filter_frames": 1},
    "hsv": {"name": "board", "method": "hsv", "hsv_min": [0, 0, 170], "hsv_max": [179, 60, 255],
            "size_m": PAPER_M[0], "other_size_m": PAPER_M[1], "shape": "rectangle", "filter_frames": 1},
    # The first paper's colour-minus-grey and a marker class, for the table: grey photos have no colour to
    # subtract, and the board carries no marker, so neither can see it.
    "difference": {"name": "board", "method": "difference", "channel": "red", "size_m": PAPER_M[0],
                   "other_size_m": PAPER_M[1], "shape": "rectangle", "filter_frames": 1},
    "marker": {"name": "board", "method": "marker", "size_m": PAPER_M[0], "filter_frames": 1},
}


@dataclass
class View:
    file: str
    z_m: float
    tilt_deg: float
    roll_deg: float
    inside: bool
    bbox: tuple[float, float, float, float]
    fx_px: float
    width_ideal_px: float

    @property
    def pinhole_m(self) -> float:
        return self.fx_px * BOARD_LONG_M / self.width_ideal_px


def views(fx_px: float) -> list[View]:
    with TRUTH.open(encoding="utf-8") as f:
        return [View(r["file"], float(r["z_m"]), float(r["tilt_deg"]), float(r["roll_deg"]), r["inside"] == "1",
                     (float(r["bbox_x"]), float(r["bbox_y"]), float(r["bbox_w"]), float(r["bbox_h"])), fx_px,
                     float(r["width_ideal_px"])) for r in csv.DictReader(f)]


def fx_of(calibration: Path) -> float:
    import cv2

    fs = cv2.FileStorage(str(calibration), cv2.FILE_STORAGE_READ)
    return float(fs.getNode("camera_matrix").mat()[0, 0])


def _overlap(a: tuple[float, ...], b: tuple[float, ...]) -> float:
    """The share of the smaller box that lies in both."""
    x0, y0 = max(a[0], b[0]), max(a[1], b[1])
    x1, y1 = min(a[0] + a[2], b[0] + b[2]), min(a[1] + a[3], b[1] + b[3])
    inter = max(0.0, x1 - x0) * max(0.0, y1 - y0)
    return inter / max(1e-9, min(a[2] * a[3], b[2] * b[3]))


@dataclass
class Result:
    view: View
    distance_m: float | None  # from extent_px (the record's distance_m is rounded to the mm)
    cut_off: bool
    others: int  # objects of the class that are not the board
    ms: float

    def error_pct(self, ref_m: float) -> float:
        """The measured distance's error against ref_m, %; only for a result with a distance."""
        if self.distance_m is None:
            raise ValueError(f"{self.view.file}: not measured")
        return 100 * (self.distance_m / ref_m - 1)


def range_views(ranged: Path, method: str, data: Path, tmp: Path) -> list[Result]:
    """Each view through the daemon, one run per photo (file:PHOTO), with the reference calibration."""
    calibration = data / "left_intrinsics.yml"
    fx = fx_of(calibration)
    cls = CLASSES[method]
    out: list[Result] = []
    for v in views(fx):
        cfg = tmp / f"board-{method}.toml"
        lines = [f'[camera]\nsource = "file:{data / v.file}"\ncalibration = "{calibration}"\n\n[[object]]']
        lines += [f"{k} = {json.dumps(x)}" for k, x in cls.items()]
        cfg.write_text("\n".join(lines) + "\n", encoding="utf-8")
        rec, summ = tmp / "board.jsonl", tmp / "board-summary.json"
        r = subprocess.run([str(ranged), "-c", str(cfg), "--fast", "--frames", "1", "--jsonl", str(rec),
                            "--summary-json", str(summ)], capture_output=True, text=True, timeout=120, check=False)
        if r.returncode != 0:
            raise RuntimeError(f"ranged failed on {v.file}:\n{r.stderr}")
        lines = rec.read_text(encoding="utf-8").splitlines()
        if not lines:
            raise RuntimeError(f"ranged wrote no record for {v.file}:\n{r.stderr}")
        objs = json.loads(lines[0])["objects"]
        board = [o for o in objs if _overlap(tuple(o["bbox"]), v.bbox) > 0.5 and o["bbox"][2] * o["bbox"][3] >
                 0.25 * v.bbox[2] * v.bbox[3]]
        best = max(board, key=lambda o: o["bbox"][2] * o["bbox"][3]) if board else None
        size_m = float(cls["size_m"])  # type: ignore[arg-type]
        d = fx * size_m / best["extent_px"] if best and best.get("extent_px") else None
        out.append(Result(v, d, bool(best and best.get("cut_off")), len(objs) - (1 if best else 0),
                          json.loads(summ.read_text(encoding="utf-8"))["processing_ms"]["median"]))
    return out


def table(results: dict[str, list[Result]]) -> list[str]:
    """Per view and method: measured distance, its error against z_m and against the pinhole ideal."""
    methods = list(results)
    head = " | ".join(f"{m}: distance m / vs z % / vs pinhole % / other objects" for m in methods)
    rows = [f"| view | tilt deg | roll deg | z_m | pinhole_m | {head} |",
            "| --- | --- | --- | --- | --- | " + " | ".join("---" for _ in methods) + " |"]
    first = results[methods[0]]
    for i, r0 in enumerate(first):
        v = r0.view
        cells = []
        for m in methods:
            r = results[m][i]
            if r.distance_m is None:
                cells.append(f"not found / - / - / {r.others}")
                continue
            cut = " (cut off)" if r.cut_off else ""
            cells.append(f"{r.distance_m:.4f}{cut} / {r.error_pct(v.z_m):+.2f} / {r.error_pct(v.pinhole_m):+.2f} / "
                         f"{r.others}")
        mark = " *" if v.tilt_deg <= FRONTAL_DEG else ""
        rows.append(f"| {v.file}{mark} | {v.tilt_deg:.1f} | {v.roll_deg:.1f} | {v.z_m:.4f} | {v.pinhole_m:.4f} | "
                    + " | ".join(cells) + " |")
    return rows
