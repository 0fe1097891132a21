#!/usr/bin/env python3
"""The counting peers beside ranged, on the same recordings and the same MOG2 detections (make bench).

Runs in the bench's own environment (.venv-bench: supervision, trackers), never the product's. Reads a spec that
tools/bench.py writes (per scene: the video, the line, the anchor, the truth's crossing events and ranged's own
events and times), and prints one table row per scene and counter:

- ranged: the daemon itself (its records' crossing events), with every stage of its own;
- supervision LineZone with ByteTrack (Roboflow's `trackers` package), fed the detections below;
- a classic centroid tracker (nearest centroid within 80 px, 5 frames of absence), crossing by the segment
  between its last two centroids, fed the same detections.

The peers' detections are the daemon's MOG2 stage as a peer is given it: OpenCV MOG2 (history 500, variance
threshold 16, shadows marked and dropped) at half resolution, a 3x3 opening and a 7x7 closing, outer contours of
at least min_area_px, their boxes at full resolution. What ranged does after that stage (shadow regions inside a
person kept, pieces of a person joined, shared blobs) is its counting, so it is in ranged's row only.
Scored per event like the tests (direction, frame within 5).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import score_crossings as sc  # noqa: E402


def cross(a: np.ndarray, b: np.ndarray) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def side(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> int:
    return 1 if cross(b - a, p - a) > 0 else -1


def crosses(p1: np.ndarray, p2: np.ndarray, a: np.ndarray, b: np.ndarray) -> bool:
    d1, d2 = cross(b - a, p1 - a), cross(b - a, p2 - a)
    d3, d4 = cross(p2 - p1, a - p1), cross(p2 - p1, b - p1)
    return d1 * d2 < 0 and d3 * d4 < 0


def detections(video: str, scale: float = 0.5, min_area_px: int = 400) -> tuple[list[np.ndarray], float]:
    """Boxes (x1, y1, x2, y2) per frame, full resolution; and the detector's median ms per frame."""
    cap = cv2.VideoCapture(video)
    mog2 = cv2.createBackgroundSubtractorMOG2(500, 16, True)
    k3 = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3))
    k7 = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (7, 7))
    out, times = [], []
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        t0 = time.perf_counter()
        small = cv2.resize(frame, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
        fg = mog2.apply(small)
        _, fg = cv2.threshold(fg, 200, 255, cv2.THRESH_BINARY)
        fg = cv2.morphologyEx(fg, cv2.MORPH_OPEN, k3)
        fg = cv2.morphologyEx(fg, cv2.MORPH_CLOSE, k7)
        contours, _ = cv2.findContours(fg, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        boxes = []
        for c in contours:
            if cv2.contourArea(c) < min_area_px * scale * scale:
                continue
            x, y, w, h = cv2.boundingRect(c)
            boxes.append([x / scale, y / scale, (x + w) / scale, (y + h) / scale])
        times.append((time.perf_counter() - t0) * 1000)
        out.append(np.array(boxes, dtype=np.float32).reshape(-1, 4))
    return out, float(np.median(times)) if times else float("nan")


def anchor_of(box: np.ndarray, anchor: str) -> np.ndarray:
    x = (box[0] + box[2]) / 2
    return np.array([x, box[3] if anchor == "bottom" else (box[1] + box[3]) / 2], dtype=np.float64)


def centroid_tracker(dets: list[np.ndarray], a: np.ndarray, b: np.ndarray, anchor: str,
                     max_distance: float = 80, max_absent: int = 5) -> tuple[list[sc.Event], list[float]]:
    objects: dict[int, np.ndarray] = {}
    absent: dict[int, int] = {}
    next_id = 0
    events, times = [], []
    for f, boxes in enumerate(dets):
        t0 = time.perf_counter()
        pts = [anchor_of(bx, anchor) for bx in boxes]
        ids = list(objects)
        used_o, used_p = set(), set()
        if ids and pts:
            d = np.linalg.norm(np.array([objects[i] for i in ids])[:, None, :] - np.array(pts)[None, :, :], axis=2)
            for r in d.min(axis=1).argsort():
                c = int(d[r].argmin())
                if r in used_o or c in used_p or d[r, c] > max_distance:
                    continue
                oid = ids[r]
                if crosses(objects[oid], pts[c], a, b):
                    events.append(sc.Event(f, "in" if side(pts[c], a, b) > 0 else "out"))
                objects[oid], absent[oid] = pts[c], 0
                used_o.add(r)
                used_p.add(c)
        for r, oid in enumerate(ids):
            if r not in used_o:
                absent[oid] += 1
                if absent[oid] > max_absent:
                    del objects[oid], absent[oid]
        for c, p in enumerate(pts):
            if c not in used_p:
                objects[next_id], absent[next_id] = p, 0
                next_id += 1
        times.append((time.perf_counter() - t0) * 1000)
    return events, times


def bytetrack_linezone(dets: list[np.ndarray], a: np.ndarray, b: np.ndarray, anchor: str,
                       fps: float) -> tuple[list[sc.Event], list[float]]:
    import supervision as sv
    from trackers import ByteTrackTracker

    tracker = ByteTrackTracker(frame_rate=fps)
    pos = sv.Position.BOTTOM_CENTER if anchor == "bottom" else sv.Position.CENTER
    zone = sv.LineZone(start=sv.Point(float(a[0]), float(a[1])), end=sv.Point(float(b[0]), float(b[1])),
                       triggering_anchors=[pos])
    events, times = [], []
    for f, boxes in enumerate(dets):
        t0 = time.perf_counter()
        d = sv.Detections(xyxy=boxes.astype(np.float32), confidence=np.ones(len(boxes), dtype=np.float32),
                          class_id=np.zeros(len(boxes), dtype=int))
        tracked = tracker.update(d)
        crossed_in, crossed_out = zone.trigger(tracked)
        for k in np.flatnonzero(crossed_in | crossed_out):
            # The direction in ranged's terms: the side of the line the object is on now.
            events.append(sc.Event(f, "in" if side(anchor_of(tracked.xyxy[k], anchor), a, b) > 0 else "out"))
        times.append((time.perf_counter() - t0) * 1000)
    return events, times


def row(scene: str, counter: str, truth: list[sc.Event], events: list[sc.Event], ms: str) -> str:
    s = sc.score(truth, events, 5)
    return (f"| {scene} | {counter} | {s['f1']:.3f} | {s['precision']:.3f} | {s['recall']:.3f} | "
            f"{s['truth_in']}/{s['truth_out']} | {s['counted_in']}/{s['counted_out']} | {ms} |")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("spec", type=Path)
    args = ap.parse_args(argv)
    spec = json.loads(args.spec.read_text(encoding="utf-8"))
    print("| recording | counter | F1 | precision | recall | truth in/out | counted in/out | ms per frame |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for scene in spec["scenes"]:
        truth = [sc.Event(f, d) for f, d in scene["truth"]]
        a, b = np.array(scene["from_px"], float), np.array(scene["to_px"], float)
        r = scene["ranged"]
        print(row(scene["name"], "ranged (the daemon, defaults)", truth, [sc.Event(f, d) for f, d in r["events"]],
                  f"{r['motion_ms']:.2f} (p99 {r['motion_p99_ms']:.2f}): every stage, MOG2 included"))
        dets, det_ms = detections(scene["video"])
        peers = (("supervision 0.33 LineZone + ByteTrack (trackers)",
                  bytetrack_linezone(dets, a, b, scene["anchor"], scene["fps"])),
                 ("centroid tracker (80 px, 5 frames)", centroid_tracker(dets, a, b, scene["anchor"])))
        for name, (events, times) in peers:
            t = np.array(times)
            print(row(scene["name"], name, truth, events,
                      f"{det_ms:.2f} detector + {np.median(t):.2f} (p99 {np.percentile(t, 99):.2f}) tracker"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
