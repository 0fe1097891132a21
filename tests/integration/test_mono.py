"""Mono ranging of several classes at once, against the ground truth of synthesized recordings."""

from __future__ import annotations

import statistics
from pathlib import Path

from rangecfg.demo_object import RED_BOX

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
