#!/usr/bin/env python3
"""make soak: the daemon on a short recording played in a loop (--fast --loop) for --frames frames, its
resident memory sampled against the frames it has processed, and the slope printed.

The frames processed come from the daemon's own Modbus registers (input registers 4-5, read with pymodbus),
the memory from /proc/PID/status (VmRSS). The slope is fitted (least squares) over the samples after the
first tenth of the run, when the pools and caches have filled; the goal is under 1 MB per million frames.
"""

from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "host"))

from pymodbus.client import ModbusTcpClient  # noqa: E402

from rangecfg import synth  # noqa: E402
from rangecfg.demo_object import object_toml  # noqa: E402


def rss_kb(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    return 0


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def slope_mb_per_million(samples: list[tuple[int, int]]) -> float:
    """Least-squares slope of RSS (kB) against frames, as MB per million frames."""
    n = len(samples)
    if n < 2:
        return float("nan")
    mx = sum(f for f, _ in samples) / n
    my = sum(r for _, r in samples) / n
    sxx = sum((f - mx) ** 2 for f, _ in samples)
    if sxx == 0:
        return float("nan")
    sxy = sum((f - mx) * (r - my) for f, r in samples)
    return sxy / sxx * 1e6 / 1024


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build", default="build")
    ap.add_argument("--binary", type=Path, help="another ranged binary than BUILD/ranged (a before-and-after run)")
    ap.add_argument("--frames", type=int, default=1_000_000)
    ap.add_argument("--motion", action="store_true", help="with motion detection and a counting line")
    ap.add_argument("--every-s", type=float, default=1.0, help="sampling period")
    ap.add_argument("--env", action="append", default=[], help="NAME=VALUE for the daemon (e.g. MALLOC_ARENA_MAX=2)")
    args = ap.parse_args()
    ranged = args.binary or ROOT / args.build / "ranged"
    with tempfile.TemporaryDirectory() as t:
        tmp = Path(t)
        scene = synth.load_scene("crossing" if args.motion else "approach")
        synth.resize_scene(scene, 320, 240)
        scene.frames = 300
        # PNG frames: FFV1 decoding costs 8 ms a frame at 320x240 (the soak would run at 100 fps), PNG about 1.
        info = synth.render_scene(scene, tmp / "rec", fmt="png")
        port = free_port()
        lines = "".join(f'[[line]]\nname = "{ln["name"]}"\nfrom_px = {list(ln["from_px"])}\n'
                        f'to_px = {list(ln["to_px"])}\n' for ln in info.get("lines", [])) if args.motion else ""
        cfg = tmp / "soak.toml"
        cfg.write_text(f'[camera]\nsource = "{info["source"]}"\ncalibration = "{info["calibration"]}"\n\n'
                       f'{object_toml()}\n[motion]\nenabled = {"true" if args.motion else "false"}\n\n{lines}'
                       f'[outputs.modbus]\ntcp = "127.0.0.1:{port}"\n')
        env = dict(os.environ)
        env.update(dict(e.split("=", 1) for e in args.env))
        p = subprocess.Popen([str(ranged), "-c", str(cfg), "--fast", "--loop", "--frames", str(args.frames)],
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env)
        client = ModbusTcpClient("127.0.0.1", port=port, timeout=2)
        samples: list[tuple[int, int]] = []
        t0 = time.monotonic()
        while p.poll() is None:
            time.sleep(args.every_s)
            if not client.connected and not client.connect():
                continue
            try:
                rr = client.read_input_registers(4, count=2, device_id=1)
            except Exception:  # the daemon ending mid-read
                break
            if rr.isError():
                continue
            frames = (rr.registers[0] << 16) | rr.registers[1]
            try:
                samples.append((frames, rss_kb(p.pid)))
            except FileNotFoundError:
                break
        client.close()
        err = p.stderr.read()
        p.wait(timeout=60)
        wall = time.monotonic() - t0
    if p.returncode != 0 or not samples:
        print(err, file=sys.stderr)
        return 1
    settled = [s for s in samples if s[0] >= args.frames // 10]
    print(f"## Soak: {args.frames} frames ({'mono + motion + a line' if args.motion else 'mono'}, 320x240, 300 "
          f"PNG frames looped, --fast) in {wall:.0f} s ({args.frames / wall:.0f} fps); env "
          f"{' '.join(args.env) or '(none)'}\n")
    print("| frames | RSS MB |")
    print("| --- | --- |")
    step = max(1, len(samples) // 10)
    for f, r in samples[::step] + [samples[-1]]:
        print(f"| {f} | {r / 1024:.1f} |")
    first, last = settled[0] if settled else samples[0], samples[-1]
    print(f"\nRSS {first[1] / 1024:.1f} MB at {first[0]} frames, {last[1] / 1024:.1f} MB at {last[0]}; peak "
          f"{max(r for _, r in samples) / 1024:.1f} MB. Slope after the first tenth: "
          f"{slope_mb_per_million(settled):.2f} MB per million frames (goal: under 1).")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
