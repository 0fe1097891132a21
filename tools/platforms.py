#!/usr/bin/env python3
"""make test-platforms: build the daemon and run its unit tests against each target's own libraries.

Targets are Debian roots made with debootstrap and kept between runs in the cache folder (default
/var/cache/ranged-platforms, outside any clone, so fresh clones on one machine share them):

    bookworm-amd64   this machine itself (make test covers it; listed here for the summary)
    trixie-amd64     a trixie root: OpenCV 4.10, libgpiod 2.2 (the v2 backend), libcamera 0.4
    bookworm-arm64   an amd64 bookworm root with the arm64 -dev packages (multiarch) and Debian's cross
                     compiler: the build uses firmware/cmake/aarch64-linux-gnu.cmake, and ctest runs the
                     arm64 unit tests under qemu-user
    trixie-arm64     as above, against trixie

The source goes into each root as a `git archive` of HEAD; the build runs in a chroot. The last line is
`PLATFORMS: <n> passed, <m> failed`, after one line per target (PASS, FAIL or SKIP with the reason).
RANGED_PLATFORMS_ARM64=0 skips the arm64 targets (they download about 1 GB each when cold); a native
target (trixie-amd64) also runs `make integration` in its root unless RANGED_PLATFORMS_INTEGRATION=0.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BUILD_DEPS = ["build-essential", "cmake", "ninja-build", "pkg-config", "libopencv-dev", "libavformat-dev",
              "libavcodec-dev", "libswscale-dev", "libmodbus-dev", "libgpiod-dev", "libcamera-dev", "libsystemd-dev",
              "libtomlplusplus-dev", "nlohmann-json3-dev", "libgtest-dev", "git", "ca-certificates",
              "libmosquitto-dev", "libcpp-httplib-dev", "libssl-dev"]
MIRROR = "http://deb.debian.org/debian"
# Where the roots (and the VM's kernel, modules and root) are kept, outside any clone.
CACHE = Path(os.environ.get("RANGED_PLATFORMS_CACHE", "/var/cache/ranged-platforms"))
# Cross targets: the build tools of the build machine, the libraries of the target (NAME:ARCH).
CROSS = {"arm64": "aarch64-linux-gnu"}
# debhelper: make deb ARCH=arm64 (tools/deb_cross.py) cross-builds the package in the same root.
CROSS_TOOLS = ["cmake", "ninja-build", "pkg-config", "git", "ca-certificates", "nlohmann-json3-dev",
               "qemu-user-static", "debhelper"]
CROSS_LIBS = ["libopencv-dev", "libavformat-dev", "libavcodec-dev", "libswscale-dev", "libmodbus-dev",
              "libgpiod-dev", "libcamera-dev", "libsystemd-dev", "libtomlplusplus-dev", "libgtest-dev",
              "libmosquitto-dev", "libcpp-httplib-dev", "libssl-dev"]


# The kernel file systems a booted system has (systemd-tmpfiles needs /proc, apt a pty).
API_MOUNTS = (("proc", "proc"), ("sysfs", "sys"), ("devtmpfs", "dev"), ("devpts", "dev/pts"))


def chroot(root: Path, script: str, stdout) -> subprocess.CompletedProcess:
    """Runs a shell script in the root; its output (stderr too) goes to `stdout` (a file, or PIPE)."""
    env = {"PATH": "/usr/sbin:/usr/bin:/sbin:/bin", "HOME": "/root", "DEBIAN_FRONTEND": "noninteractive",
           "LC_ALL": "C.UTF-8"}
    return subprocess.run(["chroot", str(root), "/bin/sh", "-ec", script], env=env, stdout=stdout,
                          stderr=subprocess.STDOUT, text=True, check=False)


def mount_api(root: Path) -> None:
    for fs, target in API_MOUNTS:
        t = root / target
        t.mkdir(exist_ok=True)
        if not os.path.ismount(t):
            subprocess.run(["mount", "-t", fs, fs, str(t)], check=False)


def umount_api(root: Path) -> None:
    for _, target in reversed(API_MOUNTS):
        subprocess.run(["umount", "-l", str(root / target)], check=False, stderr=subprocess.DEVNULL)


# Where the host's certificate authorities go in a root: update-ca-certificates adds every .crt under
# /usr/local/share/ca-certificates to the bundle it regenerates, so they survive the root's own
# ca-certificates package (its postinst rewrites /etc/ssl/certs/ca-certificates.crt from its own list).
HOST_CA_DIR = Path("usr/local/share/ca-certificates/ranged-host")


def host_certificates(bundle: Path) -> list[str]:
    """The PEM blocks of a CA bundle, one certificate each."""
    certs: list[str] = []
    block: list[str] | None = None
    for line in bundle.read_text().splitlines():
        if line.startswith("-----BEGIN CERTIFICATE-----"):
            block = [line]
        elif block is not None:
            block.append(line)
            if line.startswith("-----END CERTIFICATE-----"):
                certs.append("\n".join(block) + "\n")
                block = None
    return certs


def host_network(root: Path) -> None:
    """This machine's way out, into the root: its resolver, its certificate authorities (a TLS-inspecting
    proxy's CA is among them where there is one) and its pip settings.

    The host's bundle is copied as is (for a root without ca-certificates yet) and also split into one
    file per certificate under the root's /usr/local/share/ca-certificates, where update-ca-certificates
    keeps them: installing or upgrading the root's ca-certificates regenerates the bundle from its own
    list, which lacks a machine's local CA. Where the root already has the package (a cached root) the
    bundle is regenerated here, so it holds them."""
    shutil.copy2("/etc/resolv.conf", root / "etc" / "resolv.conf")
    bundle = Path("/etc/ssl/certs/ca-certificates.crt")
    if bundle.exists():
        if (root / "etc" / "ssl" / "certs").is_dir():
            shutil.copy2(bundle, root / "etc" / "ssl" / "certs" / "ca-certificates.crt")
        local = root / HOST_CA_DIR
        shutil.rmtree(local, ignore_errors=True)
        local.mkdir(parents=True)
        for i, pem in enumerate(host_certificates(bundle)):
            (local / f"host-{i:03d}.crt").write_text(pem)
        if (root / "usr" / "sbin" / "update-ca-certificates").exists():
            r = chroot(root, "update-ca-certificates --fresh > /dev/null", subprocess.PIPE)
            if r.returncode != 0:
                raise SystemExit(f"update-ca-certificates failed in {root}:\n{r.stdout[-2000:]}")
    if Path("/etc/pip.conf").exists():
        shutil.copy2("/etc/pip.conf", root / "etc" / "pip.conf")


def packages(arch: str) -> list[str]:
    """What a target's root needs: the native build dependencies, or the cross compiler, the build tools
    and the target's -dev packages."""
    if arch == "amd64":
        return BUILD_DEPS
    return [f"crossbuild-essential-{arch}", *CROSS_TOOLS, *(f"{p}:{arch}" for p in CROSS_LIBS)]


def prepare(root: Path, suite: str, arch: str, log) -> str | None:
    """Makes (once) and updates the root; returns a reason to skip, or None. Every root is amd64: a cross
    target's root adds the target architecture to dpkg."""
    stamp = root / ".ranged-deps"
    if not stamp.exists():
        if root.exists():
            shutil.rmtree(root)
        root.parent.mkdir(parents=True, exist_ok=True)
        r = subprocess.run(["debootstrap", "--variant=minbase", "--arch=amd64", suite, str(root), MIRROR],
                           stdout=log, stderr=subprocess.STDOUT, check=False)
        if r.returncode != 0:
            return f"debootstrap {suite} failed (see the log)"
    mount_api(root)
    host_network(root)
    # trixie keeps systemd's and udev's pkg-config files (the unit, sysusers and tmpfiles folders) in systemd-dev;
    # bookworm's systemd package has them.
    want = packages(arch) + (["systemd-dev"] if suite != "bookworm" else [])
    if not stamp.exists() or stamp.read_text() != " ".join(want):
        add_arch = f"dpkg --add-architecture {arch} && " if arch != "amd64" else ""
        install = "apt-get install -y -qq --no-install-recommends " + " ".join(want)
        rc = chroot(root, add_arch + "apt-get update -qq && " + install + " && apt-get clean", log).returncode
        if rc != 0:
            return "installing the build dependencies failed (see the log)"
        stamp.write_text(" ".join(want))
    return None


def build_and_test(root: Path, arch: str, log) -> bool:
    src = root / "src" / "ranged"
    shutil.rmtree(src, ignore_errors=True)
    src.mkdir(parents=True)
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", "HEAD"], capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(src)], input=archive, check=True)
    cross = f" -DCMAKE_TOOLCHAIN_FILE=/src/ranged/firmware/cmake/{CROSS[arch]}.cmake" if arch in CROSS else ""
    readelf = f"{CROSS[arch]}-readelf" if arch in CROSS else "readelf"
    script = (f"cd /src/ranged && cmake -S firmware -B build -G Ninja -DRANGED_WERROR=ON -DRANGED_BENCH=ON{cross} && "
              f"cmake --build build && {readelf} -h build/ranged | grep Machine: && "
              "cd build && ctest --output-on-failure")
    # The real recordings and images (../shared/data) are bound in read-only where this clone has them: the
    # unit tests read Middlebury's pairs, the integration tests the recordings.
    shared = ROOT.parent / "shared"
    target = root / "src" / "shared"
    if shared.is_dir():
        target.mkdir(exist_ok=True)
        subprocess.run(["mount", "--bind", "-o", "ro", str(shared.resolve()), str(target)], check=False)
    try:
        if chroot(root, script, log).returncode != 0:
            return False
        if arch in CROSS or os.environ.get("RANGED_PLATFORMS_INTEGRATION") == "0":
            return True
        # A native target also runs the host tool's and the daemon's integration tests, as make test does
        # here: the Makefile installs what the release lacks (apt) and makes the venv with the release's Python.
        return chroot(root, "cd /src/ranged && make integration", log).returncode == 0
    finally:
        subprocess.run(["umount", "-l", str(target)], check=False, stderr=subprocess.DEVNULL)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cache", default=str(CACHE))
    ap.add_argument("targets", nargs="*", default=["bookworm-amd64", "trixie-amd64", "bookworm-arm64", "trixie-arm64"])
    args = ap.parse_args()
    cache = Path(args.cache)
    cache.mkdir(parents=True, exist_ok=True)
    results: list[tuple[str, str, str]] = []
    for target in args.targets:
        suite, arch = target.split("-")
        t0 = time.monotonic()
        if target == "bookworm-amd64":
            results.append((target, "SKIP", "this machine: make test builds and tests it"))
            continue
        if arch != "amd64" and os.environ.get("RANGED_PLATFORMS_ARM64") == "0":
            results.append((target, "SKIP", "RANGED_PLATFORMS_ARM64=0"))
            continue
        if arch != "amd64" and arch not in CROSS:
            results.append((target, "SKIP", f"no cross toolchain file for {arch}"))
            continue
        if os.geteuid() != 0 or not shutil.which("debootstrap"):
            results.append((target, "SKIP", "needs root and debootstrap"))
            continue
        root = cache / target
        log_path = cache / f"{target}.log"
        with open(log_path, "w") as log:
            why = prepare(root, suite, arch, log)
            if why:
                results.append((target, "SKIP", why))
                continue
            try:
                ok = build_and_test(root, arch, log)
            finally:
                umount_api(root)
        results.append((target, "PASS" if ok else "FAIL", f"{time.monotonic() - t0:.0f} s; log {log_path}"))
    for target, verdict, why in results:
        print(f"{verdict}: {target}: {why}" if verdict != "SKIP" else f"SKIP: {target}: {why}")
    passed = sum(v == "PASS" for _, v, _ in results)
    failed = sum(v == "FAIL" for _, v, _ in results)
    print(f"PLATFORMS: {passed} passed, {failed} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
