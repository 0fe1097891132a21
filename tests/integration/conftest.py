"""Fixtures for integration tests: the built daemon, synthesized recordings (rendered once per session)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rangecfg import synth
from rangecfg.demo_object import object_toml

# The helpers shared with the VM tests (tests/support/ranged_test.py), importable from here and from the
# test modules however pytest is started.
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "support"))
from ranged_test import RANGED, ROOT, read_jsonl, write_config  # noqa: E402

SHARED_DATA = Path(os.environ.get("RANGED_SHARED_DATA", ROOT.parent / "shared" / "data"))


def pytest_configure(config: pytest.Config) -> None:
    if not RANGED.is_file():
        raise pytest.UsageError(f"{RANGED} is not built: run make first")


def shared_data(*parts: str) -> Path:
    """A file of ../shared/data (real recordings and images); skips loudly where the folder is absent."""
    p = SHARED_DATA.joinpath(*parts)
    if not p.exists():
        pytest.skip(f"{p} not found: the shared data folder is expected beside the repository "
                    "(or set RANGED_SHARED_DATA)")
    return p


@pytest.fixture(scope="session")
def ranged_bin() -> Path:
    return RANGED


@pytest.fixture(scope="session")
def recordings(tmp_path_factory: pytest.TempPathFactory):
    """Renders a scene on first use and keeps it for the session: recordings("approach", frames=90)."""
    root = tmp_path_factory.mktemp("rec")
    cache: dict[tuple, dict] = {}

    def get(preset: str, frames: int | None = None, exposure: float | None = None, fmt: str = "video") -> dict:
        key = (preset, frames, exposure, fmt)
        if key not in cache:
            scene = synth.load_scene(preset)
            if frames:
                scene.frames = frames
            if exposure:
                scene.camera.exposure_gain = exposure
            out = root / f"{preset}-{frames}-{exposure}-{fmt}"
            info = synth.render_scene(scene, out, fmt=fmt)
            info["dir"] = out
            cache[key] = info
        return cache[key]

    return get


def mono_config(tmp: Path, source: str, calibration: str, extra: str = "") -> Path:
    return write_config(tmp / "ranged.toml", f"""
[camera]
source = "{source}"
calibration = "{calibration}"

{object_toml()}
[[zone]]
name = "stop"
kind = "stop"
distance_m = 0.80
{extra}
""")


def read_truth(info: dict) -> list[dict]:
    return read_jsonl(Path(info["truth"]))


class PtyPair:
    """Two linked pseudo-terminals made by socat: what is written to one end is read at the other."""

    def __init__(self, folder: Path) -> None:
        if not shutil.which("socat"):
            pytest.skip("socat is not installed (make deps installs it)")
        self.a = folder / "tty-a"
        self.b = folder / "tty-b"
        self.proc = subprocess.Popen(
            ["socat", "-d", "-d", f"pty,raw,echo=0,link={self.a}", f"pty,raw,echo=0,link={self.b}"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        deadline = time.monotonic() + 5
        while not (self.a.exists() and self.b.exists()):
            if time.monotonic() > deadline:
                self.close()
                raise RuntimeError("socat did not create the pty pair")
            time.sleep(0.02)
        # socat ends the pair when the last opener of a side closes it (the master then reads EIO), so this
        # keeps side b open for the pair's life: clients can open and close it in turn. It never reads.
        self._hold = os.open(self.b, os.O_RDWR | os.O_NOCTTY)

    def close(self) -> None:
        if getattr(self, "_hold", None) is not None:
            os.close(self._hold)
        self.proc.terminate()
        self.proc.wait(timeout=5)


@pytest.fixture
def pty_pair(tmp_path: Path):
    pair = PtyPair(tmp_path)
    yield pair
    pair.close()
