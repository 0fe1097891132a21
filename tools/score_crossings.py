#!/usr/bin/env python3
"""Scores a counter per crossing event against a hand-made truth file (tests/data/crossings/*/truth.csv).

An event is one of the record's `events` (the frame on which the object crossed); records without that key (a
peer's, or an older daemon's) give one per rise of a line's `in` or `out` count, at the record's frame.
Each truth crossing (frame, direction) is matched to at most one event of the same
direction within the tolerance (nearest first); unmatched events are false counts, unmatched truth crossings
misses. Prints precision, recall, F1 and the totals.

  tools/score_crossings.py --truth tests/data/crossings/crowd_topdown/truth.csv --records out.jsonl \
      --line door --in-is down
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from dataclasses import dataclass
from pathlib import Path

# The hand-annotated real recordings (tests/data/crossings/NAME/README.md): the video under ../shared/data, the
# counting line and anchor the truth was made for, and the truth's direction that the line counts as "in". Tests
# and the bench run the daemon on these with the default motion settings: only the line is the scene's.
SCENES: dict[str, dict] = {
    "hallway": {"video": ("video", "hallway.mpg"), "from_px": (0, 240), "to_px": (383, 240), "anchor": "bottom",
                "in_is": "down"},
    "crowd_topdown": {"video": ("video", "crowd_topdown.mp4"), "from_px": (0, 460), "to_px": (1279, 460),
                      "anchor": "centre", "in_is": "down"},
}
LINE_NAME = "door"


def scene_config(name: str, video: Path) -> str:
    """The daemon's config for a scene: its video, motion with defaults but the anchor, its line."""
    sc = SCENES[name]
    return (f'[camera]\nsource = "file:{video}"\n[motion]\nenabled = true\nanchor = "{sc["anchor"]}"\n'
            f'[[line]]\nname = "{LINE_NAME}"\nfrom_px = [{sc["from_px"][0]}, {sc["from_px"][1]}]\n'
            f'to_px = [{sc["to_px"][0]}, {sc["to_px"][1]}]\n')


def truth_path(name: str) -> Path:
    return Path(__file__).resolve().parents[1] / "tests" / "data" / "crossings" / name / "truth.csv"


@dataclass(frozen=True)
class Event:
    frame: int
    direction: str  # "in" or "out"


def truth_events(path: Path, in_is: str) -> list[Event]:
    events = []
    with path.open(newline="", encoding="utf-8") as f:
        for row in csv.DictReader(f):
            events.append(Event(int(row["frame"]), "in" if row["direction"] == in_is else "out"))
    return events


def counted_events(records: Path, line: str) -> list[Event]:
    events: list[Event] = []
    last = {"in": 0, "out": 0}
    for text in records.read_text(encoding="utf-8").splitlines():
        if not text.strip():
            continue
        r = json.loads(text)
        events += [Event(e["frame"], e["dir"]) for e in r.get("events", []) if e["line"] == line]
        for ln in r["lines"]:
            if ln["name"] != line:
                continue
            for d in ("in", "out"):
                if "events" not in r:
                    events += [Event(r["frame"], d)] * max(0, ln[d] - last[d])
                last[d] = ln[d]
    return events


def score(truth: list[Event], counted: list[Event], tolerance: int) -> dict[str, float]:
    unmatched = list(counted)
    hits = 0
    for t in sorted(truth, key=lambda e: e.frame):
        near = [c for c in unmatched if c.direction == t.direction and abs(c.frame - t.frame) <= tolerance]
        if near:
            unmatched.remove(min(near, key=lambda c: abs(c.frame - t.frame)))
            hits += 1
    p = hits / len(counted) if counted else 1.0
    r = hits / len(truth) if truth else 1.0
    f1 = 2 * p * r / (p + r) if p + r else 0.0
    return {"precision": p, "recall": r, "f1": f1, "hits": hits, "truth": len(truth), "counted": len(counted),
            "truth_in": sum(e.direction == "in" for e in truth), "truth_out": sum(e.direction == "out" for e in truth),
            "counted_in": sum(e.direction == "in" for e in counted),
            "counted_out": sum(e.direction == "out" for e in counted)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--truth", type=Path, required=True)
    ap.add_argument("--records", type=Path, required=True, help="the daemon's --jsonl output")
    ap.add_argument("--line", required=True, help="the counting line's name in the config")
    ap.add_argument("--in-is", required=True, help="the truth's direction that the line counts as in")
    ap.add_argument("--tolerance", type=int, default=5, help="frames between the truth and the count (default 5)")
    args = ap.parse_args(argv)
    s = score(truth_events(args.truth, args.in_is), counted_events(args.records, args.line), args.tolerance)
    json.dump(s, sys.stdout)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
