#!/usr/bin/env python3
"""make fuzz, second half: a bounded loop of random Modbus TCP frames against the running daemon.

Sends --frames frames (valid requests, random PDUs in a valid MBAP header, truncated frames and raw
garbage) to 127.0.0.1 only, reconnecting whenever the server drops the connection. Passes when the
daemon stays up, still answers a valid request correctly, and its frame loop lost no frame.
"""

from __future__ import annotations

import argparse
import json
import random
import socket
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def frame(rng: random.Random, tid: int) -> bytes:
    kind = rng.random()
    if kind < 0.25:  # a valid read
        pdu = struct.pack(">BHH", rng.choice([1, 2, 3, 4]), rng.randrange(0, 140), rng.randrange(1, 126))
    elif kind < 0.7:  # a random PDU in a valid header
        pdu = bytes([rng.randrange(256)]) + rng.randbytes(rng.randrange(0, 40))
    elif kind < 0.85:  # a header whose length disagrees with what follows
        pdu = rng.randbytes(rng.randrange(1, 20))
        return struct.pack(">HHHB", tid, 0, rng.randrange(2, 254), 1) + pdu
    else:  # raw garbage
        return rng.randbytes(rng.randrange(1, 64))
    return struct.pack(">HHHB", tid, 0, len(pdu) + 1, rng.randrange(256)) + pdu


def read_core(port: int) -> list[int]:
    with socket.create_connection(("127.0.0.1", port), timeout=2) as s:
        s.sendall(struct.pack(">HHHBBHH", 7, 0, 6, 1, 4, 0, 8))
        data = b""
        while len(data) < 9 + 16:
            chunk = s.recv(64)
            if not chunk:
                break
            data += chunk
    assert data[7] == 4 and data[8] == 16, data.hex()
    return list(struct.unpack(">8H", data[9:25]))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--build", default="build")
    ap.add_argument("--frames", type=int, default=100000)
    ap.add_argument("--port", type=int, default=15502)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    video = ROOT.parent / "shared" / "data" / "video" / "hallway.mpg"
    with tempfile.TemporaryDirectory() as t:
        tmp = Path(t)
        cfg = tmp / "flood.toml"
        cfg.write_text(f'[camera]\nsource = "file:{video}"\n[motion]\nenabled = true\n'
                       f'[[line]]\nname = "mid"\nfrom_px = [0, 144]\nto_px = [383, 144]\n'
                       f'[outputs.modbus]\ntcp = "127.0.0.1:{args.port}"\nwrite_enable = true\n')
        jsonl = tmp / "records.jsonl"
        rng = random.Random(args.seed)
        sent = reconnects = answered = 0
        t0 = time.monotonic()
        rounds = 0
        while sent < args.frames:
            # The recording lasts 19 s; the loop restarts the daemon on it as often as needed.
            rounds += 1
            daemon = subprocess.Popen([str(ROOT / args.build / "ranged"), "-c", str(cfg), "--jsonl", str(jsonl)],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
            deadline = time.monotonic() + 10
            while True:
                try:
                    read_core(args.port)
                    break
                except OSError:
                    if time.monotonic() > deadline or daemon.poll() is not None:
                        print(f"flood: the daemon did not start: {daemon.stderr.read()}", file=sys.stderr)
                        return 1
                    time.sleep(0.05)
            sock = None
            while sent < args.frames and time.monotonic() - t0 < 600:
                if daemon.poll() is not None:
                    break
                if sock is None:
                    sock = socket.create_connection(("127.0.0.1", args.port), timeout=1)
                    sock.setblocking(False)
                    reconnects += 1
                try:
                    sock.sendall(frame(rng, sent & 0xFFFF))
                    sent += 1
                    try:
                        while sock.recv(4096):
                            answered += 1
                    except BlockingIOError:
                        pass
                    else:
                        sock.close()
                        sock = None
                except (BrokenPipeError, ConnectionResetError, BlockingIOError):
                    sock.close()
                    sock = None
                if sent % 5000 == 0:
                    time.sleep(0.01)
            if sock:
                sock.close()
            alive = daemon.poll() is None
            if alive:
                regs = read_core(args.port)
                assert regs[0] == 1, regs
            rc = daemon.wait(timeout=60)
            err = daemon.stderr.read()
            records = [json.loads(x) for x in jsonl.read_text().splitlines()]
            frames_ok = [r["frame"] for r in records] == list(range(len(records))) and len(records) == 485
            if rc != 0 or not frames_ok or "unexpected" in err:
                print(f"flood: FAILED in round {rounds}: exit {rc}, {len(records)} records\n{err[-2000:]}",
                      file=sys.stderr)
                return 1
        dt = time.monotonic() - t0
        print(f"flood: {sent} random frames in {dt:.1f} s over {reconnects} connections, {rounds} daemon runs; "
              f"{answered} reads returned answers; daemon never failed, every run recorded all 485 frames")
    return 0


if __name__ == "__main__":
    sys.exit(main())
