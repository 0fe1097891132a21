"""`rangecfg monitor --mqtt URL`: every sensor on one broker, a line each (docs/mqtt.md).

It subscribes to ranged/+/state, record, faults and counts; the retained messages give each sensor's last
state at once, so a fleet shows up complete as soon as the monitor connects.
"""

from __future__ import annotations

import json
import ssl
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

from rangecfg.errors import Failure, UsageError


@dataclass
class Sensor:
    sensor_id: str
    state: str = "?"
    record: dict[str, Any] | None = None
    faults: dict[str, Any] = field(default_factory=dict)
    counts: dict[str, Any] = field(default_factory=dict)
    updated_s: float = 0.0

    def row(self) -> dict[str, Any]:
        r = self.record or {}
        alarms = [z["name"] for z in r.get("zones", []) if z.get("alarm")]
        lines = self.counts.get("lines") or r.get("lines", [])
        return {"sensor_id": self.sensor_id, "state": self.state, "frame": r.get("frame"),
                "nearest_m": r.get("nearest_m"), "alarms": alarms,
                "faults": self.faults.get("faults", r.get("faults", [])),
                "fault_causes": self.faults.get("causes", r.get("fault_causes", {})),
                "counts": {ln["name"]: {"in": ln["in"], "out": ln["out"]} for ln in lines}}


def parse_url(url: str) -> tuple[str, int, bool]:
    u = urlsplit(url)
    if u.scheme not in ("mqtt", "mqtts") or not u.hostname or u.path not in ("", "/"):
        raise UsageError(f"--mqtt: expected mqtt://HOST[:PORT] or mqtts://HOST[:PORT], found \"{url}\"")
    try:
        port = u.port or (8883 if u.scheme == "mqtts" else 1883)
    except ValueError as e:
        raise UsageError(f"--mqtt: {e} in \"{url}\"") from e
    return u.hostname, port, u.scheme == "mqtts"


def _client(args: Any, on_message: Any, on_connect: Any) -> Any:
    import paho.mqtt.client as mqtt

    # paho-mqtt 2 (PyPI) asks for its callback API; Debian bookworm's 1.6 has only the first.
    if hasattr(mqtt, "CallbackAPIVersion"):
        c = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id=f"rangecfg-monitor-{int(time.time())}")
    else:
        c = mqtt.Client(client_id=f"rangecfg-monitor-{int(time.time())}")
    if args.username:
        password = None
        if args.password_file:
            try:
                password = Path(args.password_file).read_text(encoding="utf-8").strip()
            except OSError as e:
                raise UsageError(f"--password-file: {args.password_file}: {e.strerror}") from e
        c.username_pw_set(args.username, password)
    c.on_message = on_message
    c.on_connect = on_connect
    return c


def run(args: Any) -> int:
    host, port, tls = parse_url(args.mqtt)
    sensors: dict[str, Sensor] = {}
    lock = threading.Lock()
    changed = threading.Event()
    refused: list[str] = []

    def on_connect(client: Any, _userdata: Any, _flags: Any, rc: Any, *_: Any) -> None:
        code = getattr(rc, "value", rc)
        if code != 0:
            refused.append(str(rc))
            return
        client.subscribe([(f"ranged/+/{t}", 1) for t in ("state", "record", "faults", "counts")])

    def on_message(_client: Any, _userdata: Any, msg: Any) -> None:
        parts = msg.topic.split("/")
        if len(parts) != 3:
            return
        _, sid, leaf = parts
        payload = msg.payload.decode("utf-8", "replace")
        with lock:
            s = sensors.setdefault(sid, Sensor(sid))
            try:
                if leaf == "state":
                    s.state = payload
                elif leaf in ("record", "faults", "counts"):
                    setattr(s, leaf, json.loads(payload))
            except json.JSONDecodeError:
                return  # not a ranged sensor's payload: ignored, not a crash
            s.updated_s = time.time()
        changed.set()

    client = _client(args, on_message, on_connect)
    if tls:
        ctx = ssl.create_default_context(cafile=args.ca_file) if args.ca_file else ssl.create_default_context()
        client.tls_set_context(ctx)
    try:
        client.connect(host, port, keepalive=30)
    except (OSError, ssl.SSLError) as e:
        raise Failure(f"--mqtt: cannot connect to {host}:{port}: {getattr(e, 'strerror', None) or e}") from e
    client.loop_start()
    t_end = time.monotonic() + args.seconds if args.seconds else None
    printed = 0
    live = None
    if not args.json:
        from rich.console import Console
        from rich.live import Live

        live = Live(_table({}), console=Console(), refresh_per_second=4)
        live.start()
    try:
        while True:
            if refused:
                raise Failure(f"--mqtt: the broker refused the connection ({refused[0]}): check --username and "
                              "--password-file")
            if changed.wait(0.25):
                changed.clear()
                with lock:
                    rows = {k: s.row() for k, s in sorted(sensors.items())}
                if args.json:
                    for row in rows.values():
                        print(json.dumps(row), flush=True)
                        printed += 1
                elif live:
                    live.update(_table(rows))
                    printed += 1
            if args.count and printed >= args.count:
                break
            if t_end and time.monotonic() > t_end:
                break
    except KeyboardInterrupt:
        pass
    finally:
        if live:
            live.stop()
        client.loop_stop()
        client.disconnect()
    if not sensors:
        print(f"rangecfg: no sensor reported on mqtt://{host}:{port} (topics ranged/+/...)", file=sys.stderr)
        return 1
    return 0


def _table(rows: dict[str, dict[str, Any]]) -> Any:
    from rich.table import Table

    t = Table(title=f"ranged sensors: {len(rows)}")
    for col in ("sensor", "state", "nearest m", "alarms", "faults", "counts (in/out)"):
        t.add_column(col)
    for sid, r in rows.items():
        state = r["state"] if r["state"] == "online" else f"[red]{r['state']}[/red]"
        faults = "\n".join(f"{f}: {r['fault_causes'].get(f, '')}".rstrip(": ") for f in r["faults"]) or "none"
        counts = ", ".join(f"{k} {v['in']}/{v['out']}" for k, v in r["counts"].items()) or "-"
        nearest = "-" if r["nearest_m"] is None else f"{r['nearest_m']:.3f}"
        t.add_row(sid, state, nearest, ", ".join(r["alarms"]) or "clear", faults, counts)
    return t
