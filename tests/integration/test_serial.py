"""The serial sink through a real pty pair, read with pyserial: $RNG sentences and JSON records."""

from __future__ import annotations

import json
import subprocess
import threading
from pathlib import Path

from conftest import mono_config
from ranged_test import RANGED, read_all, read_jsonl


def checksum(body: str) -> int:
    cs = 0
    for ch in body.encode():
        cs ^= ch
    return cs


def run_with_serial(tmp_path: Path, rec: dict, pty_pair, fmt: str,
                    parity: str = "none") -> tuple[list[str], list[dict]]:
    cfg = mono_config(tmp_path, rec["source"], rec["calibration"], extra=f"""
[outputs.serial]
device = "{pty_pair.a}"
baud = 115200
parity = "{parity}"
format = "{fmt}"
""")
    got: list[bytes] = []
    stop = threading.Event()
    reader = threading.Thread(target=read_all, args=(str(pty_pair.b), stop, got))
    reader.start()
    out = tmp_path / "o.jsonl"
    try:
        r = subprocess.run([str(RANGED), "-c", str(cfg), "--fast", "--jsonl", str(out)], capture_output=True,
                           text=True, timeout=120)
        assert r.returncode == 0, r.stderr
    finally:
        stop.set()
        reader.join()
    text = b"".join(got).decode("ascii")
    assert text.endswith("\r\n")
    return text.split("\r\n")[:-1], read_jsonl(out)


def test_ascii_sentences_match_the_json_record(recordings, tmp_path: Path, pty_pair) -> None:
    rec = recordings("approach", frames=60)
    lines, records = run_with_serial(tmp_path, rec, pty_pair, "ascii")
    assert len(lines) == len(records) == 60
    for line, r in zip(lines, records, strict=True):
        assert line.startswith("$") and line[-3] == "*"
        body, cs = line[1:-3], line[-2:]
        assert int(cs, 16) == checksum(body), line
        tag, frame, nearest, zone_bits, in_total, out_total, fault_bits = body.split(",")
        assert tag == "RNG" and int(frame) == r["frame"]
        if r["nearest_m"] is None:
            assert nearest == ""
        else:
            assert abs(int(nearest) - r["nearest_m"] * 1000) <= 0.5
        assert int(zone_bits) == sum(1 << k for k, z in enumerate(r["zones"]) if z["alarm"])
        assert int(in_total) == sum(x["in"] for x in r["lines"])
        assert int(out_total) == sum(x["out"] for x in r["lines"])
        assert (int(fault_bits) == 0) == (not r["faults"])


def test_jsonl_format_on_the_serial_line(recordings, tmp_path: Path, pty_pair) -> None:
    rec = recordings("approach", frames=30)
    lines, records = run_with_serial(tmp_path, rec, pty_pair, "jsonl", parity="even")
    assert [json.loads(x)["frame"] for x in lines] == [r["frame"] for r in records]


def test_serial_device_missing_exits_2(recordings, tmp_path: Path) -> None:
    rec = recordings("approach", frames=10)
    cfg = mono_config(tmp_path, rec["source"], rec["calibration"], extra="""
[outputs.serial]
device = "/dev/nonexistent-tty"
""")
    r = subprocess.run([str(RANGED), "-c", str(cfg), "--fast"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert "outputs.serial.device: /dev/nonexistent-tty: no such serial device on this machine" in r.stderr
