"""rangecfg monitor --plot (issue #25 item 1): the nearest distance against time, each zone's threshold as a
line labelled with its name, and each zone's alarm state below; the caption says where the thresholds came
from. Over Modbus they are the sensor's own (holding registers, overrides included), names from -c; over the
serial line from -c, and without it there are none."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np

from rangecfg import monitor

from conftest import mono_config
from ranged_test import RANGED, free_port, wait_for_frame

WARN = '[[zone]]\nname = "warn"\nkind = "warn"\ndistance_m = 1.5\n'


def rangecfg(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "rangecfg.cli", *args], capture_output=True, text=True, timeout=180,
                          check=False)


def line_fraction(img: np.ndarray, y: int, bgr: tuple[int, int, int]) -> float:
    """How much of the plot's width has colour bgr on row y (or the row either side: the line is 2 px)."""
    rows = img[y - 1:y + 2, monitor.PLOT_LEFT_PX:monitor.PLOT_RIGHT_PX]
    return float((rows == np.array(bgr, np.uint8)).all(axis=2).any(axis=0).mean())


def has_colour(img: np.ndarray, bgr: tuple[int, int, int]) -> bool:
    return bool((img == np.array(bgr, np.uint8)).all(axis=2).any())


def test_the_plot_draws_each_zones_threshold_and_alarm_state_over_modbus(recordings, tmp_path: Path) -> None:
    rec = recordings("approach", frames=300)  # 3.0 m to 0.5 m and back: both zones alarm and clear
    port = free_port()
    cfg = mono_config(tmp_path, rec["source"], rec["calibration"],
                      extra=WARN + f'[outputs.modbus]\ntcp = "127.0.0.1:{port}"\n')
    frames = tmp_path / "o.jsonl"
    d = subprocess.Popen([str(RANGED), "-c", str(cfg), "--loop", "--jsonl", str(frames)], stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL)
    try:
        wait_for_frame(frames, 1, proc=d)  # Modbus TCP listens once frames are processed
        # With the config: updates until the box has been nearer than both thresholds and beyond them again (a
        # loop of the recording is 10 s at 10 updates a second): the count, not the clock, ends it. Without: a few.
        for name, extra, count in (("with-config", ["-c", str(cfg)], 130), ("registers-only", [], 20)):
            plot = tmp_path / f"{name}.png"
            r = rangecfg("monitor", "--modbus", f"127.0.0.1:{port}", "--json", "--count", str(count), "--plot",
                         str(plot), *extra)
            assert r.returncode == 0, r.stderr
            records = [json.loads(x) for x in r.stdout.splitlines()]
            zones = records[-1]["zones"]
            # The thresholds the daemon applies, read from its holding registers, with or without the config.
            assert [z["threshold_m"] for z in zones] == [0.8, 1.5], zones
            assert [z.get("name") for z in zones] == (["stop", "warn"] if extra else [None, None])
            img = cv2.imread(str(plot))
            assert img is not None and img.shape[1] == monitor.PLOT_W_PX
            dmax = monitor.axis_max_m([x["nearest_m"] for x in records if x["nearest_m"] is not None], [0.8, 1.5])
            for k, threshold in enumerate((0.8, 1.5)):
                y = monitor.y_px(threshold, dmax)
                assert line_fraction(img, y, monitor.ZONE_BGR[k]) > 0.5, (name, k, y)
                # and nowhere else: a row off the line has none of its colour
                assert line_fraction(img, y + 12, monitor.ZONE_BGR[k]) < 0.05, (name, k)
            if extra:
                alarms = [z["alarm"] for x in records for z in x["zones"]]
                assert any(alarms) and not all(alarms)
                assert has_colour(img, monitor.ALARM_BGR) and has_colour(img, monitor.CLEAR_BGR)
            print(name, plot)
    finally:
        d.terminate()
        d.wait(timeout=20)


def test_over_the_serial_line_thresholds_come_from_the_config_or_are_said_to_be_absent(recordings, tmp_path: Path,
                                                                                      pty_pair) -> None:
    rec = recordings("approach", frames=300)
    cfg = mono_config(tmp_path, rec["source"], rec["calibration"],
                      extra=WARN + f'[outputs.serial]\ndevice = "{pty_pair.a}"\nformat = "ascii"\n')
    d = subprocess.Popen([str(RANGED), "-c", str(cfg), "--loop"], stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL)
    try:
        bare, named = tmp_path / "bare.png", tmp_path / "named.png"
        r = rangecfg("monitor", "--serial", str(pty_pair.b), "--json", "--count", "20", "--seconds", "120",
                     "--plot", str(bare))
        assert r.returncode == 0, r.stderr
        img = cv2.imread(str(bare))
        assert not any(has_colour(img, c) for c in monitor.ZONE_BGR)  # no thresholds: the line has none
        r = rangecfg("monitor", "--serial", str(pty_pair.b), "--json", "--count", "20", "--seconds", "120",
                     "-c", str(cfg), "--plot", str(named))
        assert r.returncode == 0, r.stderr
        records = [json.loads(x) for x in r.stdout.splitlines()]
        # Every zone of the config, the ASCII line's alarm bits naming those that alarm.
        assert [(z["name"], z["threshold_m"]) for z in records[-1]["zones"]] == [("stop", 0.8), ("warn", 1.5)]
        img = cv2.imread(str(named))
        dmax = monitor.axis_max_m([x["nearest_m"] for x in records if x["nearest_m"] is not None], [0.8, 1.5])
        assert line_fraction(img, monitor.y_px(0.8, dmax), monitor.ZONE_BGR[0]) > 0.5
        assert line_fraction(img, monitor.y_px(1.5, dmax), monitor.ZONE_BGR[1]) > 0.5
    finally:
        d.terminate()
        d.wait(timeout=20)


def test_the_caption_says_where_the_thresholds_came_from(tmp_path: Path) -> None:
    """The caption's words, which a pixel test cannot read: serial without a config has none, and says so."""
    serial = monitor.SerialSource.__new__(monitor.SerialSource)  # its kind only: no port is opened
    samples = [monitor.Sample(float(t), t, 0.9 - 0.1 * t, zones=[{"index": 0, "alarm": t > 0}]) for t in range(3)]
    assert "the serial line does not carry them" in monitor.threshold_caption(samples, serial, None)
    for smp in samples:
        smp.zones[0].update(name="stop", threshold_m=0.8)
    assert "from ranged.toml" in monitor.threshold_caption(samples, serial, str(tmp_path / "ranged.toml"))
    plot = tmp_path / "p.png"
    monitor.plot(samples, plot, monitor.threshold_caption(samples, serial, None))
    img = cv2.imread(str(plot))
    assert line_fraction(img, monitor.y_px(0.8, monitor.axis_max_m([0.9, 0.8, 0.7], [0.8])), monitor.ZONE_BGR[0]) > 0.5
