#!/usr/bin/env python3
"""make bench: speed, memory and accuracy tables, each row beside its baseline from the same run.

Speed rows come from build/ranged_bench pinned to one core (taskset -c 0), one process per pipeline, so
peak RSS is that pipeline's own. Accuracy rows come from the real daemon (--fast) against the ground
truth of synthesized recordings. Recordings are rendered once into --cache and reused.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "host"))

from rangecfg import synth  # noqa: E402
from rangecfg.demo_object import object_toml, red_box  # noqa: E402

sys.path.insert(0, str(ROOT / "tools"))
from platforms import CACHE as PLATFORMS_CACHE  # noqa: E402  (make test-platforms' arm64 builds)

# The demo class with a V floor of 40 under its 50: in the accuracy table's 0.25x exposure row about half of
# the near box's pixels and nearly all of the far box's are darker than V 50, and most clear V 40.
MONO_OBJECT = object_toml(red_box(v_min=40))
# The demo class as tests/integration/test_stereo.py has it (named "red", S 100 and V 40, which its 0.25x
# recording needs); the stereo rows here render at 1x, where the box clears the demo's floors as well.
STEREO_OBJECT = object_toml(red_box(name="red", s_min=100, v_min=40))

# The demo box found by method edges instead: its face is square, and that shape is all edges knows of it.
EDGES_BOX = {"name": "red_box", "method": "edges", "size_m": red_box()["size_m"], "other_size_m": red_box()["size_m"],
             "shape": "rectangle"}

# (The object tables have no braces: these stay format templates.)
MONO_CONFIG = """
[camera]
source = "file:{video}"
calibration = "{calib}"

""" + MONO_OBJECT + """
[motion]
enabled = {motion}

{lines}
"""


def recording(cache: Path, preset: str, size: str = "640x480", exposure: float = 1.0, frames: int | None = None,
              seed: int = 1) -> dict:
    scene = synth.load_scene(preset)
    w, h = (int(v) for v in size.split("x"))
    synth.resize_scene(scene, w, h)
    scene.camera.exposure_gain = exposure
    scene.seed = seed
    if frames:
        scene.frames = frames
    # Keyed on the scene itself, so a changed preset is rendered anew.
    digest = hashlib.sha256(json.dumps(synth.scene_to_dict(scene), sort_keys=True).encode()).hexdigest()[:12]
    out = cache / f"{preset}-{size}-{exposure}-{digest}"
    info_path = out / "info.json"
    if info_path.is_file():
        return json.loads(info_path.read_text())
    print(f"bench: rendering {preset} {size} exposure {exposure}x", file=sys.stderr, flush=True)
    info = synth.render_scene(scene, out)
    info["lines"] = scene.lines
    info_path.write_text(json.dumps(info))
    return info


def config_for(tmp: Path, info: dict, motion: bool) -> Path:
    lines = "".join(
        f'[[line]]\nname = "{ln["name"]}"\nfrom_px = {list(ln["from_px"])}\nto_px = {list(ln["to_px"])}\n'
        for ln in info.get("lines", []))
    p = tmp / f"cfg-{abs(hash((info['source'], motion)))}.toml"
    p.write_text(MONO_CONFIG.format(video=info["source"][5:], calib=info["calibration"],
                                    motion="true" if motion else "false", lines=lines if motion else ""))
    return p


def pinned(cmd: list[str]) -> list[str]:
    return (["taskset", "-c", "0"] if shutil.which("taskset") else []) + cmd


def run_bench(build: Path, pipeline: str, info: dict, cfg: Path) -> dict:
    cmd = pinned([str(build / "ranged_bench"), "--pipeline", pipeline, "--source", info["source"], "-c", str(cfg),
                  "--calibration", info["calibration"]])
    r = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if r.returncode != 0:
        raise SystemExit(f"bench: {' '.join(cmd)} failed:\n{r.stderr}")
    return json.loads(r.stdout)


def _edges_config(cfg: Path, out: Path) -> Path:
    """cfg, a MONO_CONFIG, with its demo class found by method edges instead (EDGES_BOX), written to out."""
    text = cfg.read_text()
    if MONO_OBJECT not in text:
        raise SystemExit(f"bench: {cfg} has no demo class to replace with method edges")
    out.write_text(text.replace(MONO_OBJECT, object_toml(EDGES_BOX)))
    return out


def _speed_row(name: str, size: str, ours: dict, base_name: str, base: dict) -> str:
    """One row of the speed table: a pipeline's ranged_bench result beside its baseline's."""
    stages = ", ".join(f"{k} {v['median_ms']:.2f}/{v['p99_ms']:.2f}" for k, v in ours["stages"].items())
    return (f"| {name}; stages median/p99 ms: {stages} | {size} | "
            f"{ours['median_ms']:.3f} | {ours['p99_ms']:.3f} | {ours['fps']:.0f} | {ours['peak_rss_mb']:.0f} | "
            f"{base_name} | {base['median_ms']:.3f} | {base['p99_ms']:.3f} | "
            f"{base['median_ms'] / max(ours['median_ms'], 1e-9):.2f}x |")


def speed_table(build: Path, cache: Path, tmp: Path) -> list[str]:
    rows = ["| pipeline (stages) | size | median ms | p99 ms | fps | peak RSS MB | baseline | baseline median ms "
            "| baseline p99 ms | ratio (baseline / ours) |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    pairs = [("mono", "paper", "distances", False), ("motion", "mog2", "crossing", True)]
    stage_names = {"mono": "detect (1/4-scale HSV, open, blobs) + measure (ROI mask, sub-pixel edges, undistort, Z)",
                   "motion": "MOG2 at 1/2 scale, shadows dropped, open/close, blobs, tracker, line crossings"}
    for size in ("640x480", "1280x720"):
        for ours, base, preset, motion in pairs:
            info = recording(cache, preset, size)
            cfg = config_for(tmp, info, motion)
            a = run_bench(build, ours, info, cfg)
            b = run_bench(build, base, info, cfg)
            base_name = {"paper": "paper mono pipeline (median 3x3, R-grey, Otsu, open/close, Canny, contours, box)",
                         "mog2": "OpenCV MOG2 alone, full resolution"}[base]
            rows.append(_speed_row(f"{ours}: {stage_names[ours]}", size, a, base_name, b))
            if ours == "mono":
                # Method edges on the same frames, the box as a square outline (it is opt-in, per class).
                e = run_bench(build, ours, info, _edges_config(cfg, tmp / "cfg-edges.toml"))
                rows.append(_speed_row("mono, method edges (colour Sobel, Canny at up to 3 levels, outlines, shape "
                                       "check, gradient-peak edges)", size, e, base_name, b))
    return rows


def daemon_run(build: Path, cfg: Path, tmp: Path, pin: bool = False) -> tuple[list[dict], dict]:
    """The daemon's records of a recording and its summary (processing median and p99); pin: on core 0."""
    out, summary = tmp / "records.jsonl", tmp / "summary.json"
    cmd = [str(build / "ranged"), "-c", str(cfg), "--fast", "--jsonl", str(out), "--summary-json", str(summary)]
    r = subprocess.run(pinned(cmd) if pin else cmd, capture_output=True, text=True, check=False)
    if r.returncode != 0:
        raise SystemExit(f"bench: ranged failed on {cfg}:\n{r.stderr}")
    return [json.loads(x) for x in out.read_text().splitlines()], json.loads(summary.read_text())


def daemon_records(build: Path, cfg: Path, tmp: Path) -> list[dict]:
    return daemon_run(build, cfg, tmp)[0]


def _settled(truth: list[dict], i: int) -> bool:
    """A settled frame of a hold: the object has not moved for 3 frames. The scene jumps between holds within
    one exposure; the frames of a jump mix two positions and the temporal filter's lag."""
    o = truth[i]["objects"]
    return i >= 2 and bool(o) and all(
        truth[j]["objects"] and truth[j]["objects"][0]["bbox"] == o[0]["bbox"]
        and truth[j]["objects"][0]["distance_m"] == o[0]["distance_m"] for j in (i - 1, i - 2))


def _errors(truth: list[dict], idx: list[int], measured: list[float | None]) -> tuple[float, list[float]]:
    """Percentage of frames measured, and the sorted absolute errors in percent."""
    e = []
    for i in idx:
        d = measured[i]
        if d is not None:
            z = truth[i]["objects"][0]["distance_m"]
            e.append(abs(d - z) / z * 100)
    return 100 * len(e) / len(idx), sorted(e)


def _median_cell(v: list[float]) -> str:
    return f"{statistics.median(v):.2f}" if v else "-"


def _q(e: list[float], p: float) -> str:
    return f"{e[min(len(e) - 1, int(p * len(e)))]:.2f}" if e else "-"


def accuracy_table(build: Path, cache: Path, tmp: Path) -> list[str]:
    bands = [(0.5, 1.0), (1.0, 2.0), (2.0, 3.0 + 1e-9), (3.0 + 1e-9, 5.0 + 1e-9)]
    rows = ["| exposure | distance band m | frames | ours: measured % | ours: median abs error % | ours: p90 % "
            "| paper: measured % | paper: median abs error % | paper: p90 % |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for exposure in (1.0, 0.25, 4.0):
        info = recording(cache, "distances", exposure=exposure)
        cfg = config_for(tmp, info, False)
        ours = [r["objects"][0]["distance_m"] if r["objects"] else None for r in daemon_records(build, cfg, tmp)]
        paper = [f["distance_m"] for f in run_bench(build, "paper", info, cfg)["frames"]]
        truth = [json.loads(x) for x in Path(info["truth"]).read_text().splitlines()]
        for lo, hi in bands:
            idx = [i for i, t in enumerate(truth) if t["objects"] and lo <= t["objects"][0]["distance_m"] < hi
                   and t["objects"][0]["in_full_view"] and _settled(truth, i)]
            if not idx:
                continue
            m_o, e_o = _errors(truth, idx, ours)
            m_p, e_p = _errors(truth, idx, paper)
            med_o, med_p = _median_cell(e_o), _median_cell(e_p)
            rows.append(f"| {exposure}x | {lo:.1f}-{hi:.1f} | {len(idx)} | {m_o:.0f} | {med_o} | {_q(e_o, 0.9)} | "
                        f"{m_p:.0f} | {med_p} | {_q(e_p, 0.9)} |")
    empty = recording(cache, "empty")
    cfg = config_for(tmp, empty, False)
    recs = daemon_records(build, cfg, tmp)
    false_objects = sum(len(r["objects"]) for r in recs)
    rows.append("")
    rows.append(f"Empty noisy scene with 3 % lighting flicker: {false_objects} false objects in {len(recs)} frames.")
    erecs = daemon_records(build, _edges_config(cfg, tmp / "empty-edges.toml"), tmp)
    rows.append(f"The same with method edges (the box as a square outline): "
                f"{sum(len(r['objects']) for r in erecs)} false objects in {len(erecs)} frames.")
    return rows


def _opencv_marker_peer(info: dict, refine: str, size_m: float) -> tuple[list[float | None], list[float]]:
    """What a user would write with OpenCV alone: ArucoDetector with its own corner refinement, solvePnP
    IPPE_SQUARE with the calibration, z of the marker's centre; one thread. Distances and ms per frame."""
    import cv2
    import numpy as np

    cv2.setNumThreads(1)
    fs = cv2.FileStorage(str(info["calibration"]), cv2.FILE_STORAGE_READ)
    k, d = fs.getNode("camera_matrix").mat(), fs.getNode("distortion_coefficients").mat()
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = getattr(cv2.aruco, f"CORNER_REFINE_{refine}")
    det = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50), params)
    h = size_m / 2
    square = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]], np.float64)
    cap = cv2.VideoCapture(info["source"][5:])
    out: list[float | None] = []
    ms: list[float] = []
    while True:
        ok, img = cap.read()
        if not ok:
            break
        t0 = time.perf_counter()
        corners, ids, _ = det.detectMarkers(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY))
        z = None
        for c, i in zip(corners, ids.ravel() if ids is not None else [], strict=False):
            if i == 7:
                ok2, _, tvec = cv2.solvePnP(square, c.reshape(4, 2).astype(np.float64), k, d,
                                            flags=cv2.SOLVEPNP_IPPE_SQUARE)
                z = float(tvec[2, 0]) if ok2 else None
        ms.append((time.perf_counter() - t0) * 1000)
        out.append(z)
    return out, ms


def methods_table(build: Path, cache: Path, tmp: Path) -> list[str]:
    """Mono per method on synthesized holds: hsv and difference on the 0.20 m red box (distances preset), marker on
    a 0.15 m ArUco marker facing the camera and turned 45 degrees (marker preset), beside OpenCV's own marker
    pipeline with its corner refinements; measured %, median and p90 absolute error, ms per frame on one core."""
    rows = ["| method | scene | exposure | distance band m | frames | measured % | median abs error % | p90 % "
            "| extra objects | ms per frame median | p99 |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    bands = ((0.0, 1.0), (1.0, 3.0), (3.0, 5.0))
    box = red_box(v_min=40)
    colour = {"hsv": box, "difference": {"name": "red_box", "method": "difference", "channel": "red",
                                         "size_m": box["size_m"]},
              "edges": EDGES_BOX}
    tag = {"name": "tag", "method": "marker", "marker_id": 7, "size_m": 0.15}
    for exposure in (1.0, 0.25, 4.0):
        for scene, classes in (("distances", colour), ("marker", {"marker": tag})):
            info = recording(cache, scene, exposure=exposure)
            truth = [json.loads(x) for x in Path(info["truth"]).read_text().splitlines()]
            idx = [i for i, t in enumerate(truth) if t["objects"] and t["objects"][0]["in_full_view"]
                   and t["objects"][0]["distance_m"] <= 5.0 + 1e-9 and _settled(truth, i)]
            results: dict[str, tuple[list[float | None], float, float]] = {}
            extra: dict[str, list[int]] = {}  # per frame, the objects beyond the one object in the scene
            for name, obj in classes.items():
                cfg = tmp / "method.toml"
                cfg.write_text(f'[camera]\nsource = "{info["source"]}"\ncalibration = "{info["calibration"]}"\n\n'
                               + object_toml(obj))
                recs, summ = daemon_run(build, cfg, tmp, pin=True)
                results[f"ours, {name}"] = ([r["objects"][0]["distance_m"] if r["objects"] else None for r in recs],
                                            summ["processing_ms"]["median"], summ["processing_ms"]["p99"])
                extra[f"ours, {name}"] = [max(0, len(r["objects"]) - 1) for r in recs]
            if scene == "marker":
                for refine in ("SUBPIX", "APRILTAG"):
                    z, ms = _opencv_marker_peer(info, refine, tag["size_m"])
                    ms.sort()
                    results[f"OpenCV ArucoDetector ({refine.lower()}) + solvePnP IPPE_SQUARE"] = (
                        z, statistics.median(ms), ms[min(len(ms) - 1, int(0.99 * len(ms)))])
            for name, (measured, med_ms, p99_ms) in results.items():
                for lo, hi in bands:
                    band = [i for i in idx if lo < truth[i]["objects"][0]["distance_m"] <= hi + 1e-9]
                    if not band:
                        continue
                    m, e = _errors(truth, band, measured)
                    med = _median_cell(e)
                    more = str(sum(extra[name][i] for i in band)) if name in extra else "-"
                    rows.append(f"| {name} | {scene} | {exposure}x | {lo:g}-{hi:g} | {len(band)} | {m:.0f} | {med} | "
                                f"{_q(e, 0.9)} | {more} | {med_ms:.2f} | {p99_ms:.2f} |")
    return rows


def chessboard_table(build: Path, tmp: Path) -> list[str]:
    """The board of OpenCV's real chessboard photos ranged by method edges, by a colour class for its white paper,
    and by the plain outline method on the same colour mask (tools/chessboard_views.py)."""
    import chessboard_views as cbv

    data = Path(os.environ.get("RANGED_SHARED_DATA", ROOT.parent / "shared" / "data")) / "opencv-stereo-calib"
    if not data.is_dir():
        return [f"(skipped: {data} not found)"]
    results = {m: cbv.range_views(build / "ranged", m, data, tmp) for m in cbv.CLASSES}
    calib = data / "left_intrinsics.yml"
    plain = _plain_outline([data / r.view.file for r in results["hsv"]], calib, cbv.CLASSES["hsv"])
    results["plain outline (OpenCV minAreaRect, same colour mask)"] = [
        cbv.Result(r.view, d, False, 0, 0.0) for r, d in zip(results["hsv"], plain, strict=True)]
    rows = cbv.table(results)
    rows.append("")
    rows.append("| method | views found (of 13) | within 20 deg found (of 4) | median abs error vs pinhole %, whole "
                "views | median abs error vs z %, whole views within 20 deg | ms per photo (one cold frame; steady "
                "ms above) |")
    rows.append("| --- | --- | --- | --- | --- | --- |")
    for m, rs in results.items():
        found = [r for r in rs if r.distance_m is not None]
        frontal = [r for r in found if r.view.tilt_deg <= cbv.FRONTAL_DEG]
        # Errors only where the whole board is in the photo: a cut-off one is measured from what is seen.
        ph = [abs(r.error_pct(r.view.pinhole_m)) for r in found if r.view.inside]
        zz = [abs(r.error_pct(r.view.z_m)) for r in frontal if r.view.inside]
        ms = _median_cell([r.ms for r in rs]) if rs[0].ms else "-"
        rows.append(f"| {m} | {len(found)} | {len(frontal)} | {_median_cell(ph)} | {_median_cell(zz)} | {ms} |")
    return rows


OUTLINE_ANGLES = {1: 0.0, 2: 25.0, 3: -40.0}  # synth's outline preset: object id -> its turn, degrees


def _plain_outline(frames: list[Path], calib: Path, obj: dict) -> list[float | None]:
    """The plain outline method a user would write with OpenCV: the class's HSV mask, its largest outer contour
    (undistorted), cv2.minAreaRect, the side nearer the image's horizontal as the width, D = f L / w."""
    import cv2
    import numpy as np

    fs = cv2.FileStorage(str(calib), cv2.FILE_STORAGE_READ)
    k, d = fs.getNode("camera_matrix").mat(), fs.getNode("distortion_coefficients").mat()
    (h0, s0, v0), (h1, s1, v1) = obj["hsv_min"], obj["hsv_max"]
    out: list[float | None] = []
    for f in frames:
        hsv = cv2.cvtColor(cv2.imread(str(f)), cv2.COLOR_BGR2HSV)
        mask = cv2.inRange(hsv, (h0, s0, v0), (179, s1, v1)) | cv2.inRange(hsv, (0, s0, v0), (h1, s1, v1))
        contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        if not contours:
            out.append(None)
            continue
        c = max(contours, key=cv2.contourArea).reshape(-1, 1, 2).astype(np.float64)
        und = cv2.undistortPoints(c, k, d, P=k).astype(np.float32)
        p = cv2.boxPoints(cv2.minAreaRect(und))
        a, b = p[1] - p[0], p[2] - p[1]  # two sides of the rectangle; the width is the one nearer horizontal
        side = float(np.hypot(*a)) if abs(a[0]) >= abs(a[1]) else float(np.hypot(*b))
        out.append(float(k[0, 0]) * obj["size_m"] / side if side > 0 else None)
    return out


def _class_config(tmp: Path, info: dict, obj: dict) -> Path:
    """A config of the recording's camera and one object class."""
    cfg = tmp / "outline.toml"
    cfg.write_text(f'[camera]\nsource = "{info["source"]}"\ncalibration = "{info["calibration"]}"\n\n'
                   + object_toml(obj))
    return cfg


def outline_table(build: Path, cache: Path, tmp: Path) -> list[str]:
    """Mono on printed, turned boxes (synth preset outline): the daemon's outline measurement beside the plain
    OpenCV outline method and the first paper's pipeline, at three exposures."""
    box = red_box(size_m=synth.OUTLINE_BOX_M[0], v_min=40)
    variants = {"ours": box, "ours + other_size_m": {**box, "other_size_m": synth.OUTLINE_BOX_M[1]},
                "ours, method difference": {"name": "red_box", "method": "difference", "channel": "red",
                                            "size_m": synth.OUTLINE_BOX_M[0], "other_size_m": synth.OUTLINE_BOX_M[1]},
                "ours, method edges": {"name": "red_box", "method": "edges", "size_m": synth.OUTLINE_BOX_M[0],
                                       "other_size_m": synth.OUTLINE_BOX_M[1], "shape": "rectangle"}}
    names = [*variants, "plain outline (OpenCV minAreaRect)", "paper"]
    head = " | ".join(f"{n}: measured % / median % / p90 %" for n in names)
    rows = [f"| exposure | turn deg | frames | {head} |",
            "| --- | --- | --- | " + " | ".join("---" for _ in names) + " |"]
    for exposure in (1.0, 0.25, 4.0):
        info = recording(cache, "outline", exposure=exposure)
        truth = [json.loads(x) for x in Path(info["truth"]).read_text().splitlines()]
        measured: dict[str, list[float | None]] = {}
        for name, obj in variants.items():
            measured[name] = [r["objects"][0]["distance_m"] if r["objects"] else None
                              for r in daemon_records(build, _class_config(tmp, info, obj), tmp)]
        frames_dir = Path(info["source"][5:]).parent
        video = Path(info["source"][5:])
        if video.suffix == ".mkv":  # the plain method reads frames; decode the lossless video once
            import cv2

            frames_dir = video.parent / "frames-decoded"
            if not (frames_dir / ".ok").is_file():
                frames_dir.mkdir(exist_ok=True)
                cap = cv2.VideoCapture(str(video))
                i = 0
                while True:
                    ok, img = cap.read()
                    if not ok:
                        break
                    cv2.imwrite(str(frames_dir / f"frame_{i:06d}.png"), img)
                    i += 1
                (frames_dir / ".ok").write_text("")
        measured[names[-2]] = _plain_outline(sorted(frames_dir.glob("frame_*.png")), Path(info["calibration"]), box)
        paper = run_bench(build, "paper", info, _class_config(tmp, info, box))
        measured["paper"] = [f["distance_m"] for f in paper["frames"]]
        for oid, angle in OUTLINE_ANGLES.items():
            idx = [i for i, t in enumerate(truth) if t["objects"] and t["objects"][0]["id"] == oid
                   and t["objects"][0]["in_full_view"] and _settled(truth, i)]
            if not idx:
                continue
            cells = []
            for n in names:
                m, e = _errors(truth, idx, measured[n])
                cells.append(f"{m:.0f} / {statistics.median(e):.2f} / {_q(e, 0.9)}" if e else f"{m:.0f} / - / -")
            rows.append(f"| {exposure}x | {angle:g} | {len(idx)} | " + " | ".join(cells) + " |")
    return rows


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_listening(port: int, tries: int) -> None:
    """Until the daemon accepts on port (tries x 20 ms at most; the client then finds out)."""
    import socket

    for _ in range(tries):
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.02)


def _poll_clients(port: int, n: int, seconds: float, rtts: list[float]) -> None:
    import socket
    import struct
    import threading

    def one(k: int) -> None:
        with socket.create_connection(("127.0.0.1", port), timeout=2) as s:
            s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            period = 0.01  # 100 Hz, as a PLC scan
            t_end = time.monotonic() + seconds
            next_t = time.monotonic()
            tid = 0
            while time.monotonic() < t_end:
                tid = (tid + 1) & 0xFFFF
                t0 = time.perf_counter()
                s.sendall(struct.pack(">HHHBBHH", tid, 0, 6, 1, 4, 0, 8))
                got = b""
                while len(got) < 25:
                    got += s.recv(64)
                rtts.append((time.perf_counter() - t0) * 1000)
                next_t += period
                time.sleep(max(0.0, next_t - time.monotonic()))

    threads = [threading.Thread(target=one, args=(k,)) for k in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()


def modbus_table(build: Path, cache: Path, tmp: Path) -> list[str]:
    import re

    info = recording(cache, "demo")
    rows = ["| clients polling at 100 Hz | requests | RTT median ms | RTT p99 ms | frame loop median ms | "
            "frame loop p99 ms |", "| --- | --- | --- | --- | --- | --- |"]
    for n in (0, 1, 8):
        port = _free_port()
        cfg = config_for(tmp, info, True)
        cfg.write_text(cfg.read_text() + f'\n[outputs.modbus]\ntcp = "127.0.0.1:{port}"\n')
        daemon = subprocess.Popen(pinned([str(build / "ranged"), "-c", str(cfg), "--frames", "300"]),
                                  stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        _wait_listening(port, 200)
        rtts: list[float] = []
        if n:
            _poll_clients(port, n, 8.0, rtts)
        daemon.wait(timeout=60)
        err = daemon.stderr.read()
        m = re.search(r"processing median ([0-9.]+) ms, p99 ([0-9.]+) ms", err)
        rtts.sort()
        med = f"{rtts[len(rtts) // 2]:.3f}" if rtts else "-"
        p99 = f"{rtts[min(len(rtts) - 1, int(0.99 * len(rtts)))]:.3f}" if rtts else "-"
        rows.append(f"| {n} | {len(rtts)} | {med} | {p99} | {m.group(1) if m else '?'} | {m.group(2) if m else '?'} |")
    return rows


def _viewers(port: int, n: int, running, latencies_ms: list[float], frames: list[int]) -> None:
    """n viewers as the page is one: each asks for the next view frame as soon as it has the last, while
    running() says the daemon runs."""
    import threading
    import urllib.request

    def one() -> None:
        while running():
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/api/frame.jpg", timeout=5) as r:
                    r.read()
                    got = time.monotonic_ns()  # CLOCK_MONOTONIC, the daemon's clock for a frame's arrival
                    arrival = int(r.headers.get("X-Frame-Arrival-Ns", "0"))
                    if arrival:
                        latencies_ms.append((got - arrival) / 1e6)
                        frames.append(int(r.headers.get("X-Frame", "-1")))
            except OSError:
                time.sleep(0.05)

    threads = [threading.Thread(target=one) for _ in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()


def http_table(build: Path, cache: Path, tmp: Path, rounds: int = 3) -> list[str]:
    import statistics

    info = recording(cache, "demo")
    rows = ["| viewers | frame loop median ms | frame loop mean ms | frame loop p99 ms | median vs 0 viewers | "
            "view frames received a round | view latency median ms | view latency p99 ms |",
            "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    counts = (0, 1, 4)
    runs: dict[int, dict[str, list]] = {n: {k: [] for k in ("median", "mean", "p99", "lat", "frames")} for n in counts}
    # Rounds interleave the viewer counts, so that a drift of the machine (its clock, other load) falls on all.
    for k in range(rounds):
        for n in counts:
            port = _free_port()
            cfg = config_for(tmp, info, True)
            cfg.write_text(cfg.read_text() + f'\n[outputs.http]\nlisten = "127.0.0.1:{port}"\n')
            summary = tmp / f"http-summary-{n}-{k}.json"
            # As fast as the frame loop goes (--fast), its threads where the kernel puts them (the encoder and the
            # server's workers beside the frame loop): a busy core keeps its clock, so the runs compare; at the
            # recording's 30 fps an idle core clocks down and a viewer's load made frames faster, not slower.
            daemon = subprocess.Popen([str(build / "ranged"), "-c", str(cfg), "--fast", "--loop", "--frames", "3000",
                                       "--summary-json", str(summary)],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
            _wait_listening(port, 300)
            got: list[int] = []
            if n:
                _viewers(port, n, lambda d=daemon: d.poll() is None, runs[n]["lat"], got)
            daemon.wait(timeout=300)
            daemon.stderr.read()
            js = json.loads(summary.read_text())["processing_ms"]
            runs[n]["median"].append(js["median"])
            runs[n]["p99"].append(js["p99"])
            # The mean shows what the median hides: only the frames copied for the view (view_fps) pay for it.
            runs[n]["mean"].append(js["mean"])
            runs[n]["frames"].append(len(set(got)))
    base = statistics.median(runs[0]["median"])
    for n in counts:
        r = runs[n]
        med = statistics.median(r["median"])
        lat = sorted(r["lat"])
        lmed = f"{lat[len(lat) // 2]:.1f}" if lat else "-"
        lp99 = f"{lat[min(len(lat) - 1, int(0.99 * len(lat)))]:.1f}" if lat else "-"
        rows.append(f"| {n} | {med:.3f} | {statistics.median(r['mean']):.3f} | {statistics.median(r['p99']):.3f} | "
                    f"{100 * (med / base - 1):+.1f} % | {statistics.median(r['frames']):.0f} | {lmed} | {lp99} |")
    return rows


def modbus_attack_table(build: Path, cache: Path, tmp: Path, baseline: Path | None) -> list[str]:
    """A PLC polling every 50 ms (1 s timeout) while each attack of tools/modbus_attacks.py runs."""

    import modbus_attacks

    info = recording(cache, "approach", size="320x240", frames=900)  # 30 s at 30 fps: time for every attack
    binaries = [("this build", build / "ranged")] + ([("baseline", baseline)] if baseline else [])
    rows = ["| attack | server | PLC reads | unanswered within 1 s | RTT median ms | RTT p99 ms |",
            "| --- | --- | --- | --- | --- | --- |"]
    for name in modbus_attacks.ATTACKS:
        for label, binary in binaries:
            port = _free_port()
            cfg = config_for(tmp, info, False)
            cfg.write_text(cfg.read_text() + f'\n[outputs.modbus]\ntcp = "127.0.0.1:{port}"\n')
            daemon = subprocess.Popen(pinned([str(binary), "-c", str(cfg)]), stdout=subprocess.DEVNULL,
                                      stderr=subprocess.DEVNULL)
            _wait_listening(port, 200)
            with modbus_attacks.attack(name, port):
                time.sleep(modbus_attacks.WARMUP_S)
                rtts = modbus_attacks.plc_reads(port, seconds=5.0)
            daemon.terminate()
            daemon.wait(timeout=30)
            ok = sorted(r for r in rtts if r is not None)
            med = f"{ok[len(ok) // 2]:.2f}" if ok else "-"
            p99 = f"{ok[min(len(ok) - 1, int(0.99 * len(ok)))]:.2f}" if ok else "-"
            rows.append(f"| {name} | {label} | {len(rtts)} | {len(rtts) - len(ok)} | {med} | {p99} |")
    return rows


STEREO_CONFIG = """
[stereo]
source = "{source}"
calibration = "{calib}"
num_disparities = {ndisp}
block_size = 15
search = "{search}"
threads = {threads}

""" + STEREO_OBJECT + """
[[zone]]
name = "near"
kind = "stop"
source = "stereo"
distance_m = 1.0
region_px = [[{x0}, {y0}], [{x1}, {y0}], [{x1}, {y1}], [{x0}, {y1}]]
min_area_px = 400
"""


def default_stereo_config(source: str, calib: str, ndisp: int, w: int, h: int, search: str, threads: int) -> str:
    """`rangecfg init --use stereo`'s config, as a user starts from it: its zone (region scaled to the size) on
    the recording, its matcher settings, the number of disparities for the same metric range."""
    import tomllib

    from rangecfg.config_cmds import TEMPLATES

    t = tomllib.loads(TEMPLATES["stereo"].format(camera="v4l2:/dev/video0"))
    z = t["zone"][0]
    region = [[round(x * w / 640), round(y * h / 480)] for x, y in z["region_px"]]
    return (f'[stereo]\nsource = "{source}"\ncalibration = "{calib}"\nmatcher = "{t["stereo"]["matcher"]}"\n'
            f'num_disparities = {ndisp}\nblock_size = {t["stereo"]["block_size"]}\nsearch = "{search}"\n'
            f'threads = {threads}\n\n[[zone]]\nname = "{z["name"]}"\nkind = "{z["kind"]}"\nsource = "stereo"\n'
            f'distance_m = {z["distance_m"]}\nregion_px = {region}\nmin_area_px = {z["min_area_px"]}\n')


STEREO_ROUNDS = 3
# Emulation is slow (the whole window at 1280x720 is over a billion instructions a frame): the counts are taken
# on the approach's first frames (10 at 640x480, 4 at 1280x720), processed once and twice.
STEREO_SIZES = (("640x480", 96, 10), ("1280x720", 192, 4))  # the same metric range: f doubles, so do disparities


def stereo_configs(tmp: Path, info: dict, size: str, ndisp: int, search: str, threads: int) -> dict[str, Path]:
    w, h = (int(v) for v in size.split("x"))
    region = {"x0": w * 5 // 16, "y0": h // 4, "x1": w * 11 // 16, "y1": h * 3 // 4}
    texts = {"default zone": default_stereo_config(info["source"], info["calibration"], ndisp, w, h, search, threads),
             "zone + object": STEREO_CONFIG.format(source=info["source"], calib=info["calibration"], ndisp=ndisp,
                                                   search=search, threads=threads, **region)}
    out = {}
    for name, text in texts.items():
        f = tmp / f"stereo-{name.replace(' ', '').replace('+', '-')}-{size}-{search}-{threads}.toml"
        f.write_text(text)
        out[name] = f
    return out


def best_of(cmds: dict[str, list[str]], rounds: int) -> dict[str, dict]:
    """Runs each command in turn, `rounds` times, keeping each one's run with the lowest median: a slow spell of
    a shared machine then cannot land on one side of a ratio only."""
    res: dict[str, dict] = {}
    for _ in range(rounds):
        for k, cmd in cmds.items():
            r = subprocess.run(cmd, capture_output=True, text=True, check=False)
            if r.returncode != 0:
                raise SystemExit(f"bench: {' '.join(cmd)} failed:\n{r.stderr[-2000:]}")
            run = json.loads(r.stdout)
            if k not in res or run["median_ms"] < res[k]["median_ms"]:
                res[k] = run
    return res


def daemon_processing_ms(build: Path, cfg: Path, tmp: Path, rounds: int) -> float:
    """The daemon's own processing median (its --summary-json: health, ranging, zones), the best of `rounds` runs.

    The frame loop (the main thread, threads = 1, one OpenCV thread) keeps core 0; once the first record is out,
    every other thread (capture, FFmpeg's decoder threads) moves to core 1, as a board's camera delivers frames
    beside the frame loop. All on one core, decoding a 2560x720 frame preempted the frame loop mid-frame (its
    median read 26 ms against ranged_bench's 15 ms on the same frames); on two cores shared, 9.3 ms against 3.2
    at 640x480. Plain BM's own decoding is outside its timing."""
    best = float("inf")
    split = shutil.which("taskset") is not None and (os.cpu_count() or 1) >= 2
    for _ in range(rounds):
        summary, records = tmp / "stereo-summary.json", tmp / "stereo-records.jsonl"
        records.unlink(missing_ok=True)
        cmd = [str(build / "ranged"), "-c", str(cfg), "--fast", "--summary-json", str(summary), "--jsonl", str(records)]
        proc = subprocess.Popen(pinned(cmd), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        if split:
            while proc.poll() is None and not (records.exists() and records.stat().st_size > 0):
                time.sleep(0.005)
            for task in Path(f"/proc/{proc.pid}/task").glob("*"):
                if task.name != str(proc.pid):
                    subprocess.run(["taskset", "-p", "-c", "1", task.name], capture_output=True, check=False)
        _, err = proc.communicate()
        if proc.returncode != 0:
            raise SystemExit(f"bench: ranged -c {cfg} failed:\n{err[-2000:]}")
        best = min(best, json.loads(summary.read_text())["processing_ms"]["median"])
    return best


def arm64_qemu() -> tuple[list[str], Path] | None:
    """qemu-user and the arm64 cross build of make test-platforms (its bookworm root), if there is one."""
    root = PLATFORMS_CACHE / "bookworm-arm64"
    build_arm = root / "src" / "ranged" / "build"
    if not (build_arm / "ranged_bench").exists() or not shutil.which("qemu-aarch64"):
        return None
    libs = ":".join(f"/usr/lib/aarch64-linux-gnu/{d}" for d in ("lapack", "blas"))
    return ["qemu-aarch64", "-L", str(root), "-E", f"LD_LIBRARY_PATH={libs}"], build_arm


def _ratio(counts: dict[str, float], arch: str) -> str:
    b, f = counts.get(f"{arch} before"), counts.get(f"{arch} after")
    return f"{b / f:.1f}x" if b and f else "-"


def stereo_table(build: Path, cache: Path, tmp: Path) -> list[str]:
    """Before (search = "full": every region at full resolution over the configured window) and after (search =
    "needed"), for the default zone config and for zone + object, at two sizes: instructions per frame (qemu's
    counter, main thread, on the approach's first 10 frames at 640x480 and 4 at 1280x720), ms per frame here with 1
    and 2 matcher threads (150 frames), and the daemon's processing median against plain rectify + full-frame BM
    on the same frames."""
    plugin = qemu_insn_plugin(cache)
    arm = arm64_qemu()
    insn_rows = ["| config | size | amd64 before | amd64 after | before / after | arm64 before | arm64 after | "
                 "before / after |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    ms_rows = ["| config | size | before (full) ms | after, threads 1: median / p99 ms (stages) | after, threads 2 ms "
               "| plain rectify + full-frame BM ms | daemon's processing median ms (--summary-json) | "
               "plain / daemon |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for size, ndisp, count_frames in STEREO_SIZES:
        long_rec = recording(cache, "stereo-approach", size, frames=150)
        short = recording(cache, "stereo-approach", size, frames=count_frames)
        cfgs = {(s, t): stereo_configs(tmp, long_rec, size, ndisp, s, t) for s, t in (("full", 1), ("needed", 1),
                                                                                       ("needed", 2))}
        short_cfgs = {s: stereo_configs(tmp, short, size, ndisp, s, 1) for s in ("full", "needed")}
        for name in ("default zone", "zone + object"):
            bench_bin = str(build / "ranged_bench")
            cmds = {
                "before": pinned([bench_bin, "--pipeline", "stereo", "--source", long_rec["source"], "-c",
                                  str(cfgs["full", 1][name])]),
                "after": pinned([bench_bin, "--pipeline", "stereo", "--source", long_rec["source"], "-c",
                                 str(cfgs["needed", 1][name])]),
                # Two threads need two cores.
                "after2": ["taskset", "-c", "0,1", bench_bin, "--pipeline", "stereo", "--source",
                           long_rec["source"], "-c", str(cfgs["needed", 2][name])],
                "bm": pinned([bench_bin, "--pipeline", "bm", "--source", long_rec["source"], "-c",
                              str(cfgs["full", 1][name])]),
            }
            res = best_of(cmds, STEREO_ROUNDS)
            daemon = daemon_processing_ms(build, cfgs["needed", 1][name], tmp, STEREO_ROUNDS)
            a = res["after"]
            stages = ", ".join(f"{k} {v['median_ms']:.2f}" for k, v in a["stages"].items())
            ms_rows.append(f"| {name} | {size}, {ndisp} disparities | {res['before']['median_ms']:.2f} | "
                           f"{a['median_ms']:.2f} / {a['p99_ms']:.2f} ({stages}) | {res['after2']['median_ms']:.2f} | "
                           f"{res['bm']['median_ms']:.2f} | {daemon:.2f} | {res['bm']['median_ms'] / daemon:.1f}x |")
            print(f"bench: {ms_rows[-1]}", file=sys.stderr, flush=True)
            counts: dict[str, float] = {}
            for label, search in (("before", "full"), ("after", "needed")):
                cmd = bench_cmd(str(build / "ranged_bench"), "stereo", short, short_cfgs[search][name])
                counts[f"amd64 {label}"] = insns_per_frame_m(["qemu-x86_64"], plugin, cmd, count_frames, (1, 2))
                if arm:
                    qemu, build_arm = arm
                    cmd = bench_cmd(str(build_arm / "ranged_bench"), "stereo", short, short_cfgs[search][name])
                    counts[f"arm64 {label}"] = insns_per_frame_m(qemu, plugin, cmd, count_frames, (1, 2))

            c = {k: f"{v:.1f} M" for k, v in counts.items()}
            no_arm = "- (no arm64 build: make test-platforms)"
            insn_rows.append(f"| {name} | {size} | {c['amd64 before']} | {c['amd64 after']} | "
                             f"{_ratio(counts, 'amd64')} | {c.get('arm64 before', no_arm)} | "
                             f"{c.get('arm64 after', no_arm)} | {_ratio(counts, 'arm64')} |")
            print(f"bench: {insn_rows[-1]}", file=sys.stderr, flush=True)
    return ["Instructions per frame (qemu's counter, the main thread, the approach's first 10 frames at 640x480 and 4 "
            "at 1280x720; threads = 1):", "", *insn_rows, "",
            "Time per frame on this machine (ranged_bench, best of "
            f"{STEREO_ROUNDS} runs taken in turn; one core, two for threads 2; the daemon's frame loop on one "
            "core, its capture thread on the other):", "", *ms_rows]


# Middlebury scenes (../shared/data/middlebury, SOURCES.md): left, right, ground truth, its scale, border.
MIDDLEBURY = {
    "tsukuba": ("tsukuba/scene1.row3.col3.ppm", "tsukuba/scene1.row3.col4.ppm", "tsukuba/truedisp.row3.col3.pgm",
                16, 18),
    "venus": ("venus/im2.ppm", "venus/im6.ppm", "venus/disp2.pgm", 8, 0),
}


def _opencv_sample_disparity(cv2, left, right, matcher: str, num_disp: int):
    """OpenCV's samples/cpp/stereo_match.cpp with its defaults (no -blocksize given): BM 9x9, SGBM 3x3."""
    if matcher == "bm":
        m = cv2.StereoBM_create(num_disp, 9)
        m.setPreFilterCap(31)
        m.setTextureThreshold(10)
        m.setUniquenessRatio(15)
    else:
        m = cv2.StereoSGBM_create(0, num_disp, 3, 8 * 3 * 9, 32 * 3 * 9, 1, 63, 10, 100, 32, cv2.STEREO_SGBM_MODE_SGBM)
        return m.compute(left, right)
    m.setSpeckleWindowSize(100)
    m.setSpeckleRange(32)
    m.setDisp12MaxDiff(1)
    return m.compute(cv2.cvtColor(left, cv2.COLOR_BGR2GRAY), cv2.cvtColor(right, cv2.COLOR_BGR2GRAY))


def middlebury_table(build: Path, cache: Path, tmp: Path) -> list[str]:
    import cv2
    import numpy as np

    data = ROOT.parent / "shared" / "data" / "middlebury"
    if not data.is_dir():
        return [f"SKIP: {data} is missing"]
    rows = ["| scene | matcher | bad > 1 px (% of known) | bad > 2 px | density (% of known with a disparity) | "
            "median / mean abs error px |", "| --- | --- | --- | --- | --- | --- |"]
    for scene, (lf, rf, gf, scale, border) in MIDDLEBURY.items():
        left, right = cv2.imread(str(data / lf)), cv2.imread(str(data / rf))
        gt = cv2.imread(str(data / gf), cv2.IMREAD_GRAYSCALE).astype(np.float32) / scale
        known = gt > 0
        if border:
            known[:border, :] = known[-border:, :] = known[:, :border] = known[:, -border:] = False
        w = left.shape[1]
        num_disp = ((w // 8) + 15) & -16  # stereo_match's rule, for both
        runs = {}
        for matcher in ("bm", "sgbm"):
            runs[f"OpenCV stereo_match defaults, {matcher.upper()}"] = (
                _opencv_sample_disparity(cv2, left, right, matcher, num_disp).astype(np.float32) / 16)
            out = tmp / f"{scene}-{matcher}.png"
            cmd = [str(build / "ranged_bench"), "--disparity", str(data / lf), str(data / rf), str(out), "--matcher",
                   matcher, "--num-disparities", str(num_disp)]
            subprocess.run(cmd, check=True)
            runs[f"ours (daemon defaults), {matcher.upper()}"] = (
                cv2.imread(str(out), cv2.IMREAD_UNCHANGED).astype(np.float32) / 16)
        for name, disp in runs.items():
            valid = known & (disp > 0)
            err = np.abs(disp - gt)
            # A pixel with no disparity counts as bad (Middlebury's convention for sparse results).
            bad1 = 100 * np.count_nonzero(known & ~((disp > 0) & (err <= 1))) / np.count_nonzero(known)
            bad2 = 100 * np.count_nonzero(known & ~((disp > 0) & (err <= 2))) / np.count_nonzero(known)
            dens = 100 * np.count_nonzero(valid) / np.count_nonzero(known)
            med = float(np.median(err[valid])) if valid.any() else float("nan")
            mae = float(err[valid].mean()) if valid.any() else float("nan")
            rows.append(f"| {scene} | {name} | {bad1:.1f} | {bad2:.1f} | {dens:.1f} | {med:.2f} / {mae:.2f} |")
    return rows


def counting_table(build: Path, cache: Path, tmp: Path) -> list[str]:
    rows = ["| scenario | crossings (truth in/out) | counted in/out | missed | double or wrong-direction |",
            "| --- | --- | --- | --- | --- |"]
    about = {"crossing": "3 objects, 2-3 m, ordinary speed", "fast": "up to 1/4 frame width per frame (27 m/s at 4 m)",
             "crowd": "10 objects, both directions, occlusions", "flicker": "static scene, 5 % lighting flicker",
             "demo": "textured box at 0.6 m (make demo)"}
    for preset in ("crossing", "fast", "crowd", "flicker", "demo"):
        info = recording(cache, preset)
        cfg = config_for(tmp, info, True)
        if preset == "demo":
            cfg.write_text(cfg.read_text().replace("enabled = true", "enabled = true\nlearning_rate = 0.002"))
        recs = daemon_records(build, cfg, tmp)
        truth = [json.loads(x) for x in Path(info["truth"]).read_text().splitlines()]
        cr = [c for t in truth for c in t["crossings"]]
        t_in = sum(c["direction"] == "in" for c in cr)
        t_out = len(cr) - t_in
        got = recs[-1]["lines"][0]
        missed = max(0, t_in - got["in"]) + max(0, t_out - got["out"])
        extra = max(0, got["in"] - t_in) + max(0, got["out"] - t_out)
        rows.append(f"| {preset}: {about[preset]} | {t_in}/{t_out} | {got['in']}/{got['out']} | {missed} | {extra} |")
    return rows


BENCH_VENV = ROOT / ".venv-bench"


def counting_peers_table(build: Path, cache: Path, tmp: Path) -> list[str]:
    """ranged beside supervision's LineZone + ByteTrack and a centroid tracker, per crossing event, on the two
    hand-annotated real recordings and the synthesized fast clip (tools/bench_counting.py, in .venv-bench)."""
    import score_crossings as sc

    scenes = []
    for name in sorted(sc.SCENES):
        video = ROOT.parent / "shared" / "data" / Path(*sc.SCENES[name]["video"])
        if not video.exists():
            continue
        cfg = tmp / f"{name}.toml"
        cfg.write_text(sc.scene_config(name, video), encoding="utf-8")
        truth = sc.truth_events(sc.truth_path(name), sc.SCENES[name]["in_is"])
        scenes.append((name, video, cfg, sc.SCENES[name], truth, sc.LINE_NAME, 25.0))
    info = recording(cache, "fast")
    cfg = config_for(tmp, info, True)
    ln = info["lines"][0]
    truth = [sc.Event(t["frame"], c["direction"]) for t in
             (json.loads(x) for x in Path(info["truth"]).read_text().splitlines()) for c in t["crossings"]]
    scenes.append(("synthesized fast (640x480, up to 1/4 frame width per frame)", Path(info["source"][5:]), cfg,
                   {"from_px": ln["from_px"], "to_px": ln["to_px"], "anchor": "centre"}, truth, ln["name"], 30.0))
    spec = []
    for name, video, cfg, sc_info, truth, line, fps in scenes:
        out, summary = tmp / "peer.jsonl", tmp / "peer-summary.json"
        r = subprocess.run(pinned([str(build / "ranged"), "-c", str(cfg), "--fast", "--jsonl", str(out),
                                   "--summary-json", str(summary)]), capture_output=True, text=True, check=False)
        if r.returncode != 0:
            raise SystemExit(f"bench: ranged failed on {cfg}:\n{r.stderr}")
        motion = json.loads(summary.read_text())["stages"]["motion"]
        spec.append({"name": name, "video": str(video), "from_px": list(sc_info["from_px"]),
                     "to_px": list(sc_info["to_px"]), "anchor": sc_info["anchor"], "fps": fps,
                     "truth": [[e.frame, e.direction] for e in truth],
                     "ranged": {"events": [[e.frame, e.direction] for e in sc.counted_events(out, line)],
                                "motion_ms": motion["median_ms"], "motion_p99_ms": motion["p99_ms"]}})
    (tmp / "peers.json").write_text(json.dumps({"scenes": spec}), encoding="utf-8")
    py = BENCH_VENV / "bin" / "python"
    if not py.exists():
        return [f"(the peers' environment {BENCH_VENV} is missing: make bench makes it)"]
    r = subprocess.run(pinned([str(py), str(ROOT / "tools" / "bench_counting.py"), str(tmp / "peers.json")]),
                       capture_output=True, text=True, check=False)
    if r.returncode != 0:
        raise SystemExit(f"bench: bench_counting.py failed:\n{r.stderr}")
    return r.stdout.rstrip("\n").splitlines()


def response_table(build: Path, cache: Path, tmp: Path) -> list[str]:
    """Frame arrival to output change on the simulated GPIO chip, for an intruder that appears suddenly."""
    info = recording(cache, "intruder")
    log = tmp / "gpio.jsonl"
    cfg = config_for(tmp, info, False)
    cfg.write_text(cfg.read_text() + '\n[[zone]]\nname = "stop"\nkind = "stop"\ndistance_m = 0.8\ngpio_line = 17\n'
                   f'\n[outputs.gpio]\nchip = "sim:{log}"\n')
    r = subprocess.run(pinned([str(build / "ranged"), "-c", str(cfg), "--jsonl", str(tmp / "r.jsonl")]),
                       capture_output=True, text=True, check=False)
    if r.returncode != 0:
        raise SystemExit(f"bench: ranged failed: {r.stderr}")
    truth = [json.loads(x) for x in Path(info["truth"]).read_text().splitlines()]
    appear = [i for i in range(1, len(truth)) if truth[i]["objects"] and not truth[i - 1]["objects"]]
    events = [json.loads(x) for x in log.read_text().splitlines()]
    offs = [e for e in events if e["line"] == 17 and e["why"] == "set" and not e["energized"]]
    lat = sorted(e["since_arrival_ms"] for e in offs if "since_arrival_ms" in e)
    frames_late = [min((e["frame"] - a for e in offs if e["frame"] >= a), default=None) for a in appear]
    proc = [json.loads(x)["latency_ms"] for x in (tmp / "r.jsonl").read_text().splitlines()]
    proc.sort()
    period_ms = 1000 / 30
    confirm = 2
    p99 = lat[min(len(lat) - 1, int(0.99 * len(lat)))] if lat else float("nan")
    return ["| intrusions | output off at frame (after appearance) | confirming frame's arrival to output change ms "
            "(median / p99 / max) | frame processing ms (median / p99) | configured confirmation ms | "
            "worst case = confirmation + p99 ms |",
            "| --- | --- | --- | --- | --- | --- |",
            f"| {len(appear)} | {sorted(set(frames_late))} | {lat[len(lat) // 2]:.2f} / {p99:.2f} / {lat[-1]:.2f} | "
            f"{proc[len(proc) // 2]:.2f} / {proc[min(len(proc) - 1, int(0.99 * len(proc)))]:.2f} | "
            f"{(confirm - 1) * period_ms:.1f} (2 frames at 30 fps) | {(confirm - 1) * period_ms + p99:.1f} |"]


# What matters on a board: per pipeline, the instructions one frame costs (callgrind, counting only inside
# the pipeline's process(), so decoding and start-up are left out), the peak RSS, and the binary's size.
BOARD_PIPELINES = {"mono": "ranged::MonoRanger::process*", "motion": "ranged::MotionCounter::process*",
                   "stereo": "ranged::StereoRanger::process*"}
BOARD_FRAMES = 20


def load_sizes(binary: Path) -> tuple[int, int]:
    """(code bytes, all loaded bytes) from the ELF program headers; readelf reads every architecture."""
    out = subprocess.run(["readelf", "-lW", str(binary)], capture_output=True, text=True, check=True).stdout
    code = total = 0
    for m in re.finditer(r"^\s*LOAD\s+\S+\s+\S+\s+\S+\s+(0x[0-9a-f]+)\s+\S+\s+([RWE ]+?)\s+0x", out, re.M):
        total += int(m.group(1), 16)
        code += int(m.group(1), 16) if "E" in m.group(2) else 0
    return code, total


def board_inputs(cache: Path, tmp: Path) -> dict[str, tuple[dict, Path]]:
    mono = recording(cache, "distances", frames=BOARD_FRAMES)
    motion = recording(cache, "crossing", frames=BOARD_FRAMES)
    stereo = recording(cache, "stereo-approach", frames=BOARD_FRAMES)
    scfg = tmp / "board-stereo.toml"
    scfg.write_text(STEREO_CONFIG.format(source=stereo["source"], calib=stereo["calibration"], ndisp=96,
                                         search="needed", threads=1, x0=200, y0=120, x1=440, y1=360))
    marker = recording(cache, "marker", frames=BOARD_FRAMES)
    mcfg = tmp / "board-marker.toml"
    mcfg.write_text(f'[camera]\nsource = "{marker["source"]}"\ncalibration = "{marker["calibration"]}"\n\n'
                    + object_toml({"name": "tag", "method": "marker", "marker_id": 7, "size_m": 0.15}))
    return {"mono": (mono, config_for(tmp, mono, False)), "motion": (motion, config_for(tmp, motion, True)),
            "stereo": (stereo, scfg), "marker": (marker, mcfg)}


# The board table's rows run these ranged_bench pipelines (a marker class runs in the mono pipeline).
BOARD_PIPELINE_OF = {"mono": "mono", "motion": "motion", "stereo": "stereo", "marker": "mono"}


def bench_cmd(bench: str, pipeline: str, info: dict, cfg: Path) -> list[str]:
    cmd = [bench, "--pipeline", pipeline, "--source", info["source"], "-c", str(cfg), "--warmup", "0"]
    # The stereo pipelines take their calibration from the config's [stereo] table.
    return cmd if pipeline in ("stereo", "bm", "sgbm") else [*cmd, "--calibration", info["calibration"]]


def board_run(cmd: list[str]) -> dict:
    r = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if r.returncode != 0:
        raise SystemExit(f"bench: {' '.join(cmd)} failed:\n{r.stderr[-2000:]}")
    return json.loads(r.stdout)


def callgrind_per_frame(cmd: list[str], toggle: str, tmp: Path) -> float | str:
    """Instructions per frame inside the function matching toggle (callgrind --toggle-collect), on this machine;
    a string saying why where callgrind gives none."""
    out = tmp / "cg.out"
    out.unlink(missing_ok=True)
    opts = [f"--callgrind-out-file={out}", f"--toggle-collect={toggle}"]
    r = subprocess.run(["valgrind", "--tool=callgrind", *opts, *cmd], capture_output=True, text=True, check=False)
    m = re.search(r"^(?:summary|totals):\s*(\d+)", out.read_text(), re.M) if out.exists() else None
    frames = re.search(r'"frames_timed":\s*(\d+)', r.stdout)
    if not m or not frames:
        return f"n/a (callgrind: {r.stderr.strip().splitlines()[-1:]})"
    return int(m.group(1)) / int(frames.group(1))


def qemu_insn_plugin(cache: Path) -> Path:
    """QEMU's own instruction-counting plugin (tests/plugin/insn.c), built from the source of the qemu-user
    this machine has: Debian packages qemu with plugin support but no plugins."""
    subprocess.run([str(ROOT / "tools" / "install-deps"), "qemu-user", "libglib2.0-dev", "xz-utils"], check=True)
    version = subprocess.run(["dpkg-query", "-W", "-f=${Version}", "qemu-user"], capture_output=True, text=True,
                             check=True).stdout
    upstream = re.sub(r"^\d+:", "", version).rsplit("-", 1)[0]  # 1:7.2+dfsg-7+deb12u18+b3 -> 7.2+dfsg
    plugin = cache / f"qemu-insn-{upstream}" / "libinsn.so"
    if plugin.exists():
        return plugin
    plugin.parent.mkdir(parents=True, exist_ok=True)
    tarball = plugin.parent / f"qemu_{upstream}.orig.tar.xz"
    url = f"http://deb.debian.org/debian/pool/main/q/qemu/qemu_{upstream}.orig.tar.xz"
    print(f"bench: downloading {url} (for its instruction-counting plugin)", file=sys.stderr, flush=True)
    import urllib.request

    urllib.request.urlretrieve(url, tarball)
    src = plugin.parent / "src"
    src.mkdir(exist_ok=True)
    subprocess.run(["tar", "-xJf", str(tarball), "-C", str(src), "--strip-components=1", "--wildcards",
                    "*/include/qemu/qemu-plugin.h", "*/tests/plugin/insn.c"], check=True)
    glib = subprocess.run(["pkg-config", "--cflags", "glib-2.0"], capture_output=True, text=True, check=True)
    subprocess.run(["gcc", "-shared", "-fPIC", "-O2", "-o", str(plugin), str(src / "tests" / "plugin" / "insn.c"),
                    f"-I{src / 'include' / 'qemu'}", *glib.stdout.split()], check=True)
    tarball.unlink()
    return plugin


def qemu_insns(qemu: list[str], plugin: Path, cmd: list[str]) -> int:
    """Instructions the main thread (vCPU 0 under qemu-user, where the pipeline runs) executed.

    The plugin's per-vCPU mode, not its inline mode: the inline counter is one variable that every thread adds
    to without a lock, so the decoding thread's increments race with the main thread's and the total varies
    run to run (mono 2.4 M to 9.9 M per frame). Per vCPU, the main thread's count repeats to within a few
    hundred instructions. The plugin logs each repeated execution of one pc (x86 rep movs, millions of lines),
    so its log is read as a stream rather than kept."""
    proc = subprocess.Popen([*qemu, "-plugin", f"{plugin},inline=off", "-d", "plugin", *cmd],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, errors="replace")
    assert proc.stderr is not None
    main_thread, tail = None, []
    for line in proc.stderr:
        if line.startswith("cpu 0 insns:"):
            main_thread = int(line.split(":")[1])
        elif not line.startswith("detected repeat execution"):
            tail = [*tail[-20:], line]
    if proc.wait() != 0 or main_thread is None:
        raise SystemExit(f"bench: {' '.join(cmd)} under qemu failed:\n{''.join(tail)}")
    return main_thread


def insns_per_frame_m(qemu: list[str], plugin: Path, cmd: list[str], frames: int = BOARD_FRAMES,
                      repeats: tuple[int, int] = (1, 3)) -> float:
    """(count with every frame processed `repeats[1]` times - with `repeats[0]`) / (the difference x frames), in
    millions."""
    a = qemu_insns(qemu, plugin, [*cmd, "--repeat", str(repeats[0])])
    b = qemu_insns(qemu, plugin, [*cmd, "--repeat", str(repeats[1])])
    return (b - a) / ((repeats[1] - repeats[0]) * frames) / 1e6


def insns_per_frame(qemu: list[str], plugin: Path, cmd: list[str]) -> str:
    """Start-up and decoding cancel out of insns_per_frame_m: what is left is the pipeline's own work."""
    return f"{insns_per_frame_m(qemu, plugin, cmd):.2f} M"


def board_table(build: Path, cache: Path, tmp: Path) -> list[str]:
    inputs = board_inputs(cache, tmp)
    plugin = qemu_insn_plugin(cache)
    cols: dict[str, dict[str, str]] = {}
    code, total = load_sizes(build / "ranged")
    amd = {"size": f"{code / 1e6:.2f} / {total / 1e6:.2f} MB"}
    for p, (info, cfg) in inputs.items():
        cmd = bench_cmd(str(build / "ranged_bench"), BOARD_PIPELINE_OF[p], info, cfg)
        res = board_run(pinned(cmd))
        amd[f"rss {p}"] = f"{res['peak_rss_mb']:.0f} MB"
        amd[f"ms {p}"] = f"{res['median_ms']:.2f} ms"
        amd[f"qi {p}"] = insns_per_frame(["qemu-x86_64"], plugin, cmd)
        if shutil.which("valgrind"):
            ir = callgrind_per_frame(cmd, BOARD_PIPELINES[BOARD_PIPELINE_OF[p]], tmp)
            amd[f"ir {p}"] = f"{ir / 1e6:.1f} M" if isinstance(ir, float) else ir
    cols["amd64 (this machine)"] = amd
    # arm64: the cross build of make test-platforms, run under qemu-user with its root as the sysroot.
    for suite in ("bookworm", "trixie"):
        root = PLATFORMS_CACHE / f"{suite}-arm64"
        build_arm = root / "src" / "ranged" / "build"
        if not (build_arm / "ranged_bench").exists():
            continue
        code, total = load_sizes(build_arm / "ranged")
        arm = {"size": f"{code / 1e6:.2f} / {total / 1e6:.2f} MB"}
        # BLAS and LAPACK are reached through /etc/alternatives links, which -L does not follow into the root.
        libs = ":".join(f"/usr/lib/aarch64-linux-gnu/{d}" for d in ("lapack", "blas"))
        qemu = ["qemu-aarch64", "-L", str(root), "-E", f"LD_LIBRARY_PATH={libs}"]
        for p, (info, cfg) in inputs.items():
            cmd = bench_cmd(str(build_arm / "ranged_bench"), BOARD_PIPELINE_OF[p], info, cfg)
            res = board_run([*qemu, *cmd])
            arm[f"ms {p}"] = f"{res['median_ms']:.2f} ms (emulated, not a board's)"
            arm[f"qi {p}"] = insns_per_frame(qemu, plugin, cmd)
        cols[f"arm64 {suite} (qemu-user)"] = arm
    labels = {"size": "ranged: code / loaded bytes"}
    for p in inputs:
        labels[f"qi {p}"] = f"{p}: instructions per frame, main thread (qemu's insn plugin, 640x480)"
        labels[f"ir {p}"] = f"{p}: instructions per frame in process() (callgrind, native CPU features)"
        labels[f"rss {p}"] = f"{p}: peak RSS (ranged_bench, 640x480)"
        labels[f"ms {p}"] = f"{p}: median time per frame, one core"
    rows = ["| figure | " + " | ".join(cols) + " |", "| --- |" + " --- |" * len(cols)]
    for key, label in labels.items():
        rows.append(f"| {label} | " + " | ".join(c.get(key, "-") for c in cols.values()) + " |")
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--build", default="build")
    ap.add_argument("--baseline", type=Path, help="another ranged binary to run beside this build's (attacks table)")
    ap.add_argument("--cache", default=os.environ.get("RANGED_BENCH_CACHE", "/tmp/ranged-bench"))
    ap.add_argument("--only", choices=["speed", "stereo", "middlebury", "accuracy", "outline", "counting", "response",
                                       "modbus", "attacks", "board", "mqtt", "methods", "http"],
                    help="print one table only")
    args = ap.parse_args()
    build = ROOT / args.build
    cache = Path(args.cache)
    cache.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as t:
        tmp = Path(t)
        if args.only in (None, "speed"):
            print("## Speed: one core (taskset -c 0), OpenCV with 1 thread; decode excluded\n")
            print("\n".join(speed_table(build, cache, tmp)))
            print()
        if args.only in (None, "stereo"):
            print("## Stereo: before (search = \"full\") and after (search = \"needed\"), the default zone config "
                  "(rangecfg init --use stereo) and a stop zone over the middle quarter with one object class; "
                  "synthesized approach, B = 6 cm, f = 700 px at 640x480\n")
            print("\n".join(stereo_table(build, cache, tmp)))
            print()
        if args.only in (None, "middlebury"):
            print("## Stereo matching on Middlebury (tsukuba, venus): bad-pixel rates against ground truth, the "
                  "daemon's matcher beside OpenCV's stereo_match sample with its defaults (same disparity range)\n")
            print("\n".join(middlebury_table(build, cache, tmp)))
            print()
        if args.only in (None, "counting"):
            print("## Line counting on synthesized recordings with known crossings (640x480, the daemon)\n")
            print("\n".join(counting_table(build, cache, tmp)))
            print()
            print("## Counting per crossing event against the hand-made truth (tests/data/crossings), beside the peers "
                  "a user would pick, fed the same MOG2 detections; one core; the tracker's time beside the shared "
                  "detector's\n")
            print("\n".join(counting_peers_table(build, cache, tmp)))
            print()
        if args.only in (None, "response"):
            print("## Response time: an intruder appears suddenly at 0.6 m in a 0.8 m stop zone (the daemon at its "
                  "recorded 30 fps, pinned to core 0, simulated GPIO chip)\n")
            print("\n".join(response_table(build, cache, tmp)))
            print()
        if args.only in (None, "http"):
            print("## The web page: the frame loop with 0, 1 and 4 viewers of the live view (each asking for the next "
                  "view frame as soon as it has one; view_fps 5, 640 px), and the view's latency from the camera's "
                  "frame to the viewer (the demo recording at 30 fps, daemon on core 0)\n")
            print("\n".join(http_table(build, cache, tmp)))
            print()
        if args.only in (None, "modbus"):
            print("## Modbus TCP: read of input registers 0-7 over loopback while the daemon runs the demo "
                  "recording at 30 fps (daemon on core 0)\n")
            print("\n".join(modbus_table(build, cache, tmp)))
            print()
        if args.only in (None, "attacks"):
            print("## Modbus TCP under attack: a PLC reading input registers 0-7 every 50 ms with a 1 s timeout, over "
                  "loopback, while the attack runs (daemon on core 0, a 320x240 recording at 30 fps)\n")
            print("\n".join(modbus_attack_table(build, cache, tmp, args.baseline)))
            print()
        if args.only in (None, "board"):
            print("## On a board: size, memory and instructions per frame of each pipeline (amd64 here; arm64 from "
                  "make test-platforms' cross build, under qemu-user)\n")
            print("\n".join(board_table(build, cache, tmp)))
            print()
        if args.only in (None, "mqtt"):
            from bench_mqtt import mqtt_tables

            print("## MQTT: a fleet on one local Mosquitto broker (docs/mqtt.md)\n")
            print("\n".join(mqtt_tables(build, cache)))
            print()
        if args.only in (None, "accuracy"):
            print("## Mono accuracy on synthesized holds (0.20 m red box, f = 600 px, 640x480, lens distortion, "
                  "noise), settled frames of each hold; ours = the daemon, paper = the first paper's pipeline with the "
                  "same focal length\n")
            print("\n".join(accuracy_table(build, cache, tmp)))
            print()
        if args.only in (None, "methods"):
            print("## Mono per method (f = 600 px, 640x480, lens distortion, noise; settled frames of each hold to 5 m;"
                  " the daemon on core 0, its processing time per frame, with Debian's OpenCV; OpenCV's marker "
                  "pipeline in Python, one thread, detection and pose, with PyPI's OpenCV "
                  f"{__import__('cv2').__version__}: its times are of another OpenCV version)\n")
            print("\n".join(methods_table(build, cache, tmp)))
            print()
            print("## Mono on real photos: OpenCV's 13 chessboard views (640x480 webcam), the board's white paper "
                  "(232.4 x 179.5 mm) ranged with the reference calibration; truth z_m from the board's pose, "
                  "pinhole_m what a perfect D = f L / w measurement reads at the view's tilt; * within 20 degrees "
                  "of frontal\n")
            print("\n".join(chessboard_table(build, tmp)))
            print()
        if args.only in (None, "outline"):
            print("## Mono on printed, turned boxes (0.30 x 0.18 m, a dark label band and a white logo inside; 0.6 to "
                  "3 m; f = 600 px, 640x480, lens distortion, noise), settled frames of each hold; measured % of "
                  "frames, median and p90 absolute distance error %\n")
            print("\n".join(outline_table(build, cache, tmp)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
