"""rangecfg monitor: watch a running sensor over Modbus TCP or its serial line."""

from __future__ import annotations

import functools
import json
import os
import sys
import time
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from rangecfg.errors import Failure, UsageError, one_line
from rangecfg.files import output_image, read_text, write_image


@functools.cache
def register_map() -> dict[str, Any]:
    """The daemon's register map (generated from its one definition into the package by tools/gen_docs.py)."""
    return json.loads(resources.files("rangecfg").joinpath("register_map.json").read_text(encoding="utf-8"))


@functools.cache
def _registers_by_name() -> dict[tuple[str, str], dict[str, Any]]:
    return {(r["table"], r["name"]): r for r in register_map()["registers"]}


def register(table: str, name: str) -> dict[str, Any]:
    """The map's entry for register `name` of `table` ("input", "holding", "coil", "discrete"): its address
    and words. A name the map lacks is a KeyError that says which: the map and this tool disagree."""
    try:
        return _registers_by_name()[(table, name)]
    except KeyError:
        raise KeyError(f"register map version {register_map()['map_version']} has no {table} register {name}") from None


def slots(table: str, name: str) -> int:
    """How many numbered registers `name` (a format with {k}: "object{k}_flags") the map has, from k = 0."""
    k = 0
    while (table, name.format(k=k)) in _registers_by_name():
        k += 1
    return k


def fault_meanings(codes: list[str]) -> dict[str, str]:
    table = {f["code"]: f["meaning"] for f in register_map()["fault_bits"]}
    return {c: table.get(c, "") for c in codes}


def fault_names(bits: int) -> list[str]:
    table = {f["bit"]: f["code"] for f in register_map()["fault_bits"]}
    return [table.get(b, f"bit{b}") for b in range(16) if bits >> b & 1]


@dataclass
class Sample:
    wall_s: float
    frame: int | None = None
    nearest_m: float | None = None
    objects: list[dict] = field(default_factory=list)
    zones: list[dict] = field(default_factory=list)
    lines: list[dict] = field(default_factory=list)
    faults: list[str] = field(default_factory=list)
    # Why each fault is raised: the record's fault_causes over a JSON serial line; over Modbus and the ASCII
    # line, which carry the bits only, the fault table's meaning of each code.
    fault_causes: dict[str, str] = field(default_factory=dict)
    fps: float | None = None
    status: int | None = None

    def record(self) -> dict[str, Any]:
        return {"wall_s": round(self.wall_s, 3), "frame": self.frame, "nearest_m": self.nearest_m,
                "objects": self.objects, "zones": self.zones, "lines": self.lines, "faults": self.faults,
                "fault_causes": self.fault_causes, "fps": self.fps}


def _mm(v: int) -> float | None:
    return None if v == 65535 else v / 1000.0


def from_registers(a: list[int], b: list[int], t: float) -> Sample:
    """a and b: the input table's registers from address 0, in two reads (see ModbusSource.read and
    docs/modbus.md); each register is found by name in the map."""
    regs = a + b  # the input table from address 0, so a register's address is its index

    def value(name: str) -> int:
        r = register("input", name)
        v = 0
        for word in regs[r["address"]:r["address"] + r["words"]]:  # 32-bit values: high word first
            v = v << 16 | word
        return v

    frames = value("frames_processed")
    s = Sample(t, frames - 1 if frames else None, _mm(value("nearest_mm")), status=value("status"))
    s.faults = fault_names(value("fault_bits"))
    s.fault_causes = fault_meanings(s.faults)
    for k in range(slots("input", "object{k}_flags")):
        if value(f"object{k}_flags") & 1:
            s.objects.append({"id": value(f"object{k}_id"), "class": value(f"object{k}_class"),
                              "distance_m": _mm(value(f"object{k}_distance_mm")),
                              "cut_off": bool(value(f"object{k}_flags") & 2)})
    alarms, outputs = value("zone_alarm_bits"), value("zone_output_bits")
    for k in range(value("zone_count")):
        s.zones.append({"index": k, "alarm": bool(alarms >> k & 1), "distance_m": _mm(value(f"zone{k}_distance_mm")),
                        "output": "on" if outputs >> k & 1 else "off"})
    for k in range(value("line_count")):
        s.lines.append({"index": k, "in": value(f"line{k}_in"), "out": value(f"line{k}_out")})
    s.fps = value("fps_x100") / 100.0
    return s


def parse_serial_line(line: str, t: float) -> Sample | None:
    line = line.strip()
    if line.startswith("$RNG,") and "*" in line:
        body, cs = line[1:].rsplit("*", 1)
        x = 0
        for ch in body.encode():
            x ^= ch
        if f"{x:02X}" != cs.strip():
            return None  # a damaged line: dropped
        f = body.split(",")
        if len(f) != 7:
            return None
        zone_bits = int(f[3])
        s = Sample(t, int(f[1]), int(f[2]) / 1000 if f[2] else None)
        s.zones = [{"index": k, "alarm": True} for k in range(32) if zone_bits >> k & 1]
        s.lines = [{"index": "total", "in": int(f[4]), "out": int(f[5])}]
        s.faults = fault_names(int(f[6]))
        s.fault_causes = fault_meanings(s.faults)
        return s
    if line.startswith("{"):
        try:
            r = json.loads(line)
        except json.JSONDecodeError:
            return None
        s = Sample(t, r.get("frame"), r.get("nearest_m"), r.get("objects", []), r.get("zones", []),
                   r.get("lines", []), r.get("faults", []))
        causes = r.get("fault_causes") if isinstance(r.get("fault_causes"), dict) else {}
        s.fault_causes = {**fault_meanings(s.faults), **{str(k): str(v) for k, v in causes.items()}}
        return s
    return None


def quiet_pymodbus() -> None:
    """pymodbus logs each failed request to standard error through logging's last resort ("Invalid Modbus
    protocol id: 58865"); rangecfg says the reason itself, in one line."""
    import logging

    log = logging.getLogger("pymodbus")
    if not log.handlers:
        log.addHandler(logging.NullHandler())
    log.propagate = False


def modbus_target(target: str) -> tuple[str, int]:
    """--modbus HOST[:PORT] as (host, port); the port is 502 when left out."""
    host, _, port = target.partition(":")
    if not host or (port and not port.isdigit()):
        raise UsageError(f"--modbus: expected HOST[:PORT], found '{target}'")
    number = int(port or 502)
    if not 1 <= number <= 65535:
        raise UsageError(f"--modbus: the port is 1 to 65535, found {number}")
    return host, number


class ModbusSource:
    """The input table over Modbus TCP. A connection lost (the daemon stopped, restarted, reloaded) is
    re-made with backoff; meanwhile `lost` says since when."""

    def __init__(self, target: str) -> None:
        from pymodbus.client import ModbusTcpClient

        quiet_pymodbus()
        host, port = modbus_target(target)
        self.where = f"{host}:{port}"
        # Why the last read gave nothing, for the end's "no data received" when no read ever did.
        self.why: str | None = None
        self.client = ModbusTcpClient(host, port=port, timeout=1)
        if not self.client.connect():
            raise Failure(f"--modbus: cannot connect to {self.where}")
        self.lost: float | None = None
        self.next_try = 0.0
        self.backoff_s = 0.5

    def read(self) -> Sample | None:
        from pymodbus.exceptions import ModbusException

        t = time.time()
        if self.lost is not None:
            if time.monotonic() < self.next_try:
                return None
            if not self.client.connect():
                self.next_try = time.monotonic() + self.backoff_s
                self.backoff_s = min(5.0, self.backoff_s * 2)
                return None
            self.lost, self.backoff_s = None, 0.5
        # The whole input table, in two reads (a request takes 125 registers at most): to the objects' block,
        # then from it to the end.
        split = register("input", "object0_distance_mm")["address"]
        end = max(r["address"] + r["words"] for r in register_map()["registers"] if r["table"] == "input")
        try:
            a = self.client.read_input_registers(0, count=split, device_id=1)
            b = self.client.read_input_registers(split, count=end - split, device_id=1)
        except (ModbusException, OSError) as e:
            self.why = f"no valid Modbus answer ({one_line(str(e))})"
            self.client.close()
            self.lost = self.lost or t
            self.next_try = time.monotonic() + self.backoff_s
            return None
        if a.isError() or b.isError():
            # A Modbus server, but not one with the sensor's input table (another device, a wrong port).
            self.why = f"the server refuses the sensor's input registers ({a if a.isError() else b})"
            return None
        return from_registers(a.registers, b.registers, t)

    def close(self) -> None:
        self.client.close()


class SerialSource:
    """The $RNG or JSON lines on a serial port. A port that goes away (a USB adapter pulled) is re-opened."""

    def __init__(self, device: str, baud: int) -> None:
        self.device, self.baud = device, baud
        self.port = open_serial(device, baud)
        self.buf = b""
        self.lost: float | None = None
        self.where = device

    def read(self) -> Sample | None:
        import serial

        if self.lost is not None:
            try:
                self.port = serial.Serial(self.device, self.baud, timeout=0.2)
                self.lost = None
            except (serial.SerialException, OSError):
                time.sleep(0.5)
                return None
        try:
            self.buf += self.port.read(4096)
        except (serial.SerialException, OSError):
            self.port.close()
            self.lost = time.time()
            return None
        last = None
        while b"\n" in self.buf:
            line, self.buf = self.buf.split(b"\n", 1)
            s = parse_serial_line(line.decode("ascii", "replace"), time.time())
            if s:
                last = s
        return last

    def close(self) -> None:
        self.port.close()


def open_serial(device: str, baud: int):  # -> serial.Serial
    """The serial port, or the reason it cannot be opened: a device that is not there or is busy is the
    machine's state (exit 1); a path that is no serial device is the user's mistake (exit 2)."""
    import errno

    import serial

    p = Path(device)
    if not p.exists():
        raise Failure(f"--serial {device}: no such device (is the adapter plugged in?)")
    if p.is_dir() or p.is_file():
        raise UsageError(f"--serial {device}: is a {'folder' if p.is_dir() else 'regular file'}; expected a serial "
                         "device such as /dev/ttyUSB0")
    try:
        return serial.Serial(device, baud, timeout=0.2)
    except ValueError as e:  # pyserial's refusal of a baud rate the port cannot take
        raise UsageError(f"--baud: {device} does not take {baud} baud") from e
    except (serial.SerialException, OSError) as e:
        # pyserial keeps the errno of a failed open; a port that opens but takes no termios settings is no tty.
        code = e.errno if isinstance(e.errno, int) else None
        if code is None and e.args and isinstance(e.args[0], str) and "Inappropriate ioctl" in e.args[0]:
            code = errno.ENOTTY
        if code == errno.ENOTTY:
            raise UsageError(f"--serial {device}: not a serial port (no terminal settings)") from e
        if code == errno.EBUSY:
            raise Failure(f"--serial {device}: busy (another program holds it)") from e
        if code == errno.EACCES:
            raise Failure(f"--serial {device}: permission denied (join the dialout group)") from e
        reason = os.strerror(code) if code else one_line(str(e))
        raise Failure(f"--serial {device}: cannot open: {reason}") from e


def config_names(path: str) -> dict[str, list[str]]:
    """Zone, class and line names by index, from the sensor's config: Modbus and the ASCII line carry indices."""
    import tomllib

    try:
        root = tomllib.loads(read_text(path, "the sensor's config (TOML)"))
    except tomllib.TOMLDecodeError as e:
        raise UsageError(f"-c {path}: not valid TOML: {e}") from e

    def names(table: str) -> list[str]:
        items = root.get(table) if isinstance(root.get(table), list) else []
        return [str(x.get("name", k)) if isinstance(x, dict) else str(k) for k, x in enumerate(items)]

    return {"zone": names("zone"), "object": names("object"), "line": names("line")}


def name_things(s: Sample, names: dict[str, list[str]]) -> None:
    def at(kind: str, k: Any) -> str | None:
        return names[kind][k] if isinstance(k, int) and 0 <= k < len(names[kind]) else None

    for z in s.zones:
        z.setdefault("name", at("zone", z.get("index")) or z.get("index"))
    for ln in s.lines:
        ln.setdefault("name", at("line", ln.get("index")) or ln.get("index"))
    for o in s.objects:
        if isinstance(o.get("class"), int):
            o["class"] = at("object", o["class"]) or o["class"]


def _view(s: Sample | None, fps: float | None, lost: str | None = None):
    from rich.table import Table

    t = Table(title="ranged monitor", show_header=False)
    if lost:
        t.add_row("[bold red]reconnecting[/]", lost)
    if s is None:
        t.add_row("waiting", "no data yet")
        return t
    t.add_row("frame", str(s.frame))
    t.add_row("nearest", "--" if s.nearest_m is None else f"{s.nearest_m:.3f} m")
    t.add_row("objects", ", ".join(f"{o.get('class')}#{o.get('id')} {o.get('distance_m')} m" for o in s.objects) or "-")
    t.add_row("zones", "  ".join(f"{z.get('name', z.get('index'))}: {'ALARM' if z.get('alarm') else 'clear'}"
                                 f"{'/' + z['output'] if 'output' in z else ''}" for z in s.zones) or "-")
    t.add_row("counts", "  ".join(f"{ln.get('name', ln.get('index'))}: in {ln['in']} out {ln['out']}"
                                  for ln in s.lines) or "-")
    t.add_row("faults", "\n".join(f"{f}: {s.fault_causes[f]}" if s.fault_causes.get(f) else f for f in s.faults)
              or "none")
    t.add_row("fps", "--" if fps is None else f"{fps:.1f}")
    return t


def plot(samples: list[Sample], path: Path) -> None:
    """Distance against time, as Fig. 5(b) of the first paper, drawn with OpenCV."""
    import cv2
    import numpy as np

    w, h, m = 900, 420, 60
    img = np.full((h, w, 3), 255, np.uint8)
    pts = [(s.wall_s, s.nearest_m) for s in samples if s.nearest_m is not None]
    cv2.putText(img, "nearest distance (m) against time (s)", (m, 30), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 1)
    cv2.rectangle(img, (m, m), (w - 20, h - m), (0, 0, 0), 1)
    if len(pts) >= 2:
        t0 = pts[0][0]
        ts = [p[0] - t0 for p in pts]
        ds = [p[1] for p in pts]
        tmax, dmax = max(max(ts), 1e-6), max(ds) * 1.1
        xy = [(int(m + (w - 20 - m) * t / tmax), int(h - m - (h - 2 * m) * d / dmax)) for t, d in zip(ts, ds,
                                                                                                    strict=True)]
        cv2.polylines(img, [np.array(xy, np.int32)], False, (200, 60, 0), 2)
        for k in range(5):
            y = int(h - m - (h - 2 * m) * k / 4)
            cv2.putText(img, f"{dmax * k / 4:.2f}", (5, y + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
            x = int(m + (w - 20 - m) * k / 4)
            cv2.putText(img, f"{tmax * k / 4:.1f}", (x - 10, h - m + 18), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
    write_image(path, img, "--plot")


def run(args) -> int:
    if bool(args.modbus) == bool(args.serial):
        raise UsageError("give --modbus HOST[:PORT] or --serial DEVICE (or set RANGECFG_MODBUS)")
    # Everything the command line says is checked before the sensor is reached: a bad -c or --plot is said
    # at once, not after a run.
    if args.seconds is not None and not args.seconds > 0:
        raise UsageError(f"--seconds: expected a positive duration, found {args.seconds}")
    if args.count is not None and args.count < 1:
        raise UsageError(f"--count: expected at least 1, found {args.count}")
    if not 50 <= args.baud <= 4_000_000:
        raise UsageError(f"--baud: expected 50 to 4000000, found {args.baud}")
    if args.modbus:
        modbus_target(args.modbus)
    plot_path = output_image(args.plot, "--plot") if args.plot else None
    names = config_names(args.config) if getattr(args, "config", None) else None
    src = ModbusSource(args.modbus) if args.modbus else SerialSource(args.serial, args.baud)
    samples: list[Sample] = []
    t_end = time.monotonic() + args.seconds if args.seconds else None
    last_frame: tuple[float, int] | None = None
    fps = None
    live = None
    if not args.json:
        from rich.console import Console
        from rich.live import Live

        live = Live(_view(None, None), console=Console(stderr=False), refresh_per_second=10)
        live.start()
    said_lost = False
    try:
        while True:
            s = src.read()
            lost = None
            # A connection is "lost" once it has given data; before that its failures are the reason for "no
            # data received" at the end (a server that is no sensor, a port that hangs up).
            if src.lost is not None and samples:
                lost = f"{src.where}: connection lost at {time.strftime('%H:%M:%S', time.localtime(src.lost))}; " \
                       "retrying"
                if not said_lost:
                    print(f"rangecfg: {lost}", file=sys.stderr, flush=True)
                said_lost = True
                if live:
                    live.update(_view(samples[-1] if samples else None, None, lost))
            elif said_lost:
                print(f"rangecfg: {src.where}: connected again", file=sys.stderr, flush=True)
                said_lost = False
            if s is not None and names:
                name_things(s, names)
            if s is not None:
                if s.frame is not None:
                    if last_frame and s.frame > last_frame[1] and s.wall_s > last_frame[0]:
                        fps = (s.frame - last_frame[1]) / (s.wall_s - last_frame[0])
                    if not last_frame or s.wall_s - last_frame[0] >= 1.0:
                        last_frame = (s.wall_s, s.frame)
                if s.fps is None:
                    s.fps = round(fps, 2) if fps else None
                samples.append(s)
                if args.json:
                    print(json.dumps(s.record()), flush=True)
                elif live:
                    live.update(_view(s, s.fps))
            if args.count and len(samples) >= args.count:
                break
            if t_end and time.monotonic() > t_end:
                break
            if args.modbus:
                time.sleep(0.1)  # 10 Hz: above the 5 Hz a person needs, far below what the server takes
            elif lost:
                time.sleep(0.1)
    except KeyboardInterrupt:
        pass
    finally:
        if live:
            live.stop()
        src.close()
    if plot_path:
        plot(samples, plot_path)
    if not samples:
        why = getattr(src, "why", None)
        raise Failure(f"no data received from {src.where}" + (f": {why}" if why else ""))
    return 0
