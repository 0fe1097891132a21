"""rangecfg as a technician uses it, run as a subprocess: config init/check/show/set, monitor, conventions."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
from pathlib import Path

import cv2
import pytest

from conftest import calibration_1280x720, mono_config
from ranged_test import RANGED, run_ranged, wait_for, wait_for_frame


def rangecfg(*args: str, env: dict | None = None, timeout: float = 120) -> subprocess.CompletedProcess:
    e = dict(os.environ)
    e.update(env or {})
    return subprocess.run([sys.executable, "-m", "rangecfg.cli", *args], capture_output=True, text=True,
                          timeout=timeout, env=e)


@pytest.mark.parametrize("use", ["mono", "stereo", "count"])
def test_config_init_writes_a_commented_config(tmp_path: Path, use: str) -> None:
    out = tmp_path / "ranged.toml"
    r = rangecfg("config", "init", "--use", use, "--camera", "v4l2:/dev/video4", "-o", str(out))
    assert r.returncode == 0, r.stderr
    text = out.read_text()
    assert "#" in text and "v4l2:/dev/video4" in text
    # Valid for both checkers. What it names and a board has later (the camera, calib/mono.yaml) are warnings
    # with the next step: start-up runs without them as a fault.
    r = rangecfg("config", "check", str(out))
    d = run_ranged(["--check-config", "-c", str(out)])
    assert r.returncode == d.returncode == 0, (r.stdout, d.stdout)
    assert r.stdout == d.stdout
    problems = [x for x in r.stdout.splitlines() if not x.endswith(": ok")]
    assert all(": warning: " in p for p in problems), r.stdout
    assert all("calibration file not made yet" in p and "rangecfg calibrate" in p or ": no such device now" in p
               for p in problems), r.stdout
    assert rangecfg("config", "init", "--use", use, "-o", str(out)).returncode == 2  # no overwrite


def test_config_set_keeps_comments_and_refuses_invalid(tmp_path: Path) -> None:
    cfg = tmp_path / "ranged.toml"
    rangecfg("config", "init", "--use", "mono", "-o", str(cfg))
    before = cfg.read_text()
    r = rangecfg("config", "set", str(cfg), "zone.stop.distance_m", "0.7")
    assert r.returncode == 0, r.stderr
    after = cfg.read_text()
    assert "distance_m = 0.7" in after
    assert after.count("#") == before.count("#")  # comments kept
    assert len(after.splitlines()) == len(before.splitlines())  # layout kept
    for key, value in (("object.red_box.size_m", "0.25"), ("camera.source", "v4l2:/dev/video2"),
                       ("outputs.modbus.tcp", '"0.0.0.0:1502"'), ("zone.warn.hysteresis_m", "0.1")):
        assert rangecfg("config", "set", str(cfg), key, value).returncode == 0, key
    text = cfg.read_text()
    assert 'source = "v4l2:/dev/video2"' in text and "size_m = 0.25" in text
    # A set that makes the config invalid changes nothing.
    snapshot = cfg.read_text()
    r = rangecfg("config", "set", str(cfg), "zone.stop.distance_m", "-1")
    assert r.returncode == 2 and "not changed" in r.stderr and "zone.stop.distance_m" in r.stdout
    r = rangecfg("config", "set", str(cfg), "zone.stop.distanse_m", "1")
    assert r.returncode == 2 and "unknown key" in r.stdout
    r = rangecfg("config", "set", str(cfg), "zone.nope.distance_m", "1")
    assert r.returncode == 2 and "no [[zone]] named 'nope'" in r.stderr
    assert cfg.read_text() == snapshot


def test_config_show_effective_applies_modbus_written_settings(tmp_path: Path) -> None:
    cfg = tmp_path / "ranged.toml"
    rangecfg("config", "init", "--use", "mono", "-o", str(cfg))
    state = tmp_path / "state"
    rangecfg("config", "set", str(cfg), "state.path", json.dumps(str(state)))
    state.mkdir()
    (state / "settings.json").write_text(json.dumps({"zones": [{"name": "stop", "distance_m": 1.2,
                                                                "hysteresis_m": 0.05}]}))
    r = rangecfg("config", "show", "--effective", str(cfg))
    assert r.returncode == 0, r.stderr
    assert "zone.stop.distance_m = 1.2 (override from modbus at unknown; the config has 0.8)" in r.stdout, r.stdout
    assert "distance_m = 1.2" in r.stdout
    plain = rangecfg("config", "show", str(cfg)).stdout
    assert "distance_m = 0.80" in plain


def test_environment_default_config(tmp_path: Path) -> None:
    cfg = tmp_path / "ranged.toml"
    rangecfg("config", "init", "--use", "count", "-o", str(cfg))
    r = rangecfg("config", "check", env={"RANGECFG_CONFIG": str(cfg)})
    assert r.returncode == 0 and r.stdout.strip().endswith(": ok")


def test_help_everywhere_and_no_tracebacks() -> None:
    for args in (["--help"], ["synth", "--help"], ["calibrate", "mono", "--help"], ["calibrate", "stereo", "--help"],
                 ["focal", "--help"], ["pattern", "--help"], ["config", "init", "--help"],
                 ["config", "check", "--help"],
                 ["config", "show", "--help"], ["config", "set", "--help"], ["monitor", "--help"],
                 ["registers", "--help"]):
        r = rangecfg(*args)
        assert r.returncode == 0 and "example:" in r.stdout, args
    for args in (["config", "check", "/nonexistent.toml"], ["monitor"], ["monitor", "--modbus", "bad:port:x"],
                 ["nonsense"], ["config", "set", "/nonexistent.toml", "a.b", "1"]):
        r = rangecfg(*args)
        assert r.returncode == 2, (args, r.returncode, r.stderr)
        assert "Traceback" not in r.stderr, args
    r = rangecfg("monitor", "--modbus", "127.0.0.1:1")  # nothing listens: a failure, not a usage error
    assert r.returncode == 1 and "cannot connect" in r.stderr


def test_registers_from_the_daemons_definition() -> None:
    r = rangecfg("registers", "--json")
    assert r.returncode == 0
    assert json.loads(r.stdout) == json.loads(run_ranged(["--print-register-map"]).stdout)
    table = rangecfg("registers").stdout
    assert "fault_bits" in table and "zone0_distance_mm" in table


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_monitor_over_modbus_tcp(recordings, tmp_path: Path) -> None:
    rec = recordings("approach", frames=300)  # 10 s at the recorded rate
    port = _port()
    cfg = mono_config(tmp_path, rec["source"], rec["calibration"],
                      extra=f'[outputs.modbus]\ntcp = "127.0.0.1:{port}"')
    out = tmp_path / "o.jsonl"
    proc = subprocess.Popen([str(RANGED), "-c", str(cfg), "--jsonl", str(out)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        # Frames are being processed (and so Modbus TCP listens, opened before the frame loop).
        wait_for_frame(out, 1, proc=proc)
        plot = tmp_path / "plot.png"
        r = rangecfg("monitor", "--modbus", f"127.0.0.1:{port}", "--json", "--seconds", "2", "--plot", str(plot))
        assert r.returncode == 0, r.stderr
        records = [json.loads(x) for x in r.stdout.splitlines()]
        assert len(records) >= 10  # at least 5 updates a second
        assert all(x["nearest_m"] is None or 0.3 < x["nearest_m"] < 3.5 for x in records)
        assert records[-1]["frame"] > records[0]["frame"]
        assert records[-1]["zones"][0]["output"] in ("on", "off")
        assert cv2.imread(str(plot)) is not None
        # The live view (rich) also runs, for a person.
        r = rangecfg("monitor", "--seconds", "1", env={"RANGECFG_MODBUS": f"127.0.0.1:{port}"})
        assert r.returncode == 0 and "nearest" in r.stdout
    finally:
        proc.terminate()
        proc.wait(timeout=20)


def test_monitor_reconnects_when_the_daemon_restarts_and_names_what_it_shows(recordings, tmp_path: Path) -> None:
    rec = recordings("approach", frames=300)
    port = _port()
    cfg = mono_config(tmp_path, rec["source"], rec["calibration"], extra=f'[outputs.modbus]\ntcp = "127.0.0.1:{port}"')
    frames = tmp_path / "o.jsonl"
    daemon = [str(RANGED), "-c", str(cfg), "--loop", "--jsonl", str(frames)]
    d = subprocess.Popen(daemon, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    # Frames are being processed, so Modbus TCP listens (it opens before the frame loop): a monitor started
    # before that is told it cannot connect (test_help_everywhere_and_no_tracebacks).
    wait_for_frame(frames, 1, proc=d)
    out, err = tmp_path / "monitor.out", tmp_path / "monitor.err"
    with out.open("w") as fo, err.open("w") as fe:
        # SIGINT at its default in the monitor, as Ctrl-C finds it in a terminal: a test run started in the
        # background without job control (`make test &` in a script) passes SIGINT on ignored, and Python then
        # installs no KeyboardInterrupt handler, so the monitor would never stop.
        m = subprocess.Popen([sys.executable, "-m", "rangecfg.cli", "monitor", "--modbus", f"127.0.0.1:{port}",
                              "--json", "-c", str(cfg), "--seconds", "300"], stdout=fo, stderr=fe,
                             preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        def records() -> list[dict]:
            return [json.loads(x) for x in out.read_text().splitlines() if x.strip()]

        wait_for(lambda: len(records()) >= 3, 120, "monitor records", m)
        assert records()[-1]["zones"][0]["name"] == "stop"  # from the config, not an index
        d.terminate()
        d.wait(timeout=20)
        wait_for(lambda: "connection lost" in err.read_text(), 120, "the monitor saying the connection is lost", m)
        seen = len(records())
        d = subprocess.Popen(daemon, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        wait_for(lambda: "connected again" in err.read_text() and len(records()) > seen + 2, 120,
                 "the monitor reading the restarted daemon", m)
    finally:
        # The daemon first: a monitor slow to stop must not leave a looping daemon behind the test.
        d.terminate()
        d.wait(timeout=20)
        m.send_signal(signal.SIGINT)
        try:
            rc = m.wait(timeout=60)
        except subprocess.TimeoutExpired:
            m.kill()
            m.wait()
            raise
    assert rc == 0 and "Traceback" not in err.read_text(), err.read_text()


def test_monitor_shows_why_each_fault_is_raised(recordings, tmp_path: Path, pty_pair) -> None:
    """Over a JSON serial line the record's causes; the calibration here is for another size than the frames."""
    rec = recordings("approach", frames=150)
    calibration_1280x720(tmp_path / "c.yaml")
    cfg = mono_config(tmp_path, rec["source"], str(tmp_path / "c.yaml"),
                      extra=f'[outputs.serial]\ndevice = "{pty_pair.a}"\nformat = "jsonl"')
    # Played in a loop: the two monitor runs below start a Python each, which takes a while on a loaded machine.
    proc = subprocess.Popen([str(RANGED), "-c", str(cfg), "--loop"], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        r = rangecfg("monitor", "--serial", str(pty_pair.b), "--json", "--count", "3", "--seconds", "60")
        assert r.returncode == 0, r.stderr
        why = "calibrated for 1280x720 but the camera gives 640x480"
        assert all(why in json.loads(x)["fault_causes"]["no_calibration"] for x in r.stdout.splitlines())
        # And on the person's view.
        r = rangecfg("monitor", "--serial", str(pty_pair.b), "--count", "3", "--seconds", "60")
        assert r.returncode == 0 and "no_calibration: camera.calibration:" in r.stdout.replace("\n", " "), r.stdout
    finally:
        proc.terminate()
        proc.wait(timeout=20)


def test_monitor_over_a_serial_pty(recordings, tmp_path: Path, pty_pair) -> None:
    rec = recordings("approach", frames=150)
    cfg = mono_config(tmp_path, rec["source"], rec["calibration"],
                      extra=f'[outputs.serial]\ndevice = "{pty_pair.a}"\nformat = "ascii"')
    proc = subprocess.Popen([str(RANGED), "-c", str(cfg)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        # Until five updates have come (one line a frame from the daemon), however long they take on this
        # machine; a minute at the most.
        r = rangecfg("monitor", "--serial", str(pty_pair.b), "--json", "--count", "5", "--seconds", "60")
        assert r.returncode == 0, r.stderr
        records = [json.loads(x) for x in r.stdout.splitlines()]
        assert len(records) >= 5
        assert all(x["frame"] is not None for x in records)
        assert any(x["nearest_m"] for x in records)
    finally:
        proc.terminate()
        proc.wait(timeout=20)
