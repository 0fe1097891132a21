"""Progress bars (issue #25 item 4): synth and calibrate from files show a rich progress bar on standard error
when it is a terminal (a pseudo-terminal here), and nothing when it is piped: the JSON on standard output and
a log stay clean."""

from __future__ import annotations

import fcntl
import json
import os
import pty
import select
import struct
import subprocess
import sys
import termios
from pathlib import Path

from conftest import board_views

# What rich's bar draws: its line, and the percentage column.
BAR_CHARS = ("━", "╸", "╺")


def run_at_a_terminal(args: list[str]) -> tuple[int, str, str]:
    """rangecfg with standard error on a pseudo-terminal (100 columns) and standard output on a pipe:
    (exit status, standard output, what the terminal got)."""
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 30, 100, 0, 0))
    env = {k: v for k, v in os.environ.items() if k not in ("FORCE_TERMINAL", "NO_COLOR", "TTY_COMPACT")}
    env["TERM"] = "xterm-256color"
    p = subprocess.Popen([sys.executable, "-m", "rangecfg.cli", *args], stdout=subprocess.PIPE, stderr=slave,
                         stdin=subprocess.DEVNULL, env=env)
    os.close(slave)
    got = b""
    # Read the terminal while the command runs (a full one would stop it), until it closes (EIO on Linux).
    while True:
        ready, _, _ = select.select([master], [], [], 1.0)
        if ready:
            try:
                chunk = os.read(master, 65536)
            except OSError:
                break
            if not chunk:
                break
            got += chunk
        elif p.poll() is not None:
            break
    out = p.stdout.read().decode() if p.stdout else ""
    p.wait(timeout=60)
    os.close(master)
    return p.returncode, out, got.decode("utf-8", "replace")


def run_piped(args: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "rangecfg.cli", *args], capture_output=True, text=True, timeout=300,
                          check=False)


SYNTH = ["synth", "approach", "--frames", "12", "--size", "160x120"]


def test_synth_shows_its_progress_at_a_terminal(tmp_path: Path) -> None:
    rc, out, term = run_at_a_terminal([*SYNTH, "-o", str(tmp_path / "o")])
    assert rc == 0, term
    assert json.loads(out)["frames"] == 12  # standard output is the JSON alone
    assert "12/12" in term and "frames" in term and "100%" in term, term
    assert any(c in term for c in BAR_CHARS), term


def test_synth_piped_shows_no_progress(tmp_path: Path) -> None:
    r = run_piped([*SYNTH, "-o", str(tmp_path / "o")])
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["frames"] == 12
    assert r.stderr == ""


def test_calibrate_from_files_shows_its_progress_at_a_terminal_only(tmp_path: Path) -> None:
    views = board_views(tmp_path / "views")
    args = ["calibrate", "mono", "--images", views, "--board", "chess:9x6", "--square-m", "0.025",
            "-o", str(tmp_path / "c.yaml")]
    rc, out, term = run_at_a_terminal(args)
    assert rc == 0, term
    assert json.loads(out)["views"] == 8
    assert "8/8" in term and "images" in term and "100%" in term, term
    r = run_piped(args)
    assert r.returncode == 0 and json.loads(r.stdout)["views"] == 8
    assert r.stderr == ""
