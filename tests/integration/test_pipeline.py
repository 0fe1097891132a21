"""The frame loop on synthesized recordings: one record per frame, same records with or without --fast."""

from __future__ import annotations

import shutil
import statistics
from pathlib import Path

import cv2
import numpy as np

from conftest import calibration_1280x720, mono_config, read_truth
from ranged_test import read_jsonl, run_ranged

VOLATILE = ("latency_ms",)


def strip(records: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in VOLATILE} for r in records]


def test_one_record_per_frame_with_distances_near_truth(recordings, tmp_path: Path) -> None:
    rec = recordings("approach", frames=120)
    cfg = mono_config(tmp_path, rec["source"], rec["calibration"])
    out = tmp_path / "out.jsonl"
    r = run_ranged(["-c", str(cfg), "--fast", "--jsonl", str(out)])
    assert r.returncode == 0, r.stderr
    records = read_jsonl(out)
    assert [x["frame"] for x in records] == list(range(120))
    assert abs(records[30]["time_s"] - 1.0) < 1e-9
    truth = read_truth(rec)
    errors = [abs(x["objects"][0]["distance_m"] - t["objects"][0]["distance_m"]) / t["objects"][0]["distance_m"]
              for x, t in zip(records, truth, strict=True) if x["objects"] and x["objects"][0]["distance_m"]]
    assert len(errors) >= 0.98 * len(records)
    # Correctness of the whole chain (the accuracy targets are in the benchmark): within 2 % typically.
    assert statistics.median(errors) < 0.02
    assert "summary: 120 frames processed" in r.stderr


def test_fast_and_recorded_rate_give_the_same_records(recordings, tmp_path: Path) -> None:
    rec = recordings("approach", frames=45)
    cfg = mono_config(tmp_path, rec["source"], rec["calibration"])
    fast, paced = tmp_path / "fast.jsonl", tmp_path / "paced.jsonl"
    assert run_ranged(["-c", str(cfg), "--fast", "--jsonl", str(fast)]).returncode == 0
    assert run_ranged(["-c", str(cfg), "--jsonl", str(paced)]).returncode == 0
    assert strip(read_jsonl(fast)) == strip(read_jsonl(paced))


def test_recorded_rate_takes_recorded_time(recordings, tmp_path: Path) -> None:
    import time

    rec = recordings("approach", frames=45)
    cfg = mono_config(tmp_path, rec["source"], rec["calibration"])
    t0 = time.monotonic()
    assert run_ranged(["-c", str(cfg), "--jsonl", str(tmp_path / "o.jsonl")]).returncode == 0
    assert time.monotonic() - t0 >= 44 / 30.0


def test_frames_limit_and_stdout(recordings, tmp_path: Path) -> None:
    rec = recordings("approach", frames=45)
    cfg = mono_config(tmp_path, rec["source"], rec["calibration"])
    r = run_ranged(["-c", str(cfg), "--fast", "--frames", "10", "--jsonl", "-"])
    assert r.returncode == 0
    lines = r.stdout.strip().splitlines()
    assert len(lines) == 10


def test_zone_alarms_when_near_and_releases(recordings, tmp_path: Path) -> None:
    rec = recordings("approach")
    cfg = mono_config(tmp_path, rec["source"], rec["calibration"])
    out = tmp_path / "out.jsonl"
    assert run_ranged(["-c", str(cfg), "--fast", "--jsonl", str(out)]).returncode == 0
    records = read_jsonl(out)
    truth = read_truth(rec)
    for x, t in zip(records, truth, strict=True):
        z = t["objects"][0]["distance_m"]
        stop = x["zones"][0]
        # Away from the threshold band the decision must be unambiguous.
        if z < 0.70:
            assert stop["alarm"] and stop["output"] == "off", (x["frame"], z)
        if z > 0.95:
            assert not stop["alarm"] and stop["output"] == "on", (x["frame"], z)


def test_image_sequence_with_a_corrupt_frame(recordings, tmp_path: Path) -> None:
    rec = recordings("approach", frames=20, fmt="png")
    frames = tmp_path / "frames"
    shutil.copytree(Path(rec["dir"]) / "frames", frames)
    (frames / "frame_000007.png").write_bytes(b"\x89PNG\r\n\x1a\n broken")
    cfg = mono_config(tmp_path, f"file:{frames}/frame_*.png", rec["calibration"])
    out = tmp_path / "out.jsonl"
    r = run_ranged(["-c", str(cfg), "--fast", "--jsonl", str(out)])
    assert r.returncode == 0, r.stderr
    records = read_jsonl(out)
    assert [x["frame"] for x in records] == [i for i in range(20) if i != 7]
    assert "frame 7" in r.stderr and "could not be decoded" in r.stderr
    assert "1 corrupt frames skipped" in r.stderr
    assert "corrupt_frame" in records[7]["faults"]  # the next good frame reports it


def png_of_zeros(path: Path, width: int, height: int) -> None:
    """A valid 8-bit grey PNG of width x height that is small on disk (zeros compress to almost nothing)."""
    import struct
    import zlib

    z = zlib.compressobj(9)
    row = bytes(width + 1)  # filter byte 0, then the pixels
    data = b"".join(z.compress(row) for _ in range(height)) + z.flush()

    def chunk(kind: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))

    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0))
                     + chunk(b"IDAT", data) + chunk(b"IEND", b""))


def test_an_image_over_max_image_px_is_a_corrupt_frame_refused_before_decoding(recordings, tmp_path: Path) -> None:
    """8000x8000 (64 MP, over the default 16 MP): a PNG, and a JPEG under a .png name (OpenCV knows a format by
    its content). Each is a corrupt frame; the daemon never holds the 192 MB a decoded one would take."""
    import subprocess
    import sys

    from ranged_test import RANGED

    rec = recordings("approach", frames=20, fmt="png")
    frames = tmp_path / "frames"
    shutil.copytree(Path(rec["dir"]) / "frames", frames)
    png_of_zeros(frames / "frame_000004.png", 8000, 8000)
    ok, jpeg = cv2.imencode(".jpg", np.zeros((8000, 8000), np.uint8))
    (frames / "frame_000009.png").write_bytes(jpeg.tobytes())
    cfg = mono_config(tmp_path, f"file:{frames}/frame_*.png", rec["calibration"])
    out, summary = tmp_path / "out.jsonl", tmp_path / "summary.json"
    # In a process of its own, so that its peak RSS is the daemon's alone.
    probe = ("import resource, subprocess, sys; r = subprocess.run(sys.argv[1:], capture_output=True, text=True); "
             "sys.stderr.write(r.stderr); print(r.returncode, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)")
    r = subprocess.run([sys.executable, "-c", probe, str(RANGED), "-c", str(cfg), "--fast", "--jsonl", str(out),
                        "--summary-json", str(summary)], capture_output=True, text=True, timeout=120)
    rc, peak_kb = (int(x) for x in r.stdout.split())
    assert rc == 0, r.stderr
    assert [x["frame"] for x in read_jsonl(out)] == [i for i in range(20) if i not in (4, 9)]
    assert "larger than max_image_px = 16777216" in r.stderr
    assert "2 corrupt frames skipped" in r.stderr
    assert peak_kb < 150_000, f"peak RSS {peak_kb} kB: an 8000x8000 image was decoded"
    # A limit of one's own: the 640x480 frames are refused by 307199 px.
    cfg.write_text(cfg.read_text().replace("[camera]\n", "[camera]\nmax_image_px = 307199\n", 1))
    r2 = run_ranged(["-c", str(cfg), "--fast"])
    assert r2.returncode == 0 and "20 corrupt frames skipped" in r2.stderr, r2.stderr
    assert "640x480 is larger than max_image_px = 307199; not decoded" in r2.stderr


def test_no_calibration_is_a_fault_not_a_crash(recordings, tmp_path: Path) -> None:
    rec = recordings("approach", frames=20)
    cfg = mono_config(tmp_path, rec["source"], str(tmp_path / "missing.yaml"))
    out = tmp_path / "out.jsonl"
    r = run_ranged(["-c", str(cfg), "--fast", "--jsonl", str(out)])
    assert r.returncode == 0
    for x in read_jsonl(out):
        assert "no_calibration" in x["faults"]
        assert x["zones"][0]["output"] == "off"
        assert x["nearest_m"] is None


def test_calibration_for_another_image_size(recordings, tmp_path: Path) -> None:
    rec = recordings("approach", frames=10)
    calibration_1280x720(tmp_path / "c.yaml")
    cfg = mono_config(tmp_path, rec["source"], str(tmp_path / "c.yaml"))
    r = run_ranged(["-c", str(cfg), "--fast", "--jsonl", str(tmp_path / "o.jsonl")])
    assert r.returncode == 0
    assert "calibrated for 1280x720 but the camera gives 640x480" in r.stderr
    assert all("no_calibration" in x["faults"] for x in read_jsonl(tmp_path / "o.jsonl"))
    # The fault says why, in every record and on its log line.
    why = f"camera.calibration: {tmp_path / 'c.yaml'}: calibrated for 1280x720 but the camera gives 640x480"
    assert all(x["fault_causes"]["no_calibration"] == why for x in read_jsonl(tmp_path / "o.jsonl"))
    assert f"fault raised: no_calibration (ranging needs a calibration that is missing or invalid) at frame 0: {why}" \
        in r.stderr, r.stderr


def test_a_record_without_faults_has_no_fault_causes(recordings, tmp_path: Path) -> None:
    rec = recordings("approach", frames=10)
    out = tmp_path / "o.jsonl"
    assert run_ranged(["-c", str(mono_config(tmp_path, rec["source"], rec["calibration"])), "--fast", "--jsonl",
                       str(out)]).returncode == 0
    records = read_jsonl(out)
    assert records and all(x["faults"] == [] and "fault_causes" not in x for x in records)


def test_jsonl_path_unwritable_exits_2(recordings, tmp_path: Path) -> None:
    rec = recordings("approach", frames=10)
    cfg = mono_config(tmp_path, rec["source"], rec["calibration"])
    r = run_ranged(["-c", str(cfg), "--fast", "--jsonl", "/nonexistent/dir/out.jsonl"])
    assert r.returncode == 2 and "/nonexistent/dir/out.jsonl: cannot open" in r.stderr


def test_side_by_side_source_splits_frames(recordings, tmp_path: Path) -> None:
    rec = recordings("approach", frames=10)
    # Make a side-by-side video from the mono one: the left half must range exactly like the original.
    cap = cv2.VideoCapture(rec["source"][5:])
    w = cv2.VideoWriter(str(tmp_path / "sbs.mkv"), cv2.VideoWriter_fourcc(*"FFV1"), 30, (1280, 480))
    while True:
        ok, img = cap.read()
        if not ok:
            break
        w.write(np.concatenate([img, img[:, ::-1]], axis=1))
    w.release()
    cfg = mono_config(tmp_path, rec["source"], rec["calibration"])
    a, b = tmp_path / "a.jsonl", tmp_path / "b.jsonl"
    assert run_ranged(["-c", str(cfg), "--fast", "--jsonl", str(a)]).returncode == 0
    assert run_ranged(["-c", str(cfg), "--fast", "--source", f"sbs:file:{tmp_path / 'sbs.mkv'}",
                       "--jsonl", str(b)]).returncode == 0
    assert strip(read_jsonl(a)) == strip(read_jsonl(b))


def test_hallway_video_counts_without_error(tmp_path: Path) -> None:
    from conftest import hallway_config

    cfg = hallway_config(tmp_path / "c.toml")
    out = tmp_path / "o.jsonl"
    r = run_ranged(["-c", str(cfg), "--fast", "--jsonl", str(out)])
    assert r.returncode == 0, r.stderr
    records = read_jsonl(out)
    assert len(records) == 485  # decoded frames (the container's frame count is wrong)
    print("hallway counts:", records[-1]["lines"])


def test_fault_changes_are_logged_once_each(recordings, tmp_path: Path) -> None:
    rec = recordings("approach", frames=20, fmt="png")
    frames = tmp_path / "frames"
    shutil.copytree(Path(rec["dir"]) / "frames", frames)
    (frames / "frame_000007.png").write_bytes(b"broken")
    cfg = mono_config(tmp_path, f"file:{frames}/frame_*.png", rec["calibration"])
    r = run_ranged(["-c", str(cfg), "--fast"])
    assert r.returncode == 0
    assert r.stderr.count("fault raised: corrupt_frame") == 1
    assert r.stderr.count("fault cleared: corrupt_frame at frame 9") == 1
