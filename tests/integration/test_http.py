"""[outputs.http]: the sensor's web page and its JSON API (docs/http.md), through real HTTP clients: urllib for
the API and the security contract, raw sockets for idle and slow clients, and headless Chromium (Debian's
chromium and chromium-driver, driven by Selenium) for the page itself."""

from __future__ import annotations

import json
import shutil
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import cv2
import numpy as np
import pytest

from conftest import mono_config
from ranged_test import DEADLINE_S, free_port, start_ranged, wait_for

TOKEN = "commissioning-token-0123456789"
ARTIFACTS = Path(__file__).resolve().parents[2] / "build" / "test-artifacts"


@pytest.fixture(scope="module")
def approach(recordings) -> dict:
    return recordings("approach", frames=120)


def rangecfg(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "rangecfg.cli", *args], capture_output=True, text=True, timeout=120,
                          check=False)


class Daemon:
    def __init__(self, tmp: Path, rec: dict, write_enable: bool, extra: str = "") -> None:
        self.port = free_port()
        token = tmp / "token"
        token.write_text(TOKEN + "\n")
        token.chmod(0o600)
        self.state = tmp / "state"
        cfg = mono_config(tmp, rec["source"], rec["calibration"], extra=f"""
[state]
path = "{self.state}"
[outputs.http]
listen = "127.0.0.1:{self.port}"
write_enable = {str(write_enable).lower()}
token_file = "{token}"
{extra}""")
        self.err = tmp / "stderr"
        self.proc = start_ranged(["-c", str(cfg), "--loop"], self.err)
        wait_for(lambda: self.get("/api/record")[0] == 200, DEADLINE_S, "the page serving a frame's record", self.proc)

    def url(self, path: str) -> str:
        return f"http://127.0.0.1:{self.port}{path}"

    def get(self, path: str) -> tuple[int, bytes, str]:
        try:
            with urllib.request.urlopen(self.url(path), timeout=10) as r:
                return r.status, r.read(), r.headers.get("Content-Type", "")
        except urllib.error.HTTPError as e:
            return e.code, e.read(), e.headers.get("Content-Type", "")
        except OSError:
            return 0, b"", ""

    def post(self, path: str, body: bytes, headers: dict[str, str]) -> tuple[int, dict]:
        req = urllib.request.Request(self.url(path), data=body, method="POST", headers=headers)
        try:
            with urllib.request.urlopen(req, timeout=10) as r:
                return r.status, json.loads(r.read())
        except urllib.error.HTTPError as e:
            raw = e.read()
            return e.code, json.loads(raw) if raw.startswith(b"{") else {"raw": raw.decode(errors="replace")}

    def zone_m(self) -> float:
        return json.loads(self.get("/api/config")[1])["zone"][0]["distance_m"]

    def stop(self) -> str:
        self.proc.terminate()
        assert self.proc.wait(timeout=30) == 0
        return self.err.read_text()


def test_the_api_serves_the_record_status_config_registers_and_frames(approach, tmp_path: Path) -> None:
    d = Daemon(tmp_path, approach, write_enable=False)
    try:
        code, page, ctype = d.get("/")
        assert code == 200 and ctype.startswith("text/html") and b"<title>ranged</title>" in page
        code, body, ctype = d.get("/api/record")
        rec = json.loads(body)
        assert code == 200 and ctype == "application/json"
        assert {"frame", "time_s", "objects", "lines", "zones", "faults"} <= rec.keys()
        status = json.loads(d.get("/api/status")[1])
        assert status["frames_processed"] > 0 and status["faults"] == [] and status["write_enable"] is False
        config = json.loads(d.get("/api/config")[1])
        assert config["zone"][0]["name"] == "stop" and config["zone"][0]["distance_m"] == 0.8
        registers = json.loads(d.get("/api/registers")[1])
        assert any(r["name"] == "nearest_mm" for r in registers["registers"])
        history = json.loads(d.get("/api/history")[1])
        assert history["zones"] == [{"name": "stop", "distance_m": 0.8}]
        # The live view: a JPEG of the frame at the view's width, a new one each time it is asked for.
        frames = []
        for _ in range(2):
            code, jpeg, ctype = d.get("/api/frame.jpg")
            assert code == 200 and ctype == "image/jpeg"
            img = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
            assert img is not None and img.shape[1] == 640
            frames.append(img)
        assert np.abs(frames[0].astype(int) - frames[1].astype(int)).mean() > 0.1, "the view did not change"
        # Nothing outside the page and its API.
        for path in ("/../../etc/passwd", "/etc/passwd", "/api/nope", "/index.html"):
            assert d.get(path)[0] == 404, path
    finally:
        d.stop()


def test_writes_need_write_enable_the_token_and_this_pages_origin(approach, tmp_path: Path) -> None:
    ok_headers = {"Authorization": f"Bearer {TOKEN}", "Content-Type": "application/json"}
    body = json.dumps({"distance_m": 0.6}).encode()
    (tmp_path / "off").mkdir()
    off = Daemon(tmp_path / "off", approach, write_enable=False)
    try:
        code, reply = off.post("/api/zones/stop", body, ok_headers)
        assert code == 403 and "write_enable = false" in reply["error"]
        assert off.zone_m() == 0.8
    finally:
        off.stop()
    (tmp_path / "on").mkdir()
    d = Daemon(tmp_path / "on", approach, write_enable=True)
    try:
        for headers, why in [({}, "no valid access token"),
                             ({"Authorization": "Bearer wrong-token-wrong-token"}, "no valid access token"),
                             ({"Authorization": TOKEN}, "no valid access token"),
                             ({**ok_headers, "Origin": "http://evil.example"}, "is not this page's")]:
            code, reply = d.post("/api/zones/stop", body, headers)
            assert code == 403 and why in reply["error"], (headers, reply)
            # Decided before routing: a path that does not exist is refused the same way.
            assert d.post("/api/anything", body, headers)[0] == 403
        assert d.zone_m() == 0.8
        # Bad bodies are answered, not applied.
        for payload, code_expected, why in [(b"not json", 400, "JSON object"), (b'{"distance_m": 99}', 400, "distance"),
                                            (b'{"distance_m": "far"}', 400, "a number"), (b"{}", 400, "expected"),
                                            (b"x" * 100_000, 413, "too large")]:
            code, reply = d.post("/api/zones/stop", payload, ok_headers)
            assert code == code_expected and why in json.dumps(reply), (payload[:20], code, reply)
        assert d.post("/api/zones/nope", body, ok_headers)[0] == 404
        assert d.zone_m() == 0.8
        # The one checked path: applied, logged with who, kept in the overrides file.
        code, reply = d.post("/api/zones/stop", body, {**ok_headers, "Origin": f"http://127.0.0.1:{d.port}"})
        assert code == 200 and reply["distance_m"] == 0.6, reply
        wait_for(lambda: d.zone_m() == 0.6, DEADLINE_S, "the zone's new threshold in /api/config", d.proc)
        settings = d.state / "settings.json"
        wait_for(lambda: settings.exists() and json.loads(settings.read_text())["zones"], DEADLINE_S,
                 "the override saved", d.proc)
        assert json.loads(settings.read_text())["zones"][0]["origin"].startswith("http (127.0.0.1")
    finally:
        log = d.stop()
    assert "http: refused POST /api/zones/stop from 127.0.0.1" in log
    assert "written by http (127.0.0.1" in log or "http (127.0.0.1" in log


LINE = '[motion]\nenabled = true\n[[line]]\nname = "door"\nfrom_px = [0, 240]\nto_px = [640, 240]\n'
WRITE = {"Authorization": f"Bearer {TOKEN}", "Content-Type": "application/json"}
CORNER = [[0, 0], [80, 0], [80, 60], [0, 60]]  # the image's top-left corner: the approaching box never comes there


def _record(d: Daemon) -> dict:
    return json.loads(d.get("/api/record")[1])


def _later_records(d: Daemon, n: int, after: int) -> list[dict]:
    """The records of n different frames processed after frame `after` (the page's record is the latest)."""
    seen: dict[int, dict] = {}

    def enough() -> bool | None:
        r = _record(d)
        if r["frame"] > after or r["frame"] < after - 10:  # --loop starts the recording again
            seen[r["frame"]] = r
        return len(seen) >= n or None
    wait_for(enough, DEADLINE_S, f"{n} frames after frame {after}", d.proc)
    return list(seen.values())


def test_regions_lines_and_classes_written_from_the_page_are_checked_applied_and_kept(approach, tmp_path: Path) -> None:
    """What the page draws and teaches takes the one checked path: bad input refused naming the key, nothing
    changed by it; a drawn region changes the zone's decision on the next frames; a line moves; a class proposed
    from a box finds the object and, taught, is used; all kept over a restart and shown by rangecfg."""
    d = Daemon(tmp_path, approach, write_enable=True, extra=LINE)
    try:
        before = json.loads(d.get("/api/config")[1])
        for path, body, why in [
            ("/api/zones/stop", {"region_px": [[0, 0], [10, 0]]}, "region_px: a region needs 3 to 64 points, found 2"),
            ("/api/zones/stop", {"region_px": [[0, 0], [700, 0], [0, 100]]}, "lies outside the 640x480 image"),
            ("/api/zones/stop", {"region_px": "all"}, "region_px: expected a list"),
            ("/api/zones/stop", {"region_px": [[0, 0], [5, 5], [10, 10]]}, "the region encloses 0 px"),
            ("/api/zones/stop", {"region_px": [[0, 0], [10, 0], ["a", 3]]}, "region_px[2]: expected a point"),
            ("/api/zones/stop", {"region": CORNER}, "region: not a key of this write"),
            ("/api/lines/door", {"from_px": [0, 0]}, "to_px: missing"),
            ("/api/lines/door", {"from_px": [0, 0], "to_px": [1, 1]}, "under 4 px apart"),
            ("/api/lines/door", {"from_px": [0, 0], "to_px": [0, 900]}, "to_px: point [0, 900] lies outside"),
            ("/api/propose", {"box": [1, 2, 3]}, "box: expected [x, y, width, height]"),
            ("/api/propose", {"box": [10, 10, 50, 50]}, "size_m: expected"),
            ("/api/propose", {"box": [10, 10, 50, 50], "size_m": 0}, "size_m 0 is outside"),
            ("/api/objects/taught", {"hsv_min": [0, 0], "hsv_max": [10, 255, 255], "size_m": 0.2},
             "hsv_min: expected [h, s, v]"),
            ("/api/objects/taught", {"hsv_min": [0, 100, 70], "hsv_max": [200, 255, 255], "size_m": 0.2},
             "H runs 0 to 179"),
            ("/api/objects/taught", {"hsv_min": [0, 100, 70], "hsv_max": [10, 255, 255], "size_m": 0.2,
                                     "shape": "rectangle"}, "needs other_size_m"),
            ("/api/camera", {"exposure_us": "fast"}, "exposure_us: expected a whole number of microseconds"),
            ("/api/camera", {"exposure_us": 0}, "exposure_us 0 is outside 1 to 10000000"),
            ("/api/camera", {"gain": -1}, "gain -1 is outside"),
            ("/api/camera", {"iso": 100}, "iso: not a key of this write"),
            ("/api/camera", {}, "expected exposure_us and/or gain"),
        ]:
            code, reply = d.post(path, json.dumps(body).encode(), WRITE)
            assert code == 400 and why in reply.get("error", ""), (path, body, code, reply)
        assert d.post("/api/lines/nope", json.dumps({"from_px": [0, 0], "to_px": [9, 9]}).encode(), WRITE)[0] == 404
        # A recording has no exposure or gain: the capture thread says so (a camera's own refusals, and a
        # camera that takes them, are in the VM's tests against vivid).
        code, reply = d.post("/api/camera", json.dumps({"exposure_us": 8000}).encode(), WRITE)
        assert code == 409 and "has no exposure or gain control: a recording plays as it was recorded" in reply["error"]
        assert json.loads(d.get("/api/config")[1]) == before
        assert not (d.state / "settings.json").exists()

        # The zone sees the approaching box (the whole image is its region) ...
        rec = _record(d)
        wait_for(lambda: any(z["distance_m"] is not None for z in _record(d)["zones"]) or None, DEADLINE_S,
                 "the zone seeing the box", d.proc)
        # ... and, with a region drawn where the box never comes, sees nothing from the next frames on.
        code, reply = d.post("/api/zones/stop", json.dumps({"region_px": CORNER}).encode(), WRITE)
        assert code == 200 and reply["region_px"] == CORNER, reply
        wait_for(lambda: json.loads(d.get("/api/config")[1])["zone"][0].get("region_px") == CORNER, DEADLINE_S,
                 "the region in the effective config", d.proc)
        rec = _record(d)
        for r in _later_records(d, 10, rec["frame"]):
            assert r["objects"] and r["zones"][0]["distance_m"] is None and not r["zones"][0]["alarm"], r
        code, reply = d.post("/api/lines/door", json.dumps({"from_px": [320, 0], "to_px": [320, 480]}).encode(), WRITE)
        assert code == 200, reply
        wait_for(lambda: json.loads(d.get("/api/config")[1])["line"][0]["from_px"] == [320, 0] or None, DEADLINE_S,
                 "the line in the effective config", d.proc)

        # Teach a class from a box around the box: proposed by the daemon from its own frame, then used.
        x, y, w, h = _record(d)["objects"][0]["bbox"]
        box = [x - w // 3, y - h // 3, w + 2 * (w // 3), h + 2 * (h // 3)]
        ask = {"box": box, "size_m": 0.2, "name": "taught"}
        code, proposal = d.post("/api/propose", json.dumps(ask).encode(), WRITE)
        assert code == 200 and proposal["found"], proposal
        assert "[[object]]" in proposal["toml"] and 'name = "taught"' in proposal["toml"], proposal["toml"]
        code, reply = d.post("/api/objects/taught", json.dumps(proposal["class"]).encode(), WRITE)
        assert code == 200 and reply["new_class"] is True, reply
        wait_for(lambda: any(o["class"] == "taught" for o in _record(d)["objects"]) or None, DEADLINE_S,
                 "the taught class measuring the box", d.proc)
        taught = next(o for o in json.loads(d.get("/api/config")[1])["object"] if o["name"] == "taught")
        assert taught["hsv_min"] == proposal["class"]["hsv_min"] and taught["override"]["origin"].startswith("http (")
        saved = json.loads((d.state / "settings.json").read_text())
        assert saved["zones"][0]["region_px"] == CORNER and saved["zones"][0]["config"]["region_px"] == []
        assert saved["lines"][0]["from_px"] == [320, 0] and saved["objects"][0]["name"] == "taught"
        assert saved["objects"][0]["config"] is None
    finally:
        log = d.stop()
    assert "zone stop: region_px [[0, 0], [80, 0], [80, 60], [0, 60]] (drawn by http (127.0.0.1" in log, log
    assert "line door: from_px [320, 0], to_px [320, 480] (drawn by http (127.0.0.1" in log, log
    assert "object taught: hsv_min" in log and "ranging rebuilt for a class taught" in log, log

    # Over a restart: all of it in force again, from the state folder.
    d = Daemon(tmp_path, approach, write_enable=True, extra=LINE)
    try:
        config = json.loads(d.get("/api/config")[1])
        assert config["zone"][0]["region_px"] == CORNER and config["line"][0]["to_px"] == [320, 480]
        wait_for(lambda: any(o["class"] == "taught" for o in _record(d)["objects"]) or None, DEADLINE_S,
                 "the taught class after a restart", d.proc)
    finally:
        log = d.stop()
    assert "object taught: class taught (http (127.0.0.1" in log, log

    # The host tool shows and applies them; the config it writes passes the check.
    cfg = tmp_path / "ranged.toml"
    shown = rangecfg("config", "show", "--effective", str(cfg))
    assert shown.returncode == 0, shown.stderr
    assert "region_px = [[0, 0], [80, 0], [80, 60], [0, 60]] # override from http" in shown.stdout, shown.stdout
    listed = rangecfg("config", "overrides", str(cfg)).stdout
    assert "line.door.from_px = [320, 0]" in listed and "object.taught.hsv_min = " in listed, listed
    applied = rangecfg("config", "overrides", str(cfg), "--apply")
    assert applied.returncode == 0, applied.stdout + applied.stderr
    text = cfg.read_text()
    assert 'name = "taught"' in text and "from_px = [320, 0]" in text, text
    assert rangecfg("config", "check", str(cfg)).returncode == 0


def test_mutated_write_bodies_are_answered_and_stall_nothing(approach, tmp_path: Path) -> None:
    """A seeded fuzz of the live server's write endpoints (libFuzzer drives the same readers in make fuzz):
    every mutated body is answered with JSON, a refusal says why, and frames keep coming."""
    import random

    rng = random.Random(20261222)
    seeds = {"/api/zones/stop": b'{"distance_m": 0.8, "region_px": [[0, 0], [80, 0], [80, 60], [0, 60]]}',
             "/api/lines/door": b'{"from_px": [320, 0], "to_px": [320, 480]}',
             "/api/objects/taught": b'{"hsv_min": [172, 133, 45], "hsv_max": [8, 255, 255], "size_m": 0.2}',
             "/api/camera": b'{"exposure_us": 8000, "gain": 2}',
             "/api/propose": b'{"box": [287, 194, 95, 95], "size_m": 0.2}'}
    alphabet = b'{}[]",:0123456789.-eE truefalsn\\\x00\xff'
    d = Daemon(tmp_path, approach, write_enable=True, extra=LINE)
    try:
        first = _record(d)["frame"]
        answered: dict[int, int] = {}
        for i in range(400):
            path, seed = list(seeds.items())[i % len(seeds)]
            body = bytearray(seed)
            for _ in range(rng.randint(1, 6)):
                op, at = rng.random(), rng.randrange(len(body) + 1)
                if op < 0.4 and body:
                    del body[min(at, len(body) - 1)]
                elif op < 0.8:
                    body.insert(at, rng.choice(alphabet))
                else:
                    body[at:at] = bytes(rng.choice(alphabet) for _ in range(rng.randint(1, 40)))
            code, reply = d.post(path, bytes(body), WRITE)
            answered[code] = answered.get(code, 0) + 1
            assert code in (200, 400, 409, 422, 503), (path, bytes(body), code, reply)
            assert code == 200 or reply.get("error"), (path, bytes(body), reply)
        assert answered.get(400, 0) > 100, answered
        # Frames kept coming all along, and the page still answers.
        wait_for(lambda: _record(d)["frame"] != first or None, DEADLINE_S, "frames after the fuzz", d.proc)
        assert d.get("/api/status")[0] == 200
    finally:
        d.stop()


def test_rangecfg_snapshot_saves_the_annotated_view_and_view_checks_the_page(approach, tmp_path: Path) -> None:
    d = Daemon(tmp_path, approach, write_enable=False)
    try:
        out = tmp_path / "frame.png"
        r = rangecfg("snapshot", "-c", str(tmp_path / "ranged.toml"), "-o", str(out))
        assert r.returncode == 0 and f"wrote {out}: frame " in r.stdout, r.stdout + r.stderr
        img = cv2.imread(str(out))
        assert img is not None and img.shape[1] == 640
        # The annotation is drawn: the zone's green outline along the image's border (clear, no fault).
        assert img[3, 320, 1] > 150 and img[3, 320, 2] < 120, img[3, 320]
        r = rangecfg("view", "--url", f"127.0.0.1:{d.port}", "--no-browser")
        assert r.returncode == 0 and f"http://127.0.0.1:{d.port}/: ranged " in r.stdout, r.stdout + r.stderr
        assert "faults: none; writes off" in r.stdout
    finally:
        d.stop()
    # Nobody there, a wrong output and a config without a page: one line each, saying what to do.
    r = rangecfg("snapshot", "--url", f"http://127.0.0.1:{d.port}", "-o", str(tmp_path / "x.png"))
    assert r.returncode == 1 and "no sensor answers" in r.stderr and "[outputs.http]" in r.stderr, r.stderr
    r = rangecfg("snapshot", "--url", f"http://127.0.0.1:{d.port}", "-o", str(tmp_path / "x.txt"))
    assert r.returncode == 2 and "not an image name OpenCV can write" in r.stderr, r.stderr
    bare = tmp_path / "bare.toml"
    bare.write_text('[camera]\nsource = "file:x.mkv"\n')
    r = rangecfg("view", "-c", str(bare))
    assert r.returncode == 2 and "no [outputs.http] listen" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr


def test_the_depth_toggle_shows_the_stereo_depth_in_false_colour(recordings, approach, tmp_path: Path) -> None:
    """A stereo config: ?depth=1 gives the pair's depth in false colour (near red, far blue, no match black)
    with the same drawing; a single camera has none, and says why."""
    rec = recordings("stereo-approach", frames=12, fmt="png")
    port = free_port()
    cfg = tmp_path / "stereo.toml"
    cfg.write_text(f"""[stereo]
source = "{rec['source']}"
calibration = "{rec['calibration']}"
num_disparities = 96
block_size = 15
[[zone]]
name = "near"
kind = "stop"
source = "stereo"
distance_m = 1.0
region_px = [[200, 120], [440, 120], [440, 360], [200, 360]]
[outputs.http]
listen = "127.0.0.1:{port}"
""")
    proc = start_ranged(["-c", str(cfg), "--loop"], tmp_path / "stderr")
    url = f"http://127.0.0.1:{port}"

    def jpeg(path: str) -> tuple[np.ndarray] | None:
        try:
            with urllib.request.urlopen(url + path, timeout=10) as r:
                img = cv2.imdecode(np.frombuffer(r.read(), np.uint8), cv2.IMREAD_COLOR)
                return (img,) if img is not None else None
        except OSError:
            return None
    try:
        (plain,) = wait_for(lambda: jpeg("/api/frame.jpg"), DEADLINE_S, "the plain view", proc)
        (depth,) = wait_for(lambda: jpeg("/api/frame.jpg?depth=1"), DEADLINE_S, "the depth view", proc)
        assert depth.shape == plain.shape
        with urllib.request.urlopen(url + "/api/status", timeout=10) as r:
            assert json.loads(r.read())["depth_view"] is True
        # False colour: most of the matched textured scene is strongly coloured, unlike the grey-ish camera image.
        hsv = cv2.cvtColor(depth, cv2.COLOR_BGR2HSV)
        matched = hsv[..., 2] > 30
        assert matched.mean() > 0.3 and np.median(hsv[..., 1][matched]) > 150, (matched.mean(),)
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(ARTIFACTS / "http-depth.png"), np.hstack([plain, depth]))
    finally:
        proc.terminate()
        assert proc.wait(timeout=30) == 0
    (tmp_path / "mono").mkdir()
    d = Daemon(tmp_path / "mono", approach, write_enable=False)
    try:
        code, body, _ = d.get("/api/frame.jpg?depth=1")
        assert code == 409 and b"the depth view needs [stereo]" in body, body
    finally:
        d.stop()


def test_exposure_and_gain_set_from_the_page_are_the_camera_uris_options_to_rangecfg(tmp_path: Path) -> None:
    """The camera's override (written by the daemon as the VM's vivid test shows) is the URI's options to the host
    tool: listed, shown in the effective config, applied into the config; a whole gain stays a whole number."""
    state = tmp_path / "state"
    state.mkdir()
    cfg = tmp_path / "ranged.toml"
    cfg.write_text('# the line camera\n[camera]\nsource = "v4l2:/dev/video0?width=640&gain=42"  # the door\n'
                   f'[motion]\nenabled = true\n[state]\npath = "{state}"\n')
    (state / "settings.json").write_text(json.dumps({"zones": [], "camera": {
        "exposure_us": 8000, "gain": 1000000.0, "origin": "http (127.0.0.1)", "time": "2026-12-22T04:00:00Z"}}))
    listed = rangecfg("config", "overrides", str(cfg))
    want = '"v4l2:/dev/video0?width=640&exposure_us=8000&gain=1000000"'
    assert listed.returncode == 0 and f"camera.source = {want}" in listed.stdout, listed.stdout + listed.stderr
    shown = rangecfg("config", "show", "--effective", str(cfg)).stdout
    assert f"source = {want} # override from http (127.0.0.1)" in shown, shown
    applied = rangecfg("config", "overrides", str(cfg), "--apply")
    assert applied.returncode == 0, applied.stdout + applied.stderr
    assert f"source = {want}" in cfg.read_text() and "# the line camera" in cfg.read_text()


def test_a_saved_region_outside_the_frames_is_dropped_with_a_fault(approach, tmp_path: Path) -> None:
    """A region drawn on frames of another size (the camera's size changed since): the config's region applies
    from the first frame, and fault state_invalid says why until the next write."""
    state = tmp_path / "state"
    state.mkdir()
    big = [[700, 0], [1200, 0], [1200, 700], [700, 700]]
    (state / "settings.json").write_text(json.dumps({"zones": [{
        "name": "stop", "distance_m": 0.8, "hysteresis_m": 0.05, "region_px": big, "origin": "http (10.0.0.9)",
        "config": {"distance_m": 0.8, "hysteresis_m": 0.05, "region_px": []}}]}))
    d = Daemon(tmp_path, approach, write_enable=True)
    try:
        status = wait_for(lambda: (lambda s: s if "state_invalid" in s["faults"] else None)(
            json.loads(d.get("/api/status")[1])), DEADLINE_S, "fault state_invalid", d.proc)
        assert "zone stop: the saved region_px: point [700, 0] lies outside the 640x480 image" in \
            status["fault_causes"]["state_invalid"], status
        assert "region_px" not in json.loads(d.get("/api/config")[1])["zone"][0]
        # The next write is the operator's acknowledgement: the fault clears.
        assert d.post("/api/zones/stop", json.dumps({"distance_m": 0.7}).encode(), WRITE)[0] == 200
        wait_for(lambda: json.loads(d.get("/api/status")[1])["faults"] == [] or None, DEADLINE_S,
                 "the fault cleared by a write", d.proc)
    finally:
        log = d.stop()
    assert "the config's apply (fault state_invalid until the next write)" in log, log


def test_idle_and_slow_clients_stall_nothing(approach, tmp_path: Path) -> None:
    d = Daemon(tmp_path, approach, write_enable=False)
    idle = []
    try:
        frames_before = json.loads(d.get("/api/status")[1])["frames_processed"]
        for _ in range(200):
            s = socket.create_connection(("127.0.0.1", d.port), timeout=5)
            idle.append(s)
        # A slow client: sends half a request head, then nothing.
        slow = socket.create_connection(("127.0.0.1", d.port), timeout=5)
        slow.sendall(b"GET /api/status HTTP/1.1\r\nHost: x\r\n")
        # With 200 idle connections open, the API still answers, and frames go on.
        t0 = time.monotonic()
        code = wait_for(lambda: d.get("/api/status")[0] or None, DEADLINE_S, "an answer with 200 idle connections",
                        d.proc)
        print(f"status with 200 idle connections: {time.monotonic() - t0:.2f} s")
        assert code == 200
        frames_after = json.loads(d.get("/api/status")[1])["frames_processed"]
        assert frames_after > frames_before
        slow.close()
    finally:
        for s in idle:
            s.close()
        d.stop()


def test_a_bad_http_table_is_refused_at_start(approach, tmp_path: Path) -> None:
    from ranged_test import run_ranged

    port = free_port()
    cfg = mono_config(tmp_path, approach["source"], approach["calibration"],
                      extra=f'[outputs.http]\nlisten = "127.0.0.1:{port}"\nwrite_enable = true\n')
    r = run_ranged(["--check-config", "-c", str(cfg)])
    assert r.returncode == 2 and "outputs.http.write_enable: write_enable needs token_file" in r.stdout, r.stdout
    short = tmp_path / "short"
    short.write_text("abc\n")
    table = f'[outputs.http]\nlisten = "127.0.0.1:{port}"\nwrite_enable = true\ntoken_file = "{short}"\n'
    cfg = mono_config(tmp_path, approach["source"], approach["calibration"], extra=table)
    r = run_ranged(["-c", str(cfg), "--frames", "3"])
    assert r.returncode == 2 and "outputs.http.token_file" in r.stderr and "at least 16" in r.stderr, r.stderr
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", port))
        busy.listen()
        cfg = mono_config(tmp_path, approach["source"], approach["calibration"],
                          extra=f'[outputs.http]\nlisten = "127.0.0.1:{port}"\n')
        r = run_ranged(["-c", str(cfg), "--frames", "3"])
        assert r.returncode == 2 and "outputs.http.listen: cannot listen on" in r.stderr, r.stderr


@pytest.mark.skipif(shutil.which("chromedriver") is None, reason="needs Debian's chromium and chromium-driver")
def test_the_page_in_a_real_browser_shows_the_live_view_and_teaches_a_zone(approach, tmp_path: Path) -> None:
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    from selenium.webdriver.common.by import By

    d = Daemon(tmp_path, approach, write_enable=True)
    opts = webdriver.ChromeOptions()
    opts.binary_location = shutil.which("chromium") or "/usr/bin/chromium"
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--window-size=1400,900"):
        opts.add_argument(a)
    browser = webdriver.Chrome(service=Service(shutil.which("chromedriver")), options=opts)
    try:
        browser.get(d.url("/"))
        view = browser.find_element(By.ID, "view")
        first = wait_for(lambda: view.get_attribute("src") or None, DEADLINE_S, "the live view's first frame", d.proc)
        wait_for(lambda: view.get_attribute("src") != first, DEADLINE_S, "the live view changing", d.proc)
        assert browser.execute_script("return arguments[0].naturalWidth", view) == 640
        wait_for(lambda: browser.find_elements(By.ID, "zone-stop") or None, DEADLINE_S, "the zone row", d.proc)
        # Teach the zone from the page: the token, a new threshold, set.
        browser.find_element(By.ID, "token").send_keys(TOKEN)
        field = browser.find_element(By.ID, "zone-stop")
        field.clear()
        field.send_keys("0.65")
        browser.find_element(By.CSS_SELECTOR, "#row-stop button.set").click()
        wait_for(lambda: "0.65 m (kept as an override)" in browser.find_element(By.ID, "writeinfo").text or None,
                 DEADLINE_S, "the page saying the zone was set", d.proc)
        wait_for(lambda: d.zone_m() == 0.65, DEADLINE_S, "the daemon using it", d.proc)
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        browser.save_screenshot(str(ARTIFACTS / "http-page.png"))
    finally:
        browser.quit()
        d.stop()


@pytest.mark.skipif(shutil.which("chromedriver") is None, reason="needs Debian's chromium and chromium-driver")
def test_a_technician_commissions_from_the_page_alone(approach, tmp_path: Path) -> None:
    """In a real browser: pick the object by dragging a box around it, use the class proposed, draw the zone's
    region and the counting line by clicking on the image; the daemon's config and decisions follow."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By

    d = Daemon(tmp_path, approach, write_enable=True, extra=LINE)
    opts = webdriver.ChromeOptions()
    opts.binary_location = shutil.which("chromium") or "/usr/bin/chromium"
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--window-size=1400,1100"):
        opts.add_argument(a)
    browser = webdriver.Chrome(service=Service(shutil.which("chromedriver")), options=opts)
    ARTIFACTS.mkdir(parents=True, exist_ok=True)

    def at(px: float, py: float) -> ActionChains:
        """The pointer over image pixel (px, py) of the 640x480 frame (Selenium's offsets are from the centre)."""
        canvas = browser.find_element(By.ID, "draw")
        w = browser.execute_script("return arguments[0].clientWidth", canvas)
        h = browser.execute_script("return arguments[0].clientHeight", canvas)
        return ActionChains(browser).move_to_element_with_offset(canvas, int(px * w / 640 - w / 2),
                                                                  int(py * h / 480 - h / 2))

    def says(text: str) -> bool | None:
        return text in browser.find_element(By.ID, "drawinfo").text or None

    try:
        browser.get(d.url("/"))
        view = browser.find_element(By.ID, "view")
        wait_for(lambda: view.get_attribute("src") or None, DEADLINE_S, "the live view's first frame", d.proc)
        wait_for(lambda: browser.find_element(By.ID, "zone-draw").is_enabled() or None, DEADLINE_S,
                 "the drawing tools", d.proc)
        browser.find_element(By.ID, "token").send_keys(TOKEN)
        # Pick the object: a box dragged a little larger than it, its size typed; the daemon proposes a class.
        wait_for(lambda: _record(d)["objects"] or None, DEADLINE_S, "the box in view", d.proc)
        x, y, w, h = _record(d)["objects"][0]["bbox"]
        browser.find_element(By.ID, "class-name").clear()
        browser.find_element(By.ID, "class-name").send_keys("taught")
        browser.find_element(By.ID, "class-size").send_keys("0.2")
        browser.find_element(By.ID, "class-box").click()
        at(x - w / 3, y - h / 3).click_and_hold().perform()
        at(x + w * 4 / 3, y + h * 4 / 3).release().perform()
        wait_for(lambda: says("finds the object again"), DEADLINE_S, "the class proposed from the box", d.proc)
        assert 'name = "taught"' in browser.find_element(By.ID, "proposal").text
        browser.save_screenshot(str(ARTIFACTS / "http-page-teach.png"))
        browser.find_element(By.ID, "class-apply").click()
        wait_for(lambda: says("object taught: a new class in use"), DEADLINE_S, "the class in use", d.proc)
        wait_for(lambda: any(o["class"] == "taught" for o in _record(d)["objects"]) or None, DEADLINE_S,
                 "the daemon measuring with the taught class", d.proc)
        # Draw the zone's region: four corners clicked, then finish.
        browser.find_element(By.ID, "zone-draw").click()
        for px, py in CORNER:
            at(max(px, 1), max(py, 1)).click().perform()
        browser.find_element(By.ID, "draw-finish").click()
        wait_for(lambda: says("zone stop: region of 4 points"), DEADLINE_S, "the region sent", d.proc)
        region = wait_for(lambda: json.loads(d.get("/api/config")[1])["zone"][0].get("region_px"), DEADLINE_S,
                          "the region in the config", d.proc)
        assert len(region) == 4 and all(abs(p[0] - max(q[0], 1)) <= 2 and abs(p[1] - max(q[1], 1)) <= 2
                                        for p, q in zip(region, CORNER, strict=True)), region
        rec = _record(d)
        for r in _later_records(d, 5, rec["frame"]):
            assert r["objects"] and r["zones"][0]["distance_m"] is None, r
        # Draw the line: its two ends clicked.
        browser.find_element(By.ID, "line-draw").click()
        at(320, 10).click().perform()
        at(320, 470).click().perform()
        wait_for(lambda: says("line door: from"), DEADLINE_S, "the line sent", d.proc)
        line = wait_for(lambda: (lambda c: c if c["from_px"] != [0, 240] else None)(
            json.loads(d.get("/api/config")[1])["line"][0]), DEADLINE_S, "the line in the config", d.proc)
        assert abs(line["from_px"][0] - 320) <= 2 and abs(line["to_px"][1] - 470) <= 2, line
        # Two new view frames, so the screenshot shows the region and the line as the daemon draws them.
        for _ in range(2):
            src = view.get_attribute("src")
            wait_for(lambda old=src: view.get_attribute("src") != old or None, DEADLINE_S, "a new view frame", d.proc)
        browser.save_screenshot(str(ARTIFACTS / "http-page-commissioned.png"))
    finally:
        browser.quit()
        d.stop()
    saved = json.loads((d.state / "settings.json").read_text())
    assert [z["name"] for z in saved["zones"]] == ["stop"] and saved["lines"][0]["name"] == "door"
    assert saved["objects"][0]["name"] == "taught"


def test_the_page_shows_a_fault_banner_with_its_cause(recordings, tmp_path: Path) -> None:
    """A dark recording (0.05x exposure, under [faults] dark_level): the fault and its cause on the page."""
    if shutil.which("chromedriver") is None:
        pytest.skip("needs Debian's chromium and chromium-driver")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    from selenium.webdriver.common.by import By

    dark = recordings("approach", frames=60, exposure=0.25)
    d = Daemon(tmp_path, dark, write_enable=False, extra="[faults]\ndark_level = 250\n")
    opts = webdriver.ChromeOptions()
    opts.binary_location = shutil.which("chromium") or "/usr/bin/chromium"
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--window-size=1400,900"):
        opts.add_argument(a)
    browser = webdriver.Chrome(service=Service(shutil.which("chromedriver")), options=opts)
    try:
        browser.get(d.url("/"))
        banner = browser.find_element(By.ID, "banner")
        wait_for(lambda: "image_dark" in banner.text or None, DEADLINE_S, "the fault banner", d.proc)
        assert banner.is_displayed()
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        browser.save_screenshot(str(ARTIFACTS / "http-page-fault.png"))
    finally:
        browser.quit()
        d.stop()
