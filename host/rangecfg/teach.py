"""rangecfg teach: a colour class from a box drawn around the object in an image.

The proposal is the daemon's own (ranged --propose-class), so that the live view on a board and this tool
propose the same class; this wraps it the way `rangecfg focal` runs the daemon: it draws what the class
detects on a PNG, writes the class into the config with its comments kept, and with --distance-m also
writes the focal-only calibration from the same image."""

from __future__ import annotations

import argparse
import json
import re
import subprocess
from pathlib import Path

import cv2
import tomlkit

from rangecfg import config as cfgcheck
from rangecfg.config_cmds import _write_atomic
from rangecfg.errors import Failure, UsageError, one_line
from rangecfg.files import output_file, output_image, read_text

# Keys the proposal sets; a class taught again loses what an earlier teach or hand set for them, and keeps the
# rest (region_px, min_area_px, max_count, ...).
TAUGHT_KEYS = ("method", "hsv_min", "hsv_max", "hsv_ranges", "channel", "size_m", "other_size_m", "shape")


def propose(ranged: str, image: str, name: str, box: str, size_m: float, other_size_m: float | None) -> dict:
    cmd = [ranged, "--propose-class", image, "--box", box, "--size-m", repr(size_m), "--name", name, "--json"]
    if other_size_m is not None:
        cmd += ["--other-size-m", repr(other_size_m)]
    try:
        r = subprocess.run(cmd, capture_output=True, text=True, check=False, timeout=120)
    except OSError as e:
        raise Failure(f"cannot run the daemon {ranged}: {e.strerror} (set RANGED=/path/to/ranged)") from e
    message = one_line(r.stderr).removeprefix("ranged: ")
    if r.returncode == 2:
        raise UsageError(message or f"{ranged} --propose-class refused the arguments")
    try:
        proposal = json.loads(r.stdout)
        proposal["class"]
    except (ValueError, KeyError, TypeError) as e:
        raise Failure(f"{ranged} --propose-class gave no proposal (is it the ranged daemon?): {message}") from e
    proposal["returncode"] = r.returncode
    return proposal


def draw(image: str, proposal: dict, out: Path) -> None:
    """The box drawn (white), the object's outline box (yellow), what the class detects: the best match green,
    anything else it takes red; the class's ranges written on it."""
    img = cv2.imread(image, cv2.IMREAD_COLOR)
    if img is None:
        raise UsageError(f"{image}: not an image OpenCV can read")
    thick = max(1, round(max(img.shape[:2]) / 640))
    font, scale = cv2.FONT_HERSHEY_SIMPLEX, 0.45 * img.shape[1] / 640

    def rect(r: list[int], colour: tuple[int, int, int], t: int) -> None:
        x, y, w, h = r
        cv2.rectangle(img, (x, y), (x + w - 1, y + h - 1), colour, t)

    def label(text: str, x: int, y: int, colour: tuple[int, int, int], s: float) -> None:
        """Text on a black backing, kept inside the image."""
        (tw, th), base = cv2.getTextSize(text, font, s, thick)
        x = max(0, min(x, img.shape[1] - tw - 4))
        y = max(th + 4, min(y, img.shape[0] - base - 2))
        cv2.rectangle(img, (x, y - th - 4), (x + tw + 4, y + base), (0, 0, 0), -1)
        cv2.putText(img, text, (x + 2, y - 2), font, s, colour, thick, cv2.LINE_AA)

    rect(proposal["box"], (255, 255, 255), thick)
    rect(proposal["outline_box"], (0, 220, 255), thick)
    # The best match last, so that its label is on top.
    for i, d in reversed(list(enumerate(proposal["detected"]))):
        best = i == 0 and proposal["found"]
        colour = (0, 230, 0) if best else (0, 0, 255)
        rect(d["bbox"], colour, 2 * thick)
        if best:
            label(f"{proposal['class']['name']}  IoU {d['iou']:.2f}", d["bbox"][0],
                  min(d["bbox"][1], proposal["box"][1]) - 3, colour, scale)
        else:
            label("also taken", d["bbox"][0], d["bbox"][1] - 3, colour, scale)
    c = proposal["class"]
    text = f"hsv {c['hsv_min']} - {c['hsv_max']}, surroundings taken {100 * proposal['surroundings_matched']:.1f} %"
    fit = min(scale, scale * (img.shape[1] - 8) / cv2.getTextSize(text, font, scale, thick)[0][0])
    label(text, 0, img.shape[0], (255, 255, 255), fit)
    if not cv2.imwrite(str(out), img):
        raise Failure(f"--png {out}: cannot write the image")


def load_config(config: Path) -> tomlkit.TOMLDocument:
    """The config to teach into, read before any work: a folder, a missing or garbage file is refused first."""
    if config.is_dir():
        raise UsageError(f"-c {config}: is a folder; expected a ranged config (TOML)")
    if not config.exists():
        raise UsageError(f"-c {config}: no such config (make one with rangecfg config init)")
    text = read_text(config, "a ranged config (TOML)")
    try:
        doc = tomlkit.parse(text)
    except tomlkit.exceptions.ParseError as e:
        raise UsageError(f"{config}: not valid TOML: {e}") from e
    objects = doc.get("object")
    if objects is not None and (not isinstance(objects, list) or not all(isinstance(t, dict) for t in objects)):
        raise UsageError(f"{config}: object: expected [[object]] tables (rangecfg config check {config} says more)")
    return doc


def write_class(config: Path, cls: dict, calibration: Path | None = None) -> str:
    """The class into the config, its comments and every other table kept; 'added' or 'replaced'. A focal-only
    calibration just made becomes [camera] calibration where the camera has neither one nor focal_px."""
    doc = load_config(config)
    camera = doc.get("camera")
    if calibration is not None and isinstance(camera, dict) and not {"calibration", "focal_px"} & set(camera):
        camera["calibration"] = str(calibration.resolve())
    objects = doc.get("object")
    mine = [t for t in objects or [] if t.get("name") == cls["name"]]
    if mine:
        table = mine[0]
        for k in TAUGHT_KEYS:
            if k in table:
                del table[k]
        for k, v in cls.items():
            if k != "name":
                table[k] = v
        how = "replaced"
    else:
        table = tomlkit.table()
        for k, v in cls.items():
            table[k] = v
        if objects is None:
            doc.append("object", tomlkit.aot())
        doc["object"].append(table)
        how = "added"
    # A blank line before each [[table]] (tomlkit writes an appended one straight after the last line).
    new = re.sub(r"([^\n])\n(\[\[)", r"\1\n\n\2", tomlkit.dumps(doc))
    problems = cfgcheck.check_text(new, str(config))
    errors = [p for p in problems if not p.warning]
    if errors:
        raise UsageError(f"{config}: not changed: the taught class would make it invalid: "
                         + "; ".join(p.format() for p in errors))
    _write_atomic(config, new)
    return how


def cmd_teach(args: argparse.Namespace, ranged: str) -> int:
    config = Path(args.config)
    load_config(config)
    png = output_image(args.png or f"teach-{args.object}.png", "--png")
    if args.distance_m is not None and args.distance_m <= 0:
        raise UsageError(f"--distance-m: expected a positive distance, found {args.distance_m}")
    if args.output:
        output_file(args.output, "-o")
    proposal = propose(ranged, args.image, args.object, args.box, args.size_m, args.other_size_m)
    draw(args.image, proposal, png)
    c = proposal["class"]
    print(f"{args.object}: hsv_min {c['hsv_min']}, hsv_max {c['hsv_max']}"
          + (f", shape {c['shape']}" if "shape" in c else "")
          + f"; surroundings taken {100 * proposal['surroundings_matched']:.1f} %; drawn on {png}")
    for n in proposal["notes"]:
        print(f"note: {n}")
    if not proposal["found"]:
        raise Failure(f"{args.image}: the proposed class does not find the object in the box again; {config} not "
                      f"changed (see {png})")
    calibration = None
    if args.distance_m is not None:
        from rangecfg import calib_cmds

        # The class just proposed, not yet in the config (a config with objects and no calibration is not valid
        # until the calibration exists).
        calib_cmds.focal_from_class(args.image, c, args.distance_m, args.output, ranged)
        calibration = Path(args.output) if args.output else None
    how = write_class(config, c, calibration)
    best = proposal["detected"][0]
    print(f"{config}: [[object]] {args.object} {how}; it finds the object (IoU {best['iou']:.2f} with its outline)")
    return 0
