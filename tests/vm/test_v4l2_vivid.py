"""V4L2 capture against the kernel's virtual camera, vivid (two capture devices, /dev/video0 and 1).

vivid offers YUYV and GREY among many formats, sizes up to 1280x720 for its webcam input, a gain
control with automatic gain, no exposure control, and a "disconnect" button that unplugs the device
until its last file handle is closed: the same sequence a USB camera pulled out and put back gives.
"""

from __future__ import annotations

import json
import os
import signal
import statistics
import subprocess
import time
from pathlib import Path

import pytest
from pymodbus.client import ModbusTcpClient

from conftest import need_module, write_config
from ranged_test import RANGED, read_jsonl, read_jsonl_so_far, run_ranged, wait_for


@pytest.fixture(autouse=True)
def _vivid() -> None:
    need_module("vivid")
    # vivid's colour bars stand still by default: to the daemon that is a frozen image (fault
    # image_frozen after [faults] frozen_frames identical frames). Let them move, as a scene does.
    for dev in ("/dev/video0", "/dev/video1"):
        v4l2_ctl("-d", dev, "-c", "horizontal_movement=4")


def counting_config(tmp: Path, source: str, extra: str = "") -> Path:
    # Counting only: no object classes, so no calibration is needed; the motion counter runs per frame.
    return write_config(tmp / "ranged.toml", f'[camera]\nsource = "{source}"\n[motion]\nenabled = true\n{extra}')


def v4l2_ctl(*args: str) -> str:
    return subprocess.run(["v4l2-ctl", *args], capture_output=True, text=True, check=True).stdout


@pytest.mark.parametrize("fmt", ["YUYV", "GREY"])
def test_streams_with_driver_timestamps(tmp_path: Path, fmt: str) -> None:
    cfg = counting_config(tmp_path, f"v4l2:/dev/video0?width=640&height=480&fps=25&format={fmt}")
    out = tmp_path / "r.jsonl"
    r = run_ranged(["-c", str(cfg), "--frames", "40", "--jsonl", str(out)])
    assert r.returncode == 0, r.stderr
    assert f"640x480 {fmt} 25 fps" in r.stderr
    recs = read_jsonl(out)
    # A live camera keeps the newest frame: under emulation the frame loop is slower than 25 fps, so
    # some of the 40 captured frames are dropped, never queued.
    assert 10 <= len(recs) <= 40
    assert "dropped by the newest-frame policy" in r.stderr
    frames = [x["frame"] for x in recs]
    times = [x["time_s"] for x in recs]
    # Driver timestamps: CLOCK_MONOTONIC, strictly increasing, one frame period (25 fps) per frame index.
    periods = [(t1 - t0) / (f1 - f0) for f0, f1, t0, t1 in zip(frames, frames[1:], times, times[1:], strict=False)]
    assert all(p > 0 for p in periods)
    assert statistics.median(periods) == pytest.approx(0.04, rel=0.1)
    assert abs(time.monotonic() - times[-1]) < 5.0, "timestamps should be on CLOCK_MONOTONIC"
    assert all(x["faults"] == [] for x in recs[5:]), [x["faults"] for x in recs]


def test_gain_is_set_manually(tmp_path: Path) -> None:
    cfg = counting_config(tmp_path, "v4l2:/dev/video0?gain=42")
    r = run_ranged(["-c", str(cfg), "--frames", "3"])
    assert r.returncode == 0, r.stderr
    got = v4l2_ctl("-d", "/dev/video0", "--get-ctrl", "gain_automatic,gain")
    assert "gain_automatic: 0" in got and "gain: 42" in got, got


def _saved_camera(state: Path) -> dict:
    try:
        return json.loads((state / "settings.json").read_text()).get("camera", {})
    except (OSError, ValueError):
        return {}


def test_gain_is_set_live_from_the_web_page_and_kept_over_a_restart(tmp_path: Path) -> None:
    """POST /api/camera: the capture thread sets the camera's gain between frames; a control the camera lacks
    (vivid has no exposure) and a value out of its range are refused with the camera's reason."""
    import urllib.error
    import urllib.request

    from ranged_test import free_port, start_ranged

    port = free_port()
    token = tmp_path / "token"
    token.write_text("vivid-commissioning-token-0123\n")
    token.chmod(0o600)
    cfg = counting_config(tmp_path, "v4l2:/dev/video0?gain=42", extra=f"""[state]
path = "{tmp_path / 'state'}"
[outputs.http]
listen = "127.0.0.1:{port}"
write_enable = true
token_file = "{token}"
""")

    def post(body: dict) -> tuple[int, dict]:
        req = urllib.request.Request(f"http://127.0.0.1:{port}/api/camera", data=json.dumps(body).encode(),
                                     method="POST", headers={"Authorization": "Bearer vivid-commissioning-token-0123",
                                                             "Content-Type": "application/json"})
        try:
            with urllib.request.urlopen(req, timeout=20) as r:
                return r.status, json.loads(r.read())
        except urllib.error.HTTPError as e:
            return e.code, json.loads(e.read())

    def serving() -> bool:
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/api/record", timeout=5) as r:
                return r.status == 200
        except OSError:
            return False

    for restart in (False, True):
        err = tmp_path / f"stderr-{restart}"
        proc = start_ranged(["-c", str(cfg)], err)
        try:
            wait_for(serving, 120, "the page serving records", proc)
            if restart:
                # The override from before the restart is set on the camera at start, over the URI's 42.
                assert "gain: 77" in v4l2_ctl("-d", "/dev/video0", "--get-ctrl", "gain")
                continue
            assert post({"gain": 77}) == (200, {"ok": True, "gain": 77}), post({"gain": 77})
            assert "gain: 77" in v4l2_ctl("-d", "/dev/video0", "--get-ctrl", "gain")
            code, reply = post({"exposure_us": 8000})
            assert code == 409 and "the camera has no exposure_auto control" in reply["error"], reply
            code, reply = post({"gain": 999})
            assert code == 409 and "gain 999 is outside the camera's range 0 to 255" in reply["error"], reply
            wait_for(lambda: _saved_camera(tmp_path / "state").get("gain") == 77, 60, "the gain kept as an override",
                     proc)
        finally:
            proc.terminate()
            assert proc.wait(timeout=60) == 0
    assert "camera: exposure and gain override (http (127.0.0.1" in (tmp_path / "stderr-True").read_text()


@pytest.mark.parametrize(("query", "message"), [
    ("format=MJPG", "format MJPG is not offered; the camera has YUYV"),
    ("width=641&height=480", "size 641x480 is not offered in YUYV"),
    ("exposure_us=1000", "the camera has no exposure_auto control"),
    ("gain=999", "gain 999 is outside the camera's range 0 to 255"),
    ("widht=640", "unknown option \"widht\""),
])
def test_what_the_camera_cannot_do_is_refused_at_start(tmp_path: Path, query: str, message: str) -> None:
    cfg = counting_config(tmp_path, f"v4l2:/dev/video0?{query}")
    r = run_ranged(["-c", str(cfg), "--frames", "3"])
    assert r.returncode == 2, r.stderr
    assert message in r.stderr, r.stderr


def test_a_node_that_is_not_a_camera_is_refused(tmp_path: Path) -> None:
    cfg = counting_config(tmp_path, "v4l2:/dev/null")
    r = run_ranged(["-c", str(cfg)])
    assert r.returncode == 2
    assert "/dev/null: not a V4L2 device" in r.stderr


def fault_bits_by_code() -> dict[str, int]:
    table = json.loads(run_ranged(["--print-fault-table"]).stdout)
    return {f["code"]: 1 << f["bit"] for f in table}


def test_unplugged_camera_raises_camera_lost_and_comes_back(tmp_path: Path) -> None:
    bits = fault_bits_by_code()
    out = tmp_path / "r.jsonl"
    cfg = counting_config(tmp_path, "v4l2:/dev/video0?fps=25",
                          '[faults]\nstale_ms = 300\n[outputs.modbus]\ntcp = "127.0.0.1:15020"\n')
    log = (tmp_path / "stderr.log").open("w+")
    p = subprocess.Popen([str(RANGED), "-c", str(cfg), "--jsonl", str(out)], stderr=log, text=True)
    client = ModbusTcpClient("127.0.0.1", port=15020, timeout=2)
    seen: list[int] = []

    def fault_register() -> int:
        rr = client.read_input_registers(7, count=1)
        assert not rr.isError(), rr
        seen.append(rr.registers[0])
        return rr.registers[0]

    try:
        # (read_jsonl_so_far: the daemon is writing the file; a line not yet complete is left out.)
        wait_for(lambda: len(read_jsonl_so_far(out)) > 20, 20, "frames before the unplug")
        assert client.connect()
        assert fault_register() == 0
        # vivid stays unplugged until its last file handle closes: hold one for 2 s, as a cable out for 2 s.
        holder = os.open("/dev/video0", os.O_RDWR)
        v4l2_ctl("-d", "/dev/video0", "-c", "disconnect=1")
        # The PLC sees camera_lost (and stale_frames) in the fault register while the camera is out.
        wait_for(lambda: fault_register() & bits["camera_lost"], 10, "fault camera_lost on Modbus")
        time.sleep(2.0)
        assert fault_register() & bits["camera_lost"] and seen[-1] & bits["stale_frames"]
        assert "camera back" not in Path(log.name).read_text()
        os.close(holder)
        wait_for(lambda: "camera back" in Path(log.name).read_text(), 15, "the camera to be re-opened")
        n = len(read_jsonl_so_far(out))
        wait_for(lambda: len(read_jsonl_so_far(out)) > n + 20, 10, "frames after the re-open")
        wait_for(lambda: fault_register() == 0, 5, "the fault register to clear")
    finally:
        client.close()
        p.send_signal(signal.SIGTERM)
        rc = p.wait(10)
    text = Path(log.name).read_text()
    assert rc == 0, text
    assert "fault raised: camera_lost" in text and "fault cleared: camera_lost" in text, text
    assert read_jsonl(out)[-1]["faults"] == []


def test_a_camera_plugged_in_after_the_start_is_waited_for(tmp_path: Path) -> None:
    """A USB camera that enumerates after the daemon starts (vivid unplugged at the start, plugged in later): the
    daemon runs with camera_lost, every output off, and takes frames once the camera is there. It exited 2."""
    bits = fault_bits_by_code()
    out = tmp_path / "r.jsonl"
    cfg = counting_config(tmp_path, "v4l2:/dev/video1?fps=25",
                          '[faults]\nstale_ms = 300\n[outputs.modbus]\ntcp = "127.0.0.1:15021"\n')
    holder: int | None = os.open("/dev/video1", os.O_RDWR)
    v4l2_ctl("-d", "/dev/video1", "-c", "disconnect=1")  # gone until the holder closes
    log = (tmp_path / "stderr.log").open("w+")
    p = subprocess.Popen([str(RANGED), "-c", str(cfg), "--jsonl", str(out)], stderr=log, text=True)
    client = ModbusTcpClient("127.0.0.1", port=15021, timeout=2)

    def fault_register() -> int:
        if not client.connected and not client.connect():
            return -1
        rr = client.read_input_registers(7, count=1)
        return -1 if rr.isError() else rr.registers[0]

    try:
        wait_for(lambda: "not there at start" in Path(log.name).read_text(), 30, "the start-up message")
        wait_for(lambda: fault_register() > 0 and fault_register() & bits["camera_lost"], 30,
                 "fault camera_lost on Modbus")
        assert p.poll() is None and not read_jsonl_so_far(out)
        os.close(holder)
        holder = None
        wait_for(lambda: "camera back" in Path(log.name).read_text(), 30, "the camera to be opened")
        wait_for(lambda: len(read_jsonl_so_far(out)) > 20, 20, "frames from the camera")
        wait_for(lambda: fault_register() == 0, 10, "the fault register to clear")
    finally:
        if holder is not None:
            os.close(holder)
        client.close()
        p.send_signal(signal.SIGTERM)
        rc = p.wait(10)
    assert rc == 0, Path(log.name).read_text()


def test_a_stable_by_path_name_opens_the_same_camera(tmp_path: Path) -> None:
    # udev names each node by where it is plugged (by-path) and, for USB cameras, by serial (by-id):
    # the names a config should use, since /dev/videoN numbers follow probe order.
    links = sorted(Path("/dev/v4l/by-path").glob("platform-vivid*-video-index0"))
    if not links:
        pytest.skip("udev made no /dev/v4l/by-path link for vivid")
    cfg = counting_config(tmp_path, f"v4l2:{links[0]}")
    r = run_ranged(["-c", str(cfg), "--frames", "5"])
    assert r.returncode == 0, r.stderr
    assert f"v4l2:{links[0]} (640x480 YUYV" in r.stderr
