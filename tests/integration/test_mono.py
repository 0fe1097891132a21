"""Mono ranging of several classes at once, against the ground truth of synthesized recordings."""

from __future__ import annotations

import statistics
from pathlib import Path

from rangecfg.demo_object import RED_BOX, object_toml, red_box

from conftest import read_truth
from ranged_test import read_jsonl, run_ranged, write_config

CLASSES = {  # OpenCV HSV ranges for the synthesized paints (rangecfg synth COLOURS)
    "red": (RED_BOX["hsv_min"], RED_BOX["hsv_max"]),  # the demo class's paint
    "green": ([45, 100, 50], [85, 255, 255]),
    "blue": ([100, 120, 50], [130, 255, 255]),
    "yellow": ([20, 120, 80], [35, 255, 255]),
    "white": ([0, 0, 180], [179, 40, 255]),
    "black": ([0, 0, 0], [179, 255, 28]),
}


def multi_config(tmp: Path, rec: dict) -> Path:
    objs = "".join(f'[[object]]\nname = "{n}"\nhsv_min = {lo}\nhsv_max = {hi}\nsize_m = 0.20\n\n'
                   for n, (lo, hi) in CLASSES.items())
    return write_config(tmp / "multi.toml", f'[camera]\nsource = "{rec["source"]}"\n'
                                            f'calibration = "{rec["calibration"]}"\n\n{objs}')


def test_six_classes_at_once(recordings, tmp_path: Path) -> None:
    rec = recordings("multi")
    out = tmp_path / "o.jsonl"
    r = run_ranged(["-c", str(multi_config(tmp_path, rec)), "--fast", "--jsonl", str(out)])
    assert r.returncode == 0, r.stderr
    records, truth = read_jsonl(out), read_truth(rec)
    errors: dict[str, list[float]] = {c: [] for c in CLASSES}
    for x, t in zip(records, truth, strict=True):
        got = {o["class"]: o for o in x["objects"]}
        # Nearest first.
        dist = [o["distance_m"] for o in x["objects"] if o["distance_m"] is not None]
        assert dist == sorted(dist)
        for o in t["objects"]:
            m = got.get(o["class"])
            assert m is not None, (x["frame"], o["class"])
            if m["distance_m"] is not None and x["frame"] > 2:
                errors[o["class"]].append(abs(m["distance_m"] - o["distance_m"]) / o["distance_m"])
    for c, e in errors.items():
        med = statistics.median(e)
        print(f"{c}: {len(e)} frames, median error {100 * med:.2f} %")
        assert len(e) >= 0.95 * (len(records) - 3), c
        assert med < 0.01, (c, med)


def test_no_false_object_in_an_empty_noisy_scene(recordings, tmp_path: Path) -> None:
    rec = recordings("empty")
    out = tmp_path / "o.jsonl"
    assert run_ranged(["-c", str(multi_config(tmp_path, rec)), "--fast", "--jsonl", str(out)]).returncode == 0
    records = read_jsonl(out)
    assert len(records) == 1000
    assert sum(len(x["objects"]) for x in records) == 0


def test_a_second_hsv_range_finds_a_second_shade(recordings, tmp_path: Path) -> None:
    """One class, two ranges: the blue range alone misses the green object; with hsv_ranges it is found."""
    rec = recordings("multi", frames=10)
    base = (f'[camera]\nsource = "{rec["source"]}"\ncalibration = "{rec["calibration"]}"\n\n'
            '[[object]]\nname = "paint"\nhsv_min = [100, 120, 50]\nhsv_max = [130, 255, 255]\nsize_m = 0.20\n')
    one = write_config(tmp_path / "one.toml", base)
    two = write_config(tmp_path / "two.toml", base + "hsv_ranges = [[45, 100, 50, 85, 255, 255]]\n")
    a, b = tmp_path / "a.jsonl", tmp_path / "b.jsonl"
    assert run_ranged(["-c", str(one), "--fast", "--jsonl", str(a)]).returncode == 0
    assert run_ranged(["-c", str(two), "--fast", "--jsonl", str(b)]).returncode == 0
    assert all(len(x["objects"]) == 1 for x in read_jsonl(a))
    assert all(len(x["objects"]) == 2 for x in read_jsonl(b))


def _settled(truth: list[dict], i: int) -> bool:
    """The object has not moved for 3 frames: the frames of a jump between holds mix two positions."""
    o = truth[i]["objects"]
    return i >= 2 and bool(o) and all(truth[j]["objects"] and truth[j]["objects"][0]["bbox"] == o[0]["bbox"]
                                      for j in (i - 1, i - 2))


def test_printed_turned_boxes_are_measured_along_their_sides(recordings, tmp_path: Path) -> None:
    """synth's outline preset, its first holds: a printed 0.30 x 0.18 m box at 0.6 m, turned 0, 25 and -40
    degrees. The print cuts every row of the colour mask; a measure along image rows would be off by a third."""
    rec = recordings("outline", frames=45)
    cfg = write_config(tmp_path / "outline.toml",
                       f'[camera]\nsource = "{rec["source"]}"\ncalibration = "{rec["calibration"]}"\n\n'
                       + object_toml(red_box(size_m=0.30, other_size_m=0.18)))
    out = tmp_path / "o.jsonl"
    r = run_ranged(["-c", str(cfg), "--fast", "--jsonl", str(out)])
    assert r.returncode == 0, r.stderr
    records, truth = read_jsonl(out), read_truth(rec)
    errors: dict[int, list[float]] = {}
    for i, (x, t) in enumerate(zip(records, truth, strict=True)):
        if not _settled(truth, i):  # a jump between holds shows both places in one exposure
            continue
        assert len(x["objects"]) == 1, (x["frame"], x["objects"])  # one box, one object, print or not
        o = t["objects"][0]
        assert x["objects"] and x["objects"][0]["distance_m"] is not None, x["frame"]
        errors.setdefault(o["id"], []).append(abs(x["objects"][0]["distance_m"] - o["distance_m"]) / o["distance_m"])
    assert sorted(errors) == [1, 2, 3]
    for turn, e in errors.items():
        print(f"turn {turn}: {len(e)} frames, median error {100 * statistics.median(e):.2f} %, "
              f"worst {100 * max(e):.2f} %")
        assert statistics.median(e) < 0.005, turn
        assert max(e) < 0.01, turn


def test_a_dim_scene_is_seen_and_its_zone_alarms(recordings, tmp_path: Path) -> None:
    """The approach at a quarter of the exposure, method difference (the first paper's), a 1.0 m stop zone:
    the box is found and measured, and the zone alarms while it is inside; never blind and "clear"."""
    rec = recordings("approach", exposure=0.25)
    cfg = write_config(tmp_path / "dim.toml",
                       f'[camera]\nsource = "{rec["source"]}"\ncalibration = "{rec["calibration"]}"\n\n'
                       '[[object]]\nname = "box"\nmethod = "difference"\nchannel = "red"\nsize_m = 0.20\n\n'
                       '[[zone]]\nname = "stop"\nkind = "stop"\ndistance_m = 1.0\n')
    out = tmp_path / "o.jsonl"
    r = run_ranged(["-c", str(cfg), "--fast", "--jsonl", str(out)])
    assert r.returncode == 0, r.stderr
    records, truth = read_jsonl(out), read_truth(rec)
    errors = []
    inside = 0
    for i, (x, t) in enumerate(zip(records, truth, strict=True)):
        assert "class_not_visible" not in x["faults"], x
        if not t["objects"] or not t["objects"][0]["in_full_view"] or i < 3:
            continue
        z = t["objects"][0]["distance_m"]
        assert x["objects"], (x["frame"], z)
        d = x["objects"][0]["distance_m"]
        errors.append(abs(d - z) / z)
        if z < 0.9:  # well inside, past the on-delay and the filter's lag
            inside += 1
            assert x["zones"][0]["alarm"] and x["zones"][0]["output"] == "off", x
    print(f"{len(errors)} frames, median error {100 * statistics.median(errors):.2f} %, {inside} frames inside")
    assert inside > 30
    assert statistics.median(errors) < 0.02


def test_a_scene_too_dark_for_a_class_is_a_fault_that_names_it(recordings, tmp_path: Path) -> None:
    """The same class at 0.05x: nothing in the frame could show it. Fault class_not_visible, its cause naming
    the class, and every output de-energized: never "clear"."""
    rec = recordings("approach", frames=30, exposure=0.05)
    cfg = write_config(tmp_path / "dark.toml",
                       f'[camera]\nsource = "{rec["source"]}"\ncalibration = "{rec["calibration"]}"\n\n'
                       + object_toml(red_box()) + '\n[[zone]]\nname = "stop"\nkind = "stop"\ndistance_m = 1.0\n'
                       '\n[faults]\ndark_level = 0\n')
    out = tmp_path / "o.jsonl"
    r = run_ranged(["-c", str(cfg), "--fast", "--jsonl", str(out)])
    assert r.returncode == 0, r.stderr
    records = read_jsonl(out)
    for x in records:
        assert "class_not_visible" in x["faults"], x
        assert x["zones"][0]["output"] == "off", x
    assert "fault raised: class_not_visible" in r.stderr and "class 'red_box': too dark" in r.stderr, r.stderr


def test_a_shape_without_its_other_side_is_refused_at_start(tmp_path: Path) -> None:
    """The aspect is part of a shape: shape = "rectangle" without other_size_m is refused with the file, the line
    and the key, by the daemon and by rangecfg, which read one schema."""
    import subprocess
    import sys

    cfg = write_config(tmp_path / "shape.toml",
                       '[camera]\nsource = "file:/nonexistent.mkv"\nfocal_px = 600\n\n'
                       + object_toml(red_box(shape="rectangle")))
    r = run_ranged(["--check-config", "-c", str(cfg)])
    out = r.stdout + r.stderr
    assert r.returncode == 2, out
    assert f"{cfg}:" in out and 'object.red_box.shape: shape "rectangle" needs other_size_m' in out, out
    host = subprocess.run([sys.executable, "-m", "rangecfg.cli", "config", "check", str(cfg)], capture_output=True,
                          text=True, check=False)
    assert host.returncode != 0 and 'needs other_size_m' in host.stdout + host.stderr, host


def test_bad_outline_keys_are_refused_with_the_key_and_what_was_expected(tmp_path: Path) -> None:
    """other_size_m, shape and region_px: a bad value names the file, the key and what was expected."""
    cases: list[tuple[dict, str]] = [
        ({"other_size_m": 0}, "object.red_box.other_size_m"),
        ({"other_size_m": 0.1, "shape": "square"}, "object.red_box.shape"),
        ({"region_px": [[0, 0], [10, 0]]}, "object.red_box.region_px"),
    ]
    for keys, key in cases:
        cfg = write_config(tmp_path / "bad.toml", '[camera]\nsource = "file:/nonexistent.mkv"\nfocal_px = 600\n\n'
                           + object_toml(red_box(**keys)))
        r = run_ranged(["--check-config", "-c", str(cfg)])
        out = r.stdout + r.stderr
        assert r.returncode == 2 and f"{cfg}:" in out and key in out, (keys, out)
        print(out.strip())
