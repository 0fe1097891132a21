"""The daemon's command line (ranged --help, the README): exit codes, clear messages for bad arguments."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

from rangecfg.demo_object import object_toml, red_box

from conftest import mono_config
from ranged_test import RANGED, run_ranged, write_config


def test_version_and_help() -> None:
    r = run_ranged(["--version"])
    assert r.returncode == 0 and r.stdout.startswith("ranged ")
    r = run_ranged(["--help"])
    assert r.returncode == 0 and "--check-config" in r.stdout and "example:" in r.stdout


def test_unknown_argument_exits_2_naming_it() -> None:
    r = run_ranged(["--frobnicate"])
    assert r.returncode == 2
    assert '"--frobnicate": unknown argument' in r.stderr


def test_bad_frames_value() -> None:
    r = run_ranged(["--frames", "ten"])
    assert r.returncode == 2 and "--frames" in r.stderr and "ten" in r.stderr
    r = run_ranged(["--frames"])
    assert r.returncode == 2 and "--frames: expected a value" in r.stderr


def test_left_needs_right() -> None:
    r = run_ranged(["--left", "file:/x"])
    assert r.returncode == 2 and "--left needs --right" in r.stderr


def test_check_config_ok(tmp_path: Path) -> None:
    cal = tmp_path / "c.yaml"
    cal.write_text("%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\ncamera_matrix: !!opencv-matrix\n"
                   "   rows: 3\n   cols: 3\n   dt: d\n   data: [600., 0., 320., 0., 600., 240., 0., 0., 1.]\n")
    video = tmp_path / "v.mkv"
    video.write_bytes(b"")  # a recording is there (what it holds is read at start)
    cfg = mono_config(tmp_path, f"file:{video}", str(cal))
    r = run_ranged(["--check-config", "-c", str(cfg)])
    assert r.returncode == 0, r.stdout + r.stderr
    assert r.stdout.strip() == f"{cfg}: ok"


def test_check_config_lists_every_problem_as_file_line_key(tmp_path: Path) -> None:
    # The demo class with a size out of range on line 9 (the object table starts on line 5).
    cfg = write_config(tmp_path / "bad.toml", f"""[camera]
source = "file:/x.mkv"
focal_px = 600

{object_toml(red_box(size_m=-0.2))}
[[zone]]
name = "stop"
kind = "stop"
distanse_m = 0.8
""")
    r = run_ranged(["--check-config", "-c", str(cfg)])
    assert r.returncode == 2
    lines = r.stdout.strip().splitlines()
    assert f"{cfg}:9: object.red_box.size_m: expected (above 0 to 100), found -0.2" in lines
    assert any(line.startswith(f"{cfg}:14: zone.stop.distanse_m: unknown key") and "distance_m" in line
               for line in lines)
    assert any(line.startswith(f"{cfg}:11: zone.stop.distance_m: required key is missing") for line in lines)


def test_check_config_opens_the_calibration(tmp_path: Path) -> None:
    # Not made yet: a warning with the next step (start-up runs with fault no_calibration), not a refusal.
    cfg = mono_config(tmp_path, "v4l2:/dev/video0", str(tmp_path / "missing.yaml"))
    r = run_ranged(["--check-config", "-c", str(cfg)])
    assert r.returncode == 0, r.stdout
    missing = tmp_path / "missing.yaml"
    assert f"{cfg}:4: camera.calibration: warning: {missing}: calibration file not made yet" in r.stdout
    assert "rangecfg calibrate mono" in r.stdout
    # There but not a calibration: refused by both, and at start.
    (tmp_path / "missing.yaml").write_text("%YAML:1.0\n---\nimage_width: 640\n")
    r = run_ranged(["--check-config", "-c", str(cfg)])
    assert r.returncode == 2 and f"{cfg}:4: camera.calibration: {tmp_path / 'missing.yaml'}: camera_matrix: missing" \
        in r.stdout, r.stdout
    assert run_ranged(["-c", str(cfg)]).returncode == 2


def test_missing_config_file() -> None:
    r = run_ranged(["--check-config", "-c", "/nonexistent/ranged.toml"])
    assert r.returncode == 2 and "/nonexistent/ranged.toml:0: (file): cannot open" in r.stdout


def test_missing_source_file_exits_2(tmp_path: Path) -> None:
    cfg = write_config(tmp_path / "c.toml", '[camera]\nsource = "file:/nonexistent/video.mkv"\n')
    r = run_ranged(["-c", str(cfg)])
    assert r.returncode == 2
    assert "file:/nonexistent/video.mkv: no such file" in r.stderr


def test_unreadable_source_exits_2(tmp_path: Path) -> None:
    junk = tmp_path / "junk.mkv"
    junk.write_bytes(b"this is not a video" * 100)
    cfg = write_config(tmp_path / "c.toml", f'[camera]\nsource = "file:{junk}"\n')
    r = run_ranged(["-c", str(cfg)])
    assert r.returncode == 2 and "cannot be decoded" in r.stderr


def test_print_fault_table_and_register_map() -> None:
    faults = json.loads(run_ranged(["--print-fault-table"]).stdout)
    assert [f["bit"] for f in faults] == list(range(len(faults)))
    assert {"stale_frames", "camera_lost", "no_calibration", "image_frozen", "image_dark", "image_saturated",
            "low_valid_disparity"} <= {f["code"] for f in faults}
    regmap = json.loads(run_ranged(["--print-register-map"]).stdout)
    assert regmap["map_version"] == 1
    addrs = {r["name"]: r["address"] for r in regmap["registers"]}
    assert addrs["fault_bits"] == 7 and addrs["line0_in"] == 16 and addrs["line15_out"] == 78


def test_fault_table_documented() -> None:
    """docs/faults.md lists exactly the daemon's fault table."""
    faults = json.loads(run_ranged(["--print-fault-table"]).stdout)
    doc = (Path(__file__).resolve().parents[2] / "docs" / "faults.md").read_text(encoding="utf-8")
    rows = [line for line in doc.splitlines() if line.startswith("| `")]
    documented = [(int(r.split("|")[2].strip()), r.split("|")[1].strip().strip("`")) for r in rows]
    assert documented == [(f["bit"], f["code"]) for f in faults]


def test_generated_docs_are_current() -> None:
    """docs/config.md and docs/faults.md are generated from the schema and the fault table."""
    import sys

    root = Path(__file__).resolve().parents[2]
    # The daemon under test (RANGED), not gen_docs' default build/ranged, which a run on another build lacks.
    r = subprocess.run([sys.executable, str(root / "tools" / "gen_docs.py"), "--check", "--ranged", str(RANGED)],
                       capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stderr


def test_bench_tool_refuses_non_numbers() -> None:
    """ranged_bench (make bench's driver) names the option and the value it could not read, and exits 2."""
    bench = RANGED.parent / "ranged_bench"
    if not bench.exists():
        pytest.skip(f"{bench} not built (cmake -DRANGED_BENCH=OFF)")
    for flag, value in (("--repeat", "x"), ("--repeat", "0"), ("--warmup", "3x")):
        r = subprocess.run([str(bench), "--pipeline", "mono", "--source", "file:/x", flag, value],
                           capture_output=True, text=True, check=False, timeout=30)
        assert r.returncode == 2, (flag, value, r.stderr)
        assert f"{flag} expects a whole number" in r.stderr and f"'{value}'" in r.stderr
