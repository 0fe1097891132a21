"""The libgpiod backends against a real kernel GPIO chip: gpio-sim, set up through configfs.

Both builds are tested when present: build/ranged (libgpiod 1.6, bookworm's package) and
build-gpiod2/ranged (libgpiod 2.2, make gpio-v2). gpio-sim shows each line's level in sysfs
(sim_gpioN/value) and lets the test drive an input (sim_gpioN/pull), as a relay and a push button would.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from rangecfg.demo_object import object_toml

from conftest import SimChip, gpio_sim_chip, need_module, write_config
from ranged_test import ROOT, read_jsonl, read_jsonl_so_far, wait_for

BACKENDS = {"libgpiod1": ROOT / "build" / "ranged", "libgpiod2": ROOT / "build-gpiod2" / "ranged"}
DATA = ROOT / "build" / "vm" / "data"  # rendered on the host by make test-vm (rendering is slow under emulation)
ZONE, FAULT, HEARTBEAT, RESET = 0, 1, 2, 3


@pytest.fixture
def sim() -> SimChip:
    with gpio_sim_chip() as chip:
        yield chip


@pytest.fixture(params=sorted(BACKENDS))
def ranged(request) -> Path:
    binary = BACKENDS[request.param]
    if not binary.exists():
        pytest.skip(f"{binary} is not built (make gpio-v2 builds the libgpiod 2 daemon)")
    return binary


def recording(name: str) -> Path:
    d = DATA / name
    if not (d / "video.mkv").exists():
        pytest.skip(f"{d} is missing: run through make test-vm, which renders it")
    return d


def config(tmp: Path, source: str, calibration: str | None, chip: str, extra: str = "") -> Path:
    cal = f'calibration = "{calibration}"\n' if calibration else ""
    objects = object_toml() if calibration else ""
    zone = (f'[[zone]]\nname = "stop"\nkind = "stop"\ndistance_m = 0.80\nhysteresis_m = 0.05\ngpio_line = {ZONE}\n'
            if calibration else "")
    return write_config(tmp / "ranged.toml", f'[camera]\nsource = "{source}"\n{cal}{objects}{zone}'
                        f'[outputs.gpio]\nchip = "{chip}"\nfault_line = {FAULT}\nheartbeat_line = {HEARTBEAT}\n'
                        f'{extra}')


def transitions(levels: list[int]) -> list[int]:
    out: list[int] = []
    for v in levels:
        if not out or out[-1] != v:
            out.append(v)
    return out


def test_zone_and_fault_lines_follow_the_records(tmp_path: Path, sim: SimChip, ranged: Path) -> None:
    rec = recording("approach15")
    out = tmp_path / "r.jsonl"
    # stale_ms well above the default: under emulation on a loaded host one decoded frame can take longer than
    # 500 ms, and the outputs then rightly drop out for stale frames, which the records (one per frame) do not
    # show. Staleness has its own test (the camera pulled out); this one compares the lines with the records.
    cfg = config(tmp_path, f"file:{rec / 'video.mkv'}", str(rec / "calib.yaml"), sim.path,
                 "[faults]\nstale_ms = 10000\n")
    assert sim.value(ZONE) == 0 and sim.value(FAULT) == 0
    # --fast: the same records as at the recorded rate; each state still lasts many frames, so a 5 ms
    # poll of sysfs sees every change.
    p = subprocess.Popen([str(ranged), "-c", str(cfg), "--fast", "--jsonl", str(out)], stderr=subprocess.PIPE,
                         text=True)
    zone, beat = [], []
    while p.poll() is None:
        zone.append(sim.value(ZONE))
        beat.append(sim.value(HEARTBEAT))
        time.sleep(0.005)
    err = p.stderr.read()
    assert p.returncode == 0, err
    recs = read_jsonl(out)
    expected = transitions([0] + [1 if r["zones"][0]["output"] == "on" else 0 for r in recs] + [0])
    # The object approaches into the stop zone and recedes: the relay drops out and comes back.
    assert expected == [0, 1, 0, 1, 0], expected
    assert transitions([0, *zone, 0]) == expected
    assert len(transitions(beat)) > 10, "the heartbeat line toggles with the frames"
    # Exit: every output de-energized.
    assert sim.value(ZONE) == 0 and sim.value(FAULT) == 0


def test_a_line_held_by_another_process_is_a_clear_error(tmp_path: Path, sim: SimChip, ranged: Path) -> None:
    rec = recording("approach15")
    cfg = config(tmp_path, f"file:{rec / 'video.mkv'}", str(rec / "calib.yaml"), sim.path)
    holder = subprocess.Popen(["gpioset", "--mode=signal", sim.chip, f"{ZONE}=1"])
    try:
        wait_for(lambda: sim.value(ZONE) == 1, 10, "gpioset to hold the line")
        r = subprocess.run([str(ranged), "-c", str(cfg), "--fast"], capture_output=True, text=True, timeout=60)
    finally:
        holder.send_signal(signal.SIGINT)
        holder.wait(10)
    assert r.returncode == 2, r.stderr
    assert f'line {ZONE} is held by "gpioset"' in r.stderr, r.stderr


def test_camera_unplugged_drops_the_fault_relay(tmp_path: Path, sim: SimChip, ranged: Path) -> None:
    # A real camera and a real chip: healthy frames energize the fault output; the camera pulled out
    # de-energizes it until frames return.
    need_module("vivid")
    # vivid's bars must move, or the daemon sees a frozen image (a fault of its own).
    subprocess.run(["v4l2-ctl", "-d", "/dev/video1", "-c", "horizontal_movement=4"], check=True)
    cfg = config(tmp_path, "v4l2:/dev/video1?fps=25", None, sim.path,
                 "[motion]\nenabled = true\n[faults]\nstale_ms = 300\n")
    p = subprocess.Popen([str(ranged), "-c", str(cfg)], stderr=subprocess.DEVNULL)
    try:
        wait_for(lambda: sim.value(FAULT) == 1, 30, "the fault output to energize")
        holder = os.open("/dev/video1", os.O_RDWR)
        subprocess.run(["v4l2-ctl", "-d", "/dev/video1", "-c", "disconnect=1"], check=True)
        wait_for(lambda: sim.value(FAULT) == 0, 5, "the fault output to drop out")
        os.close(holder)
        wait_for(lambda: sim.value(FAULT) == 1, 20, "the fault output to energize again")
    finally:
        p.send_signal(signal.SIGTERM)
        assert p.wait(10) == 0
    assert sim.value(FAULT) == 0


def test_reset_input_releases_a_latched_zone(tmp_path: Path, sim: SimChip, ranged: Path) -> None:
    rec = recording("approach15")
    out = tmp_path / "r.jsonl"
    cfg = config(tmp_path, f"file:{rec / 'video.mkv'}", str(rec / "calib.yaml"), sim.path,
                 f"reset_line = {RESET}\ndebounce_ms = 20\n")
    cfg.write_text(cfg.read_text().replace("gpio_line = 0\n", "gpio_line = 0\nlatch = true\n"))
    sim.pull(RESET, up=False)
    p = subprocess.Popen([str(ranged), "-c", str(cfg), "--jsonl", str(out)], stderr=subprocess.PIPE, text=True)
    try:
        # Wait until the zone has latched and the object has gone back out (records read while the daemon
        # writes them: read_jsonl_so_far leaves out a line not yet complete).
        wait_for(lambda: any(r["zones"][0]["alarm"] for r in read_jsonl_so_far(out)), 60, "the alarm")
        wait_for(lambda: (lambda rs: rs and rs[-1]["nearest_m"] and rs[-1]["nearest_m"] > 1.0)(read_jsonl_so_far(out)),
                 60, "the object to recede")
        assert read_jsonl_so_far(out)[-1]["zones"][0]["alarm"], "latched: still in alarm with the object gone"
        # The button, held until the latch is released: the daemon reads it once a frame and must see it
        # pressed for debounce_ms, which a fixed hold may not cover when emulated frames are slow.
        sim.pull(RESET, up=True)
        wait_for(lambda: not read_jsonl_so_far(out)[-1]["zones"][0]["alarm"], 10, "the reset to release the latch")
        sim.pull(RESET, up=False)
        wait_for(lambda: sim.value(ZONE) == 1, 5, "the zone output to energize")
    finally:
        p.send_signal(signal.SIGTERM)
        p.wait(10)
