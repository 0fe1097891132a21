"""`rangecfg cameras` and `ranged --list-cameras` where no camera is connected (this machine; the VM's suite,
tests/vm/test_cameras.py, lists vivid's and vimc's). A board without a camera gets a plain answer, not an
empty table or an error."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

from ranged_test import RANGED, ROOT, run_ranged


def rangecfg(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(ROOT / ".venv" / "bin" / "rangecfg"), *args], capture_output=True, text=True,
                          timeout=120, check=False, env={**os.environ, "RANGED": str(RANGED)})


def test_the_listing_is_the_daemons_and_says_plainly_what_is_there() -> None:
    daemon = run_ranged(["--list-cameras", "--json"])
    assert daemon.returncode == 0, daemon.stderr
    listed = json.loads(daemon.stdout)
    assert set(listed) == {"v4l2", "libcamera"} and isinstance(listed["v4l2"], list)
    assert "available" in listed["libcamera"] and isinstance(listed["libcamera"]["cameras"], list)
    r = rangecfg("cameras", "--json")
    assert r.returncode == 0 and json.loads(r.stdout) == listed, r.stderr
    table = rangecfg("cameras")
    assert table.returncode == 0 and "Traceback" not in table.stderr, table.stderr
    nodes = sorted(p.name for p in Path("/dev").glob("video*"))
    if not listed["v4l2"]:
        assert "V4L2: no capture device" in table.stdout, table.stdout
    else:
        assert all(c["device"] in table.stdout for c in listed["v4l2"]), (nodes, table.stdout)
    if listed["libcamera"]["available"] and not listed["libcamera"]["cameras"]:
        assert "libcamera: no camera" in table.stdout, table.stdout


def test_json_is_only_for_the_listing() -> None:
    r = run_ranged(["--json"])
    assert r.returncode == 2 and "--json: only with --list-cameras" in r.stderr, r.stderr


def test_a_daemon_that_cannot_be_run_is_one_line() -> None:
    r = subprocess.run([str(ROOT / ".venv" / "bin" / "rangecfg"), "cameras"], capture_output=True, text=True,
                       timeout=120, check=False, env={**os.environ, "RANGED": "/nonexistent/ranged"})
    assert r.returncode == 1 and r.stderr.startswith("rangecfg: /nonexistent/ranged: cannot run"), r.stderr
    assert "Traceback" not in r.stderr
