"""One verdict on a config: `rangecfg config check`, `ranged --check-config` and an actual daemon start agree.

Each case is refused by all three (exit 2, the same FILE:LINE: key: message lines), or accepted by all three
with the same warnings (what start-up runs with as a fault, or a likely mistake), or accepted plainly.
"""

from __future__ import annotations

import subprocess
import sys
import threading
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import pytest

from conftest import mono_config
from ranged_test import RANGED, read_jsonl, write_config

ROS_INFO = """image_width: {w}
image_height: {h}
camera_name: narrow_stereo
camera_matrix:
  rows: 3
  cols: 3
  data: [{f}, 0.0, {cx}, 0.0, {f}, {cy}, 0.0, 0.0, 1.0]
distortion_model: {model}
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0.0, 0.0, 0.0, 0.0, 0.0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
projection_matrix:
  rows: 3
  cols: 4
  data: [{f}, 0.0, {cx}, 0.0, 0.0, {f}, {cy}, 0.0, 0.0, 0.0, 1.0, 0.0]
"""


def ros_info(p: Path, w: int = 640, h: int = 480, f: float = 600.0, model: str = "plumb_bob") -> str:
    p.write_text(ROS_INFO.format(w=w, h=h, f=f, cx=(w - 1) / 2, cy=(h - 1) / 2, model=model))
    return str(p)


def stereo_calibration(p: Path, focal_px: float = 600.0, baseline_m: float = 0.1) -> str:
    fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_WRITE)
    k = np.array([[focal_px, 0, 319.5], [0, focal_px, 239.5], [0, 0, 1]])
    fs.write("image_width", 640)
    fs.write("image_height", 480)
    for key, m in (("M1", k), ("D1", np.zeros((1, 5))), ("M2", k), ("D2", np.zeros((1, 5))), ("R", np.eye(3)),
                   ("T", np.array([[-baseline_m], [0], [0]])), ("R1", np.eye(3)), ("R2", np.eye(3)),
                   ("P1", np.hstack([k, np.zeros((3, 1))])),
                   ("P2", np.hstack([k, np.array([[-focal_px * baseline_m], [0], [0]])])), ("Q", np.eye(4))):
        fs.write(key, m)
    fs.release()
    return str(p)


def verdict(rc: int, lines: list[str]) -> str:
    if rc == 2:
        return "refused"
    return "warned" if any(": warning: " in x for x in lines) else "ok"


def problems(text: str, cfg: Path) -> list[str]:
    """The FILE:LINE: key: message lines about this config, in order."""
    return [x for x in text.splitlines() if x.startswith(f"{cfg}:") and not x.endswith(": ok")]


def start(cfg: Path) -> tuple[int, list[str]]:
    """Starts the daemon on a few frames. A camera that is not there is waited for: once the daemon says so it has
    started (with fault camera_lost) and is stopped."""
    p = subprocess.Popen([str(RANGED), "-c", str(cfg), "--fast", "--frames", "3"], stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, text=True)
    killer = threading.Timer(120, p.kill)  # only a failing test waits this long
    killer.start()
    lines: list[str] = []
    try:
        assert p.stderr is not None
        for line in p.stderr:
            lines.append(line.rstrip("\n"))
            if "waiting for it" in line:
                p.terminate()
                break
        rc = p.wait()
    finally:
        killer.cancel()
    assert rc != -9, "the daemon neither started nor refused within 120 s:\n" + "\n".join(lines)
    assert "Traceback" not in "\n".join(lines) and "terminate called" not in "\n".join(lines)
    return (2 if rc == 2 else 0), problems("\n".join(lines), cfg)


def good(tmp: Path, rec: dict) -> Path:
    return mono_config(tmp, rec["source"], rec["calibration"])


def zones(tmp: Path, rec: dict, warn_m: float) -> Path:
    return mono_config(tmp, rec["source"], rec["calibration"],
                       f'[[zone]]\nname = "warn"\nkind = "warn"\ndistance_m = {warn_m}\n')


def stereo_zone(tmp: Path, rec: dict, distance_m: float) -> Path:
    cal = stereo_calibration(tmp / "stereo.yaml")  # f*B = 60 px m; 96 disparities: nothing nearer than 0.625 m
    return write_config(tmp / "ranged.toml", f"""[stereo]
source = "sbs:{rec['source']}"
calibration = "{cal}"
num_disparities = 96

[[zone]]
name = "stop"
kind = "stop"
source = "stereo"
distance_m = {distance_m}
""")


def config_init(tmp: Path, rec: dict) -> Path:
    cfg = tmp / "ranged.toml"
    subprocess.run([sys.executable, "-m", "rangecfg.cli", "config", "init", "--use", "mono", "--camera",
                    "v4l2:/dev/video9", "-o", str(cfg)], check=True, capture_output=True)
    cfg.write_text(cfg.read_text().replace('"/var/lib/ranged"', f'"{tmp / "state"}"'))
    return cfg


def with_gpio(tmp: Path, rec: dict) -> Path:
    return mono_config(tmp, rec["source"], rec["calibration"], '[outputs.gpio]\nchip = "gpiochip9"\nfault_line = 4\n')


# name: (how the config is made from a recording, the one verdict expected)
CASES: dict[str, tuple[Callable[[Path, dict], Path], str]] = {
    "a good config": (good, "ok"),
    "a source with no scheme": (lambda t, r: mono_config(t, "/dev/video0", r["calibration"]), "refused"),
    "a misspelt URI option": (lambda t, r: mono_config(t, "v4l2:/dev/video0?widht=640", r["calibration"]), "refused"),
    "a URI option out of range": (lambda t, r: mono_config(t, "v4l2:/dev/video0?fps=0", r["calibration"]), "refused"),
    "a recording that is not there": (lambda t, r: mono_config(t, f"file:{t}/none.mkv", r["calibration"]), "refused"),
    "a camera not there now": (lambda t, r: mono_config(t, "v4l2:/dev/video9", r["calibration"]), "warned"),
    "a ROS camera_info calibration": (lambda t, r: mono_config(t, r["source"], ros_info(t / "ros.yaml")), "ok"),
    "a ROS fisheye calibration": (
        lambda t, r: mono_config(t, r["source"], ros_info(t / "ros.yaml", model="equidistant")), "refused"),
    "a calibration for another size than the URI asks": (
        lambda t, r: mono_config(t, "v4l2:/dev/video9?width=1280&height=720", ros_info(t / "ros.yaml")), "refused"),
    "a calibration not made yet": (lambda t, r: mono_config(t, r["source"], str(t / "calib" / "mono.yaml")),
                                   "warned"),
    "a calibration that is not one": (
        lambda t, r: mono_config(t, r["source"], str((t / "c.yaml").write_text("%YAML:1.0\n---\na: 1\n") and
                                                     t / "c.yaml")), "refused"),
    "a warn zone inside its stop zone": (lambda t, r: zones(t, r, 0.5), "warned"),
    "a warn zone beyond its stop zone": (lambda t, r: zones(t, r, 1.5), "ok"),
    "a stereo zone nearer than the minimum range": (lambda t, r: stereo_zone(t, r, 0.5), "refused"),
    "a ROS file as a stereo calibration": (
        lambda t, r: write_config(t / "ranged.toml", f'[stereo]\nsource = "sbs:{r["source"]}"\n'
                                                     f'calibration = "{ros_info(t / "ros.yaml")}"\n'), "refused"),
    "a GPIO chip that is not there": (with_gpio, "refused"),
    "a serial device that is not there": (
        lambda t, r: mono_config(t, r["source"], r["calibration"], '[outputs.serial]\ndevice = "/dev/ttyNONE9"\n'),
        "refused"),
    "what config init writes": (config_init, "warned"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_the_checkers_and_start_up_give_one_verdict(case: str, recordings, tmp_path: Path) -> None:
    make, expected = CASES[case]
    rec = recordings("approach", frames=10)
    cfg = make(tmp_path, rec)
    tool = subprocess.run([sys.executable, "-m", "rangecfg.cli", "config", "check", str(cfg)], capture_output=True,
                          text=True, check=False, timeout=60)
    check = subprocess.run([str(RANGED), "--check-config", "-c", str(cfg)], capture_output=True, text=True,
                           check=False, timeout=60)
    assert "Traceback" not in tool.stderr, tool.stderr
    rc, started = start(cfg)
    said = {"rangecfg config check": (tool.returncode, problems(tool.stdout, cfg)),
            "ranged --check-config": (check.returncode, problems(check.stdout, cfg)), "start-up": (rc, started)}
    seen = {name: (verdict(code, lines), lines) for name, (code, lines) in said.items()}
    assert {name: v for name, (v, _) in seen.items()} == dict.fromkeys(seen, expected), seen
    # The same lines, word for word, from all three.
    assert seen["rangecfg config check"][1] == seen["ranged --check-config"][1] == seen["start-up"][1], seen
    assert (expected == "ok") == (seen["start-up"][1] == [])


def test_a_ros_camera_info_calibration_ranges(recordings, tmp_path: Path) -> None:
    """A calibration from ROS's camera_calibration is read as it is: the daemon ranges with it as with its own."""
    rec = recordings("approach", frames=10)
    fs = cv2.FileStorage(rec["calibration"], cv2.FILE_STORAGE_READ)
    k = fs.getNode("camera_matrix").mat()
    size = int(fs.getNode("image_width").real()), int(fs.getNode("image_height").real())
    ros = ros_info(tmp_path / "ros.yaml", *size, f=float(k[0, 0]))
    runs = {}
    for name, cal in (("own", rec["calibration"]), ("ros", ros)):
        out = tmp_path / f"{name}.jsonl"
        cfg = mono_config(tmp_path, rec["source"], cal)
        r = subprocess.run([str(RANGED), "-c", str(cfg), "--fast", "--jsonl", str(out)], capture_output=True, text=True,
                           check=False, timeout=120)
        assert r.returncode == 0, r.stderr
        runs[name] = read_jsonl(out)
    assert all(not x["faults"] for x in runs["ros"]), runs["ros"][0]
    near = [(a["nearest_m"], b["nearest_m"]) for a, b in zip(runs["own"], runs["ros"], strict=True)]
    assert all(b is not None for _, b in near)
    # The same focal length; only the principal point and distortion may differ from the file's own.
    assert all(abs(a - b) / a < 0.02 for a, b in near if a is not None), near
