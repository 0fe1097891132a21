#!/usr/bin/env python3
"""make demo: render the demo recording once, then run the daemon on it at its recorded rate."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--build", default="build")
    ap.add_argument("--dir", default="/tmp/ranged-demo")
    args = ap.parse_args()
    demo = Path(args.dir)
    ranged = ROOT / args.build / "ranged"
    if not (demo / "video.mkv").is_file() or not (demo / "truth.jsonl").is_file():
        print(f"demo: rendering the demo recording into {demo} (once; about 20 s)", flush=True)
        r = subprocess.run([sys.executable, "-m", "rangecfg.cli", "synth", "demo", "-o", str(demo)])
        if r.returncode != 0:
            return r.returncode
    config = ROOT / "examples" / "demo-mono.toml"
    print(f"demo: ranged -c {config.relative_to(ROOT)} --console --jsonl {demo / 'records.jsonl'}", flush=True)
    print("demo: Modbus TCP on 127.0.0.1:1502 while it runs, e.g. "
          "mbpoll -m tcp -p 1502 -t 3 -r 1 -c 8 127.0.0.1", flush=True)
    r = subprocess.run([str(ranged), "-c", str(config), "--console", "--jsonl", str(demo / "records.jsonl")])
    if r.returncode != 0:
        return r.returncode
    truth = [json.loads(x) for x in (demo / "truth.jsonl").read_text().splitlines()]
    records = [json.loads(x) for x in (demo / "records.jsonl").read_text().splitlines()]
    errs = sorted(abs(rec["objects"][0]["distance_m"] - t["objects"][0]["distance_m"]) / t["objects"][0]["distance_m"]
                  for rec, t in zip(records, truth, strict=False)
                  if rec["objects"] and rec["objects"][0]["distance_m"] is not None and t["objects"])
    crossings = [c for t in truth for c in t["crossings"]]
    true_in = sum(c["direction"] == "in" for c in crossings)
    true_out = len(crossings) - true_in
    door = records[-1]["lines"][0]
    print(f"demo: {len(records)} frames; distance error median {100 * errs[len(errs) // 2]:.2f} % "
          f"(moving object, 3-frame filter lag included); door counted in {door['in']} out {door['out']} "
          f"(truth in {true_in} out {true_out})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
