"""Tests that need kernel drivers: they run inside the VM of tools/vm/vm.py (make test-vm)."""

from __future__ import annotations

import contextlib
import sys
import uuid
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

# The helpers shared with the integration tests (tests/support/ranged_test.py), importable from here and
# from the test modules however pytest is started.
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "support"))
import ranged_test  # noqa: E402


def need_module(name: str) -> None:
    if not Path(f"/sys/module/{name}").exists():
        pytest.skip(f"needs the kernel module {name}: run in the test VM (make test-vm)")


# Software emulation runs the frame loop some 30 times slower than the board: a budget no frame misses
# here, so that processing_overrun (a real fault on the device) does not stand for the emulator's speed.
EMULATION_FAULTS = "[faults]\noverrun_ms = 60000\n"


def write_config(path: Path, text: str) -> Path:
    """ranged_test.write_config with the emulation's overrun budget in [faults]."""
    return ranged_test.write_config(path, text, faults=EMULATION_FAULTS)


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
