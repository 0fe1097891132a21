"""Damaged frames inside a video file: each is counted as corrupt and skipped, the frames around it are measured as
if it were not there, and a file that cannot be read to its end is an error (exit 1), not an end (exit 0).

The videos are written here (OpenCV's writer, in AVI, whose RIFF chunks give each frame's bytes) and damaged in
the middle of one frame's data, the way a bad sector or a flipped bit in transit would.
"""

from __future__ import annotations

import json
import struct
import subprocess
from pathlib import Path

import cv2
import pytest

from conftest import mono_config
from ranged_test import read_jsonl, run_ranged

FRAMES = 90
DAMAGED = 30
SETTLE_FRAMES = 10  # frames after the damaged one that the distance filter still remembers it


def avi_frames(path: Path) -> list[tuple[int, int]]:
    """(offset, size) of each video chunk's data ('00dc'/'00db') in an AVI file, in file order."""
    data = path.read_bytes()
    found: list[tuple[int, int]] = []

    def walk(offset: int, end: int) -> None:
        while offset + 8 <= end:
            tag = data[offset:offset + 4]
            size = struct.unpack("<I", data[offset + 4:offset + 8])[0]
            if tag in (b"RIFF", b"LIST"):
                walk(offset + 12, offset + 8 + size)
            elif tag[2:] in (b"dc", b"db"):
                found.append((offset + 8, size))
            offset += 8 + size + (size & 1)

    walk(0, len(data))
    return found


def write_avi(source: str, out: Path, fourcc: str) -> Path:
    cap = cv2.VideoCapture(source.removeprefix("file:"))
    writer = None
    for _ in range(FRAMES):
        ok, img = cap.read()
        assert ok
        if writer is None:
            writer = cv2.VideoWriter(str(out), cv2.VideoWriter_fourcc(*fourcc), 30, (img.shape[1], img.shape[0]))
            assert writer.isOpened(), f"no {fourcc} writer"
        writer.write(img)
    assert writer is not None
    writer.release()
    assert len(avi_frames(out)) == FRAMES
    return out


def damage_frame(path: Path, index: int) -> None:
    """Flips 64 bytes in the middle of one frame's data."""
    offset, size = avi_frames(path)[index]
    with open(path, "r+b") as f:
        f.seek(offset + size // 2)
        chunk = f.read(64)
        f.seek(offset + size // 2)
        f.write(bytes(b ^ 0x5A for b in chunk))


def play(tmp: Path, rec: dict, video: Path, name: str) -> tuple[subprocess.CompletedProcess, list[dict], dict]:
    config = mono_config(tmp, f"file:{video}", rec["calibration"])
    summary = tmp / f"{name}.summary.json"
    out = tmp / f"{name}.jsonl"
    r = run_ranged(["-c", str(config), "--fast", "--jsonl", str(out), "--summary-json", str(summary)])
    return r, read_jsonl(out), json.loads(summary.read_text())


@pytest.mark.parametrize("fourcc", ["MJPG", "FFV1"])
def test_a_damaged_frame_is_skipped_and_the_rest_measured_as_without_it(recordings, tmp_path: Path,
                                                                         fourcc: str) -> None:
    """MJPEG: the decoder refuses the frame. FFV1: its slice CRC fails (FFmpeg conceals the slice and flags
    nothing; the reader counts the decoder's error). Before, the MJPEG file played as good frames or stopped there
    (exit 0), and the FFV1 frame was measured from concealed pixels."""
    rec = recordings("approach", frames=FRAMES)
    clean = write_avi(rec["source"], tmp_path / "clean.avi", fourcc)
    damaged = tmp_path / "damaged.avi"
    damaged.write_bytes(clean.read_bytes())
    damage_frame(damaged, DAMAGED)

    r0, good, s0 = play(tmp_path, rec, clean, "clean")
    assert r0.returncode == 0, r0.stderr
    assert (s0["frames_processed"], s0["frames_corrupt"]) == (FRAMES, 0)

    r, records, s = play(tmp_path, rec, damaged, "damaged")
    assert r.returncode == 0, r.stderr
    assert (s["frames_processed"], s["frames_corrupt"], s["source_failed"]) == (FRAMES - 1, 1, False), r.stderr
    assert [x["frame"] for x in records] == [i for i in range(FRAMES) if i != DAMAGED]
    assert "could not be decoded" in r.stderr
    # Every other frame is measured as in the clean file: exactly so before the damaged frame and once the
    # distance filter's window has passed it (it averages over a few frames), within 5 cm in between.
    by_frame = {x["frame"]: x for x in good}
    for x in records:
        g = by_frame[x["frame"]]
        assert x["time_s"] == g["time_s"]
        if x["frame"] < DAMAGED or x["frame"] >= DAMAGED + SETTLE_FRAMES:
            assert x["nearest_m"] == g["nearest_m"], x["frame"]
        else:
            assert abs(x["nearest_m"] - g["nearest_m"]) <= 0.05, x["frame"]
    # The record after the damaged frame says so.
    after = next(x for x in records if x["frame"] == DAMAGED + 1)
    assert "corrupt_frame" in after["faults"]


def test_a_file_cut_short_is_an_error_not_an_end(recordings, tmp_path: Path) -> None:
    """A copy that stopped half way: the daemon measures what is there, says how many frames never came and exits
    1, so that systemd (Restart=on-failure) starts it again; a whole file exits 0 (the test above)."""
    rec = recordings("approach", frames=FRAMES)
    video = write_avi(rec["source"], tmp_path / "cut.avi", "MJPG")
    offset, _ = avi_frames(video)[DAMAGED]
    with open(video, "r+b") as f:
        f.truncate(offset)
    r, records, s = play(tmp_path, rec, video, "cut")
    assert r.returncode == 1, r.stderr
    assert s["source_failed"] is True
    assert len(records) == s["frames_processed"] >= DAMAGED - 1
    assert f"{video}" in s["source_failure"] and "never came" in s["source_failure"], s["source_failure"]
    assert "(source failed)" in r.stderr
