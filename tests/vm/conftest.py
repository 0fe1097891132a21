"""Tests that need kernel drivers: they run inside the VM of tools/vm/vm.py (make test-vm)."""

from __future__ import annotations

import contextlib
import json
import subprocess
import time
import uuid
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
RANGED = ROOT / "build" / "ranged"


def need_module(name: str) -> None:
    if not Path(f"/sys/module/{name}").exists():
        pytest.skip(f"needs the kernel module {name}: run in the test VM (make test-vm)")


# Software emulation runs the frame loop some 30 times slower than the board: a budget no frame misses
# here, so that processing_overrun (a real fault on the device) does not stand for the emulator's speed.
EMULATION_FAULTS = "[faults]\noverrun_ms = 60000\n"


def write_config(path: Path, text: str) -> Path:
    if "[faults]" in text:
        text = text.replace("[faults]\n", EMULATION_FAULTS)
    else:
        text += "\n" + EMULATION_FAULTS
    path.write_text(text)
    return path


def run_ranged(args: list[str], timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([str(RANGED), *args], capture_output=True, text=True, timeout=timeout, check=False)


def read_jsonl(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def wait_for(predicate, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


@dataclass
class SimChip:
    dev: str
    chip: str

    @property
    def path(self) -> str:
        return f"/dev/{self.chip}"

    def value(self, line: int) -> int:
        return int(Path(f"/sys/devices/platform/{self.dev}/{self.chip}/sim_gpio{line}/value").read_text())

    def pull(self, line: int, up: bool) -> None:
        Path(f"/sys/devices/platform/{self.dev}/{self.chip}/sim_gpio{line}/pull").write_text(
            "pull-up" if up else "pull-down")


@contextlib.contextmanager
def gpio_sim_chip() -> Iterator[SimChip]:
    """A simulated GPIO chip with 8 lines, made through gpio-sim's configfs and removed afterwards."""
    need_module("gpio_sim")
    root = Path("/sys/kernel/config/gpio-sim") / f"ranged-{uuid.uuid4().hex[:8]}"
    root.mkdir()
    bank = root / "bank0"
    bank.mkdir()
    (bank / "num_lines").write_text("8")
    (bank / "label").write_text("ranged-test")
    (root / "live").write_text("1")
    chip = SimChip((root / "dev_name").read_text().strip(), (bank / "chip_name").read_text().strip())
    try:
        yield chip
    finally:
        (root / "live").write_text("0")
        bank.rmdir()
        root.rmdir()
