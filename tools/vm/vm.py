#!/usr/bin/env python3
"""A throw-away virtual machine for the tests that need kernel drivers this machine lacks.

The VM boots Debian's own kernel (the linux-image package of this release, downloaded with apt) under
qemu (software emulation; RANGED_VM_ACCEL=kvm for KVM). Its initramfs holds busybox and the modules
the tests need; its root file system is this machine's / over 9p, read-only, with fresh /dev, /proc, /sys
and /tmp, so the tests run the very binaries and venv that were built here. One writable 9p share
carries the command's output back.

    tools/vm/vm.py run -- .venv/bin/pytest -q tests/vm      # exit status is the command's

Kernel drivers: vivid (the kernel's virtual camera, loaded with two capture devices) from the package;
gpio-sim (simulated GPIO chips, set up through configfs) and vimc (the virtual media-controller camera
libcamera drives), which Debian's kernel config leaves out: they are built here as out-of-tree modules
from the release's linux-source against its linux-headers.
Nothing here touches the host's kernel.
"""

from __future__ import annotations

import argparse
import os
import re
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
# Modules the initramfs loads, with their dependencies worked out from the modules' own depends= tags.
BOOT_MODULES = ["virtio_pci", "9pnet_virtio", "9p", "vivid", "configfs",
                # what the out-of-tree vimc needs
                "videobuf2_vmalloc", "videobuf2_dma_contig", "v4l2_tpg"]
# vivid: two devices, each a single video-capture node (/dev/video0, /dev/video1), webcam input first.
MODULE_PARAMS = {"vivid": "n_devs=2 node_types=0x1,0x1 input_types=0x00,0x00",
                 "v4l2loopback": "devices=1 video_nr=10 card_label=ranged-feed"}
# libcamera-ipa holds the IPA module libcamera's vimc pipeline handler needs.
HOST_PACKAGES = ["qemu-system-x86", "busybox-static", "cpio", "v4l-utils", "xz-utils", "make", "libcamera-ipa",
                 "udev"]


def sh(cmd: list[str], **kw) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, check=True, **kw)


def kernel_package() -> str:
    out = subprocess.run(["apt-cache", "depends", "linux-image-amd64"], capture_output=True, text=True,
                         check=True).stdout
    m = re.search(r"Depends: (linux-image-\S+-amd64)", out)
    if not m:
        raise SystemExit("vm: cannot tell which kernel linux-image-amd64 depends on")
    return m.group(1)


def fetch_kernel(cache: Path) -> tuple[Path, Path, str]:
    """Downloads and unpacks the release's kernel once; returns (vmlinuz, modules dir, version)."""
    pkg = kernel_package()
    unpacked = cache / pkg
    if not (unpacked / ".ok").exists():
        cache.mkdir(parents=True, exist_ok=True)
        shutil.rmtree(unpacked, ignore_errors=True)
        for old in cache.glob(f"{pkg}_*.deb"):
            old.unlink()
        print(f"vm: downloading {pkg}", flush=True)
        sh(["apt-get", "download", "-q", pkg], cwd=cache, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        deb = next(cache.glob(f"{pkg}_*.deb"))
        sh(["dpkg-deb", "-x", str(deb), str(unpacked)])
        deb.unlink()
        (unpacked / ".ok").touch()
    version = pkg.removeprefix("linux-image-")
    return next((unpacked / "boot").glob("vmlinuz-*")), unpacked / "lib" / "modules" / version, version


def module_order(moddir: Path, wanted: list[str]) -> list[Path]:
    mods = {p.stem.replace("-", "_"): p for p in moddir.rglob("*.ko")}
    order: list[str] = []

    def visit(name: str) -> None:
        if name in order:
            return
        if name not in mods:
            raise SystemExit(f"vm: module {name} is not in {moddir}")
        m = re.search(rb"depends=([^\x00]*)\x00", mods[name].read_bytes())
        for dep in (m.group(1).decode().split(",") if m else []):
            if dep:
                visit(dep.replace("-", "_"))
        order.append(name)

    for w in wanted:
        visit(w)
    return [mods[n] for n in order]


INIT = r"""#!/bin/busybox sh
/bin/busybox --install -s /bin
export PATH=/bin
mount -t proc proc /proc
mount -t sysfs sys /sys
mount -t devtmpfs dev /dev
for m in $(cat /modules.list); do
  name=$(basename $m .ko | tr - _)
  params=$(grep "^$name " /modules.params | cut -d' ' -f2-)
  insmod /lib/modules/$m $params || echo "vm: insmod $m failed"
done
mkdir -p /host
# cache=loose: the share is read-only, so the guest may cache it (libraries load once, not per start).
P9=trans=virtio,version=9p2000.L,msize=524288
mount -t 9p -o $P9,ro,cache=loose hostroot /host || { echo "vm: no host root"; poweroff -f; }
mount -t proc proc /host/proc
mount -t sysfs sys /host/sys
mount -t configfs none /host/sys/kernel/config
mount -t devtmpfs dev /host/dev
mkdir -p /host/dev/pts /host/dev/shm
mount -t devpts devpts /host/dev/pts
mount -t tmpfs tmp /host/dev/shm
# /tmp stays the host's (read-only): the project may live there, as a CI clone does. Scratch space
# is a tmpfs at /run, and the command gets TMPDIR=/run/tmp.
mount -t tmpfs run /host/run
OUT=$(cat /out.path)
mount -t 9p -o $P9 out /host$OUT || { echo "vm: no out share"; poweroff -f; }
ip link set lo up
echo "vm: up $(cut -d' ' -f1 /proc/uptime) s after boot"
chroot /host /usr/bin/env -i HOME=/root PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin \
  /bin/sh $OUT/cmd.sh > /host$OUT/output.log 2>&1
echo $? > /host$OUT/rc
sync
poweroff -f
"""


# Out-of-tree modules, built from the release's linux-source against its linux-headers: drivers that
# Debian's kernel config leaves out. Each: source files (under linux-source-X.Y/), Kbuild, and edits.
OOT_MODULES: dict[str, dict] = {
    # gpio-sim, with the irq_sim helper it selects (CONFIG_IRQ_SIM, also off) linked into the module.
    "gpio-sim": {
        "files": {"drivers/gpio/gpio-sim.c": "gpio-sim-core.c", "drivers/gpio/gpiolib.h": "gpiolib.h",
                  "kernel/irq/irq_sim.c": "irq_sim.c"},
        "kbuild": "obj-m := gpio-sim.o\ngpio-sim-y := gpio-sim-core.o irq_sim.o\n",
        # irq_to_desc() is not exported to modules; generic_handle_irq() runs the same flow handler.
        "edits": {"irq_sim.c": ("handle_simple_irq(irq_to_desc(irqnum));", "generic_handle_irq(irqnum);")},
    },
    # vimc, the virtual media-controller camera libcamera has a pipeline handler for.
    "vimc": {
        "files": {f"drivers/media/test-drivers/vimc/{n}": n for n in (
            "vimc-core.c", "vimc-common.c", "vimc-common.h", "vimc-streamer.c", "vimc-streamer.h", "vimc-capture.c",
            "vimc-debayer.c", "vimc-scaler.c", "vimc-sensor.c", "vimc-lens.c")},
        "kbuild": "obj-m := vimc.o\nvimc-y := vimc-core.o vimc-common.o vimc-streamer.o vimc-capture.o "
                  "vimc-debayer.o vimc-scaler.o vimc-sensor.o vimc-lens.o\n",
        "edits": {},
    },
}
# v4l2loopback comes from Debian's v4l2loopback-dkms sources (built here, not by dkms): a V4L2 device
# the tests write a recording into, so the daemon reads frames with ground truth through the kernel.


def kbuild(src: Path, name: str, version: str) -> None:
    """Builds the out-of-tree module in `src` against the kernel's linux-headers."""
    print(f"vm: building {name}.ko for {version}", flush=True)
    sh(["make", "-s", "-C", f"/usr/src/linux-headers-{version}", f"M={src}", "modules"],
       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def build_oot_modules(work: Path, cache: Path, version: str) -> list[Path]:
    kos = [work / "oot" / name / f"{name}.ko" for name in OOT_MODULES]
    if all(k.exists() for k in kos):
        return kos
    subprocess.run([str(ROOT / "tools" / "install-deps"), f"linux-headers-{version}"], check=True)
    series = re.match(r"(\d+\.\d+)", version).group(1)
    src_pkg = f"linux-source-{series}"
    if not list(cache.glob(f"{src_pkg}_*.deb")):
        print(f"vm: downloading {src_pkg} (for {', '.join(OOT_MODULES)})", flush=True)
        sh(["apt-get", "download", "-q", src_pkg], cwd=cache, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deb = next(cache.glob(f"{src_pkg}_*.deb"))
    src = work / "oot" / "src"
    shutil.rmtree(work / "oot", ignore_errors=True)
    src.mkdir(parents=True)
    members = [f"{src_pkg}/{f}" for m in OOT_MODULES.values() for f in m["files"]]
    sh(["sh", "-c", f"dpkg-deb --fsys-tarfile {shlex.quote(str(deb))} | tar -xO ./usr/src/{src_pkg}.tar.xz | "
        f"xz -dc -T2 | tar -x -C {shlex.quote(str(src))} {' '.join(members)}"])
    for name, m in OOT_MODULES.items():
        d = work / "oot" / name
        d.mkdir()
        for rel, dest in m["files"].items():
            shutil.copy2(src / src_pkg / rel, d / dest)
        for f, (old, new) in m["edits"].items():
            text = (d / f).read_text()
            if old not in text:
                raise SystemExit(f"vm: {name}: {f} has changed; the edit for it no longer applies")
            (d / f).write_text(text.replace(old, new))
        (d / "Kbuild").write_text(m["kbuild"])
        kbuild(d, name, version)
    return kos


def build_v4l2loopback(work: Path, cache: Path, version: str) -> Path:
    ko = work / "oot" / "v4l2loopback" / "v4l2loopback.ko"
    if ko.exists():
        return ko
    for old in cache.glob("v4l2loopback-dkms_*.deb"):
        old.unlink()
    sh(["apt-get", "download", "-q", "v4l2loopback-dkms"], cwd=cache, stdout=subprocess.DEVNULL,
       stderr=subprocess.DEVNULL)
    deb = next(cache.glob("v4l2loopback-dkms_*.deb"))
    unpacked = work / "oot" / "v4l2loopback-deb"
    shutil.rmtree(unpacked, ignore_errors=True)
    sh(["dpkg-deb", "-x", str(deb), str(unpacked)])
    src = next((unpacked / "usr" / "src").glob("v4l2loopback-*"))
    d = ko.parent
    shutil.rmtree(d, ignore_errors=True)
    shutil.copytree(src, d)
    kbuild(d, "v4l2loopback", version)
    return ko


# Run inside the VM's root before the command. udev, as on the device: it makes the /dev/v4l/by-path
# links, and libcamera enumerates cameras through it. SYSTEMD_IGNORE_CHROOT: the root is a chroot into
# the 9p share, and udevadm would otherwise ignore every request.
CMD_PRELUDE = """mkdir -p /run/tmp
export TMPDIR=/run/tmp
if [ -x /lib/systemd/systemd-udevd ]; then
  export SYSTEMD_IGNORE_CHROOT=1
  /lib/systemd/systemd-udevd > /dev/null 2>&1 &
  udevadm settle --timeout=10 > /dev/null 2>&1 || sleep 2
  udevadm trigger --action=add
  udevadm settle --timeout=30
  unset SYSTEMD_IGNORE_CHROOT
fi
"""


def build_initramfs(work: Path, vmlinuz_moddir: Path, out_dir: Path, extra: list[Path]) -> Path:
    tree = work / "initramfs"
    shutil.rmtree(tree, ignore_errors=True)
    for d in ("bin", "proc", "sys", "dev", "lib/modules", "tmp"):
        (tree / d).mkdir(parents=True, exist_ok=True)
    busybox = Path("/bin/busybox")
    shutil.copy2(busybox, tree / "bin" / "busybox")
    listed = []
    for ko in module_order(vmlinuz_moddir, BOOT_MODULES):
        shutil.copy2(ko, tree / "lib" / "modules" / ko.name)
        listed.append(ko.name)
    for ko in extra:
        shutil.copy2(ko, tree / "lib" / "modules" / ko.name)
        listed.append(ko.name)
    (tree / "modules.list").write_text("\n".join(listed) + "\n")
    (tree / "modules.params").write_text("".join(f"{k} {v}\n" for k, v in MODULE_PARAMS.items()))
    (tree / "out.path").write_text(str(out_dir))
    init = tree / "init"
    init.write_text(INIT)
    init.chmod(0o755)
    image = work / "initramfs.cpio.gz"
    files = subprocess.run(["find", "."], cwd=tree, capture_output=True, text=True, check=True).stdout
    cpio = subprocess.run(["cpio", "-o", "-H", "newc", "--quiet"], cwd=tree, input=files.encode(),
                          capture_output=True, check=True).stdout
    image.write_bytes(subprocess.run(["gzip", "-1"], input=cpio, capture_output=True, check=True).stdout)
    return image


def kvm_usable() -> bool:
    try:
        fd = os.open("/dev/kvm", os.O_RDWR)
    except OSError:
        return False
    os.close(fd)
    return True


def run(command: list[str], timeout_s: float) -> int:
    subprocess.run([str(ROOT / "tools" / "install-deps"), *HOST_PACKAGES], check=True)
    work = ROOT / "build" / "vm"
    vmlinuz, moddir, version = fetch_kernel(work / "cache")
    out = work / "out"
    shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True)
    (out / "cmd.sh").write_text(CMD_PRELUDE + f"cd {shlex.quote(str(ROOT))} && exec {shlex.join(command)}\n")
    extra = [*build_oot_modules(work, work / "cache", version), build_v4l2loopback(work, work / "cache", version)]
    initrd = build_initramfs(work, moddir, out, extra)
    # KVM only when asked: on this project's machines /dev/kvm exists but a nested guest hangs before its
    # first console line, while software emulation boots in seconds (the tests are light).
    use_kvm = os.environ.get("RANGED_VM_ACCEL") == "kvm" and kvm_usable()
    accel = ["-enable-kvm", "-cpu", "host"] if use_kvm else ["-accel", "tcg", "-cpu", "max"]
    qemu = ["qemu-system-x86_64", *accel, "-m", "2048", "-smp", "2", "-nographic", "-no-reboot",
            "-kernel", str(vmlinuz), "-initrd", str(initrd),
            "-append", "console=ttyS0 panic=-1 quiet loglevel=4",
            "-virtfs", "local,path=/,mount_tag=hostroot,security_model=none,readonly=on,multidevs=remap",
            "-virtfs", f"local,path={out},mount_tag=out,security_model=none,multidevs=remap"]
    print(f"vm: booting {version} ({'KVM' if use_kvm else 'software emulation'}): "
          f"{shlex.join(command)}", flush=True)
    t0 = time.monotonic()
    with open(work / "console.log", "wb") as console:
        try:
            subprocess.run(qemu, stdout=console, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                           timeout=timeout_s, check=False)
        except subprocess.TimeoutExpired:
            print(f"vm: timed out after {timeout_s:.0f} s; console in {work / 'console.log'}")
            return 1
    log = out / "output.log"
    if log.exists():
        sys.stdout.write(log.read_text(errors="replace"))
    rc_file = out / "rc"
    if not rc_file.exists():
        print(f"vm: the command did not finish; console:\n{(work / 'console.log').read_text(errors='replace')[-3000:]}")
        return 1
    rc = int(rc_file.read_text().strip() or 1)
    print(f"vm: exit {rc} after {time.monotonic() - t0:.1f} s")
    return rc


def rig_summary(junit: Path) -> int:
    """One line per check and the RIG: summary, from the tests' JUnit report; returns the failures."""
    import xml.etree.ElementTree as ET

    passed = failed = 0
    for case in ET.parse(junit).getroot().iter("testcase"):
        name = f"{case.get('classname', '').split('.')[-1]}::{case.get('name')}"
        if case.find("failure") is not None or case.find("error") is not None:
            failed += 1
            print(f"FAIL: {name}")
        elif (skip := case.find("skipped")) is not None:
            print(f"SKIP: {name}: {skip.get('message', '')}")
        else:
            passed += 1
            print(f"PASS: {name}")
    print(f"RIG: {passed} checks passed, {failed} failed")
    return failed


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="verb", required=True)
    r = sub.add_parser("run", help="boot the VM, run a command in this project's folder, power off")
    r.add_argument("--timeout-s", type=float, default=900)
    r.add_argument("--junit", type=Path, help="after the run, summarize this JUnit report (RIG: line)")
    r.add_argument("command", nargs=argparse.REMAINDER)
    args = ap.parse_args()
    cmd = args.command[1:] if args.command[:1] == ["--"] else args.command
    if not cmd:
        ap.error("run: no command")
    if not shutil.which("qemu-system-x86_64") and os.geteuid() != 0:
        print("SKIP: qemu-system-x86_64 is not installed and installing it needs root")
        return 0
    rc = run(cmd, args.timeout_s)
    if args.junit:
        if not args.junit.exists():
            print("RIG: 0 checks passed, 1 failed (no test report)")
            return 1
        return 1 if rig_summary(args.junit) else rc
    return rc


if __name__ == "__main__":
    sys.exit(main())
