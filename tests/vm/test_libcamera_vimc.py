"""libcamera capture against vimc, the kernel's virtual media-controller camera, which Debian's
libcamera 0.0.3 drives with its vimc pipeline handler (sensor, debayer, scaler, capture)."""

from __future__ import annotations

import statistics
import time
from pathlib import Path

import pytest

from conftest import need_module, write_config
from ranged_test import read_jsonl, run_ranged


@pytest.fixture(autouse=True)
def _vimc() -> None:
    need_module("vimc")


def counting_config(tmp: Path, source: str) -> Path:
    return write_config(tmp / "ranged.toml", f'[camera]\nsource = "{source}"\n[motion]\nenabled = true\n')


def test_streams_from_the_vimc_camera(tmp_path: Path) -> None:
    out = tmp_path / "r.jsonl"
    cfg = counting_config(tmp_path, "libcamera:0?width=960&height=720&fps=30")
    r = run_ranged(["-c", str(cfg), "--frames", "30", "--jsonl", str(out)], timeout=180)
    assert r.returncode == 0, r.stderr
    assert "Sensor B" in r.stderr and "960x720" in r.stderr, r.stderr
    recs = read_jsonl(out)
    assert 3 <= len(recs) <= 30  # the newest-frame policy drops what emulation is too slow for
    frames = [x["frame"] for x in recs]
    times = [x["time_s"] for x in recs]
    periods = [(t1 - t0) / (f1 - f0) for f0, f1, t0, t1 in zip(frames, frames[1:], times, times[1:], strict=False)]
    # Timestamps from the driver (CLOCK_MONOTONIC), increasing; vimc paces itself, slower under emulation.
    assert all(p > 0 for p in periods)
    assert 0.005 < statistics.median(periods) < 1.0
    assert abs(time.monotonic() - times[-1]) < 10.0


@pytest.mark.parametrize(("uri", "message"), [
    ("libcamera:7", "no camera 7; libcamera sees 1 camera(s)"),
    ("libcamera:0?width=640&height=480", "size 640x480 is not offered (the camera would give 636x480)"),
    ("libcamera:0?fsp=30", "unknown option \"fsp\""),
])
def test_what_libcamera_cannot_do_is_refused_at_start(tmp_path: Path, uri: str, message: str) -> None:
    r = run_ranged(["-c", str(counting_config(tmp_path, uri)), "--frames", "3"], timeout=120)
    assert r.returncode == 2, r.stderr
    assert message in r.stderr, r.stderr
