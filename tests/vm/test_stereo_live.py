"""Two live cameras as one stereo pair: vivid's two capture devices, paired by their driver timestamps.

Two free-running cameras keep an arbitrary phase between them; the nearest frames are then never more
than half a period apart, which is the pairing tolerance, so pairs must keep coming at the camera rate.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from conftest import need_module, write_config
from ranged_test import ROOT, read_jsonl, run_ranged

DATA = ROOT / "build" / "vm" / "data"  # rendered on the host by make test-vm


def test_two_vivid_cameras_are_paired_by_driver_timestamps(tmp_path: Path) -> None:
    need_module("vivid")
    calib = DATA / "stereo" / "calib.yaml"
    if not calib.exists():
        pytest.skip(f"{calib} is missing: run through make test-vm, which renders it")
    cfg = write_config(tmp_path / "stereo.toml", f"""[stereo]
left = "v4l2:/dev/video0?fps=25"
right = "v4l2:/dev/video1?fps=25"
calibration = "{calib}"
num_disparities = 64
block_size = 15

[[zone]]
name = "near"
kind = "stop"
source = "stereo"
distance_m = 1.0
region_px = [[280, 200], [360, 200], [360, 280], [280, 280]]
""")
    out = tmp_path / "r.jsonl"
    r = run_ranged(["-c", str(cfg), "--frames", "30", "--jsonl", str(out)], timeout=180)
    assert r.returncode == 0, r.stderr
    assert "pair(v4l2:/dev/video0 (640x480" in r.stderr and "v4l2:/dev/video1 (640x480" in r.stderr, r.stderr
    records = read_jsonl(out)
    assert len(records) == 30
    # One record per pair, in driver time order, each a real frame: no camera_lost, no stale frames. (vivid's
    # two test patterns are no stereo scene, so low_valid_disparity is expected and says the matcher ran.)
    times = [x["time_s"] for x in records]
    assert all(b > a for a, b in zip(times, times[1:], strict=False)), times
    camera_faults = [f for x in records for f in x["faults"] if f in ("camera_lost", "stale_frames")]
    assert camera_faults == [], camera_faults
