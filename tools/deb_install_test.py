#!/usr/bin/env python3
"""make test-deb: install build/deb/ranged_*_amd64.deb and rangecfg_*_all.deb into a clean bookworm root
(debootstrap, cached in the platforms cache as bookworm-amd64-runtime) and check what the packages
promise: apt pulls the daemon's runtime libraries and the host tool's Debian Python libraries, postinst
makes the user and the gpio group and /var/lib/ranged, the unit is enabled and passes systemd-analyze
verify, the config is a conffile, the daemon runs, rangecfg checks a config and renders a recording on
Debian's NumPy and OpenCV with its vendored pymodbus, tomlkit and reportlab. A copy of the clean root is
used each time, so the cached root stays clean.

--arch arm64 (make test-deb-arm64): build/deb/ranged_*_arm64.deb installed with apt into a copy-on-write
overlay of make test-platforms' bookworm-arm64 root (an amd64 system with the arm64 libraries through
multiarch), and its daemon run under qemu-user (binfmt_misc is not needed): --version, --check-config,
and 20 frames of a real recording counted by motion."""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

# The same cache, chroot, mounts and network setup as make test-platforms.
from platforms import CACHE, MIRROR, chroot, host_network, mount_api, umount_api

ROOT = Path(__file__).resolve().parents[1]
BASE = CACHE / "bookworm-amd64-runtime"
# Downloaded .debs kept between runs: each run's root is fresh, and the host tool's dependencies (OpenCV's
# Python binding and its libraries) are a few hundred MB.
APT_ARCHIVES = CACHE / "apt-archives-bookworm"
# The real recording the arm64 daemon counts (as tests/integration/test_record_file.py's hallway_config).
HALLWAY = ROOT.parent / "shared" / "data" / "video" / "hallway.mpg"
HALLWAY_CONFIG = """[camera]
source = "file:/tmp/hallway.mpg"
[motion]
enabled = true
[[line]]
name = "middle"
from_px = [0, 144]
to_px = [383, 144]
"""


def newest(pattern: str) -> Path | None:
    debs = sorted((ROOT / "build" / "deb").glob(pattern))
    return debs[-1] if debs else None


def run_checks(root: Path, checks: list[tuple[str, str]]) -> int:
    """Runs each check's script in the root, in order; returns how many failed."""
    failed = 0
    for what, script in checks:
        t0 = time.monotonic()
        r = chroot(root, script, subprocess.PIPE)
        ok = r.returncode == 0
        failed += not ok
        print(f"{'PASS' if ok else 'FAIL'}: {what} ({time.monotonic() - t0:.0f} s)", flush=True)
        if not ok:
            print(r.stdout[-2000:])
    return failed


def amd64_checks(ranged: str, rangecfg: str) -> list[tuple[str, str]]:
    return [
        ("apt installs the package and its runtime libraries",
         f"apt-get update -qq && apt-get install -y -qq --no-install-recommends /tmp/{ranged}"),
        ("the daemon runs", "ranged --version && ranged --print-fault-table > /dev/null"),
        ("postinst made the user ranged in video, gpio and dialout",
         "id ranged && id -nG ranged | tr ' ' '\\n' | grep -qx gpio && id -nG ranged | tr ' ' '\\n' | grep -qx video "
         "&& id -nG ranged | tr ' ' '\\n' | grep -qx dialout"),
        ("/var/lib/ranged belongs to ranged", "test \"$(stat -c %U /var/lib/ranged)\" = ranged"),
        ("the unit is enabled", "systemctl is-enabled ranged.service"),
        ("systemd-analyze verify passes", "systemd-analyze verify /usr/lib/systemd/system/ranged.service"),
        ("the packaged config is a conffile and passes --check-config",
         "grep -qx /etc/ranged/ranged.toml /var/lib/dpkg/info/ranged.conffiles && "
         "ranged --check-config -c /etc/ranged/ranged.toml"),
        ("the daemon's man page and completion are in ranged, the host tool's are not",
         "dpkg -L ranged > /tmp/files && grep -q ^/usr/share/man/man8/ranged.8 /tmp/files && "
         "grep -qx /usr/share/bash-completion/completions/ranged /tmp/files && "
         "! grep -q rangecfg /tmp/files"),
        ("ranged recommends rangecfg", "dpkg-query -W -f '${Recommends}' ranged | grep -qw rangecfg"),
        ("apt installs rangecfg and its Debian Python libraries",
         f"apt-get install -y -qq --no-install-recommends /tmp/{rangecfg} && "
         "dpkg -s python3-opencv python3-numpy python3-serial python3-rich > /dev/null"),
        ("rangecfg's man page and bash and zsh completion are in rangecfg",
         "dpkg -L rangecfg > /tmp/files && grep -q ^/usr/share/man/man1/rangecfg.1 /tmp/files && "
         "grep -qx /usr/bin/rangecfg /tmp/files && "
         "grep -qx /usr/share/bash-completion/completions/rangecfg /tmp/files && "
         "grep -qx /usr/share/zsh/vendor-completions/_rangecfg /tmp/files"),
        ("postinst byte-compiled the private folder", "find /usr/share/rangecfg -name '*.pyc' | grep -q ."),
        # Debian's NumPy and OpenCV from dist-packages, the vendored three from the private folder.
        ("rangecfg imports Debian's numpy and cv2 and the vendored pymodbus, tomlkit, reportlab",
         "python3 -c \"import sys; sys.path.insert(0, '/usr/share/rangecfg'); "
         "import numpy, cv2, serial, rich, pymodbus, tomlkit, reportlab; "
         "assert all(m.__file__.startswith('/usr/lib/python3/dist-packages/') for m in (numpy, cv2, serial)), 1; "
         "assert all(m.__file__.startswith('/usr/share/rangecfg/') for m in (pymodbus, tomlkit, reportlab)), 2; "
         "print(numpy.__version__, cv2.__version__, pymodbus.__version__, tomlkit.__version__, reportlab.Version)\""),
        ("rangecfg --version and config check of the packaged config",
         "rangecfg --version && rangecfg config check /etc/ranged/ranged.toml"),
        ("rangecfg synth demo renders a recording",
         "rangecfg synth demo --frames 10 -o /tmp/synth && test -s /tmp/synth/truth.jsonl && "
         "test -s /tmp/synth/calib.yaml && ls /tmp/synth"),
        ("the daemon plays the rendered recording",
         "ls /tmp/synth/*.mkv /tmp/synth/*.avi 2>/dev/null | head -1 > /tmp/video && test -s /tmp/video && "
         "printf '[camera]\\nsource = \"file:%s\"\\n[motion]\\nenabled = true\\n' \"$(cat /tmp/video)\" "
         "> /tmp/s.toml && "
         "ranged -c /tmp/s.toml --frames 5 --fast --jsonl - | grep -c '\"frame\"' | grep -qx 5"),
        ("rangecfg pattern writes a PDF (reportlab)",
         "rangecfg pattern --board chess:9x6 --square-m 0.025 --paper a4 -o /tmp/board.pdf && "
         "head -c 5 /tmp/board.pdf | grep -q %PDF"),
        ("purge removes both packages", "apt-get purge -y -qq rangecfg ranged && ! test -e /usr/bin/ranged && "
         "! test -e /usr/bin/rangecfg && ! test -e /usr/share/rangecfg"),
    ]


def clean_root() -> None:
    """The clean bookworm root, made once."""
    if not (BASE / ".ok").exists():
        shutil.rmtree(BASE, ignore_errors=True)
        BASE.parent.mkdir(parents=True, exist_ok=True)
        # systemd in the root: the unit's verify and enable need it, as on the device.
        subprocess.run(["debootstrap", "--variant=minbase", "--include=systemd,udev", "bookworm", str(BASE), MIRROR],
                       check=True, stdout=subprocess.DEVNULL)
        (BASE / ".ok").touch()


def test_amd64() -> int:
    ranged, rangecfg = newest("ranged_*_amd64.deb"), newest("rangecfg_*_all.deb")
    if not ranged or not rangecfg:
        print("test-deb: no build/deb/ranged_*_amd64.deb or rangecfg_*_all.deb; run make deb first")
        return 1
    clean_root()
    root = CACHE / "bookworm-amd64-deb-test"
    shutil.rmtree(root, ignore_errors=True)
    subprocess.run(["cp", "-a", str(BASE), str(root)], check=True)
    host_network(root)
    for deb in (ranged, rangecfg):
        shutil.copy2(deb, root / "tmp" / deb.name)
    archives = root / "var" / "cache" / "apt" / "archives"
    APT_ARCHIVES.mkdir(parents=True, exist_ok=True)
    subprocess.run(["mount", "--bind", str(APT_ARCHIVES), str(archives)], check=True)
    mount_api(root)
    try:
        failed = run_checks(root, amd64_checks(ranged.name, rangecfg.name))
    finally:
        umount_api(root)
        # Unmounted before the copy is removed: the kept archives are not the copy's to delete.
        subprocess.run(["umount", str(archives)], check=True)
        shutil.rmtree(root, ignore_errors=True)
    n = len(amd64_checks("", ""))
    print(f"test-deb: {n - failed} passed, {failed} failed")
    return 1 if failed else 0


def arm64_checks(deb: str) -> list[tuple[str, str]]:
    # Inside the root, qemu's -L / finds the arm64 loader and libraries where multiarch put them.
    qemu = "qemu-aarch64-static -L /"
    return [
        ("apt installs the arm64 package beside the amd64 tools, on the root's arm64 libraries",
         f"apt-get update -qq && apt-get install -y -qq --no-install-recommends /tmp/{deb} && "
         "test \"$(dpkg-query -W -f '${Architecture}' ranged)\" = arm64"),
        ("the daemon is an arm64 executable", "aarch64-linux-gnu-readelf -h /usr/bin/ranged | grep -q AArch64"),
        ("its Depends came from the arm64 libraries' shlibs",
         "dpkg-query -W -f '${Depends}' ranged | grep -q libopencv && "
         "dpkg-query -W -f '${Recommends}' ranged | grep -qw rangecfg"),
        ("the unit, sysusers, tmpfiles and udev files and the conffile are in the package",
         "dpkg -L ranged > /tmp/files && grep -q /systemd/system/ranged.service /tmp/files && "
         "grep -q /sysusers.d/ranged.conf /tmp/files && grep -q /tmpfiles.d/ranged.conf /tmp/files && "
         "grep -q /rules.d/60-ranged.rules /tmp/files && "
         "grep -qx /etc/ranged/ranged.toml /var/lib/dpkg/info/ranged.conffiles"),
        ("ranged --version under qemu-user", f"{qemu} /usr/bin/ranged --version"),
        ("ranged --check-config of the packaged config under qemu-user",
         f"{qemu} /usr/bin/ranged --check-config -c /etc/ranged/ranged.toml"),
        ("20 frames of hallway.mpg counted by motion under qemu-user",
         f"{qemu} /usr/bin/ranged -c /tmp/hallway.toml --frames 20 --fast --jsonl - > /tmp/out.jsonl && "
         "cat /tmp/out.jsonl"),
        ("purge removes the package", "apt-get purge -y -qq ranged && ! test -e /usr/bin/ranged"),
    ]


def test_arm64() -> int:
    deb = newest("ranged_*_arm64.deb")
    if not deb:
        print("test-deb-arm64: no build/deb/ranged_*_arm64.deb; run make deb ARCH=arm64 first")
        return 1
    lower = CACHE / "bookworm-arm64"
    if not (lower / ".ranged-deps").exists():
        print(f"test-deb-arm64: no {lower}; make deb ARCH=arm64 makes it")
        return 1
    # A copy-on-write overlay: the multiarch root is a few GB, and the cached root must stay as the
    # platforms and the cross build left it.
    work = CACHE / "bookworm-arm64-deb-test"
    shutil.rmtree(work, ignore_errors=True)
    upper, wdir, root = work / "upper", work / "work", work / "root"
    for d in (upper, wdir, root):
        d.mkdir(parents=True)
    subprocess.run(["mount", "-t", "overlay", "overlay", "-o", f"lowerdir={lower},upperdir={upper},workdir={wdir}",
                    str(root)], check=True)
    try:
        host_network(root)
        shutil.copy2(deb, root / "tmp" / deb.name)
        shutil.copy2(HALLWAY, root / "tmp" / "hallway.mpg")
        (root / "tmp" / "hallway.toml").write_text(HALLWAY_CONFIG)
        mount_api(root)
        try:
            checks = arm64_checks(deb.name)
            failed = run_checks(root, checks)
            out = root / "tmp" / "out.jsonl"
            records = out.read_text().splitlines() if out.exists() else []
        finally:
            umount_api(root)
    finally:
        subprocess.run(["umount", str(root)], check=False)
        shutil.rmtree(work, ignore_errors=True)
    # The records are checked here (the root has no Python): 20 whole JSON lines, frames 0 to 19.
    frames = [json.loads(line).get("frame") for line in records if line.startswith("{")]
    ok = frames == list(range(20))
    failed += not ok
    print(f"{'PASS' if ok else 'FAIL'}: the arm64 daemon's records are frames 0 to 19 ({len(frames)} records)")
    print(f"test-deb-arm64: {len(checks) + 1 - failed} passed, {failed} failed")
    return 1 if failed else 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--arch", default="amd64", choices=["amd64", "arm64"])
    return test_arm64() if ap.parse_args().arch == "arm64" else test_amd64()


if __name__ == "__main__":
    sys.exit(main())
