"""Moving objects and line-crossing counts on synthesized recordings with known crossings."""

from __future__ import annotations

import json
import signal
import subprocess
import time
from pathlib import Path

import pytest
from pymodbus.client import ModbusTcpClient

from conftest import read_truth
from ranged_test import RANGED, read_jsonl, run_ranged, write_config


def counting_config(tmp: Path, rec: dict, extra: str = "", motion: str = "") -> Path:
    scene = json.loads((Path(rec["dir"]) / "scene.json").read_text())
    lines = "".join(f'[[line]]\nname = "{ln["name"]}"\nfrom_px = {ln["from_px"]}\nto_px = {ln["to_px"]}\n'
                    for ln in scene["lines"])
    return write_config(tmp / "count.toml", f'[camera]\nsource = "{rec["source"]}"\n[motion]\nenabled = true\n'
                                            f'{motion}\n{lines}{extra}')


def truth_counts(rec: dict) -> tuple[int, int]:
    crossings = [c for t in read_truth(rec) for c in t["crossings"]]
    n_in = sum(c["direction"] == "in" for c in crossings)
    return n_in, len(crossings) - n_in


@pytest.mark.parametrize("preset", ["crossing", "fast", "crowd"])
def test_every_crossing_counted_in_its_direction(recordings, tmp_path: Path, preset: str) -> None:
    rec = recordings(preset)
    out = tmp_path / "o.jsonl"
    r = run_ranged(["-c", str(counting_config(tmp_path, rec)), "--fast", "--jsonl", str(out)])
    assert r.returncode == 0, r.stderr
    final = read_jsonl(out)[-1]["lines"][0]
    t_in, t_out = truth_counts(rec)
    print(f"{preset}: truth in {t_in} out {t_out}; counted in {final['in']} out {final['out']}")
    assert t_in + t_out >= 3
    assert (final["in"], final["out"]) == (t_in, t_out)


def test_static_scene_with_flicker_counts_nothing(recordings, tmp_path: Path) -> None:
    rec = recordings("flicker")
    out = tmp_path / "o.jsonl"
    assert run_ranged(["-c", str(counting_config(tmp_path, rec)), "--fast", "--jsonl", str(out)]).returncode == 0
    assert all(r["lines"][0] == {"name": "door", "in": 0, "out": 0} for r in read_jsonl(out))


def test_counts_survive_a_restart_and_sigterm_loses_none(recordings, tmp_path: Path) -> None:
    rec = recordings("crossing")
    state = tmp_path / "state"
    # A long save interval: only the exit save can have written the final counts.
    cfg = counting_config(tmp_path, rec, extra=f'[state]\npath = "{state}"\nsave_interval_s = 3600\n')
    proc = subprocess.Popen([str(RANGED), "-c", str(cfg), "--jsonl", str(tmp_path / "a.jsonl")],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    time.sleep(5.5)  # past the first two crossings at the recorded rate
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=20) == 0
    last = read_jsonl(tmp_path / "a.jsonl")[-1]["lines"][0]
    saved = json.loads((state / "counts.json").read_text())["lines"][0]
    assert (saved["in"], saved["out"]) == (last["in"], last["out"])
    assert last["in"] + last["out"] >= 1
    # Restart on the same recording: counts continue from the saved ones.
    r = run_ranged(["-c", str(cfg), "--fast", "--jsonl", str(tmp_path / "b.jsonl")])
    assert r.returncode == 0 and "counts restored" in r.stderr
    first = read_jsonl(tmp_path / "b.jsonl")[0]["lines"][0]
    assert (first["in"], first["out"]) == (last["in"], last["out"])
    t_in, t_out = truth_counts(rec)
    final = read_jsonl(tmp_path / "b.jsonl")[-1]["lines"][0]
    assert (final["in"], final["out"]) == (last["in"] + t_in, last["out"] + t_out)


def test_damaged_counts_file_is_reported_not_fatal(recordings, tmp_path: Path) -> None:
    rec = recordings("crossing")
    state = tmp_path / "state"
    state.mkdir()
    (state / "counts.json").write_text("{not json")
    cfg = counting_config(tmp_path, rec, extra=f'[state]\npath = "{state}"\n')
    r = run_ranged(["-c", str(cfg), "--fast", "--frames", "5", "--jsonl", str(tmp_path / "o.jsonl")])
    assert r.returncode == 0
    assert "counts.json: damaged, counts start at zero" in r.stderr


def test_counts_reset_over_modbus(recordings, tmp_path: Path) -> None:
    import socket

    rec = recordings("crossing")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    cfg = counting_config(tmp_path, rec, extra=f'[outputs.modbus]\ntcp = "127.0.0.1:{port}"\nwrite_enable = true\n')
    out = tmp_path / "o.jsonl"
    proc = subprocess.Popen([str(RANGED), "-c", str(cfg), "--jsonl", str(out)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(5.5)
        c = ModbusTcpClient("127.0.0.1", port=port)
        assert c.connect()
        before = c.read_input_registers(16, count=4, device_id=1).registers
        assert sum(before) >= 1
        assert c.write_coil(81, True, device_id=1).isError()  # line 1 does not exist: exception 02
        assert not c.write_coil(80, True, device_id=1).isError()
        time.sleep(0.2)
        after = c.read_input_registers(16, count=4, device_id=1).registers
        c.close()
        # The same through rangecfg.
        import sys

        r = subprocess.run([sys.executable, "-m", "rangecfg.cli", "counts", "reset", "--modbus",
                            f"127.0.0.1:{port}"], capture_output=True, text=True, timeout=30)
        assert r.returncode == 0 and "counts reset" in r.stdout, r.stderr
    finally:
        proc.terminate()
        proc.wait(timeout=20)
    # Reset to zero; a crossing in the 0.2 s before the read may already count again.
    assert sum(after) < sum(before), (before, after)
    err = proc.stderr.read()
    assert "counts of line 0 reset" in err and "all counts reset" in err


def test_bad_motion_settings_are_refused(tmp_path: Path) -> None:
    cfg = write_config(tmp_path / "c.toml", """[camera]
source = "file:/x.mkv"
[motion]
enabled = true
scale = 2.0
anchor = "feet"
[[line]]
name = "door"
from_px = [320, 0]
to_px = [320, 479]
hysteresis_px = -1
""")
    r = run_ranged(["--check-config", "-c", str(cfg)])
    assert r.returncode == 2
    assert "motion.scale: expected (0.1 to 1), found 2" in r.stdout
    assert 'motion.anchor: "feet" is not one of "centre", "bottom"' in r.stdout
    assert "line.door.hysteresis_px" in r.stdout


def test_line_at_the_image_border_counts(recordings, tmp_path: Path) -> None:
    """A line along the left border (x = 2): objects leaving the view there, and entering, cross it."""
    rec = recordings("crowd")
    scene = json.loads((Path(rec["dir"]) / "scene.json").read_text())
    # Each object crosses the whole view: leftward ones leave across the line ("in": right to left),
    # rightward ones enter across it ("out").
    leftward = sum(1 for o in scene["objects"] if o["keyframes"][3][1] < o["keyframes"][2][1])
    rightward = len(scene["objects"]) - leftward
    cfg = write_config(tmp_path / "c.toml", f'[camera]\nsource = "{rec["source"]}"\n[motion]\nenabled = true\n'
                                            '[[line]]\nname = "edge"\nfrom_px = [2, 0]\nto_px = [2, 479]\n')
    out = tmp_path / "o.jsonl"
    assert run_ranged(["-c", str(cfg), "--fast", "--jsonl", str(out)]).returncode == 0
    final = read_jsonl(out)[-1]["lines"][0]
    print(f"border line: leftward {leftward}, rightward {rightward}; counted in {final['in']} out {final['out']}")
    assert (final["in"], final["out"]) == (leftward, rightward)


def test_count_reset_input(recordings, tmp_path: Path) -> None:
    rec = recordings("crossing")
    log = tmp_path / "gpio.jsonl"
    cfg = counting_config(tmp_path, rec, extra=f'[outputs.gpio]\nchip = "sim:{log}"\ncount_reset_line = 6\n'
                                               'debounce_ms = 20\n')
    proc = subprocess.Popen([str(RANGED), "-c", str(cfg), "--jsonl", str(tmp_path / "o.jsonl")],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(5.5)
        Path(str(log) + ".inputs").write_text("6 1\n")
        time.sleep(0.4)
        Path(str(log) + ".inputs").write_text("6 0\n")
        time.sleep(0.3)
    finally:
        proc.terminate()
        proc.wait(timeout=20)
    assert "GPIO count-reset input: every line's counts reset" in proc.stderr.read()
    counts = [r["lines"][0]["in"] + r["lines"][0]["out"] for r in read_jsonl(tmp_path / "o.jsonl")]
    peak = max(counts)
    assert peak >= 1 and counts[-1] < peak  # reset to zero, then counting on
