"""Teach from an image: ranged --propose-class proposes a colour class from a box around the object, and what
it proposes finds the object again, on synthesized frames in other light and on a real photograph."""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import tomllib
from pathlib import Path

import cv2
import pytest

from conftest import read_truth, shared_data
from ranged_test import read_jsonl, run_ranged, write_config


def _frame(rec: dict, i: int) -> Path:
    return Path(rec["dir"]) / "frames" / f"frame_{i:06d}.png"


def _box_around(bbox: list[int], pad: int) -> str:
    x, y, w, h = bbox
    return f"{x - pad},{y - pad},{w + 2 * pad},{h + 2 * pad}"


def _propose(image: Path, box: str, *more: str) -> tuple[int, dict, str]:
    r = run_ranged(["--propose-class", str(image), "--box", box, *more, "--json"])
    return r.returncode, json.loads(r.stdout) if r.stdout.strip() else {}, r.stderr


def _class_toml(c: dict) -> str:
    return "[[object]]\n" + "".join(f"{k} = {json.dumps(v)}\n" for k, v in c.items())


def test_a_class_taught_on_one_frame_finds_its_object_and_no_other(recordings, tmp_path: Path) -> None:
    """synth's multi preset: six paints. A box around the green one, with background and part of nothing else
    in it: the class finds the green object again, and over the whole recording it finds that object and no
    other, measured as well as the hand-written class (under 1 %)."""
    png = recordings("multi", frames=3, fmt="png")
    green = next(o for o in read_truth(png)[0]["objects"] if o["class"] == "green")
    rc, p, err = _propose(_frame(png, 0), _box_around(green["bbox"], 15), "--size-m", "0.20", "--name", "green")
    assert rc == 0, err
    assert p["found"] and p["detected"][0]["iou"] > 0.9, p
    assert len(p["detected"]) == 1, p  # no other paint taken
    assert p["surroundings_matched"] < 0.01
    rec = recordings("multi")
    cfg = write_config(tmp_path / "taught.toml", f'[camera]\nsource = "{rec["source"]}"\n'
                                                 f'calibration = "{rec["calibration"]}"\n\n' + _class_toml(p["class"]))
    out = tmp_path / "o.jsonl"
    r = run_ranged(["-c", str(cfg), "--fast", "--jsonl", str(out)])
    assert r.returncode == 0, r.stderr
    errors = []
    for x, t in zip(read_jsonl(out), read_truth(rec), strict=True):
        assert len(x["objects"]) <= 1, x["objects"]
        truth = next(o for o in t["objects"] if o["class"] == "green")
        if x["frame"] > 2 and x["objects"] and x["objects"][0]["distance_m"] is not None:
            errors.append(abs(x["objects"][0]["distance_m"] - truth["distance_m"]) / truth["distance_m"])
    print(f"{len(errors)} frames measured, median error {100 * statistics.median(errors):.2f} %")
    assert len(errors) >= 0.95 * (len(read_truth(rec)) - 3)
    assert statistics.median(errors) < 0.01


@pytest.mark.parametrize("exposure", [0.25, 4.0])
def test_a_class_taught_in_normal_light_sees_in_dim_and_bright_light(recordings, tmp_path: Path,
                                                                     exposure: float) -> None:
    """Taught on one frame of the approach at 1x, with --other-size-m (a rectangle): the approach at 0.25x and
    4x exposure is found on every frame in full view and measured within the mono bar for them (2 %)."""
    png = recordings("approach", frames=40, fmt="png")
    o = read_truth(png)[39]["objects"][0]
    rc, p, err = _propose(_frame(png, 39), _box_around(o["bbox"], 20), "--size-m", "0.20", "--other-size-m", "0.20")
    assert rc == 0, err
    assert p["class"]["shape"] == "rectangle"
    rec = recordings("approach", exposure=exposure)
    cfg = write_config(tmp_path / "t.toml", f'[camera]\nsource = "{rec["source"]}"\n'
                                            f'calibration = "{rec["calibration"]}"\n\n' + _class_toml(p["class"]))
    out = tmp_path / "o.jsonl"
    r = run_ranged(["-c", str(cfg), "--fast", "--jsonl", str(out)])
    assert r.returncode == 0, r.stderr
    errors, shown = [], 0
    for x, t in zip(read_jsonl(out), read_truth(rec), strict=True):
        if not t["objects"] or not t["objects"][0]["in_full_view"] or x["frame"] < 3:
            continue
        shown += 1
        assert x["objects"], (exposure, x["frame"])
        z = t["objects"][0]["distance_m"]
        errors.append(abs(x["objects"][0]["distance_m"] - z) / z)
    print(f"{exposure}x: {len(errors)} of {shown} frames, median error {100 * statistics.median(errors):.2f} %")
    assert shown > 100 and statistics.median(errors) < 0.02


def test_a_real_photograph_the_lamp_of_tsukuba() -> None:
    """Middlebury's tsukuba (a real photograph): a box dragged around the orange lamp shade. The class finds the
    shade again (its outline, not the whole box), and says that it also takes other things of its colour."""
    image = shared_data("middlebury", "tsukuba", "scene1.row3.col3.ppm")
    rc, p, err = _propose(image, "185,90,92,100", "--size-m", "0.20", "--name", "lamp")
    assert rc == 0, err
    assert p["found"] and p["detected"][0]["iou"] > 0.8, p
    x, y, w, h = p["outline_box"]
    assert 185 <= x and 90 <= y and x + w <= 277 and y + h <= 190, p  # inside the box, not the box
    assert p["object_fraction"] < 0.8
    assert p["notes"], p  # the arm and the shelf are of its colour: said


def test_an_object_without_colour_is_refused_with_the_reason(recordings) -> None:
    png = recordings("multi", frames=3, fmt="png")
    white = next(o for o in read_truth(png)[0]["objects"] if o["class"] == "white")
    rc, p, err = _propose(_frame(png, 0), _box_around(white["bbox"], 10), "--size-m", "0.20")
    assert rc == 2 and not p
    assert "not coloured enough for a colour class" in err, err
    image = shared_data("middlebury", "tsukuba", "scene1.row3.col3.ppm")  # the white plaster head
    rc, _, err = _propose(image, "115,135,90,120", "--size-m", "0.20")
    assert rc == 2 and "not coloured enough" in err, err


@pytest.mark.parametrize("args, says", [
    (["--box", "600,400,100,100", "--size-m", "0.2"], "--box: 600,400,100,100 reaches outside the 640 x 480 image"),
    (["--box", "10,10,5,5", "--size-m", "0.2"], "--box: expected at least 8 x 8 pixels"),
    (["--box", "0,0,630,470", "--size-m", "0.2"], "--box: covers 96 % of the image"),
    (["--box", "10,10,100", "--size-m", "0.2"], "--box: expected X,Y,W,H in whole pixels"),
    (["--box", "10,10,100,100,5", "--size-m", "0.2"], "--box: expected X,Y,W,H in whole pixels"),
    (["--box", "2147483647,10,100,100", "--size-m", "0.2"], "--box: expected X,Y,W,H in whole pixels"),
    (["--box", "10,10,0,100", "--size-m", "0.2"], "--box: expected X,Y,W,H in whole pixels"),
    (["--box", "10,10,1e3,100", "--size-m", "0.2"], "--box: expected X,Y,W,H in whole pixels"),
    (["--box", "10,10,100,100"], "--propose-class: expected --size-m L with it"),
    (["--size-m", "0.2"], "--propose-class: expected --box X,Y,W,H with it"),
    (["--box", "10,10,100,100", "--size-m", "0"], "--size-m: expected a size in metres above 0"),
    (["--box", "10,10,100,100", "--size-m", "0.2", "--other-size-m", "-1"], "--other-size-m: expected a size"),
    (["--box", "10,10,100,100", "--size-m", "0.2", "--name", "a b"], "--name: expected 1 to 32 letters"),
])
def test_bad_arguments_name_the_option(recordings, args: list[str], says: str) -> None:
    png = recordings("multi", frames=3, fmt="png")
    r = run_ranged(["--propose-class", str(_frame(png, 0)), *args])
    assert r.returncode == 2 and says in r.stderr, r.stderr
    assert "Traceback" not in r.stderr and r.stdout == ""


def test_bad_images_and_misplaced_options_are_refused(tmp_path: Path) -> None:
    text = tmp_path / "notes.png"
    text.write_text("not an image\n")
    for image, says in ((tmp_path / "missing.png", "no such file"), (tmp_path, "not a regular file"),
                        (text, "not an image OpenCV can read")):
        r = run_ranged(["--propose-class", str(image), "--box", "1,1,20,20", "--size-m", "0.2"])
        assert r.returncode == 2 and str(image) in r.stderr and says in r.stderr, r.stderr
    r = run_ranged(["--box", "1,1,20,20", "--check-config"])
    assert r.returncode == 2 and "--box: only with --propose-class" in r.stderr, r.stderr
    r = run_ranged(["--json", "--check-config"])
    assert r.returncode == 2 and "--json: only with --list-cameras or --propose-class" in r.stderr, r.stderr


def rangecfg(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "rangecfg.cli", *args], capture_output=True, text=True, timeout=300,
                          check=False)


CONFIG = """# the press line's sensor: commissioning notes stay where they are
[camera]
source = "file:{image}"   # the camera of the test
focal_px = 600

[[object]]
name = "green"        # taught again below: its colour replaced, its count kept
hsv_min = [0, 0, 0]
hsv_max = [10, 10, 10]
size_m = 0.5
max_count = 2

[[zone]]
name = "stop"
kind = "stop"
distance_m = 1.0
"""


def test_teach_writes_the_class_into_the_config_keeping_its_comments(recordings, tmp_path: Path) -> None:
    png = recordings("multi", frames=3, fmt="png")
    objs = {o["class"]: o for o in read_truth(png)[0]["objects"]}
    cfg = tmp_path / "ranged.toml"
    cfg.write_text(CONFIG.format(image=_frame(png, 0)))
    drawn = tmp_path / "green.png"
    r = rangecfg("teach", str(_frame(png, 0)), "-c", str(cfg), "--object", "green", "--box",
                 _box_around(objs["green"]["bbox"], 15), "--size-m", "0.20", "--png", str(drawn))
    assert r.returncode == 0, r.stderr
    assert "[[object]] green replaced" in r.stdout
    text = cfg.read_text()
    assert "# the press line's sensor: commissioning notes stay where they are" in text
    assert "# the camera of the test" in text and "# taught again below" in text
    doc = tomllib.loads(text)
    green = doc["object"][0]
    assert len(doc["object"]) == 1 and green["max_count"] == 2 and green["size_m"] == 0.2
    assert 40 <= green["hsv_min"][0] <= 60 and green["hsv_max"][0] <= 90, green  # the green paint's hue
    assert doc["zone"][0]["name"] == "stop"
    assert rangecfg("config", "check", str(cfg)).returncode == 0
    image = cv2.imread(str(drawn))
    assert image is not None and image.shape == (480, 640, 3)
    # A second class is added after it; the config keeps both.
    r = rangecfg("teach", str(_frame(png, 0)), "-c", str(cfg), "--object", "blue", "--box",
                 _box_around(objs["blue"]["bbox"], 12), "--size-m", "0.20", "--png", str(tmp_path / "b.png"))
    assert r.returncode == 0, r.stderr
    assert [o["name"] for o in tomllib.loads(cfg.read_text())["object"]] == ["green", "blue"]


def test_teach_refuses_and_leaves_the_config_alone(recordings, tmp_path: Path) -> None:
    png = recordings("multi", frames=3, fmt="png")
    white = next(o for o in read_truth(png)[0]["objects"] if o["class"] == "white")
    cfg = tmp_path / "ranged.toml"
    config = CONFIG.format(image=_frame(png, 0))
    cfg.write_text(config)
    r = rangecfg("teach", str(_frame(png, 0)), "-c", str(cfg), "--object", "white", "--box",
                 _box_around(white["bbox"], 10), "--size-m", "0.20", "--png", str(tmp_path / "w.png"))
    assert r.returncode == 2 and "not coloured enough" in r.stderr, r.stderr
    assert cfg.read_text() == config
    for args, says in ((["--box", "600,400,100,100"], "--box: 600,400,100,100 reaches outside"),
                       (["--box", "1,1,50,50", "--png", str(tmp_path / "x.txt")], "--png"),
                       (["--box", "1,1,50,50", "-c", str(tmp_path / "none.toml")], "no such config")):
        r = rangecfg("teach", str(_frame(png, 0)), "-c", str(cfg), "--object", "x", "--size-m", "0.2", *args)
        assert r.returncode == 2 and says in r.stderr, r.stderr
        assert "Traceback" not in r.stderr
    assert cfg.read_text() == config


def test_teach_with_a_distance_also_writes_the_focal_length(tmp_path: Path) -> None:
    """The distances preset at 1.0 m without distortion (a focal-only calibration assumes none): taught with
    --distance-m, the focal length is the camera's 600 px within 0.5 %, and the daemon then ranges with both."""
    from rangecfg import synth

    sc = synth.load_scene("distances")
    sc.camera.distortion = (0.0, 0.0, 0.0, 0.0, 0.0)
    sc.objects[0].keyframes = [(0.0, 0.0, 0.0, 1.0), (0.45, 0.0, 0.0, 1.0)]
    sc.frames = 15
    synth.render_scene(sc, tmp_path / "one", fmt="png")
    truth = [json.loads(line) for line in (tmp_path / "one" / "truth.jsonl").read_text().splitlines()]
    cfg = tmp_path / "ranged.toml"
    image = tmp_path / "one" / "frames" / "frame_000007.png"
    cfg.write_text(f'[camera]\nsource = "file:{image}"\n')
    focal = tmp_path / "focal.yaml"
    r = rangecfg("teach", str(image), "-c", str(cfg), "--object", "box",
                 "--box", _box_around(truth[7]["objects"][0]["bbox"], 25), "--size-m", "0.20", "--other-size-m",
                 "0.20", "--distance-m", "1.0", "-o", str(focal), "--png", str(tmp_path / "t.png"))
    assert r.returncode == 0, r.stderr
    print(r.stdout)
    info = next(json.loads(line) for line in r.stdout.splitlines() if line.startswith("{"))
    assert abs(info["focal_px"] - 600) / 600 < 0.005, info
    doc = tomllib.loads(cfg.read_text())
    assert doc["object"][0]["shape"] == "rectangle"
    assert doc["camera"]["calibration"] == str(focal)  # the camera had none: the one just made
    assert cv2.FileStorage(str(focal), cv2.FILE_STORAGE_READ).getNode("focal_only").real() == 1
    assert rangecfg("config", "check", str(cfg)).returncode == 0
