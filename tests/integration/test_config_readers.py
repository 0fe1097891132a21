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
        assert sorted(daemon.stdout.splitlines()) == sorted(
            line for line in tool.stdout.splitlines() if LINE.match(line)) or d == set()


def test_the_demo_config_has_the_demo_class() -> None:
    """examples/demo-mono.toml (make demo) cannot import the demo class, being TOML: it must agree with it."""
    import tomllib

    from rangecfg.demo_object import RED_BOX

    obj = tomllib.loads((ROOT / "examples" / "demo-mono.toml").read_text(encoding="utf-8"))["object"][0]
    assert {k: obj.get(k) for k in RED_BOX} == RED_BOX
