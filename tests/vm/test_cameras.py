"""`rangecfg cameras` (`ranged --list-cameras`) on the VM's kernel cameras: vivid's two V4L2 devices and vimc,
which libcamera drives. What it lists is checked against v4l2-ctl, and the URI it gives is opened."""

from __future__ import annotations

import json
import os
import subprocess
import time
from pathlib import Path

from conftest import need_module, write_config
from ranged_test import RANGED, ROOT, read_jsonl, run_ranged

RANGECFG = ROOT / ".venv" / "bin" / "rangecfg"


def cameras(*args: str) -> subprocess.CompletedProcess:
    t0 = time.monotonic()
    r = subprocess.run([str(RANGECFG), "cameras", *args], capture_output=True, text=True, timeout=400,
                       check=False, env={**os.environ, "RANGED": str(RANGED), "COLUMNS": "200"})
    print(f"rangecfg cameras {' '.join(args)}: {time.monotonic() - t0:.1f} s")  # emulation is slow: say how slow
    return r


def listing() -> dict:
    r = cameras("--json")
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def v4l2_ctl(*args: str) -> str:
    return subprocess.run(["v4l2-ctl", *args], capture_output=True, text=True, check=True).stdout


def opens(tmp: Path, uri: str) -> None:
    """The listed URI is one the daemon opens and streams from."""
    cfg = write_config(tmp / "ranged.toml", f'[camera]\nsource = "{uri}"\n[motion]\nenabled = true\n')
    out = tmp / "r.jsonl"
    r = run_ranged(["-c", str(cfg), "--frames", "5", "--jsonl", str(out)], timeout=180)
    assert r.returncode == 0, r.stderr
    assert read_jsonl(out), r.stderr


def test_lists_the_vivid_cameras_as_v4l2_ctl_sees_them(tmp_path: Path) -> None:
    need_module("vivid")
    vivid = [c for c in listing()["v4l2"] if c.get("driver") == "vivid"]
    assert [c["device"] for c in vivid] == ["/dev/video0", "/dev/video1"]
    for c in vivid:
        fourccs = [f["fourcc"] for f in c["formats"]]
        # v4l2-ctl --list-formats: "[0]: 'YUYV' (YUYV 4:2:2)" per format, in the driver's order.
        expected = [line.split("'")[1].strip() for line in v4l2_ctl("-d", c["device"], "--list-formats").splitlines()
                    if "]: '" in line]
        assert fourccs == expected
        yuyv = next(f for f in c["formats"] if f["fourcc"] == "YUYV")
        sizes = [f"{s['width']}x{s['height']}" for s in yuyv["sizes"]]
        listed = v4l2_ctl("-d", c["device"], "--list-framesizes=YUYV")
        assert all(s in listed for s in sizes) and "1280x720" in sizes
        assert all(s["fps"] for s in yuyv["sizes"])  # each size with its frame rates
        names = {k["name"] for k in c["controls"]}
        assert {"Brightness", "Gain"} <= names, names
        # The stable names are udev's links to this node, every one of them (by-id is for USB cameras; what
        # udev makes for a platform device such as vivid depends on the rules of the release).
        for kind in ("by-id", "by-path"):
            folder = Path("/dev/v4l") / kind
            links = sorted(str(p) for p in folder.iterdir() if p.resolve() == Path(c["device"])) \
                if folder.is_dir() else []
            assert c[kind.replace("-", "_")] == links, kind
    assert "?width=640&height=480&fps=" in vivid[0]["uri"]
    opens(tmp_path, vivid[0]["uri"])
    # The table for a person names each device and its URI.
    r = cameras()
    assert r.returncode == 0, r.stderr
    assert "/dev/video0" in r.stdout and "/dev/video1" in r.stdout and "uri:" in r.stdout, r.stdout
    assert "Traceback" not in r.stderr


def test_lists_the_vimc_camera_through_libcamera(tmp_path: Path) -> None:
    need_module("vimc")
    lc = listing()["libcamera"]
    assert lc["available"], lc
    assert len(lc["cameras"]) == 1, lc
    cam = lc["cameras"][0]
    assert "vimc" in cam["id"] and cam["formats"], cam
    assert any(f["pixel_format"] in ("RGB888", "BGR888", "YUYV") for f in cam["formats"])
    assert cam["uri"].startswith(f"libcamera:{cam['id']}?width=")
    opens(tmp_path, cam["uri"])
    # Listing again after a stream has run (and the camera was released) gives the same camera.
    t0 = time.monotonic()
    again = run_ranged(["--list-cameras", "--json"], timeout=300)
    print(f"ranged --list-cameras after streaming: {time.monotonic() - t0:.1f} s")
    assert again.returncode == 0, again.stderr
    assert json.loads(again.stdout)["libcamera"]["cameras"][0]["id"] == cam["id"]
    # The daemon's own table (for a board without the host tool) names the camera by its URI.
    table = run_ranged(["--list-cameras"], timeout=300)
    assert table.returncode == 0 and f"libcamera:{cam['id']}" in table.stdout, table.stdout + table.stderr
