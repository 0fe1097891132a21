"""A synthesized recording with ground truth fed through the kernel: written into v4l2loopback
(/dev/video10) at its recorded rate, read back by the daemon as a live V4L2 camera, and its distances
checked against the truth of the frame that was on the device at each driver timestamp."""

from __future__ import annotations

import bisect
import fcntl
import json
import os
import signal
import statistics
import struct
import subprocess
import threading
import time
from pathlib import Path

import cv2
import pytest

from rangecfg.demo_object import object_toml

from conftest import need_module, write_config
from ranged_test import RANGED, ROOT, read_jsonl, read_jsonl_so_far, wait_for

DATA = ROOT / "build" / "vm" / "data" / "approach"
DEVICE = "/dev/video10"
VIDIOC_S_FMT = 0xC0D05605  # _IOWR('V', 5, struct v4l2_format), 208 bytes on 64-bit
V4L2_BUF_TYPE_VIDEO_OUTPUT = 2
FOURCC = {"BGR3": int.from_bytes(b"BGR3", "little"), "MJPG": int.from_bytes(b"MJPG", "little")}


def open_output(width: int, height: int, fmt: str) -> int:
    fd = os.open(DEVICE, os.O_RDWR)
    stride = width * 3 if fmt == "BGR3" else 0
    pix = struct.pack("=12I", width, height, FOURCC[fmt], 1, stride, width * height * 3, 8, 0, 0, 0, 0, 0)
    fmt = bytearray(struct.pack("=I4x", V4L2_BUF_TYPE_VIDEO_OUTPUT) + pix.ljust(200, b"\0"))
    fcntl.ioctl(fd, VIDIOC_S_FMT, fmt)
    return fd


class Feeder(threading.Thread):
    """Writes the recording, looping, at its recorded rate; notes when each frame went onto the device."""

    def __init__(self, video: Path, fps: float, fmt: str) -> None:
        super().__init__(daemon=True)
        cap = cv2.VideoCapture(str(video))
        self.frames: list[bytes] = []
        self.size = (0, 0)
        while True:
            ok, img = cap.read()
            if not ok:
                break
            self.size = (img.shape[1], img.shape[0])
            # MJPG: each frame a JPEG of its own length, as a USB camera sends them.
            self.frames.append(img.tobytes() if fmt == "BGR3" else cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY,
                                                                                           95])[1].tobytes())
        self.fmt = fmt
        self.fps = fps
        self.written: list[tuple[float, int]] = []  # (CLOCK_MONOTONIC, frame index)
        self.stop = threading.Event()

    def run(self) -> None:
        fd = open_output(*self.size, self.fmt)
        t0 = time.monotonic()
        k = 0
        while not self.stop.is_set():
            i = k % len(self.frames)
            os.write(fd, self.frames[i])
            self.written.append((time.monotonic(), i))
            k += 1
            delay = t0 + k / self.fps - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        os.close(fd)

    def frame_at(self, t: float) -> int | None:
        times = [w[0] for w in self.written]
        j = bisect.bisect_right(times, t) - 1
        return self.written[j][1] if j >= 0 else None


@pytest.mark.parametrize("fmt", ["BGR3", "MJPG"])
def test_distances_through_v4l2loopback_match_the_truth(tmp_path: Path, fmt: str) -> None:
    need_module("v4l2loopback")
    if not (DATA / "video.mkv").exists():
        pytest.skip(f"{DATA} is missing: run through make test-vm, which renders it")
    truth = [json.loads(x) for x in (DATA / "truth.jsonl").read_text().splitlines()]
    feeder = Feeder(DATA / "video.mkv", 30.0, fmt)
    feeder.start()
    wait_for(lambda: len(feeder.written) > 5, 30, "the feeder to start")
    out = tmp_path / "r.jsonl"
    cfg = write_config(tmp_path / "ranged.toml", f"""[camera]
source = "v4l2:{DEVICE}?format={fmt}&fps=30"
calibration = "{DATA / 'calib.yaml'}"
{object_toml()}""")
    p = subprocess.Popen([str(RANGED), "-c", str(cfg), "--jsonl", str(out)], stderr=subprocess.PIPE, text=True)
    try:
        # One pass of the 12 s recording after the daemon is up.
        wait_for(lambda: read_jsonl_so_far(out), 60, "the first record")
        time.sleep(len(feeder.frames) / feeder.fps + 1)
    finally:
        p.send_signal(signal.SIGTERM)
        p.wait(20)
        feeder.stop.set()
        feeder.join(5)
    err = p.stderr.read()
    assert p.returncode == 0, err
    assert f"640x480 {fmt}" in err, err
    recs = read_jsonl(out)
    errors = []
    for r in recs:
        i = feeder.frame_at(r["time_s"])
        if i is None or not truth[i]["objects"] or not r["objects"] or r["objects"][0]["distance_m"] is None:
            continue
        d_true = truth[i]["objects"][0]["distance_m"]
        errors.append(abs(r["objects"][0]["distance_m"] - d_true) / d_true)
    assert len(errors) >= 0.8 * len(recs) > 20, (len(errors), len(recs))
    # A moving object (up to 0.5 m/s) read live: the 3-frame filter's lag and the frame matching add to
    # the ranging error, so the bound is looser than the settled-frame figures of make bench.
    med = statistics.median(errors)
    print(f"v4l2loopback feed {fmt}: {len(errors)} records matched, median error {100 * med:.2f} %, "
          f"p90 {100 * sorted(errors)[int(0.9 * len(errors))]:.2f} %")
    assert med < 0.03, med
