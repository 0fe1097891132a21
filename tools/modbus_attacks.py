#!/usr/bin/env python3
"""Attacks on the Modbus TCP server, and a PLC reading through them.

Used by tests/integration/test_modbus_attacks.py (every read of the PLC answered within its timeout) and by
make bench (the PLC's round-trip median and p99 under each attack). Each attack runs in threads of its own
until stopped; only 127.0.0.1 or ::1 is ever attacked.

    python3 tools/modbus_attacks.py --port 1502   # against a daemon already serving 127.0.0.1:1502
"""

from __future__ import annotations

import argparse
import contextlib
import socket
import struct
import threading
import time
from collections.abc import Callable, Iterator

READ = struct.pack(">HHHBBHH", 1, 0, 6, 1, 0x04, 0, 8)  # read input registers 0..7, unit 1
REPLY_BYTES = 7 + 2 + 16


def _connect(host: str, port: int, timeout_s: float = 2.0, rcvbuf: int = 0) -> socket.socket | None:
    s = socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_STREAM)
    if rcvbuf:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)  # before connect: it sets the window
    s.settimeout(timeout_s)
    try:
        s.connect((host, port))
    except OSError:
        s.close()
        return None
    s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    return s


def _pipeline_never_read(host: str, port: int, stop: threading.Event) -> None:
    """Sends requests back to back and never reads a reply, reconnecting when dropped."""
    while not stop.is_set():
        s = _connect(host, port, rcvbuf=1024)  # a small window: replies pile up at the server soon
        if s is None:
            time.sleep(0.05)
            continue
        s.settimeout(0.2)
        burst = READ * 64
        with s:
            while not stop.is_set():
                try:
                    s.sendall(burst)
                except TimeoutError:
                    continue  # the server stopped reading us: keep the connection and try again
                except OSError:
                    break


def _trickle(host: str, port: int, stop: threading.Event, clients: int = 8, every_s: float = 2.0) -> None:
    """`clients` connections, each sending one byte of a request every `every_s`, reconnecting when dropped."""
    socks: list[socket.socket | None] = [None] * clients
    sent = [0] * clients
    while not stop.is_set():
        for k in range(clients):
            if socks[k] is None:
                socks[k] = _connect(host, port)
                sent[k] = 0
            s = socks[k]
            if s is None:
                continue
            try:
                s.send(READ[sent[k] % len(READ):sent[k] % len(READ) + 1])
                sent[k] += 1
            except OSError:
                s.close()
                socks[k] = None
        stop.wait(every_s)
    for s in socks:
        if s is not None:
            s.close()


def _silent_hold(host: str, port: int, stop: threading.Event, clients: int = 16) -> None:
    """Connections that are opened and never send anything, reopened when closed."""
    socks: list[socket.socket] = []
    while not stop.is_set():
        alive = []
        for s in socks:
            try:
                s.setblocking(False)
                if s.recv(1) == b"":
                    s.close()
                    continue
            except BlockingIOError:
                pass
            except OSError:
                s.close()
                continue
            alive.append(s)
        socks = alive
        while len(socks) < clients and not stop.is_set():
            s = _connect(host, port)
            if s is None:
                break
            socks.append(s)
        stop.wait(0.05)
    for s in socks:
        s.close()


def _storm(host: str, port: int, stop: threading.Event) -> None:
    """Connects and closes as fast as it can: a connection storm."""
    while not stop.is_set():
        s = _connect(host, port, 0.5)
        if s is not None:
            s.close()


# name: (attack, threads running it)
ATTACKS: dict[str, tuple[Callable[[str, int, threading.Event], None], int]] = {
    "4 clients pipelining, never reading": (_pipeline_never_read, 4),
    "8 clients (max_clients) trickling a byte every 2 s": (_trickle, 1),
    "16 silent connections held open": (_silent_hold, 1),
    "connection storm": (_storm, 2),
}
# Long enough for the pipelining clients to fill the server's socket buffers (they block it after 3 to 5 s
# on a server that writes its replies blocking).
WARMUP_S = 5.0


@contextlib.contextmanager
def attack(name: str, port: int, host: str = "127.0.0.1") -> Iterator[None]:
    """Runs the attack in the background for the body of the with block."""
    stop = threading.Event()
    fn, threads = ATTACKS[name]
    workers = [threading.Thread(target=fn, args=(host, port, stop), daemon=True) for _ in range(threads)]
    for w in workers:
        w.start()
    try:
        yield
    finally:
        stop.set()
        for w in workers:
            w.join(timeout=10)


def plc_reads(port: int, seconds: float, timeout_s: float = 1.0, period_s: float = 0.05,
              host: str = "127.0.0.1") -> list[float | None]:
    """A PLC polling input registers 0..7 every period_s: each read's round trip in ms, None when not answered
    within timeout_s (the connection is then made anew, as a PLC does)."""
    out: list[float | None] = []
    s: socket.socket | None = None
    tid = 0
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end:
        if s is None:
            s = _connect(host, port, timeout_s)
            if s is None:
                out.append(None)
                time.sleep(period_s)
                continue
        tid = (tid + 1) & 0xFFFF
        req = struct.pack(">H", tid) + READ[2:]
        t0 = time.perf_counter()
        try:
            s.settimeout(timeout_s)
            s.sendall(req)
            got = b""
            while len(got) < REPLY_BYTES:
                left = timeout_s - (time.perf_counter() - t0)
                if left <= 0:
                    raise TimeoutError
                s.settimeout(left)
                chunk = s.recv(64)
                if not chunk:
                    raise ConnectionResetError
                got += chunk
            ok = struct.unpack(">H", got[:2])[0] == tid and got[7] == 0x04
            out.append((time.perf_counter() - t0) * 1000 if ok else None)
        except OSError:
            out.append(None)
            s.close()
            s = None
        time.sleep(period_s)
    if s is not None:
        s.close()
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--seconds", type=float, default=5.0)
    args = ap.parse_args()
    for name in ATTACKS:
        with attack(name, args.port):
            time.sleep(WARMUP_S)
            rtts = plc_reads(args.port, args.seconds)
        ok = sorted(r for r in rtts if r is not None)
        med = f"{ok[len(ok) // 2]:.2f}" if ok else "-"
        p99 = f"{ok[min(len(ok) - 1, int(0.99 * len(ok)))]:.2f}" if ok else "-"
        print(f"{name}: {len(rtts)} reads, {len(rtts) - len(ok)} unanswered, median {med} ms, p99 {p99} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
