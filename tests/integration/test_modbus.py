"""Modbus TCP and RTU with real clients (pymodbus, Debian's mbpoll) against the running daemon."""

from __future__ import annotations

import json
import re
import shutil
import socket
import struct
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from pymodbus.client import ModbusSerialClient, ModbusTcpClient
from pymodbus.exceptions import ModbusIOException
from pymodbus.pdu.mei_message import ReadDeviceInformationRequest

from conftest import mono_config
from ranged_test import DEADLINE_S, RANGED, free_port, read_jsonl, start_ranged, wait_for, wait_for_frame


class Daemon:
    """The daemon on a recording at its recorded rate, with Modbus on; stopped with SIGTERM."""

    def __init__(self, tmp: Path, rec: dict, modbus: str, extra: str = "", fast: bool = False) -> None:
        self.jsonl = tmp / f"records-{time.monotonic_ns()}.jsonl"
        cfg = mono_config(tmp, rec["source"], rec["calibration"], extra=f"[outputs.modbus]\n{modbus}\n{extra}")
        args = [str(RANGED), "-c", str(cfg), "--jsonl", str(self.jsonl)] + (["--fast"] if fast else [])
        self.proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        self.stderr = ""

    def wait_listening(self, port: int) -> None:
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", port)) == 0:
                    return
            if self.proc.poll() is not None:
                raise AssertionError(f"ranged exited: {self.proc.stderr.read()}")
            time.sleep(0.05)
        raise AssertionError("Modbus TCP never listened")

    def wait_end(self) -> int:
        """Lets the recording play to its end (every frame recorded), then collects stderr."""
        rc = self.proc.wait(timeout=60)
        self.stderr = self.proc.stderr.read()
        return rc

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.terminate()
        rc = self.proc.wait(timeout=20)
        self.stderr = self.proc.stderr.read()
        return rc

    def records(self) -> dict[int, dict]:
        return {r["frame"]: r for r in read_jsonl(self.jsonl)}

    def wait_frame(self, frame: int) -> None:
        """Until the record of `frame` (or a later one) is written: the registers have the frames before it."""
        wait_for_frame(self.jsonl, frame, proc=self.proc)


def status_bits(r: dict) -> int:
    bits = 0
    healthy = not r["faults"]
    bits |= 1 << 0 if healthy else 0
    bits |= 1 << 1 if r["objects"] else 0
    # zones of the test config: one stop zone
    bits |= 1 << 3 if any(z["alarm"] for z in r["zones"]) else 0
    bits |= 1 << 4 if r["faults"] else 0
    bits |= 1 << 5  # the test configs load a calibration
    return bits


def check_core_against_record(regs: list[int], records: dict[int, dict]) -> int:
    """regs = input registers 0..7 read in one request; returns the frame they belong to."""
    frames = (regs[4] << 16) | regs[5]
    frame = frames - 1  # a file with no corrupt frame: frame index = frames processed - 1
    r = records[frame]
    assert regs[0] == 1
    assert regs[2] == frames & 0xFFFF
    expected_mm = 65535 if r["nearest_m"] is None else round(r["nearest_m"] * 1000)
    assert abs(regs[3] - expected_mm) <= 1, (frame, regs, r)
    assert regs[6] == sum(o["distance_m"] is not None for o in r["objects"])
    assert regs[1] == status_bits(r), (frame, regs, r)
    assert (regs[7] == 0) == (not r["faults"])
    return frame


@pytest.fixture
def approach(recordings) -> dict:
    return recordings("approach", frames=240)  # 8 s at the recorded rate: time for the clients


def test_tcp_core_registers_match_the_json_record(approach, tmp_path: Path) -> None:
    port = free_port()
    d = Daemon(tmp_path, approach, f'tcp = "127.0.0.1:{port}"')
    try:
        d.wait_listening(port)
        client = ModbusTcpClient("127.0.0.1", port=port)
        assert client.connect()
        samples = []
        for _ in range(20):
            rr = client.read_input_registers(0, count=8, device_id=1)
            assert not rr.isError(), rr
            samples.append(rr.registers)
            # Three frames on (0.1 s at the recorded rate) before the next sample, however fast the
            # machine plays them; the registers lag the written records by a frame at most.
            d.wait_frame(((rr.registers[4] << 16) | rr.registers[5]) + 2)
        client.close()
    finally:
        assert d.stop() == 0, d.stderr
    records = d.records()
    frames = {check_core_against_record(s, records) for s in samples if ((s[4] << 16) | s[5]) > 0}
    assert len(frames) >= 10  # the registers followed the frames


def test_mbpoll_reads_the_core_registers_over_tcp(approach, tmp_path: Path) -> None:
    if not shutil.which("mbpoll"):
        pytest.skip("mbpoll is not installed (make deps installs it)")
    port = free_port()
    d = Daemon(tmp_path, approach, f'tcp = "127.0.0.1:{port}"')
    try:
        d.wait_listening(port)
        d.wait_frame(2)  # the registers then hold a frame: their record is there to compare with
        out = subprocess.run(["mbpoll", "-m", "tcp", "-p", str(port), "-a", "1", "-t", "3", "-r", "1", "-c", "8",
                              "-1", "127.0.0.1"], capture_output=True, text=True, timeout=20)
    finally:
        assert d.stop() == 0, d.stderr
    assert out.returncode == 0, out.stdout + out.stderr
    regs = [int(v) for v in re.findall(r"^\[\d+\]:\s+(-?\d+)", out.stdout, re.M)]
    assert len(regs) == 8, out.stdout
    regs = [v & 0xFFFF for v in regs]
    check_core_against_record(regs, d.records())


def test_rtu_over_a_pty_pair_with_pymodbus_and_mbpoll(approach, tmp_path: Path, pty_pair) -> None:
    # A Linux pty refuses parity (tcsetattr with PARENB: EINVAL), so the pair runs 8N1; real ports default to 8E1.
    d = Daemon(tmp_path, approach, f'rtu = "{pty_pair.a}"\nbaud = 19200\nparity = "none"\nunit_id = 7')
    try:
        d.wait_frame(0)  # the serial server opens before the frame loop starts
        client = ModbusSerialClient(str(pty_pair.b), baudrate=19200, parity="N", stopbits=1, timeout=1)
        assert client.connect()
        samples = []
        for _ in range(8):
            rr = client.read_input_registers(0, count=8, device_id=7)
            assert not rr.isError(), rr
            samples.append(rr.registers)
            time.sleep(0.1)
        info = client.execute(False, ReadDeviceInformationRequest(read_code=1, object_id=0, dev_id=7))
        assert info.information[1] == b"ranged"
        client.close()
        mb = None
        if shutil.which("mbpoll"):
            mb = subprocess.run(["mbpoll", "-m", "rtu", "-b", "19200", "-P", "none", "-a", "7", "-t", "3", "-r", "1",
                                 "-c", "8", "-1", str(pty_pair.b)], capture_output=True, text=True, timeout=20)
        # Another unit id is not answered (pymodbus raises after its retries, about 4 s: keep this last).
        client = ModbusSerialClient(str(pty_pair.b), baudrate=19200, parity="N", stopbits=1, timeout=1)
        assert client.connect()
        with pytest.raises(ModbusIOException):
            client.read_input_registers(0, count=8, device_id=9)
        client.close()
    finally:
        assert d.stop() == 0, d.stderr
    records = d.records()
    for s in samples:
        if ((s[4] << 16) | s[5]) > 0:
            check_core_against_record(s, records)
    if mb is not None:
        assert mb.returncode == 0, mb.stdout + mb.stderr
        regs = [int(v) & 0xFFFF for v in re.findall(r"^\[\d+\]:\s+(-?\d+)", mb.stdout, re.M)]
        check_core_against_record(regs, records)


def raw_request(sock: socket.socket, tid: int, pdu: bytes, unit: int = 1) -> bytes:
    sock.sendall(struct.pack(">HHHB", tid, 0, len(pdu) + 1, unit) + pdu)
    head = sock.recv(7)
    assert len(head) == 7, head
    t, proto, length, u = struct.unpack(">HHHB", head)
    assert (t, proto, u) == (tid, 0, unit)
    body = b""
    while len(body) < length - 1:
        body += sock.recv(length - 1 - len(body))
    return body


def test_bad_requests_get_the_right_exceptions(approach, tmp_path: Path) -> None:
    port = free_port()
    d = Daemon(tmp_path, approach, f'tcp = "127.0.0.1:{port}"\nidle_timeout_ms = 500\nmax_clients = 3')
    try:
        d.wait_listening(port)
        with socket.create_connection(("127.0.0.1", port), timeout=3) as s:
            assert raw_request(s, 1, bytes([0x07])) == bytes([0x87, 0x01])  # illegal function
            assert raw_request(s, 2, struct.pack(">BHH", 0x04, 200, 2)) == bytes([0x84, 0x02])  # address
            assert raw_request(s, 3, struct.pack(">BHH", 0x04, 0, 126)) == bytes([0x84, 0x03])  # too many
            assert raw_request(s, 4, struct.pack(">BH", 0x04, 0)) == bytes([0x84, 0x03])  # short frame
            assert raw_request(s, 5, struct.pack(">BHH", 0x06, 80, 700)) == bytes([0x86, 0x01])  # writes off
            assert raw_request(s, 6, bytes([0x2B, 0x0E, 0x05, 0x00])) == bytes([0xAB, 0x03])  # bad id code
            assert raw_request(s, 7, bytes([0x2B, 0x0E, 0x04, 0x40])) == bytes([0xAB, 0x02])  # no such object
            ok = raw_request(s, 8, struct.pack(">BHH", 0x04, 0, 8))
            assert ok[0] == 0x04 and ok[1] == 16
            # Exceptions come back at once: libmodbus 3.1.6 would sleep its response timeout (0.5 s) before
            # some exception replies, stalling every client of the server thread.
            t0 = time.monotonic()
            for i in range(20):
                assert raw_request(s, 100 + i, struct.pack(">BHH", 0x03, 0, 200)) == bytes([0x83, 0x03])
                assert raw_request(s, 200 + i, struct.pack(">BHH", 0x01, 0, 1)) == bytes([0x81, 0x02])
            assert time.monotonic() - t0 < 1.0
        # Garbage (not MBAP) closes that client only.
        with socket.create_connection(("127.0.0.1", port), timeout=3) as s:
            s.sendall(b"\xde\xad\xbe\xef" * 8)
            assert s.recv(16) == b""
        # A silent client is disconnected after idle_timeout_ms.
        with socket.create_connection(("127.0.0.1", port), timeout=5) as s:
            t0 = time.monotonic()
            assert s.recv(16) == b""
            assert 0.3 < time.monotonic() - t0 < 3
        # max_clients: a fourth connection while three silent ones are open takes the place of the one that
        # has waited longest without a request (silent connections cannot lock a PLC out); the others stay.
        held = [socket.create_connection(("127.0.0.1", port), timeout=3) for _ in range(3)]
        raw_request(held[1], 10, struct.pack(">BHH", 0x04, 0, 8))  # held[1] and held[2] have asked something
        raw_request(held[2], 11, struct.pack(">BHH", 0x04, 0, 8))
        with socket.create_connection(("127.0.0.1", port), timeout=3) as extra:
            assert raw_request(extra, 12, struct.pack(">BHH", 0x04, 0, 8))[0] == 0x04
            assert held[0].recv(16) == b"", "the silent connection was closed for the new one"
            assert raw_request(held[1], 13, struct.pack(">BHH", 0x04, 0, 8))[0] == 0x04
        for h in held:
            h.close()
        time.sleep(0.2)
        # A flood from one client: the server keeps answering another client.
        flood = socket.create_connection(("127.0.0.1", port), timeout=3)
        req = struct.pack(">HHHBBHH", 1, 0, 6, 1, 0x04, 0, 8)
        flood.sendall(req * 2000)
        with socket.create_connection(("127.0.0.1", port), timeout=3) as s:
            ok = raw_request(s, 9, struct.pack(">BHH", 0x04, 0, 8))
            assert ok[0] == 0x04
        flood.close()
        assert d.wait_end() == 0, d.stderr
    finally:
        d.stop()
    assert "Traceback" not in d.stderr
    records = read_jsonl(d.jsonl)
    assert [r["frame"] for r in records] == list(range(240))  # the frame loop lost nothing


def test_writes_are_checked_applied_and_persist(approach, tmp_path: Path) -> None:
    port = free_port()
    state = tmp_path / "state"
    modbus = f'tcp = "127.0.0.1:{port}"\nwrite_enable = true'
    extra = f'[state]\npath = "{state}"\nsave_interval_s = 0.5'
    d = Daemon(tmp_path, approach, modbus, extra)
    try:
        d.wait_listening(port)
        c = ModbusTcpClient("127.0.0.1", port=port)
        assert c.connect()
        assert c.read_holding_registers(80, count=2, device_id=1).registers == [800, 50]
        assert not c.write_register(80, 70, device_id=1).isError()  # 70 mm: inside 50..60000
        bad = c.write_register(80, 60001, device_id=1)
        assert bad.isError() and bad.exception_code == 3
        bad = c.write_registers(80, [1200, 9000], device_id=1)  # hysteresis above 5000: all or nothing
        assert bad.isError() and bad.exception_code == 3
        assert c.read_holding_registers(80, count=2, device_id=1).registers == [70, 50]
        bad = c.write_register(82, 900, device_id=1)  # zone 1 does not exist
        assert bad.isError() and bad.exception_code == 2
        assert not c.write_registers(80, [1200, 100], device_id=1).isError()
        assert c.read_holding_registers(80, count=2, device_id=1).registers == [1200, 100]
        c.close()
        assert d.wait_end() == 0, d.stderr
    finally:
        d.stop()
    saved = json.loads((state / "settings.json").read_text())
    # An override says who wrote it, when, and the config's values it replaced.
    assert len(saved["zones"]) == 1 and re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ", saved["zones"][0].pop("time"))
    assert saved["zones"] == [{"name": "stop", "distance_m": 1.2, "hysteresis_m": 0.1, "origin": "modbus",
                               "config": {"distance_m": 0.8, "hysteresis_m": 0.05}}]
    # The zone used the new threshold: alarm from 1.2 m on.
    records = read_jsonl(d.jsonl)
    late = [r for r in records if r["frame"] > 100 and r["nearest_m"] is not None]
    assert late
    assert all(r["zones"][0]["alarm"] == (r["nearest_m"] < 1.2) for r in late if abs(r["nearest_m"] - 1.2) > 0.15)
    # Restart: the written settings apply over the config.
    d2 = Daemon(tmp_path, approach, modbus, extra)
    try:
        d2.wait_listening(port)
        c = ModbusTcpClient("127.0.0.1", port=port)
        assert c.connect()
        assert c.read_holding_registers(80, count=2, device_id=1).registers == [1200, 100]
        c.close()
    finally:
        assert d2.stop() == 0, d2.stderr
    assert "zone stop: distance_m 1.200, hysteresis_m 0.100 override (modbus at " in d2.stderr, d2.stderr


class _Run:
    """The daemon on a recording played in a loop, its stderr in a file (a pipe would fill while it runs)."""

    def __init__(self, cfg: Path, port: int) -> None:
        self.log = cfg.with_name(f"stderr-{time.monotonic_ns()}.txt")
        self.proc = start_ranged(["-c", str(cfg), "--loop"], self.log)
        wait_for(lambda: _listening(port), DEADLINE_S, "Modbus TCP listening", self.proc)

    def stop(self) -> str:
        self.proc.terminate()
        assert self.proc.wait(timeout=20) == 0
        return self.log.read_text()


def _listening(port: int) -> bool:
    with socket.socket() as s:
        return s.connect_ex(("127.0.0.1", port)) == 0


def _registers(port: int) -> list[int]:
    c = ModbusTcpClient("127.0.0.1", port=port)
    assert c.connect()
    try:
        return c.read_holding_registers(80, count=2, device_id=1).registers
    finally:
        c.close()


def _saved(state: Path, want: Callable[[list], bool]) -> list:
    """The overrides file once it says what `want` waits for (the frame loop writes it at a frame boundary)."""
    def read() -> tuple[list] | None:
        try:
            zones = json.loads((state / "settings.json").read_text())["zones"]
        except (OSError, ValueError, KeyError):
            return None
        return (zones,) if want(zones) else None
    return wait_for(read, DEADLINE_S, "the overrides file")[0]


def rangecfg(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "rangecfg.cli", *args], capture_output=True, text=True, timeout=120,
                          check=False)


def test_overrides_have_one_place_and_the_config_edited_since_wins(approach, tmp_path: Path) -> None:
    """Values written over Modbus are overrides of the config: listed with origin and time, cleared by a coil or
    by rangecfg, applied into the config by rangecfg; a config edited under one since is the newer intent."""
    port = free_port()
    state = tmp_path / "state"
    cfg = mono_config(tmp_path, approach["source"], approach["calibration"],
                      extra=f'[outputs.modbus]\ntcp = "127.0.0.1:{port}"\nwrite_enable = true\n'
                            f'[state]\npath = "{state}"')
    d = _Run(cfg, port)
    c = ModbusTcpClient("127.0.0.1", port=port)
    assert c.connect()
    assert not c.write_register(80, 700, device_id=1).isError()
    _saved(state, lambda z: z and z[0]["distance_m"] == 0.7)
    # The coil clears it at once: the config's 0.80 is back on the registers and in the file.
    assert not c.write_coil(98, True, device_id=1).isError()
    _saved(state, lambda z: z == [])
    assert _registers(port) == [800, 50]
    assert not c.write_register(80, 700, device_id=1).isError()
    _saved(state, lambda z: z and z[0]["distance_m"] == 0.7)
    c.close()
    err = d.stop()
    assert "overrides cleared (modbus): 1 zone(s) back to the config's values" in err, err
    assert "zone stop: distance_m 0.700, hysteresis_m 0.050 (written by modbus; the config has 0.800, 0.050)" in err
    listed = rangecfg("config", "overrides", str(cfg))
    assert listed.returncode == 0 and re.search(r"^zone\.stop\.distance_m = 0\.7  # from modbus at \d{4}-\S+Z; "
                                                r"the config has 0\.8$", listed.stdout, re.M), listed.stdout
    shown = rangecfg("config", "show", "--effective", str(cfg)).stdout
    assert "distance_m = 0.7 # override from modbus at " in shown, shown
    # The config edited after the write: the file is the newer intent, the override is dropped at start.
    assert rangecfg("config", "set", str(cfg), "zone.stop.distance_m", "0.9").returncode == 0
    assert "dropped at the next start: the config was changed since" in rangecfg("config", "overrides",
                                                                                str(cfg)).stdout
    d = _Run(cfg, port)
    assert _registers(port) == [900, 50]
    err = d.stop()
    assert "is dropped: the config was changed since (it has 0.900, 0.050)" in err, err
    assert json.loads((state / "settings.json").read_text())["zones"] == []
    # Written into the config by rangecfg, comments kept; the overrides file is then removed.
    d = _Run(cfg, port)
    c = ModbusTcpClient("127.0.0.1", port=port)
    assert c.connect() and not c.write_register(81, 120, device_id=1).isError()
    c.close()
    _saved(state, lambda z: z and z[0]["hysteresis_m"] == 0.12)
    d.stop()
    comments = cfg.read_text().count("#")
    r = rangecfg("config", "overrides", str(cfg), "--apply")
    assert r.returncode == 0 and "wrote 1 override(s) into" in r.stdout, r.stdout + r.stderr
    assert "hysteresis_m = 0.12" in cfg.read_text() and cfg.read_text().count("#") == comments
    assert not (state / "settings.json").exists()
    assert rangecfg("config", "overrides", str(cfg), "--clear").returncode == 0


def test_port_in_use_exits_2(approach, tmp_path: Path) -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        d = Daemon(tmp_path, approach, f'tcp = "127.0.0.1:{port}"')
        assert d.proc.wait(timeout=20) == 2
        d.stop()
    assert f"Modbus TCP 127.0.0.1:{port}: cannot listen" in d.stderr
