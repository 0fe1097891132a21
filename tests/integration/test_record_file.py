"""The JSON record file (`--jsonl PATH`, [outputs.jsonl]) over days: rotated by size and count, kept across a
restart, and a full disk a counted fault that clears, never a stall of the frame loop nor a half record."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest
from pymodbus.client import ModbusTcpClient

from conftest import hallway_config
from ranged_test import DEADLINE_S, free_port, run_ranged, start_ranged, wait_for, wait_for_text

SINK_FAILED_BIT = 8  # docs/faults.md


def frames_of(path: Path) -> list[int]:
    """The frames of a record file, every line parsed whole."""
    return [json.loads(line)["frame"] for line in path.read_text(encoding="utf-8").splitlines()]


def test_the_record_file_rotates_by_size_and_keeps_its_count(tmp_path: Path) -> None:
    rec = tmp_path / "rec.jsonl"
    cfg = hallway_config(tmp_path / "c.toml", f"""[outputs.jsonl]
path = "{rec}"
max_size_mb = 0.02
max_files = 3
""")
    r = run_ranged(["-c", str(cfg), "--fast"])
    assert r.returncode == 0, r.stderr
    kept = sorted(p.name for p in tmp_path.glob("rec.jsonl*"))
    assert kept == ["rec.jsonl", "rec.jsonl.1", "rec.jsonl.2"]  # the oldest removed
    for p in tmp_path.glob("rec.jsonl*"):
        assert p.stat().st_size <= 20_000, p.name
    # Oldest first, the files hold consecutive frames up to the last one: no record split or repeated.
    frames = frames_of(rec.with_name("rec.jsonl.2")) + frames_of(rec.with_name("rec.jsonl.1")) + frames_of(rec)
    assert frames == list(range(frames[0], 485))
    assert frames[0] > 0  # the first frames were in files removed since


def test_a_restart_keeps_the_last_runs_records(tmp_path: Path) -> None:
    rec = tmp_path / "rec.jsonl"
    cfg = hallway_config(tmp_path / "c.toml")
    assert run_ranged(["-c", str(cfg), "--fast", "--frames", "50", "--jsonl", str(rec)]).returncode == 0
    first = rec.read_text(encoding="utf-8")
    assert run_ranged(["-c", str(cfg), "--fast", "--frames", "20", "--jsonl", str(rec)]).returncode == 0
    # --jsonl PATH rotates as [outputs.jsonl] does by default: the last run's file is PATH.1, not truncated.
    assert rec.with_name("rec.jsonl.1").read_text(encoding="utf-8") == first
    assert frames_of(rec) == list(range(20))


def test_rotation_keys_are_checked_at_start(tmp_path: Path) -> None:
    cfg = hallway_config(tmp_path / "c.toml", f"""[outputs.jsonl]
path = "{tmp_path / 'r.jsonl'}"
max_size_mb = -1
max_files = 0
""")
    r = run_ranged(["--check-config", "-c", str(cfg)])
    assert r.returncode == 2
    assert "outputs.jsonl.max_size_mb" in r.stdout and "outputs.jsonl.max_files" in r.stdout, r.stdout


@contextlib.contextmanager
def small_disk(where: Path, size_kb: int) -> Iterator[Path]:
    """A real file system that fills up: a tmpfs of size_kb mounted at `where` (needs CAP_SYS_ADMIN, as root in
    CI and here), unmounted afterwards."""
    where.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size_kb}k", "tmpfs", str(where)],
                       capture_output=True, text=True, check=False)
    if r.returncode != 0:
        pytest.skip(f"a full disk needs a small tmpfs, and mount refused: {r.stderr.strip()}")
    try:
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], check=False)


def fill(disk: Path, leave_bytes: int) -> Path:
    """Fills the disk with one file, then gives back `leave_bytes` (a whole page or none)."""
    filler = disk / "filler"
    fd = os.open(filler, os.O_WRONLY | os.O_CREAT, 0o644)
    try:
        with contextlib.suppress(OSError):  # ENOSPC: full
            while True:
                os.write(fd, b"\0" * 4096)
        os.ftruncate(fd, max(0, os.fstat(fd).st_size - leave_bytes))
    finally:
        os.close(fd)
    return filler


def read_inputs(client: ModbusTcpClient) -> tuple[int, int]:
    """(frames_processed, fault_bits) from the input registers (docs/modbus.md)."""
    rr = client.read_input_registers(4, count=4, device_id=1)
    assert not rr.isError(), rr
    return (rr.registers[0] << 16) | rr.registers[1], rr.registers[3]


def test_a_full_disk_is_a_counted_fault_that_clears_and_never_stalls_frames(tmp_path: Path) -> None:
    with small_disk(tmp_path / "disk", 128) as disk:
        # One page free: some records fit, one is cut short by the full disk, the rest find no room.
        filler = fill(disk, 4096)
        rec = disk / "rec.jsonl"
        port = free_port()
        cfg = hallway_config(tmp_path / "c.toml", f"""[outputs.modbus]
tcp = "127.0.0.1:{port}"
""")
        err = tmp_path / "stderr"
        summary = tmp_path / "summary.json"
        proc = start_ranged(["-c", str(cfg), "--loop", "--jsonl", str(rec), "--summary-json", str(summary)], err)
        try:
            wait_for_text(err, "write failed", proc=proc)
            wait_for_text(err, "fault raised: sink_failed", proc=proc)
            client = ModbusTcpClient("127.0.0.1", port=port)
            wait_for(client.connect, 10, "a Modbus connection", proc)
            frames_at_fault, bits = read_inputs(client)
            assert bits & (1 << SINK_FAILED_BIT)
            # The frame loop goes on while nothing can be written: 50 more frames, the fault still up.
            later = wait_for(lambda: (lambda f, b: (f, b) if f >= frames_at_fault + 50 else None)(*read_inputs(client)),
                             DEADLINE_S, "50 more frames processed with the disk full", proc)
            assert later[1] & (1 << SINK_FAILED_BIT)
            log = err.read_text(encoding="utf-8")
            assert "No space left on device" in log
            assert log.count("write failed") == 1  # said once, not once a record
            filler.unlink()
            wait_for_text(err, "writing again after", proc=proc)
            wait_for(lambda: not read_inputs(client)[1] & (1 << SINK_FAILED_BIT), DEADLINE_S,
                     "sink_failed cleared once the disk has room", proc)
            client.close()
        finally:
            proc.send_signal(signal.SIGTERM)
            rc = proc.wait(timeout=30)
        assert rc == 0, err.read_text(encoding="utf-8")
        # Whole records only: the one the disk cut short was taken back.
        frames = frames_of(rec)
        assert frames, "records were written before and after the full disk"
        gaps = [b for a, b in zip(frames, frames[1:], strict=False) if b != a + 1 and b != 0]
        assert gaps, "the records the full disk refused are missing from the file"
        jsonl = next(o for o in json.loads(summary.read_text(encoding="utf-8"))["outputs"] if o["name"] == "jsonl")
        assert jsonl["dropped"] >= 50 and jsonl["written"] == len(frames) and not jsonl["failed"], jsonl
