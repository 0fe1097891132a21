"""Stereo ranging on synthesized pairs with ground truth, and the calibration checks around it."""

from __future__ import annotations

import statistics
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from rangecfg.demo_object import object_toml, red_box

from conftest import read_truth, shared_data
from ranged_test import read_jsonl, run_ranged, write_config

F_PX, B_M = 700.0, 0.06
# The demo class under the name the stereo configs have always given it, with floors under its S 120 and V 50:
# stereo_range_rec renders the box at 0.25x exposure too, where about half of its pixels are darker than V 50
# and some nine in ten clear V 40. S 100 is the stereo configs' own floor since they were written.
STEREO_OBJECT = object_toml(red_box(name="red", s_min=100, v_min=40))


def stereo_config(tmp: Path, source: str, calibration: str, zone_m: float = 1.0, extra: str = "") -> Path:
    return write_config(tmp / "stereo.toml", f"""[stereo]
source = "{source}"
calibration = "{calibration}"
num_disparities = 96
block_size = 15

{STEREO_OBJECT}
[[zone]]
name = "near"
kind = "stop"
source = "stereo"
distance_m = {zone_m}
region_px = [[200, 120], [440, 120], [440, 360], [200, 360]]
min_area_px = 400
{extra}""")


@pytest.fixture(scope="module")
def stereo_rec(tmp_path_factory) -> dict:
    from rangecfg import synth

    sc = synth.load_scene("stereo-approach")
    sc.frames = 150
    out = tmp_path_factory.mktemp("stereo")
    info = synth.render_scene(sc, out)
    info["dir"] = out
    return info


@pytest.fixture(scope="module", params=[0.25, 1.0, 4.0], ids=lambda e: f"exposure {e}x")
def stereo_range_rec(request, tmp_path_factory) -> dict:
    """The stereo approach from 4 m to 0.5 m (the range the bound is asked for), at one exposure."""
    from rangecfg import synth

    d = synth.PRESETS["stereo-approach"]()
    d["objects"][0]["keyframes"] = [[0, 0.05, 0.02, 4.0], [5, 0.02, 0.0, 0.5], [7, 0.02, 0.0, 0.5],
                                    [12, 0.05, 0.02, 4.0]]
    sc = synth.scene_from_dict(d, where="stereo-approach from 4 m")
    sc.frames = 150
    sc.camera.exposure_gain = request.param
    out = tmp_path_factory.mktemp("stereo-range")
    info = synth.render_scene(sc, out)
    info["dir"] = out
    return info


def test_object_depth_within_the_physical_bound(stereo_range_rec, tmp_path: Path) -> None:
    stereo_rec = stereo_range_rec
    cfg = stereo_config(tmp_path, stereo_rec["source"], stereo_rec["calibration"])
    out = tmp_path / "o.jsonl"
    r = run_ranged(["-c", str(cfg), "--fast", "--jsonl", str(out)])
    assert r.returncode == 0, r.stderr
    records, truth = read_jsonl(out), read_truth(stereo_rec)
    assert "stereo" in r.stderr and "minimum range 0.43" in r.stderr
    rows = []
    for lo, hi in ((0.5, 1.0), (1.0, 2.0), (2.0, 3.0), (3.0, 4.01)):
        err, bound = [], []
        for x, t in zip(records, truth, strict=True):
            z = t["objects"][0]["distance_m"]
            if lo <= z < hi and x["objects"] and x["objects"][0]["distance_m"]:
                err.append(abs(x["objects"][0]["distance_m"] - z))
                bound.append(z * z / (F_PX * B_M) * 0.25)  # a quarter-pixel disparity error
        rows.append((lo, hi, statistics.median(err), 1.5 * statistics.median(bound)))
        print(f"{lo}-{hi} m: median error {1000 * rows[-1][2]:.1f} mm, 1.5 x bound {1000 * rows[-1][3]:.1f} mm")
        assert len(err) >= 10
        assert rows[-1][2] <= rows[-1][3]
    # Zone mode: the nearest obstacle in the region is the object (the background is 6 m away).
    zerr = [abs(x["zones"][0]["distance_m"] - t["objects"][0]["distance_m"]) / t["objects"][0]["distance_m"]
            for x, t in zip(records, truth, strict=True) if x["zones"][0]["distance_m"]]
    assert len(zerr) > 100 and statistics.median(zerr) < 0.03
    alarms = [x["zones"][0]["alarm"] for x in records]
    assert any(alarms) and not all(alarms)


def _wall_scene(tmp: Path, wall_m: float, box_m: float | None) -> dict:
    """The stereo rig before a textured background plane at wall_m, with the textured red box held at box_m."""
    from rangecfg import synth

    d = synth.PRESETS["stereo-approach"]()
    d["background_m"] = wall_m
    if box_m is None:
        d["objects"] = []
    else:
        d["objects"][0]["keyframes"] = [[0, 0.0, 0.0, box_m], [1, 0.0, 0.0, box_m]]
    sc = synth.scene_from_dict(d, where=f"wall at {wall_m} m")
    sc.frames = 12
    return synth.render_scene(sc, tmp / f"wall-{wall_m}-{box_m}")


@pytest.mark.parametrize("times", [1.5, 3.0, 10.0])
def test_a_textured_wall_beyond_the_zone_never_reads_as_near(times: float, tmp_path: Path) -> None:
    """The zone (1.0 m) is matched at half resolution over the whole window and refined near its thresholds
    only: a textured surface beyond it must not alias into the near disparities (no alarm; at most a fault)."""
    info = _wall_scene(tmp_path, times * 1.0, None)
    cfg = stereo_config(tmp_path, info["source"], info["calibration"])
    out = tmp_path / "o.jsonl"
    r = run_ranged(["-c", str(cfg), "--fast", "--jsonl", str(out)])
    assert r.returncode == 0, r.stderr
    assert "stereo: zone near (241x241 px at 200,120): half resolution" in r.stderr
    records = read_jsonl(out)
    assert len(records) == 12
    for x in records:
        z = x["zones"][0]
        assert not z["alarm"], x
        assert z["distance_m"] is None or z["distance_m"] > 1.05, x
    # The wall is matched (at half resolution even where its texture is too smooth for full resolution's block:
    # search = "full" reads the 1.5 m and 3 m walls as low_valid_disparity), so it is no blank-surface fault.
    # Its depth is the nearest min_area_px pixels': the matcher's error tail puts it nearer than the wall, by
    # 13 to 19 % measured (1.27 m, 2.44 m, 8.7 m), never beyond it.
    depths = [x["zones"][0]["distance_m"] for x in records if x["zones"][0]["distance_m"]]
    assert len(depths) == len(records) and 1.05 < statistics.median(depths) <= 1.02 * times
    assert not any("low_valid_disparity" in x["faults"] for x in records)


def test_a_near_box_before_a_far_textured_wall_alarms(tmp_path: Path) -> None:
    info = _wall_scene(tmp_path, 10.0, 0.7)
    cfg = stereo_config(tmp_path, info["source"], info["calibration"])
    out = tmp_path / "o.jsonl"
    r = run_ranged(["-c", str(cfg), "--fast", "--jsonl", str(out)])
    assert r.returncode == 0, r.stderr
    records = read_jsonl(out)
    # From the second frame (the zone's on-delay) the box trips it. Far from the zone's thresholds its depth
    # is the half-resolution pass's: the nearest min_area_px pixels, 2.6 % nearer than the box measured.
    assert all(x["zones"][0]["alarm"] for x in records[2:]), [x["zones"][0] for x in records]
    depth = statistics.median(x["zones"][0]["distance_m"] for x in records)
    assert 0.7 * 0.95 < depth <= 0.7
    ranged = [x["objects"][0]["distance_m"] for x in records if x["objects"] and x["objects"][0]["distance_m"]]
    assert len(ranged) >= 10 and abs(statistics.median(ranged) - 0.7) < 0.02


def _broken(src: Path, dst: Path, edit) -> Path:
    fs = cv2.FileStorage(str(src), cv2.FILE_STORAGE_READ)
    keys = ["M1", "D1", "M2", "D2", "R", "T", "E", "F", "R1", "R2", "P1", "P2", "Q"]
    data = {k: fs.getNode(k).mat() for k in keys}
    w, h = fs.getNode("image_width").real(), fs.getNode("image_height").real()
    fs.release()
    edit(data)
    out = cv2.FileStorage(str(dst), cv2.FILE_STORAGE_WRITE)
    out.write("image_width", int(w))
    out.write("image_height", int(h))
    for k, v in data.items():
        if v is not None:
            out.write(k, v)
    out.release()
    return dst


@pytest.mark.parametrize("name, edit, message", [
    ("missing", lambda d: d.update(Q=None), "Q: missing"),
    ("size", lambda d: d.update(M1=np.eye(2)), "M1: expected a 3x3 matrix, found 2x2"),
    ("nan", lambda d: d["P1"].__setitem__((0, 0), np.nan), "P1: values must be finite"),
    ("baseline", lambda d: d["P2"].__setitem__((0, 3), 0.0), "the baseline is zero"),
])
def test_broken_calibration_files(stereo_rec, tmp_path: Path, name: str, edit, message: str) -> None:
    bad = _broken(Path(stereo_rec["calibration"]), tmp_path / f"{name}.yaml", edit)
    cfg = stereo_config(tmp_path, stereo_rec["source"], str(bad))
    check = run_ranged(["--check-config", "-c", str(cfg)])
    assert check.returncode == 2 and message in check.stdout, check.stdout
    # One verdict: rangecfg and start-up refuse it with the same line (a calibration not made yet is what it runs
    # with as the fault no_calibration: test_a_missing_stereo_calibration_is_a_fault); nothing crashes.
    tool = subprocess.run([sys.executable, "-m", "rangecfg.cli", "config", "check", str(cfg)], capture_output=True,
                          text=True, check=False)
    assert tool.returncode == 2 and tool.stdout == check.stdout, (tool.stdout, tool.stderr, check.stdout)
    r = run_ranged(["-c", str(cfg), "--fast", "--frames", "5"])
    assert r.returncode == 2 and check.stdout.strip() in r.stderr, r.stderr


def test_a_missing_stereo_calibration_is_a_fault(stereo_rec, tmp_path: Path) -> None:
    cfg = stereo_config(tmp_path, stereo_rec["source"], str(tmp_path / "not-made.yaml"))
    out = tmp_path / "o.jsonl"
    r = run_ranged(["-c", str(cfg), "--fast", "--frames", "5", "--jsonl", str(out)])
    assert r.returncode == 0, r.stderr
    assert "stereo.calibration: warning:" in r.stderr and "calibration file not made yet" in r.stderr
    assert all("no_calibration" in x["faults"] and x["zones"][0]["output"] == "off" for x in read_jsonl(out))


def test_zone_nearer_than_the_minimum_range_is_refused(stereo_rec, tmp_path: Path) -> None:
    cfg = stereo_config(tmp_path, stereo_rec["source"], stereo_rec["calibration"], zone_m=0.3)
    r = run_ranged(["--check-config", "-c", str(cfg)])
    assert r.returncode == 2
    assert "zone.near.distance_m: 0.300 m is nearer than the matcher's minimum range 0.43" in r.stdout


def test_an_object_class_wanted_only_nearer_than_the_minimum_range_is_refused(stereo_rec, tmp_path: Path) -> None:
    """max_distance_m bounds the class's search: one not beyond the minimum range could never be ranged. The
    daemon and rangecfg say so alike, naming the file, line and key."""
    cfg = stereo_config(tmp_path, stereo_rec["source"], stereo_rec["calibration"])
    text = cfg.read_text().replace('size_m = 0.2\n', 'size_m = 0.2\nmax_distance_m = 0.4\n', 1)
    assert "max_distance_m = 0.4" in text
    cfg.write_text(text)
    line = next(i for i, t in enumerate(text.splitlines(), 1) if t.startswith("max_distance_m"))
    want = (f"{cfg}:{line}: object.red.max_distance_m: 0.400 m is not beyond the matcher's minimum range 0.43")
    r = run_ranged(["--check-config", "-c", str(cfg)])
    assert r.returncode == 2 and want in r.stdout, r.stdout
    r = subprocess.run([sys.executable, "-m", "rangecfg.cli", "config", "check", str(cfg)], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 2 and want in r.stdout, r.stdout + r.stderr


def test_calibration_for_another_size_is_refused(stereo_rec, tmp_path: Path) -> None:
    bad = _broken(Path(stereo_rec["calibration"]), tmp_path / "s.yaml", lambda d: None)
    bad.write_text(bad.read_text().replace("image_width: 640", "image_width: 1280"))
    cfg = stereo_config(tmp_path, stereo_rec["source"], str(bad))
    r = run_ranged(["-c", str(cfg), "--fast", "--frames", "3", "--jsonl", str(tmp_path / "o.jsonl")])
    assert r.returncode == 0
    assert "stereo.calibration:" in r.stderr and "calibrated for 1280x480 but the cameras give 640x480" in r.stderr


def test_the_opencv_pairs_through_left_and_right(tmp_path: Path) -> None:
    """A calibration made from OpenCV's stereo set, then the daemon on the same pairs as --left/--right."""
    d = shared_data("opencv-stereo-calib")
    cal = tmp_path / "stereo.yaml"
    r = subprocess.run([sys.executable, "-m", "rangecfg.cli", "calibrate", "stereo", "--left", f"{d}/left*.jpg",
                        "--right", f"{d}/right*.jpg", "--board", "chess:9x6", "--square-m", "0.025", "-o", str(cal)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    cfg = write_config(tmp_path / "c.toml", f"""[stereo]
left = "file:{d}/left*.jpg"
right = "file:{d}/right*.jpg"
calibration = "{cal}"
num_disparities = 64
[[zone]]
name = "board"
kind = "warn"
source = "stereo"
distance_m = 1.0
min_area_px = 2000
""")
    out = tmp_path / "o.jsonl"
    r = run_ranged(["-c", str(cfg), "--fast", "--jsonl", str(out)])
    assert r.returncode == 0, r.stderr
    records = read_jsonl(out)
    assert len(records) == 13 and all("no_calibration" not in x["faults"] for x in records)
    # The board is held about 0.3-0.6 m from cameras 83 mm apart.
    near = [x["zones"][0]["distance_m"] for x in records if x["zones"][0]["distance_m"]]
    assert near and 0.15 < statistics.median(near) < 1.5


def test_a_pair_of_another_size_mid_stream_is_a_corrupt_frame(stereo_rec, tmp_path: Path) -> None:
    """The size is checked against the calibration on the first frame; a later frame of another size (a camera
    reconfigured under the daemon) is reported as a corrupt frame and skipped, and ranging goes on."""
    cap = cv2.VideoCapture(stereo_rec["source"].removeprefix("sbs:file:"))
    frames = tmp_path / "frames"
    frames.mkdir()
    for i in range(12):
        ok, img = cap.read()
        assert ok
        if i == 6:
            img = cv2.resize(img, (img.shape[1] // 2, img.shape[0] // 2))
        cv2.imwrite(str(frames / f"pair_{i:03d}.png"), img)
    cfg = stereo_config(tmp_path, f"sbs:file:{frames}/pair_*.png", stereo_rec["calibration"])
    out = tmp_path / "out.jsonl"
    r = run_ranged(["-c", str(cfg), "--fast", "--jsonl", str(out)])
    assert r.returncode == 0, r.stderr
    records = read_jsonl(out)
    assert len(records) == 12
    assert "corrupt_frame" in records[6]["faults"]
    assert records[6]["objects"] == []
    ranged_after = [x for x in records[7:] if x["objects"] and x["objects"][0]["distance_m"] is not None]
    assert ranged_after and all("corrupt_frame" not in x["faults"] for x in records[8:])


def test_a_calibrated_stereo_sensor_says_so_over_modbus(stereo_rec, tmp_path: Path) -> None:
    """Input register 1 bit 5 and discrete input 114 (calibration loaded), read with mbpoll and pymodbus while
    the daemon ranges a calibrated stereo pair (they read 0 when the flag came from the mono calibration)."""
    import re
    import shutil
    import socket
    import time

    from pymodbus.client import ModbusTcpClient

    from conftest import RANGED

    if not shutil.which("mbpoll"):
        pytest.skip("mbpoll is not installed (make deps installs it)")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    cfg = stereo_config(tmp_path, stereo_rec["source"], stereo_rec["calibration"],
                        extra=f'[outputs.modbus]\ntcp = "127.0.0.1:{port}"\n')
    out = tmp_path / "records.jsonl"
    proc = subprocess.Popen([str(RANGED), "-c", str(cfg), "--jsonl", str(out)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    try:
        # The registers hold the latest frame's image: wait for the first record, not for a time.
        deadline = time.monotonic() + 60
        while not (out.exists() and out.read_text().strip()):
            assert proc.poll() is None, proc.stderr.read()
            assert time.monotonic() < deadline, "no record within 60 s"
            time.sleep(0.05)
        poll = subprocess.run(["mbpoll", "-m", "tcp", "-p", str(port), "-a", "1", "-t", "3", "-r", "1", "-c", "8",
                               "-1", "127.0.0.1"], capture_output=True, text=True, timeout=20)
        discrete = subprocess.run(["mbpoll", "-m", "tcp", "-p", str(port), "-a", "1", "-t", "1", "-r", "115",
                                   "-c", "1", "-1", "127.0.0.1"], capture_output=True, text=True, timeout=20)
        client = ModbusTcpClient("127.0.0.1", port=port, timeout=5)
        assert client.connect()
        try:
            regs = client.read_input_registers(0, count=8, device_id=1)
            di = client.read_discrete_inputs(114, count=1, device_id=1)
        finally:
            client.close()
    finally:
        proc.terminate()
        stderr = proc.communicate(timeout=30)[1]
    assert poll.returncode == 0, poll.stdout + poll.stderr
    values = [int(v) & 0xFFFF for v in re.findall(r"^\[\d+\]:\s+(-?\d+)", poll.stdout, re.M)]
    assert len(values) == 8, poll.stdout
    assert values[1] & (1 << 5), f"status {values[1]:#06x}: calibration bit not set\n{stderr}"
    assert discrete.returncode == 0, discrete.stdout + discrete.stderr
    assert re.search(r"^\[115\]:\s+1", discrete.stdout, re.M), discrete.stdout
    assert not regs.isError() and regs.registers[1] & (1 << 5)
    assert not di.isError() and di.bits[0]
    assert "no_calibration" not in stderr
