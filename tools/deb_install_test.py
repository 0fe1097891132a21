#!/usr/bin/env python3
"""make test-deb: install build/deb/ranged_*.deb into a clean bookworm root (debootstrap, cached in
/var/cache/ranged-platforms/bookworm-amd64-runtime) and check what the package promises: apt pulls
the runtime libraries, postinst makes the user and the gpio group and /var/lib/ranged, the unit is
enabled and passes systemd-analyze verify, the config is a conffile, the daemon runs. A copy of the
clean root is used each time, so the cached root stays clean."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

# The same cache, chroot, mounts and network setup as make test-platforms.
from platforms import CACHE, MIRROR, chroot, host_network, mount_api, umount_api

ROOT = Path(__file__).resolve().parents[1]
BASE = CACHE / "bookworm-amd64-runtime"


def main() -> int:
    debs = sorted((ROOT / "build" / "deb").glob("ranged_*_amd64.deb"))
    if not debs:
        print("test-deb: no build/deb/ranged_*.deb; run make deb first")
        return 1
    if not (BASE / ".ok").exists():
        shutil.rmtree(BASE, ignore_errors=True)
        BASE.parent.mkdir(parents=True, exist_ok=True)
        # systemd in the root: the unit's verify and enable need it, as on the device.
        subprocess.run(["debootstrap", "--variant=minbase", "--include=systemd,udev", "bookworm", str(BASE), MIRROR],
                       check=True, stdout=subprocess.DEVNULL)
        (BASE / ".ok").touch()
    root = CACHE / "bookworm-amd64-deb-test"
    shutil.rmtree(root, ignore_errors=True)
    subprocess.run(["cp", "-a", str(BASE), str(root)], check=True)
    host_network(root)
    shutil.copy2(debs[-1], root / "tmp" / debs[-1].name)
    mount_api(root)
    try:
        return run_checks(root, debs[-1].name)
    finally:
        umount_api(root)
        shutil.rmtree(root, ignore_errors=True)


def run_checks(root: Path, deb: str) -> int:
    checks = [
        ("apt installs the package and its runtime libraries",
         f"apt-get update -qq && apt-get install -y -qq --no-install-recommends /tmp/{deb}"),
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
        ("the man pages and shell completion are in the package",
         "dpkg -L ranged > /tmp/files && grep -q ^/usr/share/man/man1/rangecfg.1 /tmp/files && "
         "grep -q ^/usr/share/man/man8/ranged.8 /tmp/files && "
         "grep -qx /usr/share/bash-completion/completions/rangecfg /tmp/files && "
         "grep -qx /usr/share/zsh/vendor-completions/_rangecfg /tmp/files"),
        ("purge removes the package", "apt-get purge -y -qq ranged && ! test -e /usr/bin/ranged"),
    ]
    failed = 0
    for what, script in checks:
        r = chroot(root, script, subprocess.PIPE)
        ok = r.returncode == 0
        failed += not ok
        print(f"{'PASS' if ok else 'FAIL'}: {what}")
        if not ok:
            print(r.stdout[-2000:])
    print(f"test-deb: {len(checks) - failed} passed, {failed} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
