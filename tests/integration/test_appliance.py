"""The appliance files: make install DESTDIR=..., then systemd-analyze verify against the staged root."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from ranged_test import ROOT


def pkg_dir(package: str, variable: str, default: str) -> str:
    r = subprocess.run(["pkg-config", f"--variable={variable}", package], capture_output=True, text=True, check=False)
    return r.stdout.strip() or default


def test_staged_install_verifies(tmp_path: Path) -> None:
    if not shutil.which("systemd-analyze"):
        pytest.skip("systemd-analyze is not installed")
    stage = tmp_path / "stage"
    r = subprocess.run(["make", "-s", "-C", str(ROOT), "install", f"DESTDIR={stage}"], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    # The unit, sysusers, tmpfiles and udev folders are this release's, from systemd's and udev's .pc files.
    unitdir = pkg_dir("systemd", "systemdsystemunitdir", "/lib/systemd/system")
    # Without the .pc files (trixie's systemd-dev not installed) the same folders CMake falls back to.
    for f in ("usr/bin/ranged", f"{unitdir}/ranged.service",
              f"{pkg_dir('systemd', 'sysusersdir', '/usr/lib/sysusers.d')}/ranged.conf",
              f"{pkg_dir('systemd', 'tmpfilesdir', '/usr/lib/tmpfiles.d')}/ranged.conf",
              f"{pkg_dir('udev', 'udevdir', '/lib/udev')}/rules.d/60-ranged.rules", "etc/ranged/ranged.toml",
              "usr/share/ranged/config.schema.json", "usr/share/doc/ranged/modbus.md",
              "usr/share/man/man1/rangecfg.1", "usr/share/man/man8/ranged.8",
              "usr/share/bash-completion/completions/rangecfg", "usr/share/bash-completion/completions/ranged",
              "usr/share/zsh/vendor-completions/_rangecfg"):
        assert (stage / f.lstrip("/")).is_file(), f
    # The staged root holds only the package; give it the OS basics a real root has (the targets the unit
    # orders against, /bin/kill for ExecReload), so verify checks the unit and not the stage's bareness.
    os.symlink("usr/bin", stage / "bin")
    shutil.copy("/usr/bin/kill", stage / "usr/bin/kill")
    for t in Path(unitdir).glob("*.target"):
        shutil.copy(t, stage / unitdir.lstrip("/") / t.name, follow_symlinks=True)
    r = subprocess.run(["systemd-analyze", "verify", f"--root={stage}", f"{unitdir}/ranged.service"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and not r.stderr.strip(), r.stdout + r.stderr
    # The packaged config passes the daemon's own check inside the stage.
    r = subprocess.run([str(stage / "usr/bin/ranged"), "--check-config", "-c", str(stage / "etc/ranged/ranged.toml")],
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == 0, r.stdout


def test_the_unit_says_what_the_sensor_needs() -> None:
    unit = (ROOT / "systemd" / "ranged.service").read_text()
    for line in ("Type=notify", "WatchdogSec=", "Restart=on-failure", "User=ranged", "ProtectSystem=strict",
                 "ReadWritePaths=/var/lib/ranged", "NoNewPrivileges=yes", "PrivateTmp=yes", "ProtectHome=yes",
                 "SystemCallFilter=@system-service", "AmbientCapabilities=CAP_NET_BIND_SERVICE",
                 "SupplementaryGroups=video gpio dialout", "RestrictAddressFamilies=", "DeviceAllow=char-gpiochip"):
        assert line in unit, line
    sysusers = (ROOT / "systemd" / "ranged.sysusers").read_text()
    assert "g gpio" in sysusers and "u ranged" in sysusers


def test_the_unit_is_confined(tmp_path: Path) -> None:
    """systemd's own exposure score of the unit (0 = fully confined, 10 = not at all); it was 2.9."""
    if not shutil.which("systemd-analyze"):
        pytest.skip("systemd-analyze is not installed")
    unit = tmp_path / "ranged.service"
    unit.write_text((ROOT / "systemd" / "ranged.service").read_text())
    r = subprocess.run(["systemd-analyze", "security", "--offline=true", "--no-pager", str(unit)],
                       capture_output=True, text=True, timeout=60)
    m = re.search(r"Overall exposure level for ranged.service: ([0-9.]+)", r.stdout)
    assert m, r.stdout + r.stderr
    assert float(m.group(1)) <= 2.0, r.stdout
    for line in ("RestrictSUIDSGID=yes", "SystemCallFilter=~@privileged @resources", "MemoryMax=", "IPAddressAllow="):
        assert line in unit.read_text(), line


def test_sd_notify_ready_watchdog_and_status(recordings, tmp_path: Path) -> None:
    """The daemon under a notify socket, as systemd runs it: READY=1, WATCHDOG=1 pings, STATUS=, STOPPING=1."""
    import socket
    import time

    from conftest import mono_config
    from ranged_test import DEADLINE_S, RANGED

    rec = recordings("approach", frames=90)
    cfg = mono_config(tmp_path, rec["source"], rec["calibration"])
    sock_path = tmp_path / "notify.sock"
    s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    s.bind(str(sock_path))
    s.settimeout(0.2)
    env = dict(os.environ, NOTIFY_SOCKET=str(sock_path), WATCHDOG_USEC="400000")
    proc = subprocess.Popen([str(RANGED), "-c", str(cfg)], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    env["WATCHDOG_PID"] = str(proc.pid)
    msgs: list[str] = []
    # Read until the daemon exits at the end of the recording, however long a loaded machine takes to play
    # it: a reader that stopped early would leave the daemon blocked on a full socket.
    t_end = time.monotonic() + DEADLINE_S
    try:
        while time.monotonic() < t_end and proc.poll() is None:
            try:
                msgs.append(s.recv(4096).decode())
            except TimeoutError:
                pass
        while True:  # what it sent before it exited
            try:
                msgs.append(s.recv(4096).decode())
            except TimeoutError:
                break
        assert proc.poll() is not None, f"ranged still running after {DEADLINE_S} s of a 3 s recording"
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait(timeout=10)
        s.close()
    assert msgs and msgs[0] == "READY=1", msgs[:3]
    assert sum(m == "WATCHDOG=1" for m in msgs) >= 10  # every 100 ms (a quarter of 400 ms) for 3 s
    assert any(m.startswith("STATUS=") and "fps, nearest" in m for m in msgs)
    assert msgs[-1] == "STOPPING=1"
