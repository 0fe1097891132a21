"""`--summary-json PATH`: what the summary line says, as JSON, for scripts and tests to read instead of the log."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from rangecfg.demo_object import object_toml

from conftest import mono_config
from ranged_test import read_jsonl, run_ranged, write_config


def test_summary_json_agrees_with_the_records(recordings, tmp_path: Path) -> None:
    rec = recordings("approach", frames=90)
    cfg = mono_config(tmp_path, rec["source"], rec["calibration"])
    out, summary = tmp_path / "records.jsonl", tmp_path / "summary.json"
    r = run_ranged(["-c", str(cfg), "--fast", "--jsonl", str(out), "--summary-json", str(summary)])
    assert r.returncode == 0, r.stderr
    s = json.loads(summary.read_text())
    records = read_jsonl(out)
    assert s["frames_processed"] == len(records) == 90
    assert s["frames_corrupt"] == 0 and s["frames_dropped"] == 0
    assert s["frames_with_objects"] == sum(1 for x in records if x["objects"])
    assert 0 < s["processing_ms"]["median"] <= s["processing_ms"]["p99"]
    # The mono pipeline's stages, each with its median and p99.
    assert {"health", "detect", "measure", "zones"} <= set(s["stages"])
    assert all(v["median_ms"] <= v["p99_ms"] for v in s["stages"].values())
    jsonl = [o for o in s["outputs"] if o["name"] == "jsonl"]
    assert jsonl == [{"name": "jsonl", "written": 90, "dropped": 0, "failed": False}]
    assert s["lines"] == []


def test_a_mono_frame_of_another_size_is_corrupt_not_a_distance(tmp_path: Path) -> None:
    """Frames alternating 320x240 and 160x120 with a 320x240 focal-only calibration: the small frames would read
    twice the distance; they are corrupt frames, with every output off, never a distance."""
    frames = tmp_path / "frames"
    frames.mkdir()
    rng = np.random.default_rng(1)
    for i in range(12):
        w, h = (320, 240) if i % 2 == 0 else (160, 120)
        img = np.full((h, w, 3), 110, np.uint8) + rng.integers(0, 8, (h, w, 3), dtype=np.uint8)
        box = w * 3 // 8  # 120 px at 320 wide: 1.0 m for a 0.20 m box at f = 600 px
        cv2.rectangle(img, (w // 2 - box // 2, h // 2 - box // 2), (w // 2 + box // 2, h // 2 + box // 2),
                      (20, 20, 200), cv2.FILLED)
        cv2.imwrite(str(frames / f"{i:03d}.png"), img)
    cfg = write_config(tmp_path / "sizes.toml", f"""
[camera]
source = "file:{frames}/*.png"
focal_px = 600.0

{object_toml()}
[[zone]]
name = "stop"
kind = "stop"
distance_m = 0.80
""")
    out = tmp_path / "records.jsonl"
    r = run_ranged(["-c", str(cfg), "--fast", "--jsonl", str(out)])
    assert r.returncode == 0, r.stderr
    records = read_jsonl(out)
    assert len(records) == 12
    for x in records[2:]:
        if x["frame"] % 2 == 0:
            assert "corrupt_frame" not in x["faults"], x
            assert abs(x["nearest_m"] - 1.0) < 0.05, x
        else:
            assert "corrupt_frame" in x["faults"], x
            assert x["nearest_m"] is None and not x["objects"], x
            assert all(z["output"] == "off" for z in x["zones"]), x
