"""rangecfg monitor: watch a running sensor over Modbus TCP or its serial line."""

from __future__ import annotations

import functools
import json
import math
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
    # zones holds only those that alarm (the ASCII serial line's zone bits), not every zone.
    alarming_only: bool = False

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
        s.alarming_only = True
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
        # Each zone's alarm threshold as the daemon applies it (the config's, or an override written over
        # Modbus), from the holding registers; None while they could not be read.
        self.thresholds_m: list[float | None] | None = None
        self._thresholds_due = 0.0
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
        s = from_registers(a.registers, b.registers, t)
        self._read_thresholds(len(s.zones))
        if self.thresholds_m:
            for z in s.zones:
                if z["index"] < len(self.thresholds_m):
                    z["threshold_m"] = self.thresholds_m[z["index"]]
        return s

    def _read_thresholds(self, zones: int) -> None:
        """The zones' thresholds (holding registers zone{k}_distance_mm), once a second: they change only when
        written over Modbus, and a line in the plot a second late is no harm."""
        from pymodbus.exceptions import ModbusException

        if not zones or time.monotonic() < self._thresholds_due:
            return
        self._thresholds_due = time.monotonic() + 1.0
        try:
            first = register("holding", "zone0_distance_mm")["address"]
            last = register("holding", f"zone{zones - 1}_distance_mm")["address"]
            r = self.client.read_holding_registers(first, count=last - first + 1, device_id=1)
        except (KeyError, ModbusException, OSError):
            return  # a map without them, or the connection went: the next read says so
        if r.isError():
            return
        self.thresholds_m = [_mm(r.registers[register("holding", f"zone{k}_distance_mm")["address"] - first])
                             for k in range(zones)]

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


def config_names(path: str) -> dict[str, list[Any]]:
    """Zone, class and line names by index, from the sensor's config: Modbus and the ASCII line carry indices;
    and each zone's distance_m, its alarm threshold, which the serial line does not carry."""
    import tomllib

    try:
        root = tomllib.loads(read_text(path, "the sensor's config (TOML)"))
    except tomllib.TOMLDecodeError as e:
        raise UsageError(f"-c {path}: not valid TOML: {e}") from e

    def items(table: str) -> list[Any]:
        return root.get(table) if isinstance(root.get(table), list) else []

    def names(table: str) -> list[str]:
        return [str(x.get("name", k)) if isinstance(x, dict) else str(k) for k, x in enumerate(items(table))]

    def threshold(z: Any) -> float | None:
        d = z.get("distance_m") if isinstance(z, dict) else None
        return float(d) if isinstance(d, (int, float)) and not isinstance(d, bool) else None

    return {"zone": names("zone"), "object": names("object"), "line": names("line"),
            "zone_threshold_m": [threshold(z) for z in items("zone")]}


def name_things(s: Sample, names: dict[str, list[Any]]) -> None:
    def at(kind: str, k: Any) -> Any:
        return names[kind][k] if isinstance(k, int) and 0 <= k < len(names[kind]) else None

    if s.alarming_only:
        # The ASCII serial line lists the zones that alarm: with the config, every zone is there, the others clear.
        listed = {z["index"] for z in s.zones}
        s.zones = sorted(s.zones + [{"index": k, "alarm": False} for k in range(len(names["zone"]))
                                    if k not in listed], key=lambda z: z["index"])
        s.alarming_only = False

    for z in s.zones:
        z.setdefault("name", at("zone", z.get("index")) or z.get("index"))
        # The sensor's own threshold where Modbus gave it (an override included); else the config's.
        if at("zone_threshold_m", z.get("index")) is not None:
            z.setdefault("threshold_m", at("zone_threshold_m", z.get("index")))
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


# The plot's layout, in pixels: the tests find a threshold's line at y_px(its distance).
PLOT_W_PX = 900
PLOT_LEFT_PX, PLOT_RIGHT_PX = 60, 880
PLOT_TOP_PX, PLOT_BOTTOM_PX = 60, 360
STRIP_H_PX = 14  # one alarm-state strip per zone, below the time axis
# Colours (BGR). A zone's threshold line has its zone's colour, by index; its alarm strip is red while it alarms.
DISTANCE_BGR = (200, 60, 0)
ZONE_BGR = [(0, 0, 220), (0, 140, 255), (170, 0, 170), (0, 150, 0), (40, 90, 150), (150, 150, 0)]
ALARM_BGR, CLEAR_BGR = (40, 40, 220), (215, 215, 215)


def axis_max_m(distances_m: list[float], thresholds_m: list[float]) -> float:
    """The distance axis' top: above every distance and every threshold, a whole number of 0.5 m."""
    top = max([*distances_m, *thresholds_m], default=1.0)
    return max(0.5, math.ceil(top * 1.1 / 0.5) * 0.5)


def y_px(d_m: float, dmax_m: float) -> int:
    return int(round(PLOT_BOTTOM_PX - (PLOT_BOTTOM_PX - PLOT_TOP_PX) * d_m / dmax_m))


def zone_series(samples: list[Sample]) -> dict[Any, dict[str, Any]]:
    """Per zone index: its name, its threshold over time [(t_s, m)] and its alarm state over time [(t_s, bool)]."""
    zones: dict[Any, dict[str, Any]] = {}
    # The ASCII serial line's zone bits name the zones that alarm: a zone seen alarming once is clear where
    # its bit is not set.
    seen = {z["index"] for smp in samples if smp.alarming_only for z in smp.zones}
    for smp in samples:
        listed = smp.zones
        if smp.alarming_only:
            present = {z["index"] for z in smp.zones}
            listed = sorted(smp.zones + [{"index": k, "alarm": False} for k in seen - present],
                            key=lambda z: z["index"])
        for z in listed:
            k = z.get("index", z.get("name"))
            entry = zones.setdefault(k, {"name": str(z.get("name", f"zone {k}")), "threshold": [], "alarm": []})
            if isinstance(z.get("threshold_m"), (int, float)):
                entry["threshold"].append((smp.wall_s, float(z["threshold_m"])))
            if "alarm" in z:
                entry["alarm"].append((smp.wall_s, bool(z["alarm"])))
    return dict(sorted(zones.items(), key=lambda kv: (not isinstance(kv[0], int), str(kv[0]).zfill(3))))


def _dashed(img, y: int, x0: int, x1: int, colour: tuple[int, int, int], dash_px: int = 10, gap_px: int = 6) -> None:
    import cv2

    for x in range(x0, x1, dash_px + gap_px):
        cv2.line(img, (x, y), (min(x + dash_px, x1), y), colour, 2)


def plot(samples: list[Sample], path: Path, caption: str = "") -> None:
    """Distance against time, as Fig. 5(b) of the first paper, drawn with OpenCV: the nearest distance, each
    zone's threshold as a dashed line labelled with its name, and below the time axis each zone's alarm state
    (red while it alarms). The caption says where the thresholds came from, or why there are none."""
    import cv2
    import numpy as np

    zones = zone_series(samples)
    strips = [z for z in zones.values() if z["alarm"]]
    h = PLOT_BOTTOM_PX + 40 + len(strips) * (STRIP_H_PX + 4) + 30
    img = np.full((h, PLOT_W_PX, 3), 255, np.uint8)
    font = cv2.FONT_HERSHEY_SIMPLEX
    cv2.putText(img, "nearest distance (m) against time (s)", (PLOT_LEFT_PX, 30), font, 0.6, (0, 0, 0), 1)
    cv2.rectangle(img, (PLOT_LEFT_PX, PLOT_TOP_PX), (PLOT_RIGHT_PX, PLOT_BOTTOM_PX), (0, 0, 0), 1)
    pts = [(s.wall_s, s.nearest_m) for s in samples if s.nearest_m is not None]
    times = [s.wall_s for s in samples]
    t0 = min(times, default=0.0)
    tmax = max(max(times, default=0.0) - t0, 1e-6)
    thresholds = [d for z in zones.values() for _, d in z["threshold"] if d is not None]
    dmax = axis_max_m([d for _, d in pts], thresholds)

    def x_px(t: float) -> int:
        return int(round(PLOT_LEFT_PX + (PLOT_RIGHT_PX - PLOT_LEFT_PX) * (t - t0) / tmax))

    step = next(s for s in (0.25, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0) if dmax / s <= 8)
    for k in range(int(dmax / step + 1e-9) + 1):
        y = y_px(k * step, dmax)
        cv2.line(img, (PLOT_LEFT_PX - 4, y), (PLOT_LEFT_PX, y), (0, 0, 0), 1)
        cv2.putText(img, f"{k * step:.2f}", (8, y + 4), font, 0.4, (0, 0, 0), 1)
    decimals = 2 if tmax < 4 else 1 if tmax < 40 else 0
    for k in range(5):
        x = int(PLOT_LEFT_PX + (PLOT_RIGHT_PX - PLOT_LEFT_PX) * k / 4)
        cv2.putText(img, f"{tmax * k / 4:.{decimals}f}", (x - 10, PLOT_BOTTOM_PX + 18), font, 0.4, (0, 0, 0), 1)
    # Thresholds under the distance line: a step line over time where one was changed while watching.
    for i, z in enumerate(zones.values()):
        colour = ZONE_BGR[i % len(ZONE_BGR)]
        series = z["threshold"]
        for j, (t, d) in enumerate(series):
            if d is None or (j and series[j - 1][1] == d):
                continue
            t_next = next((u for u, e in series[j + 1:] if e != d), t0 + tmax)
            _dashed(img, y_px(d, dmax), x_px(t) if j else PLOT_LEFT_PX, x_px(t_next), colour)
            cv2.putText(img, f"{z['name']} {d:.2f} m", ((x_px(t) if j else PLOT_LEFT_PX) + 6, y_px(d, dmax) - 6),
                        font, 0.45, colour, 1, cv2.LINE_AA)
    if len(pts) >= 2:
        xy = [(x_px(t), y_px(d, dmax)) for t, d in pts]
        cv2.polylines(img, [np.array(xy, np.int32)], False, DISTANCE_BGR, 2)
    elif not samples:
        cv2.putText(img, "no data", (PLOT_LEFT_PX + 20, PLOT_TOP_PX + 40), font, 0.6, (0, 0, 0), 1)
    # Alarm state per zone, on the same time axis.
    y = PLOT_BOTTOM_PX + 30
    for z in strips:
        cv2.putText(img, z["name"][:8], (4, y + STRIP_H_PX - 3), font, 0.4, (0, 0, 0), 1)
        for j, (t, alarm) in enumerate(z["alarm"]):
            t_next = z["alarm"][j + 1][0] if j + 1 < len(z["alarm"]) else t
            cv2.rectangle(img, (x_px(t), y), (max(x_px(t_next), x_px(t) + 1), y + STRIP_H_PX),
                          ALARM_BGR if alarm else CLEAR_BGR, -1)
        y += STRIP_H_PX + 4
    if strips:
        cv2.putText(img, "alarm (red) / clear (grey) per zone", (PLOT_LEFT_PX, y + 12), font, 0.4, (0, 0, 0), 1)
    cv2.putText(img, caption, (8, h - 10), font, 0.42, (60, 60, 60), 1, cv2.LINE_AA)
    write_image(path, img, "--plot")


def threshold_caption(samples: list[Sample], src: Any, config: str | None) -> str:
    """Where the plot's thresholds came from, or why there are none."""
    named = f", names from {Path(config).name}" if config else " (give -c CONFIG for zone names)"
    if any("threshold_m" in z for smp in samples for z in smp.zones):
        if isinstance(src, ModbusSource) and src.thresholds_m:
            return f"zone thresholds: the sensor's (Modbus holding registers, overrides included){named}"
        if isinstance(src, ModbusSource):
            return f"zone thresholds and names: from {Path(config).name if config else 'the config'} (the " \
                   "sensor's holding registers could not be read)"
        return f"zone thresholds and names: from {Path(config).name if config else 'the config'} (values " \
               "changed over Modbus since are not seen over the serial line)"
    if not any(smp.zones for smp in samples):
        return "no zone thresholds: no zones reported"
    if isinstance(src, ModbusSource):
        return "no zone thresholds: the sensor's holding registers could not be read" + \
            ("" if config else "; give -c CONFIG to draw the config's")
    return "no zone thresholds: the serial line does not carry them (give -c CONFIG to draw them)"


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
        plot(samples, plot_path, threshold_caption(samples, src, getattr(args, "config", None)))
    if not samples:
        why = getattr(src, "why", None)
        raise Failure(f"no data received from {src.where}" + (f": {why}" if why else ""))
    return 0
