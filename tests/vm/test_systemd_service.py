"""The appliance under systemd as PID 1: the VM boots the debootstrap root, the daemon installed as
`make install` lays it out and the package's postinst run, so these tests drive the packaged unit as a
device would run it.

They check what the unit promises: READY=1 only once the outputs are in their safe state and Modbus
listens; the daemon runs as the unprivileged user and still binds port 502; the udev rules give GPIO
chips to the gpio group and cameras a stable name; a lost camera is a fault the outputs report, not a
restart; a hung daemon is killed by the watchdog and restarted, its outputs dropping out meanwhile.
"""

from __future__ import annotations

import grp
import os
import signal
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from pymodbus.client import ModbusTcpClient

from conftest import SimChip, gpio_sim_chip, need_module, write_config
from ranged_test import wait_for

pytestmark = pytest.mark.skipif(not Path("/run/systemd/system").is_dir(),
                                reason="needs systemd as PID 1: run in the test VM (make test-vm)")

UNIT = "ranged.service"
CONFIG = Path("/etc/ranged/ranged.toml")
FAULT = 1  # the fault output's line on the simulated chip


def systemctl(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["systemctl", *args], capture_output=True, text=True, check=False)


def prop(name: str) -> str:
    return systemctl("show", "-p", name, "--value", UNIT).stdout.strip()


def journal() -> str:
    return subprocess.run(["journalctl", "-u", UNIT, "--no-pager", "-o", "short-monotonic"], capture_output=True,
                          text=True, check=False).stdout


def running_pid() -> int:
    return int(prop("MainPID")) if prop("SubState") == "running" else 0


@pytest.fixture(scope="module")
def chip() -> Iterator[SimChip]:
    with gpio_sim_chip() as c:
        subprocess.run(["udevadm", "settle", "--timeout=10"], check=False)
        yield c


@pytest.fixture(scope="module")
def service(chip: SimChip) -> Iterator[SimChip]:
    """The packaged config with a fault relay on the simulated chip, started through systemd."""
    need_module("vivid")
    packaged = CONFIG.read_text()
    write_config(CONFIG, packaged + f'\n[outputs.gpio]\nchip = "{chip.path}"\nfault_line = {FAULT}\n')
    systemctl("reset-failed", UNIT)
    try:
        # Type=notify: `systemctl start` returns once READY=1 has arrived, or fails.
        r = systemctl("start", UNIT)
        assert r.returncode == 0, r.stderr + journal()
        yield chip
    finally:
        systemctl("stop", UNIT)
        CONFIG.write_text(packaged)


def test_ready_comes_after_the_outputs_are_safe_and_modbus_listens(service: SimChip) -> None:
    assert prop("ActiveState") == "active" and prop("SubState") == "running"
    log = journal()
    started = log.index("Started ranged.service")
    assert log.index("Modbus TCP 0.0.0.0:502") < started, log
    assert log.index("GPIO outputs on") < started, log
    # The banner a technician reads: version, mode, source, calibration, response time, outputs.
    assert "ranged 0.1.0: mono, source v4l2:/dev/video0" in log and "worst-case response" in log, log
    assert "; outputs gpio, modbus" in log, log


def test_runs_unprivileged_and_still_serves_port_502(service: SimChip) -> None:
    pid = running_pid()
    status = Path(f"/proc/{pid}/status").read_text()
    uid = next(line.split()[1] for line in status.splitlines() if line.startswith("Uid:"))
    assert uid == subprocess.run(["id", "-u", "ranged"], capture_output=True, text=True).stdout.strip()
    assert "CapEff:\t0000000000000400" in status  # CAP_NET_BIND_SERVICE (bit 10) and nothing else
    client = ModbusTcpClient("127.0.0.1", port=502, timeout=3)
    assert client.connect()
    try:
        rr = client.read_input_registers(0, count=8)
        assert not rr.isError(), rr
    finally:
        client.close()


def test_status_line_has_fps_nearest_and_faults(service: SimChip) -> None:
    wait_for(lambda: "fps" in prop("StatusText"), 15, "STATUS= from the frame loop")
    text = prop("StatusText")
    assert "nearest" in text and "faults" in text, text


def test_udev_gives_gpio_chips_to_the_gpio_group_and_cameras_a_stable_name(chip: SimChip) -> None:
    st = os.stat(chip.path)
    assert st.st_gid == grp.getgrnam("gpio").gr_gid and st.st_mode & 0o777 == 0o660, oct(st.st_mode)
    links = sorted(Path("/dev").glob("ranged-camera-*"))
    assert links, "no /dev/ranged-camera-* link"
    assert all(os.path.realpath(p).startswith("/dev/video") for p in links), links


def test_fault_relay_is_energized_while_all_is_well(service: SimChip) -> None:
    wait_for(lambda: service.value(FAULT) == 1, 15, "the fault output energized")


def test_a_lost_camera_is_a_fault_not_a_restart(service: SimChip) -> None:
    pid, restarts = running_pid(), prop("NRestarts")
    watchdog_s = int(prop("WatchdogUSec").removesuffix("s"))  # the unit's WatchdogSec=5s shows as "5s"
    # vivid stays unplugged while a handle is open: hold one, as a cable pulled for longer than the watchdog.
    holder = os.open("/dev/video0", os.O_RDWR)
    try:
        subprocess.run(["v4l2-ctl", "-d", "/dev/video0", "-c", "disconnect=1"], check=True)
        wait_for(lambda: service.value(FAULT) == 0, 10, "the fault output dropping out")
        wait_for(lambda: "camera_lost" in prop("StatusText"), 10, "camera_lost in STATUS=")
        time.sleep(2 * watchdog_s)
        assert running_pid() == pid and prop("NRestarts") == restarts, journal()
    finally:
        os.close(holder)
    wait_for(lambda: "camera back" in journal(), 20, "the camera re-opened")
    wait_for(lambda: service.value(FAULT) == 1, 15, "the fault output energized again")
    assert running_pid() == pid


def test_the_watchdog_restarts_a_hung_daemon(service: SimChip) -> None:
    pid, restarts = running_pid(), int(prop("NRestarts"))
    wait_for(lambda: service.value(FAULT) == 1, 15, "the fault output energized")
    os.kill(pid, signal.SIGSTOP)
    # The watchdog (WatchdogSec) kills it; the kernel releases its lines, so the relay drops out.
    wait_for(lambda: service.value(FAULT) == 0, 30, "the fault output dropping out after the hang")
    wait_for(lambda: int(prop("NRestarts")) == restarts + 1 and running_pid() not in (0, pid), 60,
             "systemd to restart the daemon")
    assert "Watchdog timeout" in journal(), journal()
    wait_for(lambda: service.value(FAULT) == 1, 30, "the fault output energized after the restart")


def test_stop_is_clean_and_drops_the_outputs(service: SimChip) -> None:
    r = systemctl("stop", UNIT)
    assert r.returncode == 0, r.stderr
    assert prop("ActiveState") == "inactive" and prop("Result") == "success", journal()
    assert service.value(FAULT) == 0
    assert "stop requested: outputs de-energized" in journal()
