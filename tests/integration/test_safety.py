"""Zones, GPIO outputs and fail-safe behaviour, on the simulated GPIO chip (these machines have no GPIO chip;
the libgpiod backend is tested against a kernel gpio-sim chip in the VM rig, where it can run)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import cv2
import pytest
from pymodbus.client import ModbusTcpClient

from conftest import mono_config, read_truth
from ranged_test import (
    RANGED,
    free_port,
    press_sim_input,
    read_jsonl,
    read_jsonl_so_far,
    run_ranged,
    start_ranged,
    wait_for,
    wait_for_frame,
    wait_for_record,
    wait_for_text,
    write_config,
)

GPIO = """
[[zone]]
name = "warn"
kind = "warn"
distance_m = 1.5
hysteresis_m = 0.1
gpio_line = 17

[outputs.gpio]
chip = "sim:{log}"
fault_line = 22
heartbeat_line = 27
"""


def gpio_events(log: Path) -> list[dict]:
    return [json.loads(x) for x in log.read_text().splitlines()]


def level_by_frame(events: list[dict], line: int, frames: int) -> list[bool]:
    """The output's state after each frame, from the simulated chip's change log."""
    state, out, i = False, [], 0
    ev = [e for e in events if e["line"] == line]
    for f in range(frames):
        while i < len(ev) and ev[i]["frame"] <= f and ev[i]["why"] != "release":
            state = ev[i]["energized"]
            i += 1
        out.append(state)
    return out


def stop_config(tmp: Path, rec: dict, log: Path, extra: str = "") -> Path:
    cfg = mono_config(tmp, rec["source"], rec["calibration"], extra=GPIO.format(log=log) + extra)
    text = cfg.read_text().replace('distance_m = 0.80\n', 'distance_m = 0.80\nhysteresis_m = 0.1\ngpio_line = 18\n')
    cfg.write_text(text)
    return cfg


def test_approach_warn_stop_retreat_with_hysteresis(recordings, tmp_path: Path) -> None:
    rec = recordings("approach")
    log = tmp_path / "gpio.jsonl"
    out = tmp_path / "o.jsonl"
    r = run_ranged(["-c", str(stop_config(tmp_path, rec, log)), "--fast", "--jsonl", str(out)])
    assert r.returncode == 0, r.stderr
    records = read_jsonl(out)
    events = gpio_events(log)
    n = len(records)
    for line, zone in ((18, "stop"), (17, "warn")):
        levels = level_by_frame(events, line, n)
        for rec_, lv in zip(records, levels, strict=True):
            z = next(x for x in rec_["zones"] if x["name"] == zone)
            assert lv == (z["output"] == "on"), (zone, rec_["frame"])
    truth = read_truth(rec)
    stop = level_by_frame(events, 18, n)
    for t, on in zip(truth, stop, strict=True):
        d = t["objects"][0]["distance_m"]
        if d < 0.75:
            assert not on, t["frame"]
        if d > 0.95:  # beyond distance_m + hysteresis_m with the filter's lag
            assert on, t["frame"]
    # Release happens only beyond 0.9 m on the way out (hysteresis), not at 0.8 m.
    release = next(i for i in range(1, n) if stop[i] and not stop[i - 1] and i > 150)
    assert truth[release]["objects"][0]["distance_m"] > 0.9
    # Heartbeat toggles once per frame; every output is de-energized at the end.
    beats = [e for e in events if e["line"] == 27 and e["why"] == "set"]
    assert len(beats) == n
    assert all(not e["energized"] for e in events if e["why"] == "release")


def test_flicker_at_the_threshold_does_not_chatter(tmp_path: Path) -> None:
    from rangecfg import synth

    sc = synth.load_scene("distances")
    sc.frames = 90
    kfs = []
    for i in range(90):  # 0.78 m and 0.82 m on alternate frames, around the 0.80 m threshold
        z = 0.78 if i % 2 else 0.82
        kfs += [(i / 30 - 0.004, 0.0, 0.0, z), (i / 30 + 0.004, 0.0, 0.0, z)]
    sc.objects[0].keyframes = kfs
    rec = synth.render_scene(sc, tmp_path / "flicker")
    log = tmp_path / "gpio.jsonl"
    assert run_ranged(["-c", str(stop_config(tmp_path, rec, log)), "--fast"]).returncode == 0
    changes = [e for e in gpio_events(log) if e["line"] == 18 and e["why"] == "set"]
    assert len(changes) <= 3, changes  # on at the first good frame, then at most one alarm and nothing more


def test_camera_stall_de_energizes_and_recovers(recordings, tmp_path: Path) -> None:
    rec = recordings("approach", frames=60)
    fifo = tmp_path / "camera.mjpeg"
    os.mkfifo(fifo)

    def writer() -> None:
        cap = cv2.VideoCapture(rec["source"][5:])
        with open(fifo, "wb") as f:
            for i in range(60):
                ok, img = cap.read()
                f.write(cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 95])[1].tobytes())
                f.flush()
                time.sleep(1 / 30)
                if i == 29:
                    time.sleep(1.5)  # the camera stalls for 1.5 s

    t = threading.Thread(target=writer)
    t.start()
    log = tmp_path / "gpio.jsonl"
    cfg = write_config(tmp_path / "c.toml", f'[camera]\nsource = "file:{fifo}"\n'
                                            f'[outputs.gpio]\nchip = "sim:{log}"\nfault_line = 22\n')
    r = run_ranged(["-c", str(cfg)], timeout=60)
    t.join()
    assert r.returncode == 0, r.stderr
    assert "fault stale_frames" in r.stderr
    fault = [e for e in gpio_events(log) if e["line"] == 22 and e["why"] == "set"]
    states = [e["energized"] for e in fault]
    assert states[:3] == [True, False, True], fault  # well, stalled (off), recovered (on)
    assert 450 < fault[1]["since_arrival_ms"] < 1500  # off after stale_ms (500 ms) without a frame


def test_sigterm_de_energizes_and_sigkill_stops_the_heartbeat(recordings, tmp_path: Path) -> None:
    rec = recordings("approach", frames=240)
    for sig in (signal.SIGTERM, signal.SIGKILL):
        log = tmp_path / f"gpio-{sig.name}.jsonl"
        proc = subprocess.Popen([str(RANGED), "-c", str(stop_config(tmp_path, rec, log))],
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        # Two seconds into the recording by its own clock: the outputs are driven, the heartbeat toggles.
        wait_for_record(log, lambda e: e["line"] == 27 and e["frame"] >= 60, "the heartbeat at frame 60",
                        proc=proc)
        proc.send_signal(sig)
        rc = proc.wait(timeout=20)
        t_stop = time.monotonic_ns()
        events = gpio_events(log)
        time.sleep(0.5)
        assert gpio_events(log) == events  # nothing changes any more
        if sig == signal.SIGTERM:
            assert rc == 0
            assert "outputs de-energized" in proc.stderr.read()
            tail = [e for e in events if e["why"] == "release"]
            assert {e["line"] for e in tail} >= {17, 18, 22} and not any(e["energized"] for e in tail)
        else:
            assert rc == -signal.SIGKILL
            # After a kill the lines are where they were (libgpiod promises nothing more): the heartbeat
            # stopped toggling, which is what the external watchdog relay watches.
            assert not any(e["why"] == "release" for e in events)
            assert max(e["t_ns"] for e in events if e["line"] == 27) < t_stop


def test_sighup_applies_a_valid_config_and_refuses_a_bad_one(recordings, tmp_path: Path) -> None:
    rec = recordings("approach", frames=240)
    log = tmp_path / "gpio.jsonl"
    out = tmp_path / "o.jsonl"
    cfg = stop_config(tmp_path, rec, log)
    err_path = tmp_path / "stderr.txt"  # to wait for the daemon's answer to each SIGHUP
    proc = start_ranged(["-c", str(cfg), "--jsonl", str(out)], err_path)
    good = cfg.read_text()
    try:
        wait_for_frame(out, 30, proc=proc)  # in the frame loop, which answers SIGHUP
        cfg.write_text(good.replace("distance_m = 0.80", "distanse_m = 0.80"))
        proc.send_signal(signal.SIGHUP)
        wait_for_text(err_path, "SIGHUP: the new config is refused", proc=proc)
        # The running config stays in force: frames go on (30 more, a second at the recorded rate).
        last = read_jsonl_so_far(out)[-1]["frame"]
        wait_for_frame(out, last + 30, proc=proc)
        assert proc.poll() is None
        cfg.write_text(good.replace("distance_m = 0.80", "distance_m = 1.25"))
        proc.send_signal(signal.SIGHUP)
        wait_for_text(err_path, "is valid; restarting with it", proc=proc)
    finally:
        proc.terminate()
        proc.wait(timeout=20)
    err = err_path.read_text()
    assert "SIGHUP: the new config is refused; the running one stays in force" in err
    assert "zone.stop.distanse_m: unknown key" in err
    assert "is valid; restarting with it" in err


def test_sighup_refuses_what_is_no_config_while_the_frames_go_on(recordings, tmp_path: Path) -> None:
    """A FIFO (no writer), a link to /dev/zero and a 10 MB file as the new config: each is refused at once
    (before: a 4 s or endless freeze of the frame loop, std::bad_alloc and exit 1, a 790 ms freeze), the check
    runs beside the frame loop, and the run goes on to its end."""
    rec = recordings("approach", frames=240)
    out = tmp_path / "o.jsonl"
    cfg = mono_config(tmp_path, rec["source"], rec["calibration"])
    good = cfg.read_text()
    err_path = tmp_path / "stderr.txt"
    proc = start_ranged(["-c", str(cfg), "--jsonl", str(out)], err_path)
    bad = [("a FIFO", lambda: os.mkfifo(cfg)), ("a character device", lambda: cfg.symlink_to("/dev/zero")),
           ("10000000 bytes", lambda: cfg.write_text("#" * 9_999_999 + "\n"))]
    try:
        wait_for_frame(out, 10, proc=proc)
        for n, (why, make) in enumerate(bad, start=1):
            cfg.unlink()
            make()
            proc.send_signal(signal.SIGHUP)
            wait_for_text(err_path, "SIGHUP: the new config is refused", proc=proc, count=n)
            wait_for_text(err_path, why, proc=proc)
        cfg.unlink()
        cfg.write_text(good)
        assert proc.wait(timeout=60) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
    frames = [r["frame"] for r in read_jsonl(out)]
    assert frames == list(range(240)), "every frame processed, none lost to the reloads"


def test_a_valid_reload_keeps_the_energized_outputs(recordings, tmp_path: Path) -> None:
    """A reload to a config that drives the same lines leaves them as they are (before: every output dropped
    for about 0.8 s while everything restarted); the new session's frames take them over."""
    rec = recordings("approach", frames=240)
    log = tmp_path / "gpio.jsonl"
    out = tmp_path / "o.jsonl"
    cfg = stop_config(tmp_path, rec, log)
    err_path = tmp_path / "stderr.txt"
    proc = start_ranged(["-c", str(cfg), "--jsonl", str(out)], err_path)
    try:
        wait_for_frame(out, 20, proc=proc)  # far away: the fault output and both zones energized
        t_hup = time.monotonic_ns()
        cfg.write_text(cfg.read_text().replace("distance_m = 1.5", "distance_m = 1.4"))
        proc.send_signal(signal.SIGHUP)
        wait_for_text(err_path, "kept as they were across the reload", proc=proc)
        wait_for_frame(out, 10, proc=proc)  # the new session's records (its JSON-lines file starts anew)
    finally:
        proc.terminate()
        proc.wait(timeout=20)
    events = gpio_events(log)
    assert events[0]["why"] == "request" and events[0]["t_ns"] < t_hup, "the lines were not requested anew"
    assert sum(e["why"] == "request" for e in events) == len({e["line"] for e in events if e["why"] == "request"})
    fault = [e for e in events if e["line"] == 22 and e["why"] != "release"]
    first_on = next(i for i, e in enumerate(fault) if e["energized"])
    assert fault[first_on]["t_ns"] < t_hup
    assert all(e["energized"] for e in fault[first_on:]), "the fault output stayed energized across the reload"


def test_latched_zone_needs_the_reset_input(recordings, tmp_path: Path) -> None:
    rec = recordings("approach")
    log = tmp_path / "gpio.jsonl"
    cfg = stop_config(tmp_path, rec, log, extra="reset_line = 5\ndebounce_ms = 30\n")
    cfg.write_text(cfg.read_text().replace("gpio_line = 18\n", "gpio_line = 18\nlatch = true\n"))
    out = tmp_path / "o.jsonl"
    err_path = tmp_path / "stderr.txt"
    proc = start_ranged(["-c", str(cfg), "--jsonl", str(out)], err_path)

    def stop_zone(r: dict) -> dict:
        return next(z for z in r["zones"] if z["name"] == "stop")

    latched = 300  # 10 s in: past the retreat, the object left the zone some 2 s before
    try:
        # Frame 300's record is written before the press, which therefore cannot reach it.
        wait_for_frame(out, latched, proc=proc)
        press_sim_input(log, 5, err_path, "GPIO reset input: latched zones released", proc)  # the reset button
        # The release takes effect at a frame boundary: the first record after it.
        wait_for_record(out, lambda r: r["frame"] > latched and not stop_zone(r)["alarm"],
                        "a record with the stop zone released", proc=proc)
    finally:
        proc.terminate()
        proc.wait(timeout=20)
    assert "GPIO reset input: latched zones released" in err_path.read_text()
    records = read_jsonl(out)
    stop = [stop_zone(r) for r in records]
    assert stop[latched]["alarm"]  # latched long after the object left the zone
    assert not stop[-1]["alarm"]  # released by the input


def test_gpio_errors_are_clear_at_start(recordings, tmp_path: Path) -> None:
    rec = recordings("approach", frames=10)
    cfg = stop_config(tmp_path, rec, tmp_path / "x.jsonl")
    cfg.write_text(cfg.read_text().replace(f'chip = "sim:{tmp_path / "x.jsonl"}"', 'chip = "gpiochip-none"'))
    r = run_ranged(["-c", str(cfg), "--fast"])
    assert r.returncode == 2 and 'GPIO chip "gpiochip-none": cannot open' in r.stderr
    cfg.write_text(cfg.read_text().replace("fault_line = 22", "fault_line = 18"))
    r = run_ranged(["--check-config", "-c", str(cfg)])
    assert r.returncode == 2 and "gpio line 18 is already used by zone.stop.gpio_line" in r.stdout


def test_processing_over_budget_is_a_fault(tmp_path: Path) -> None:
    # A budget no frame can meet (1 ms with motion counting on a 1280x720 frame, which takes a few ms
    # here): from the fourth frame on, processing_overrun is raised and every output is off. With a
    # budget every frame meets, the same recording gives no such fault.
    big = tmp_path / "big"
    subprocess.run([sys.executable, "-m", "rangecfg.cli", "synth", "approach", "--frames", "30", "--size",
                    "1280x720", "-o", str(big)], check=True, capture_output=True)
    for budget_ms, expect in ((1, True), (60000, False)):
        log = tmp_path / f"gpio-{budget_ms}.jsonl"
        out = tmp_path / f"o-{budget_ms}.jsonl"
        rec = {"source": f"file:{big / 'video.mkv'}", "calibration": str(big / "calib.yaml")}
        cfg = stop_config(tmp_path, rec, log, f"[motion]\nenabled = true\n[faults]\noverrun_ms = {budget_ms}\n")
        r = run_ranged(["-c", str(cfg), "--fast", "--jsonl", str(out)])
        assert r.returncode == 0, r.stderr
        recs = read_jsonl(out)
        over = ["processing_overrun" in x["faults"] for x in recs]
        if expect:
            assert over[:3] == [False] * 3 and all(over[3:]), over
            assert all(z["output"] == "off" for x in recs[3:] for z in x["zones"])
            assert "fault raised: processing_overrun" in r.stderr
            assert not any(level_by_frame(gpio_events(log), 22, len(recs))[3:]), "the fault output drops out"
        else:
            assert not any(over)


@pytest.mark.parametrize("kind", ["v4l2", "libcamera"])
def test_a_camera_not_there_at_start_is_a_fault_not_an_exit(tmp_path: Path, kind: str) -> None:
    """A USB camera that enumerates after the daemon starts (or a CSI camera libcamera does not see): before,
    the daemon exited 2 (and systemd soon stopped restarting it). Now it runs with camera_lost raised and every
    output off, re-opening with backoff (the VM test plugs the camera in later and sees frames)."""
    bit = {f["code"]: f["bit"] for f in json.loads(run_ranged(["--print-fault-table"]).stdout)}["camera_lost"]
    port = free_port()
    log = tmp_path / "gpio.jsonl"
    source = f"v4l2:{tmp_path / 'video-not-yet'}" if kind == "v4l2" else "libcamera:7"  # this machine has none
    cfg = write_config(tmp_path / "c.toml", f'[camera]\nsource = "{source}"\nfocal_px = 600\n'
                                            f'[outputs.gpio]\nchip = "sim:{log}"\nfault_line = 22\n'
                                            f'[outputs.modbus]\ntcp = "127.0.0.1:{port}"\n')
    if "this build has no libcamera" in run_ranged(["--check-config", "-c", str(cfg)]).stdout:
        pytest.skip("this build has no libcamera (libcamera-dev was not found at build time)")
    stderr = tmp_path / "stderr.txt"
    proc = start_ranged(["-c", str(cfg)], stderr)
    try:
        client = ModbusTcpClient("127.0.0.1", port=port)

        def camera_lost() -> bool:
            if not client.connected and not client.connect():
                return False
            rr = client.read_input_registers(7, count=1, device_id=1)
            return not rr.isError() and bool(rr.registers[0] >> bit & 1)

        wait_for(camera_lost, 30, "the camera_lost fault bit over Modbus", proc=proc)
        client.close()
        wait_for_text(stderr, "re-open failed", proc=proc)  # it keeps trying
        assert proc.poll() is None
    finally:
        proc.send_signal(signal.SIGTERM)
        rc = proc.wait(timeout=30)
    assert rc == 0, stderr.read_text()
    assert "the camera is not there at start (fault camera_lost)" in stderr.read_text()
    fault = [e for e in gpio_events(log) if e["line"] == 22]
    assert fault and not any(e["energized"] for e in fault), fault  # never energized without a frame


def test_a_device_that_is_no_camera_is_still_refused_at_start(tmp_path: Path) -> None:
    """Only a camera that is not there is waited for: a node that is there and is no camera is a config error."""
    cfg = write_config(tmp_path / "c.toml", '[camera]\nsource = "v4l2:/dev/null"\nfocal_px = 600\n')
    r = run_ranged(["-c", str(cfg), "--frames", "3"], timeout=60)
    assert r.returncode == 2, r.stderr
    assert "/dev/null: not a V4L2 device" in r.stderr
