#!/usr/bin/env python3
"""make deb ARCH=arm64: the daemon's package cross-built in make test-platforms' multiarch root
(bookworm-arm64 in the platforms cache: an amd64 bookworm with crossbuild-essential-arm64, the arm64
-dev packages and debhelper), with `dpkg-buildpackage -aarm64 -B`. debhelper's cmake build system passes
the cross compiler and pkg-config to CMake, and dh_shlibdeps reads the arm64 libraries' shlibs from the
root. The source is a `git archive` of HEAD, as for the platforms; the package is copied to
build/deb/ranged_VERSION_ARCH.deb, the build's log to build/deb/ranged-ARCH-build.log."""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import time
from pathlib import Path

from platforms import CACHE, CROSS, chroot, prepare, umount_api

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--arch", default="arm64", choices=sorted(CROSS))
    ap.add_argument("--suite", default="bookworm")
    args = ap.parse_args()
    out = ROOT / "build" / "deb"
    out.mkdir(parents=True, exist_ok=True)
    root = CACHE / f"{args.suite}-{args.arch}"
    log_path = out / f"ranged-{args.arch}-build.log"
    t0 = time.monotonic()
    with open(log_path, "w") as log:
        # The same root as make test-platforms' target (not at the same time: both mount into it).
        why = prepare(root, args.suite, args.arch, log)
        if why:
            print(f"deb-cross: {why}; log {log_path}")
            return 1
        try:
            src = root / "src" / "ranged-deb"
            shutil.rmtree(src, ignore_errors=True)
            for old in src.parent.glob("ranged_*"):  # the last build's package, .buildinfo and .changes
                old.unlink()
            src.mkdir(parents=True)
            archive = subprocess.run(["git", "-C", str(ROOT), "archive", "HEAD"], capture_output=True,
                                     check=True).stdout
            subprocess.run(["tar", "-x", "-C", str(src)], input=archive, check=True)
            # -B: the arch-dependent package only (rangecfg is Architecture: all, built by make deb on
            # any machine). -d: the build dependencies are the root's, installed for the target, which
            # dpkg-checkbuilddeps would want as the build machine's too. DEB_DESTDIR: the package goes
            # where dpkg-buildpackage puts the .buildinfo and .changes that list it (/src in the root).
            script = (f"cd /src/ranged-deb && DEB_DESTDIR=.. dpkg-buildpackage -a{args.arch} -B -d --no-sign")
            rc = chroot(root, script, log).returncode
        finally:
            umount_api(root)
    debs = sorted(src.parent.glob(f"ranged_*_{args.arch}.deb"))
    if rc != 0 or not debs:
        print(f"deb-cross: dpkg-buildpackage failed after {time.monotonic() - t0:.0f} s; log {log_path}")
        subprocess.run(["tail", "-25", str(log_path)], check=False)
        return 1
    for deb in debs:
        shutil.copy2(deb, out / deb.name)
        print(f"deb-cross: {out / deb.name} in {time.monotonic() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
