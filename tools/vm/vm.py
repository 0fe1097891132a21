#!/usr/bin/env python3
"""A throw-away virtual machine for the tests that need kernel drivers this machine lacks.

The VM boots Debian's own kernel (the linux-image package of this release, downloaded with apt) under
qemu (software emulation; RANGED_VM_ACCEL=kvm for KVM). Its initramfs holds busybox and the modules the
tests need. Its root file system is a debootstrap root of this release with systemd and the daemon's
runtime libraries (built once, cached in /var/cache/ranged-platforms), read-only over 9p under a tmpfs
overlay; the daemon goes in as `make install` lays it out, the package's postinst runs, and systemd boots
as PID 1, as on the device. The project folder is shared read-only at its own path, so the tests run the
binaries and venv built here; one writable 9p share carries the command's output back. The command runs
as a systemd service once the system is up; the VM powers off when it ends.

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
sys.path.insert(0, str(ROOT / "tools"))
# make test-platforms' cache, chroot and mounts: the VM's root is made the way its roots are.
from platforms import CACHE, MIRROR, chroot, host_network, mount_api, umount_api  # noqa: E402

# Modules the initramfs loads, with their dependencies worked out from the modules' own depends= tags.
BOOT_MODULES = ["virtio_pci", "9pnet_virtio", "9p", "overlay", "vivid", "configfs",
                # what the out-of-tree vimc needs
                "videobuf2_vmalloc", "videobuf2_dma_contig", "v4l2_tpg"]
# vivid: two devices, each a single video-capture node (/dev/video0, /dev/video1), webcam input first.
MODULE_PARAMS = {"vivid": "n_devs=2 node_types=0x1,0x1 input_types=0x00,0x00",
                 "v4l2loopback": "devices=1 video_nr=10 card_label=ranged-feed"}
# libcamera-ipa holds the IPA module libcamera's vimc pipeline handler needs.
HOST_PACKAGES = ["qemu-system-x86", "busybox-static", "cpio", "xz-utils", "make", "debootstrap", "binutils"]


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
# Stage one, in the initramfs: load the modules, put the VM's root together, hand over to systemd.
/bin/busybox --install -s /bin
export PATH=/bin
fail() { echo "vm: $*"; /bin/busybox poweroff -f; }
mount -t proc proc /proc
mount -t sysfs sys /sys
mount -t devtmpfs dev /dev
for m in $(cat /modules.list); do
  name=$(basename $m .ko | tr - _)
  params=$(grep "^$name " /modules.params | cut -d' ' -f2-)
  insmod /lib/modules/$m $params || echo "vm: insmod $m failed"
done
# The root: the debootstrap bookworm root (read-only 9p; cache=loose, as nothing changes it while the VM
# runs) under a tmpfs overlay, so the guest writes where a device would and the cached root stays clean.
P9=trans=virtio,version=9p2000.L,msize=524288
mkdir -p /lower /rw /newroot
mount -t 9p -o $P9,ro,cache=loose vmroot /lower || fail "no VM root share"
mount -t tmpfs -o mode=0755 rw /rw
mkdir -p /rw/upper /rw/work
mount -t overlay overlay -o lowerdir=/lower,upperdir=/rw/upper,workdir=/rw/work /newroot || fail "no overlay root"
# The project (read-only, at its own path, so the venv and the build tree work as on the host) and the
# writable share that carries the results back.
PROJECT=$(cat /project.path)
OUT=$(cat /out.path)
mkdir -p /newroot$PROJECT
mount -t 9p -o $P9,ro,cache=loose project /newroot$PROJECT || fail "no project share"
mount -t 9p -o $P9 out /newroot$OUT || fail "no out share"
# The Python the project's venv was made from, where it is not the root's own /usr/bin/python3.
PYHOME=$(cat /python.path)
if [ -n "$PYHOME" ]; then
  mkdir -p /newroot$PYHOME
  mount -t 9p -o $P9,ro,cache=loose python /newroot$PYHOME || fail "no python share"
fi
# The daemon as `make install` lays it out, then the package's postinst (user, gpio group, state folder),
# then the rig's own unit.
mount --move /dev /newroot/dev
mount --move /sys /newroot/sys
mount --move /proc /newroot/proc
cp -a /newroot$PROJECT/build/vm/stage/. /newroot/ || fail "cannot install the staged daemon"
chroot /newroot /bin/sh $PROJECT/debian/postinst configure || fail "postinst failed"
cp -a /guest/. /newroot/
echo "vm: root ready $(cut -d' ' -f1 /newroot/proc/uptime) s after boot; starting systemd"
exec switch_root /newroot /lib/systemd/systemd
"""

# Stage two: systemd runs the command as a service once the system is up, then powers the VM off.
RIG_UNIT = """[Unit]
Description=ranged test rig: the VM's command
After=multi-user.target systemd-udev-settle.service
Wants=systemd-udev-settle.service

[Service]
Type=oneshot
Environment=HOME=/root TMPDIR=/run/tmp
ExecStart=/bin/sh -c 'mkdir -p /run/tmp; /bin/sh {out}/cmd.sh > {out}/output.log 2>&1; echo $? > {out}/rc; sync'
ExecStopPost=/bin/systemctl poweroff --force --force
TimeoutStartSec=infinity
StandardOutput=journal+console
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


# Run before the command: systemd's udevd has made the /dev/v4l links (libcamera enumerates through it).
CMD_PRELUDE = """export TMPDIR=/run/tmp
udevadm settle --timeout=30
"""

# The VM's root: a debootstrap root of this release with systemd, udev, the daemon's runtime libraries
# (the packages that own the libraries its binaries link) and what the tests run (python3 for the
# project's venv, v4l2-ctl, gpioset, libcamera's IPA modules). Cached outside the clone and reused.
VM_ROOT_PACKAGES = ["systemd", "udev", "python3", "v4l-utils", "gpiod", "libcamera-ipa", "procps"]
VM_BINARIES = ["build/ranged", "build-gpiod2/ranged"]


def owner_package(lib: str) -> str:
    """The Debian package that ships a library path (merged /usr: try both spellings)."""
    for path in (lib, "/usr" + lib, os.path.realpath(lib)):
        r = subprocess.run(["dpkg", "-S", path], capture_output=True, text=True, check=False)
        if r.returncode == 0:
            return r.stdout.split(":")[0]
    raise SystemExit(f"vm: no package owns {lib}")


def runtime_packages(binaries: list[Path], shared: Path | None) -> set[str]:
    """The packages of the libraries each binary links directly (apt brings the rest), as dh_shlibdeps does;
    libraries under `shared` (a folder the VM gets as it is) need none."""
    pkgs: set[str] = set()
    for b in binaries:
        if not b.exists():
            continue
        needed = re.findall(r"NEEDED\s+(\S+)", subprocess.run(["objdump", "-p", str(b)], capture_output=True,
                                                                text=True, check=True).stdout)
        paths = dict(re.findall(r"^\s*(\S+) => (/\S+)", subprocess.run(["ldd", str(b)], capture_output=True,
                                                                       text=True, check=True).stdout, re.M))
        pkgs |= {owner_package(paths[n]) for n in needed
                 if n in paths and not (shared and Path(paths[n]).is_relative_to(shared))}
    return pkgs


def venv_python_home() -> Path | None:
    """The prefix of the Python the venv was made from, when it is not the system's (pyenv, /opt, ...)."""
    cfg = ROOT / ".venv" / "pyvenv.cfg"
    if not cfg.exists():
        return None
    m = re.search(r"^home\s*=\s*(\S+)", cfg.read_text(), re.M)
    prefix = Path(m.group(1)).parent if m else Path("/usr")
    return None if prefix == Path("/usr") else prefix


def python_binaries(prefix: Path | None) -> list[Path]:
    """A non-system Python and its extension modules: the libraries they link go into the VM root."""
    if prefix is None:
        return []
    return [*prefix.glob("bin/python3.*[0-9]"), *prefix.glob("lib/libpython3*.so*"),
            *prefix.glob("lib/python3*/lib-dynload/*.so")]


def suite() -> str:
    m = re.search(r"^VERSION_CODENAME=(\S+)", Path("/etc/os-release").read_text(), re.M)
    return m.group(1) if m else "bookworm"


def vm_root(cache: Path, pyhome: Path | None) -> Path:
    root = cache / f"{suite()}-amd64-vm"
    binaries = [ROOT / b for b in VM_BINARIES] + python_binaries(pyhome)
    want = sorted(set(VM_ROOT_PACKAGES) | runtime_packages(binaries, pyhome))
    stamp = root / ".ranged-vm"
    if stamp.exists() and set(want) <= set(stamp.read_text().split()):
        return root
    t0 = time.monotonic()
    if not (root / ".debootstrap-ok").exists():
        shutil.rmtree(root, ignore_errors=True)
        cache.mkdir(parents=True, exist_ok=True)
        print(f"vm: debootstrap {suite()} into {root}", flush=True)
        sh(["debootstrap", "--variant=minbase", "--include=systemd,udev", suite(), str(root), MIRROR],
           stdout=subprocess.DEVNULL)
        (root / ".debootstrap-ok").touch()
    print(f"vm: installing {len(want)} packages into the VM root", flush=True)
    mount_api(root)
    try:
        host_network(root)
        r = chroot(root, "apt-get update -qq && apt-get install -y -qq --no-install-recommends "
                   + " ".join(want) + " && apt-get clean", subprocess.PIPE)
    finally:
        umount_api(root)
    if r.returncode != 0:
        raise SystemExit(f"vm: installing into the VM root failed:\n{r.stdout[-3000:]}")
    stamp.write_text(" ".join(want))
    print(f"vm: VM root ready in {time.monotonic() - t0:.0f} s", flush=True)
    return root


def stage_install(work: Path) -> Path:
    """`make install DESTDIR=` of the build, laid out for a merged-/usr root (/lib is a link to usr/lib)."""
    stage = work / "stage"
    shutil.rmtree(stage, ignore_errors=True)
    sh(["cmake", "--install", str(ROOT / "build"), "--prefix", "/usr"], env={**os.environ, "DESTDIR": str(stage)},
       stdout=subprocess.DEVNULL)
    for top in ("bin", "sbin", "lib"):
        if (stage / top).is_dir():
            shutil.copytree(stage / top, stage / "usr" / top, dirs_exist_ok=True, symlinks=True)
            shutil.rmtree(stage / top)
    return stage


def build_initramfs(work: Path, vmlinuz_moddir: Path, out_dir: Path, extra: list[Path], pyhome: Path | None) -> Path:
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
    (tree / "project.path").write_text(str(ROOT))
    (tree / "python.path").write_text(str(pyhome) if pyhome else "")
    # What the rig adds to the root: its unit, started with multi-user.target, and no /tmp clean-up at
    # boot (the project may live under /tmp, as a CI clone does, and its out share is writable).
    units = tree / "guest" / "etc" / "systemd" / "system"
    (units / "multi-user.target.wants").mkdir(parents=True)
    (units / "ranged-rig.service").write_text(RIG_UNIT.format(out=out_dir))
    (units / "multi-user.target.wants" / "ranged-rig.service").symlink_to("../ranged-rig.service")
    (tree / "guest" / "etc" / "tmpfiles.d").mkdir(parents=True)
    (tree / "guest" / "etc" / "tmpfiles.d" / "tmp.conf").symlink_to("/dev/null")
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
    # Downloads, module builds and the root are kept outside the clone, so fresh clones on one machine
    # share them: the kernel and its modules per kernel version, the root per release.
    vm_cache = CACHE / "vm"
    vmlinuz, moddir, version = fetch_kernel(vm_cache)
    out = work / "out"
    shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True)
    (out / "cmd.sh").write_text(CMD_PRELUDE + f"cd {shlex.quote(str(ROOT))} && exec {shlex.join(command)}\n")
    kernel_dir = vm_cache / version
    extra = [*build_oot_modules(kernel_dir, vm_cache, version), build_v4l2loopback(kernel_dir, vm_cache, version)]
    pyhome = venv_python_home()
    root = vm_root(CACHE, pyhome)
    stage_install(work)
    initrd = build_initramfs(work, moddir, out, extra, pyhome)
    # KVM only when asked: on this project's machines /dev/kvm exists but a nested guest hangs before its
    # first console line, while software emulation boots in seconds (the tests are light).
    use_kvm = os.environ.get("RANGED_VM_ACCEL") == "kvm" and kvm_usable()
    accel = ["-enable-kvm", "-cpu", "host"] if use_kvm else ["-accel", "tcg", "-cpu", "max"]
    qemu = ["qemu-system-x86_64", *accel, "-m", "2048", "-smp", "2", "-nographic", "-no-reboot",
            "-kernel", str(vmlinuz), "-initrd", str(initrd),
            "-append", "console=ttyS0 panic=-1 quiet loglevel=4",
            "-virtfs", f"local,path={root},mount_tag=vmroot,security_model=none,readonly=on,multidevs=remap",
            "-virtfs", f"local,path={ROOT},mount_tag=project,security_model=none,readonly=on,multidevs=remap",
            "-virtfs", f"local,path={out},mount_tag=out,security_model=none,multidevs=remap"]
    if pyhome is not None:
        qemu += ["-virtfs", f"local,path={pyhome},mount_tag=python,security_model=none,readonly=on,multidevs=remap"]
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
