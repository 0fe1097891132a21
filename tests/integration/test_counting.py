"""Moving objects and line-crossing counts on synthesized recordings with known crossings."""

from __future__ import annotations

import json
import signal
import subprocess
import threading
from pathlib import Path

import pytest
from pymodbus.client import ModbusTcpClient

from conftest import read_truth
from ranged_test import (
    RANGED,
    free_port,
    press_sim_input,
    read_all,
    read_jsonl,
    read_jsonl_so_far,
    run_ranged,
    start_ranged,
    wait_for,
    wait_for_frame,
    write_config,
)

# 5.5 s into the crossing recording at its 30 fps: past its first two crossings (at about 1.5 s and 3.75 s).
PAST_TWO_CROSSINGS = 165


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


@pytest.mark.parametrize("preset", ["crossing", "crowd"])
def test_each_crossing_is_an_event_on_the_record_where_its_count_rises(recordings, tmp_path: Path,
                                                                      preset: str) -> None:
    rec = recordings(preset)
    out = tmp_path / "o.jsonl"
    r = run_ranged(["-c", str(counting_config(tmp_path, rec)), "--fast", "--jsonl", str(out)])
    assert r.returncode == 0, r.stderr
    records = read_jsonl(out)
    events = []
    before = {ln["name"]: (0, 0) for ln in records[0]["lines"]}
    for x in records:
        rose = {ln["name"]: (ln["in"] - before[ln["name"]][0], ln["out"] - before[ln["name"]][1]) for ln in x["lines"]}
        got = {name: (sum(e["line"] == name and e["dir"] == "in" for e in x.get("events", [])),
                      sum(e["line"] == name and e["dir"] == "out" for e in x.get("events", []))) for name in rose}
        assert got == rose, x
        # The event's frame is the one on which it crossed; the count rises once the object has settled on the
        # new side, a few frames on (2 observations beyond the band; later only for a track lost meanwhile).
        assert all(x["frame"] - 8 <= e["frame"] <= x["frame"] and isinstance(e["track"], int)
                   for e in x.get("events", [])), x
        assert "events" not in x or x["events"], x  # no empty list: the key is there only with crossings
        events += x.get("events", [])
        before = {ln["name"]: (ln["in"], ln["out"]) for ln in x["lines"]}
    # Each event is a true crossing: its direction, within a few frames of the truth's, one truth crossing each.
    truth = [(t["frame"], c["direction"]) for t in read_truth(rec) for c in t["crossings"]]
    unmatched = list(truth)
    for e in events:
        match = next((t for t in unmatched if t[1] == e["dir"] and abs(t[0] - e["frame"]) <= 5), None)
        assert match is not None, (e, unmatched)
        unmatched.remove(match)
    assert not unmatched and len(events) == len(truth) >= 3


def test_crossing_events_on_the_serial_line_and_modbus(recordings, tmp_path: Path, pty_pair) -> None:
    rec = recordings("crossing")
    port = free_port()
    out = tmp_path / "o.jsonl"
    cfg = counting_config(tmp_path, rec, extra=f'[outputs.serial]\ndevice = "{pty_pair.a}"\n'
                                               f'[outputs.modbus]\ntcp = "127.0.0.1:{port}"\n')
    got: list[bytes] = []
    stop = threading.Event()
    reader = threading.Thread(target=read_all, args=(str(pty_pair.b), stop, got))
    reader.start()
    proc = start_ranged(["-c", str(cfg), "--jsonl", str(out)], tmp_path / "stderr.txt")
    try:
        wait_for_frame(out, PAST_TWO_CROSSINGS, proc=proc)

        def written() -> list[dict]:
            return [e for x in read_jsonl_so_far(out) for e in x.get("events", [])]

        c = ModbusTcpClient("127.0.0.1", port=port)
        assert c.connect()
        regs = c.read_input_registers(8, count=7, device_id=1).registers
        c.close()
        # The event counter and the last crossing are those of the records. The file and the registers may be a
        # record apart either way (the file's writer has a thread of its own; the registers follow each record), so
        # the file is waited on until it holds the registers' last crossing. Two crossings are past at this frame.
        total = regs[0] << 16 | regs[1]
        assert total >= 2
        last = wait_for(lambda: (e := written()) and len(e) >= total and e, 60, f"{total} events in the records",
                        proc)[total - 1]
        assert regs[2:5] == [0, 1 if last["dir"] == "in" else 2, last["track"]], (regs, last)
        assert regs[5] << 16 | regs[6] == last["frame"], (regs, last)
    finally:
        proc.terminate()
        proc.wait(timeout=20)
        stop.set()
        reader.join(timeout=20)
    lines = b"".join(got).decode("ascii", errors="replace").splitlines()
    sentences = [x for x in lines if x.startswith("$RNGEV,")]
    events = [e for x in read_jsonl(out) for e in x.get("events", [])]
    assert len(sentences) == len(events) >= 2
    for line, e in zip(sentences, events, strict=True):
        body, cs = line[1:].split("*")
        x = 0
        for ch in body.encode():
            x ^= ch
        assert f"{x:02X}" == cs.strip()
        assert body.split(",")[1:] == [str(e["frame"]), "0", e["dir"], str(e["track"])]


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
    wait_for_frame(tmp_path / "a.jsonl", PAST_TWO_CROSSINGS, proc=proc)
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
        wait_for_frame(out, PAST_TWO_CROSSINGS, proc=proc)
        c = ModbusTcpClient("127.0.0.1", port=port)
        assert c.connect()

        def frames_processed() -> int:
            regs = c.read_input_registers(4, count=2, device_id=1).registers
            return regs[0] << 16 | regs[1]

        before = c.read_input_registers(16, count=4, device_id=1).registers
        assert sum(before) >= 1
        assert c.write_coil(81, True, device_id=1).isError()  # line 1 does not exist: exception 02
        assert not c.write_coil(80, True, device_id=1).isError()
        # The reset is taken at the start of the frame after the one in hand when the coil was written:
        # two more published frames than were published then, and the registers hold its result.
        written_at = frames_processed()
        wait_for(lambda: frames_processed() >= written_at + 2, 60, "two frames after the coil write", proc)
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
    # Reset to zero; a crossing in the frames before the read may already count again.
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
    out = tmp_path / "o.jsonl"
    err_path = tmp_path / "stderr.txt"
    proc = start_ranged(["-c", str(cfg), "--jsonl", str(out)], err_path)

    def total(r: dict) -> int:
        return r["lines"][0]["in"] + r["lines"][0]["out"]

    def reset_recorded() -> bool:
        # A record whose count is below one before it (counts only fall by a reset).
        peak = 0
        for r in read_jsonl_so_far(out):
            if total(r) < peak:
                return True
            peak = max(peak, total(r))
        return False

    try:
        wait_for_frame(out, PAST_TWO_CROSSINGS, proc=proc)
        press_sim_input(log, 6, err_path, "GPIO count-reset input: every line's counts reset", proc)
        # The reset takes effect at a frame boundary: wait for its record.
        wait_for(reset_recorded, 60, "a record after the count reset", proc)
    finally:
        proc.terminate()
        proc.wait(timeout=20)
    assert "GPIO count-reset input: every line's counts reset" in err_path.read_text()
    counts = [total(r) for r in read_jsonl(out)]
    peak = max(counts)
    assert peak >= 1 and counts[-1] < peak  # reset to zero, then counting on
