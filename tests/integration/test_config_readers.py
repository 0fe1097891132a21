"""One schema, two readers: `ranged --check-config` and `rangecfg config check` give the same verdicts."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from ranged_test import ROOT, run_ranged

CONFIGS = sorted((ROOT / "tests" / "data" / "configs").glob("*.toml")) + sorted((ROOT / "examples").glob("*.toml"))
DEMO_DIR = "/tmp/ranged-demo"
LINE = re.compile(r"^(.*?):(\d+): (\S+): (.*)$")


def verdicts(text: str) -> set[tuple[int, str]]:
    out = set()
    for line in text.splitlines():
        m = LINE.match(line)
        if m:
            out.add((int(m.group(2)), m.group(3)))
    return out


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.name)
def test_both_readers_agree(path: Path, tmp_path: Path, recordings) -> None:
    text = path.read_text()
    if DEMO_DIR in text:
        # The demo config names the files `make demo` renders; a fresh machine has none yet, so it is
        # checked against the same scene rendered here (a few frames: the calibration is the same).
        demo = recordings("demo", frames=3)
        path = tmp_path / path.name
        path.write_text(text.replace(DEMO_DIR, str(demo["dir"])))
    daemon = run_ranged(["--check-config", "-c", str(path)])
    tool = subprocess.run([sys.executable, "-m", "rangecfg.cli", "config", "check", str(path)], capture_output=True,
                          text=True, check=False)
    assert daemon.returncode == tool.returncode, (daemon.stdout, tool.stdout + tool.stderr)
    assert (daemon.returncode == 0) == path.name.startswith(("good", "demo")), daemon.stdout
    d, t = verdicts(daemon.stdout), verdicts(tool.stdout)
    if path.name != "bad-syntax.toml":  # both name line 3; the parsers' messages differ
        assert d == t, f"daemon only: {sorted(d - t)}\ntool only: {sorted(t - d)}"
    else:
        assert {k for _, k in d} == {k for _, k in t} == {"(syntax)"}
        assert {ln for ln, _ in d} == {ln for ln, _ in t} == {3}
    # The messages are the same words too (the schema's hints), apart from the syntax error.
    if path.name != "bad-syntax.toml":
        assert sorted(line for line in daemon.stdout.splitlines() if LINE.match(line)) == sorted(
            line for line in tool.stdout.splitlines() if LINE.match(line)) or d == set()


def test_the_demo_config_has_the_demo_class() -> None:
    """examples/demo-mono.toml (make demo) cannot import the demo class, being TOML: it must agree with it."""
    import tomllib

    from rangecfg.demo_object import RED_BOX

    obj = tomllib.loads((ROOT / "examples" / "demo-mono.toml").read_text(encoding="utf-8"))["object"][0]
    assert {k: obj.get(k) for k in RED_BOX} == RED_BOX


def test_rangecfg_reads_the_rules_from_the_schema(monkeypatch: pytest.MonkeyPatch) -> None:
    """The rules across keys that are data come from the schema: a rule added there is applied, each kind."""
    from rangecfg import config

    sch = config.schema()
    assert {k for r in sch["rules"] for k in ("requires", "one_of", "excludes", "not_above", "unique", "refers")
            if k in r} == {"requires", "one_of", "excludes", "not_above", "unique", "refers"}
    sch["rules"] = [
        {"if": "camera", "requires": "camera.fps", "message": "t1"},
        {"if": {"zone[].kind": "warn"}, "one_of": ["zone[].hold_ms", "zone[].latch"], "at": "zone[]",
         "message": "t2"},
        {"excludes": ["zone[].latch"], "message": "t3"},
        {"not_above": ["zone[].distance_m", "zone[].hysteresis_m"], "message": "t4"},
        {"unique": "zone[].kind", "line": "zone[]", "message": "t5 {value}"},
        {"refers": "zone[].objects", "to": "line[].name", "message": "t6 {value}"},
        {"bogus": "camera", "message": "t7"},
    ]
    monkeypatch.setattr(config, "schema", lambda: sch)
    text = ('[camera]\nsource = "file:/x"\nfocal_px = 600\n'
            '[[zone]]\nname = "a"\nkind = "warn"\ndistance_m = 0.01\nobjects = ["n"]\n'
            '[[zone]]\nname = "b"\nkind = "warn"\ndistance_m = 1\nlatch = true\n')
    got = {p.format() for p in config.check_text(text, "c.toml")}
    assert got == {"c.toml:1: camera.fps: t1", "c.toml:4: zone.a: t2", "c.toml:13: zone.b.latch: t3",
                   "c.toml:12: zone.b.distance_m: t4", "c.toml:9: zone.b.kind: t5 warn",
                   "c.toml:8: zone.a.objects: t6 n",
                   'c.toml:1: (schema): schema error: unknown rule {"bogus":"camera","message":"t7"}'}
