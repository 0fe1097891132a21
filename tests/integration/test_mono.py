"""Mono ranging of several classes at once, against the ground truth of synthesized recordings."""

from __future__ import annotations

import json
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


def _run_with(tmp: Path, rec: dict, name: str, objects: str, stop_m: float) -> list[dict]:
    """The daemon's records of a recording with its calibration, the given [[object]] tables and a stop zone."""
    cfg = write_config(tmp / f"{name}.toml",
                       f'[camera]\nsource = "{rec["source"]}"\ncalibration = "{rec["calibration"]}"\n\n{objects}\n'
                       f'[[zone]]\nname = "stop"\nkind = "stop"\ndistance_m = {stop_m}\n')
    out = tmp / f"{name}.jsonl"
    r = run_ranged(["-c", str(cfg), "--fast", "--jsonl", str(out)])
    assert r.returncode == 0, r.stderr
    return read_jsonl(out)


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
    records = _run_with(tmp_path, rec, "dim",
                        '[[object]]\nname = "box"\nmethod = "difference"\nchannel = "red"\nsize_m = 0.20\n', 1.0)
    truth = read_truth(rec)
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


def _marker_errors(recordings, tmp_path: Path, exposure: float | None) -> dict[tuple[float, float], float]:
    """synth's marker preset (a 0.15 m ArUco marker, id 7 of 4x4_50, facing the camera at 0.5 to 5 m, then turned
    45 degrees at 0.5 to 3 m) through method marker: the median signed error of each hold, by (yaw, distance)."""
    rec = recordings("marker", exposure=exposure)
    scene = json.loads((Path(rec["dir"]) / "scene.json").read_text(encoding="utf-8"))
    yaw = {o["id"]: o.get("yaw_deg", 0.0) for o in scene["objects"]}
    records = _run_with(tmp_path, rec, "marker",
                        '[[object]]\nname = "tag"\nmethod = "marker"\nmarker_id = 7\nsize_m = 0.15\n', 0.8)
    truth = read_truth(rec)
    holds: dict[tuple[float, float], list[float]] = {}
    for i, (x, t) in enumerate(zip(records, truth, strict=True)):
        if not t["objects"]:
            continue
        o = t["objects"][0]
        # A jump between holds keeps the track (same id): the filter's median mixes the two places for a frame.
        if not _settled(truth, i) or not all(truth[j]["objects"][0]["distance_m"] == o["distance_m"]
                                             for j in (i - 1, i - 2)):
            continue
        found = [m for m in x["objects"] if m.get("marker_id") == 7]
        assert len(found) == 1 and found[0]["class"] == "tag", (x["frame"], x["objects"])
        assert found[0]["distance_m"] is not None, x["frame"]
        holds.setdefault((yaw[o["id"]], o["distance_m"]), []).append(
            (found[0]["distance_m"] - o["distance_m"]) / o["distance_m"])
    for (y, z), e in sorted(holds.items()):
        print(f"exposure {exposure or 1}x yaw {y:.0f} z {z:.2f} m: {len(e)} frames, "
              f"median {100 * statistics.median(e):+.3f} %")
    return {k: statistics.median(e) for k, e in holds.items()}


def test_a_marker_is_ranged_from_its_pose_within_its_bars(recordings, tmp_path: Path) -> None:
    """The marker bars at 640x480, f 600 px: median error at most 0.3 % facing the camera from 0.5 to 3 m and 1 %
    to 5 m, and at most 1 % to 3 m turned 45 degrees."""
    med = _marker_errors(recordings, tmp_path, None)
    assert len(med) == 9 + 7, sorted(med)  # 0.5 to 5 m facing, 0.5 to 3 m turned
    for (yaw, z), e in med.items():
        bar = 0.003 if yaw == 0 and z <= 3 else 0.01
        assert abs(e) <= bar, (yaw, z, e)


def test_a_marker_is_ranged_in_dim_and_overexposed_frames(recordings, tmp_path: Path) -> None:
    """At 0.25x and 4x exposure (at 4x the white paper is clipped, so every edge moves toward the black and the
    ranger fits the middle of the border): median error at most 1 % to 3 m, facing or turned 45 degrees."""
    for exposure in (0.25, 4.0):
        med = _marker_errors(recordings, tmp_path, exposure)
        for (yaw, z), e in med.items():
            if z <= 3:
                assert abs(e) <= 0.01, (exposure, yaw, z, e)


def test_a_marker_of_another_id_or_dictionary_is_not_the_class(recordings, tmp_path: Path) -> None:
    """Only the configured id counts: a class for id 8, or for another dictionary, sees nothing in the recording of
    id 7, and a class without an id reports id 7."""
    rec = recordings("marker", frames=20)
    results = {}
    for name, extra in (("other_id", "marker_id = 8\n"), ("other_dict", 'marker_dictionary = "apriltag_36h11"\n'),
                        ("any_id", "")):
        records = _run_with(tmp_path, rec, name, f'[[object]]\nname = "tag"\nmethod = "marker"\nsize_m = 0.15\n{extra}',
                            0.8)
        results[name] = {o.get("marker_id") for x in records for o in x["objects"]}
    assert results == {"other_id": set(), "other_dict": set(), "any_id": {7}}
