"""The Modbus TCP server under attack, and the addresses it binds.

Each attack (tools/modbus_attacks.py, which make bench also runs) goes on while a PLC polls: every one of
the PLC's reads must be answered within its 1 s timeout. On a server that writes replies blocking and keeps
any client that sends a byte now and then, the pipelining clients and the trickling ones lock it out.
"""

from __future__ import annotations

import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymodbus.client import ModbusTcpClient

from rangecfg.demo_object import object_toml

from ranged_test import DEADLINE_S, RANGED, ROOT, free_port, read_jsonl, wait_for, wait_for_frame, write_config

sys.path.insert(0, str(ROOT / "tools"))
import modbus_attacks  # noqa: E402


def start(tmp: Path, rec: dict, tcp: str) -> tuple[subprocess.Popen, Path]:
    """The daemon on a recording at its recorded rate (a video at 30 fps, or PNG frames at 1 fps)."""
    jsonl = tmp / "records.jsonl"
    fps = "fps = 1\n" if rec["source"].endswith(".png") else ""
    camera = f'[camera]\nsource = "{rec["source"]}"\ncalibration = "{rec["calibration"]}"\n{fps}'
    cfg = write_config(tmp / "ranged.toml",
                       f'{camera}\n{object_toml()}\n[faults]\nstale_ms = 3000\n\n[outputs.modbus]\ntcp = "{tcp}"\n')
    p = subprocess.Popen([str(RANGED), "-c", str(cfg), "--jsonl", str(jsonl)], stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, text=True)
    return p, jsonl


def wait_listening(p: subprocess.Popen, host: str, port: int) -> None:
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as s:
            if s.connect_ex((host, port)) == 0:
                return
        if p.poll() is not None:
            raise AssertionError(f"ranged exited: {p.stderr.read()}")
        time.sleep(0.05)
    raise AssertionError("Modbus TCP never listened")


def stop(p: subprocess.Popen) -> str:
    if p.poll() is None:
        p.terminate()
    assert p.wait(timeout=20) == 0
    return p.stderr.read()


@pytest.mark.parametrize("name", list(modbus_attacks.ATTACKS))
def test_a_polling_plc_is_answered_through_each_attack(name: str, recordings, tmp_path: Path) -> None:
    # 10 s at 30 fps: the frame loop busy as in service (the blocking server gave way under the pipelining
    # clients with frames to process, not on an idle machine), and time for the attack and the PLC's reads.
    rec = recordings("approach", frames=300)
    port = free_port()
    p, jsonl = start(tmp_path, rec, f"127.0.0.1:{port}")
    try:
        wait_listening(p, "127.0.0.1", port)
        with modbus_attacks.attack(name, port):
            time.sleep(modbus_attacks.WARMUP_S)
            rtts = modbus_attacks.plc_reads(port, seconds=3.0, timeout_s=1.0)
    finally:
        err = stop(p)
    assert len(rtts) >= 10, rtts
    unanswered = sum(r is None for r in rtts)
    assert unanswered == 0, f"{unanswered} of {len(rtts)} reads not answered within 1 s during {name!r}"
    assert "Traceback" not in err
    frames = [r["frame"] for r in read_jsonl(jsonl)]
    assert frames == list(range(len(frames))), "the frame loop lost no frame"


def resolved(name: str) -> list[str]:
    """What this machine's resolver gives for a listening socket (/etc/hosts may or may not list ::1)."""
    found = socket.getaddrinfo(name, 1, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE | socket.AI_NUMERICSERV)
    return list(dict.fromkeys(f[4][0] for f in found))


@pytest.mark.parametrize(("tcp", "reachable", "unreachable"), [
    ("localhost:{port}", None, []),
    ("[::1]:{port}", ["::1"], ["127.0.0.1"]),
    ("127.0.0.1:{port}", ["127.0.0.1"], ["::1"]),
])
def test_the_daemon_binds_what_was_asked(tcp: str, reachable: list[str] | None, unreachable: list[str], recordings,
                                         tmp_path: Path) -> None:
    rec = recordings("approach", frames=20, fmt="png")  # 20 s at 1 fps
    port = free_port()
    reachable = reachable or resolved("localhost")
    p, jsonl = start(tmp_path, rec, tcp.format(port=port))
    try:
        wait_listening(p, reachable[0], port)
        wait_for_frame(jsonl, 0, proc=p)
        for host in reachable:
            c = ModbusTcpClient(host, port=port, timeout=2)
            assert c.connect(), host

            def a_frame_in_the_registers(client: ModbusTcpClient = c, at: str = host) -> bool:
                # The Modbus sink takes the frame beside the record's sink, not after it: the record of frame 0
                # can be out a moment before the registers hold it (seen once on a loaded machine).
                rr = client.read_input_registers(0, count=8, device_id=1)
                assert not rr.isError(), (at, rr)
                return rr.registers[0] == 1

            wait_for(a_frame_in_the_registers, DEADLINE_S, f"register 0 at 1 over {host}", p)
            c.close()
        for host in unreachable:
            with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as s:
                assert s.connect_ex((host, port)) != 0, f"{host} answered: only {tcp} was asked"
    finally:
        err = stop(p)
    if tcp.startswith("localhost"):
        bound = ", ".join(f"[{a}]:{port}" if ":" in a else f"{a}:{port}" for a in reachable)
        assert f"Modbus TCP localhost:{port} ({bound})" in err, err
