"""The second reader of ranged's config schema (config.schema.json, the file the daemon embeds).

Same verdicts as `ranged --check-config`: every problem as FILE:LINE: key: message, the same keys and
lines (the tests run both readers over the same good and bad files). Lines are found from the text,
since tomllib gives values only.
"""

from __future__ import annotations

import json
import math
import os
import re
import socket
import stat
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any


def schema() -> dict[str, Any]:
    return json.loads(resources.files("rangecfg").joinpath("config.schema.json").read_text(encoding="utf-8"))


@dataclass(frozen=True)
class Problem:
    file: str
    line: int
    key: str
    message: str
    # A warning does not refuse the config: what start-up runs with as a fault (a calibration not made yet, a
    # camera not there now) or a setting that is allowed but likely a mistake (a warn zone inside its stop zone).
    warning: bool = False

    def format(self) -> str:
        # A key can be as long as the file (a careless paste): its start names it well enough.
        key = self.key if len(self.key) <= 80 else f"{self.key[:60]}... ({len(self.key)} characters)"
        return f"{self.file}:{self.line}: {key}: {'warning: ' if self.warning else ''}{self.message}"


class Lines:
    """Line numbers of tables and keys, from the text: headers, array elements, keys within each."""

    HEADER = re.compile(r"^\s*(\[\[?)\s*([A-Za-z0-9_.\-\"' ]+?)\s*\]\]?\s*(#.*)?$")
    KEY = re.compile(r"^\s*([A-Za-z0-9_\-]+|\"[^\"]*\")\s*=")

    def __init__(self, text: str) -> None:
        self.tables: dict[tuple[str, int], int] = {}  # (table, index or -1) -> header line
        self.keys: dict[tuple[str, int, str], int] = {}
        counts: dict[str, int] = {}
        current = ("", -1)
        in_multiline = None
        for n, line in enumerate(text.splitlines(), start=1):
            if in_multiline:
                if in_multiline in line:
                    in_multiline = None
                continue
            m = self.HEADER.match(line)
            if m and not self.KEY.match(line):
                name = m.group(2).replace('"', "").replace("'", "").replace(" ", "")
                if m.group(1) == "[[":
                    idx = counts.get(name, 0)
                    counts[name] = idx + 1
                    current = (name, idx)
                else:
                    current = (name, -1)
                self.tables.setdefault(current, n)
                continue
            k = self.KEY.match(line)
            if k:
                self.keys.setdefault((current[0], current[1], k.group(1).strip('"')), n)
                for q in ('"""', "'''"):
                    if line.count(q) == 1:
                        in_multiline = q

    def table(self, name: str, idx: int = -1) -> int:
        return self.tables.get((name, idx), 0)

    def key(self, table: str, idx: int, key: str) -> int:
        return self.keys.get((table, idx, key), 0)


def _fmt(x: float) -> str:
    # As C++'s ostream << double: up to 6 significant digits, no trailing zeros.
    s = f"{x:.6g}"
    return s


def _range_hint(spec: dict) -> str:
    if "values" in spec:
        return " (one of" + _enum_hint(spec) + ")"
    lo = _fmt(spec["min"]) if "min" in spec else (f"above {_fmt(spec['min_exclusive'])}" if "min_exclusive" in spec
                                                    else "")
    hi = _fmt(spec["max"]) if "max" in spec else ""
    if not lo and not hi:
        return ""
    return f" ({lo or 'up'} to {hi or 'any'})"


def _enum_hint(spec: dict) -> str:
    return "".join((" " if i == 0 else ", ") + json.dumps(v) for i, v in enumerate(spec.get("values", [])))


def _suggest(name: str, keys: dict) -> str:
    if len(name) > 64:  # no key is this long, so it is no typo of one (and the distance costs its length squared)
        return ""

    def dist(a: str, b: str) -> int:
        prev = list(range(len(b) + 1))
        for i in range(1, len(a) + 1):
            cur = [i] + [0] * len(b)
            for j in range(1, len(b) + 1):
                cur[j] = min(prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (a[i - 1] != b[j - 1]))
            prev = cur
        return prev[len(b)]

    best, best_d = "", 3
    for k in keys:
        d = dist(name, k)
        if d < best_d:
            best, best_d = k, d
    return f' (did you mean "{best}"?)' if best else ""


def _item_bound(spec: dict, name: str, i: int, dflt: float) -> float:
    b = spec.get(name)
    if b is None:
        return dflt
    return (b[i] if i < len(b) else dflt) if isinstance(b, list) else b


def broker_problem(url: str) -> str | None:
    """An MQTT broker URL as the daemon reads it (parse_broker_url in firmware/src/net/endpoint.cpp): syntax
    only, the broker is resolved when the daemon connects."""
    defaults = {"mqtt://": "1883", "mqtts://": "8883"}
    scheme = next((s for s in defaults if url.startswith(s)), None)
    if scheme is None:
        return f'"{url}": expected mqtt://HOST[:PORT] or mqtts://HOST[:PORT]'
    rest, port = url[len(scheme):], defaults[scheme]
    rest = rest[:-1] if rest.endswith("/") else rest
    if not rest or any(c in rest for c in "/?#@"):
        return f'"{url}": expected mqtt://HOST[:PORT] or mqtts://HOST[:PORT] (no path, user or query)'
    colon = rest.rfind(":")
    has_port = colon >= 0 and "]" not in rest[colon:] and (rest.startswith("[") or rest.find(":") == colon)
    return endpoint_problem(rest if has_port else f"{rest}:{port}", resolve=False)


def endpoint_problem(text: str, resolve: bool = True) -> str | None:
    """HOST:PORT as the daemon binds it (firmware/src/net/endpoint.cpp): None when it parses and resolves
    (or, with resolve=False, when it parses)."""
    expected = f'expected HOST:PORT (IPv6 in brackets, [::1]:502) with a port of 1 to 65535, found "{text}"'
    host, colon, port = text.rpartition(":")
    if not colon or not host or not port.isdigit() or len(port) > 5 or not 1 <= int(port) <= 65535:
        return expected
    if host.startswith("["):
        inner = host[1:-1] if host.endswith("]") else ""
        try:
            socket.inet_pton(socket.AF_INET6, inner)
        except OSError:
            return f'"{host}" is not an IPv6 address in brackets'
        host = inner
    elif ":" in host:
        return f"an IPv6 address must be in brackets: [{host}]:{port}"
    elif re.fullmatch(r"[0-9.]+", host):
        try:
            socket.inet_pton(socket.AF_INET, host)
        except OSError:
            return f'"{host}" is not an IPv4 address (four numbers of 0 to 255)'
    elif len(host) > 253 or not re.fullmatch(r"[A-Za-z0-9.\-]+", host):
        return f'"{host}" is not a host name or an IP address'
    if not resolve:
        return None
    try:
        found = socket.getaddrinfo(host, int(port), type=socket.SOCK_STREAM,
                                   flags=socket.AI_PASSIVE | socket.AI_NUMERICSERV)
    except (socket.gaierror, UnicodeError) as e:
        return f'"{host}" does not resolve: {e.strerror if isinstance(e, socket.gaierror) else e}'
    if not any(f[0] in (socket.AF_INET, socket.AF_INET6) for f in found):
        return f'"{host}" has no IPv4 or IPv6 address'
    return None


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_num(v: Any) -> bool:
    return (isinstance(v, (int, float))) and not isinstance(v, bool)


class Checker:
    def __init__(self, file: str, lines: Lines) -> None:
        self.pixel_max = schema()["limits"]["pixel_max"]
        self.file, self.lines = file, lines
        self.problems: list[Problem] = []

    def warn(self, line: int, key: str, message: str) -> None:
        self.problems.append(Problem(self.file, line, key, message, True))

    def add(self, line: int, key: str, message: str) -> None:
        self.problems.append(Problem(self.file, line, key, message))

    def value(self, v: Any, spec: dict, key: str, line: int) -> bool:
        t = spec["type"]
        if t in ("string", "path", "endpoint", "enum"):
            if not isinstance(v, str):
                self.add(line, key, "expected a string" + _enum_hint(spec))
                return False
            if t == "enum":
                if v in spec["values"]:
                    return True
                self.add(line, key, f'"{v}" is not one of' + _enum_hint(spec))
                return False
            if t == "endpoint":
                why = endpoint_problem(v)
                if why:
                    self.add(line, key, why)
                return why is None
            if not v:
                self.add(line, key, "expected a non-empty string")
                return False
            # A source URI names its kind (the daemon refuses any other at start): "/dev/video0" is not one.
            schemes = spec.get("schemes")
            if schemes and not any(v.startswith(x) for x in schemes):
                hint = ", ".join(schemes[:-1]) + " or " + schemes[-1] if len(schemes) > 1 else schemes[0]
                self.add(line, key, f'"{v}": expected a URI starting with {hint}')
                return False
            if spec.get("identifier") and not re.fullmatch(r"[A-Za-z][A-Za-z0-9_\-]*", v):
                self.add(line, key, f"\"{v}\" must be letters, digits, '_' or '-', starting with a letter")
                return False
            return True
        if t in ("integer", "number"):
            if (t == "integer" and not _is_int(v)) or (t == "number" and not _is_num(v)):
                self.add(line, key, ("expected an integer" if t == "integer" else "expected a number") +
                         _range_hint(spec))
                return False
            x = float(v)
            if not math.isfinite(x):
                self.add(line, key, "expected a finite number")
                return False
            if "values" in spec:
                if x in [float(a) for a in spec["values"]]:
                    return True
                self.add(line, key, f"{_fmt(x)} is not one of" + _enum_hint(spec))
                return False
            low = ("min" in spec and x < spec["min"]) or ("min_exclusive" in spec and x <= spec["min_exclusive"])
            if low or ("max" in spec and x > spec["max"]):
                self.add(line, key, "expected" + _range_hint(spec) + f", found {_fmt(x)}")
                return False
            if t == "integer" and "multiple_of" in spec and int(x) % spec["multiple_of"] != 0:
                self.add(line, key, f"expected a multiple of {spec['multiple_of']}, found {_fmt(x)}")
                return False
            if t == "integer" and spec.get("odd") and int(x) % 2 == 0:
                self.add(line, key, f"expected an odd number, found {_fmt(x)}")
                return False
            return True
        if t == "boolean":
            if not isinstance(v, bool):
                self.add(line, key, "expected true or false")
                return False
            return True
        if t in ("int_array", "number_array", "string_array"):
            if not isinstance(v, list):
                self.add(line, key, "expected an array")
                return False
            if "length" in spec and len(v) != spec["length"]:
                self.add(line, key, f"expected {spec['length']} items, found {len(v)}")
                return False
            ok = True
            for i, item in enumerate(v):
                ik = f"{key}[{i}]"
                if t == "string_array":
                    if not isinstance(item, str):
                        self.add(line, ik, "expected a string")
                        ok = False
                    continue
                if (t == "int_array" and not _is_int(item)) or (t == "number_array" and not _is_num(item)):
                    self.add(line, ik, "expected an integer" if t == "int_array" else "expected a number")
                    ok = False
                    continue

                lo, hi = _item_bound(spec, "item_min", i, -1e300), _item_bound(spec, "item_max", i, 1e300)
                if item < lo or item > hi:
                    self.add(line, ik, f"expected {_fmt(lo)} to {_fmt(hi)}, found {_fmt(item)}")
                    ok = False
            return ok
        if t == "int_array_list":
            if not isinstance(v, list):
                self.add(line, key, "expected an array of arrays")
                return False
            inner = dict(spec, type="int_array")
            ok = True
            for i, item in enumerate(v):
                ok = self.value(item, inner, f"{key}[{i}]", line) and ok
            return ok
        if t == "point_px":
            return self.point(v, key, line)
        if t == "polygon_px":
            if not isinstance(v, list) or len(v) < 3:
                self.add(line, key, "expected an array of at least 3 points [[x, y], ...]")
                return False
            ok = True
            for i, p in enumerate(v):
                ok = self.point(p, f"{key}[{i}]", line) and ok
            return ok
        self.add(line, key, f"schema error: unknown type {t}")
        return False

    def point(self, v: Any, key: str, line: int) -> bool:
        if not isinstance(v, list) or len(v) != 2 or not all(_is_num(x) for x in v):
            self.add(line, key, "expected a point [x, y] in pixels")
            return False
        if not all(math.isfinite(x) for x in v):
            self.add(line, key, "pixel coordinates must be finite numbers")
            return False
        if v[0] < 0 or v[1] < 0:
            self.add(line, key, "pixel coordinates must not be negative")
            return False
        top = self.pixel_max
        if v[0] > top or v[1] > top:
            self.add(line, key, f"pixel coordinates must be at most {_fmt(top)}, found [{_fmt(v[0])}, {_fmt(v[1])}]")
            return False
        return True

    def table(self, t: dict, spec: dict, prefix: str, tname: str, idx: int) -> None:
        keys = spec["keys"]
        for k, v in t.items():
            line = self.lines.key(tname, idx, k)
            full = f"{prefix}.{k}"
            if k not in keys:
                self.add(line, full, "unknown key" + _suggest(k, keys))
                continue
            self.value(v, keys[k], full, line)
        for k, s in keys.items():
            if s.get("required") and k not in t:
                self.add(self.lines.table(tname, idx), f"{prefix}.{k}", "required key is missing")


def _get(t: dict | None, spec: dict, key: str) -> Any:
    """A value if valid-typed, else the schema default (as the daemon's View)."""
    s = spec["keys"][key]
    v = (t or {}).get(key)
    typ = s["type"]
    if typ in ("string", "path", "enum", "endpoint") and isinstance(v, str):
        return v
    if typ in ("integer", "number") and _is_num(v):
        return v
    if typ == "boolean" and isinstance(v, bool):
        return v
    if typ in ("int_array", "number_array", "string_array", "point_px", "polygon_px") and isinstance(v, list):
        return v
    return s.get("default")


def _typed(v: Any, spec: dict) -> Any:
    """A value of the key's schema type, else None ("" too): what a rule counts as given."""
    t = spec["type"]
    ok = (_is_num(v) if t in ("integer", "number") else isinstance(v, bool) if t == "boolean"
          else isinstance(v, str) if t in ("string", "path", "endpoint", "enum") else isinstance(v, list))
    return v if ok and v != "" else None


def _apply_rules(root: dict, chk: Checker, sch: dict) -> None:
    """The schema's "rules" (its "rules_doc" says how they read); the daemon's Rules reads them the same way."""
    T, L = sch["tables"], chk.lines

    def split(p: str) -> tuple[str, bool, str]:  # "zone[].source" -> ("zone", True, "source")
        if "[]" in p:
            t, _, k = p.partition("[]")
            return t, True, k[1:]
        return (p, False, "") if p in T else (p.rpartition(".")[0], False, p.rpartition(".")[2])

    def table(t: str, each: bool, i: int) -> tuple[dict | None, int]:  # the table and its Lines index
        node: Any = root
        for part in t.split("."):
            node = node.get(part) if isinstance(node, dict) else None
        if not isinstance(node, list):
            return (node if isinstance(node, dict) else None), -1
        idx = i if each else 0
        ok = all(isinstance(x, dict) for x in node) and idx < len(node)
        return (node[idx] if ok else None), idx

    def value(p: str, i: int, default: bool = False) -> Any:
        t, each, k = split(p)
        tab, _ = table(t, each, i)
        if not k:
            return True if tab is not None else None
        spec = T[t]["keys"][k]
        v = _typed((tab or {}).get(k), spec)
        return spec.get("default") if v is None and default else v

    def holds(c: Any, i: int) -> bool:
        if isinstance(c, str):
            return value(c, i) is not None
        (p, want), = c.items()
        return value(p, i, True) == want

    def key(p: str, i: int) -> str:
        t, each, k = split(p)
        if each:
            n = (table(t, True, i)[0] or {}).get("name")
            t = f"{t}.{n if isinstance(n, str) and n else i}"
        return f"{t}.{k}" if k else t

    def line(p: str, i: int) -> int:
        t, each, k = split(p)
        tab, idx = table(t, each, i)
        if tab is None:
            return 1
        return L.key(t, idx, k) if k and value(p, i) is not None else L.table(t, idx)

    def count(t: str) -> int:
        arr = root.get(t)
        return len(arr) if isinstance(arr, list) and all(isinstance(x, dict) for x in arr) else 0

    def listed(x: Any) -> list:
        return x if isinstance(x, list) else [] if x is None else [x]

    def report(rule: dict, at: str, i: int, v: str = "") -> None:
        chk.add(line(rule.get("line", rule.get("at", at)), i), key(rule.get("key", rule.get("at", at)), i),
                rule["message"].replace("{value}", v))

    for rule in sch.get("rules", []):
        scope = json.dumps({k: v for k, v in rule.items() if k not in ("to", "message")})
        each = re.search(r'"(\w+)\[\]', scope)
        seen: list = []
        targets = [value(rule["to"], j) for j in range(count(split(rule["to"])[0]))] if "refers" in rule else []
        for i in range(count(each.group(1))) if each else [-1]:
            if not all(holds(c, i) for c in listed(rule.get("if"))):
                continue
            kind = next((k for k in ("requires", "one_of", "excludes") if k in rule), None)
            if kind:
                items = listed(rule[kind])
                hit = [c if isinstance(c, str) else next(iter(c)) for c in items
                       if holds(c, i) == (kind == "excludes")]
                if hit and (kind != "one_of" or len(hit) == len(items)):
                    report(rule, hit[0], i)
            elif "not_above" in rule:
                a, b = (value(p, i, True) for p in rule["not_above"])
                if _is_num(a) and _is_num(b) and a > b:
                    report(rule, rule["not_above"][0], i)
            elif "unique" in rule:
                v = value(rule["unique"], i)
                if v is not None and v in seen:
                    report(rule, rule["unique"], i, str(v))
                seen.append(v)
            elif "refers" in rule:
                for x in listed(value(rule["refers"], i)):
                    if isinstance(x, str) and x not in targets:
                        report(rule, rule["refers"], i, x)
            else:
                chk.add(1, "(schema)", "schema error: unknown rule " +
                        json.dumps(rule, sort_keys=True, separators=(",", ":"), ensure_ascii=False))


def _rules(root: dict, chk: Checker, sch: dict) -> None:
    """The rules across keys that need code; the rest are data in the schema (_apply_rules)."""
    T = sch["tables"]
    L = chk.lines
    objs = [o for o in root.get("object", []) if isinstance(o, dict)] if isinstance(root.get("object"), list) else []
    zones = [z for z in root.get("zone", []) if isinstance(z, dict)] if isinstance(root.get("zone"), list) else []
    lines = [x for x in root.get("line", []) if isinstance(x, dict)] if isinstance(root.get("line"), list) else []
    outputs = root.get("outputs") if isinstance(root.get("outputs"), dict) else {}

    def names(items: list[dict]) -> list[str]:
        return [i.get("name") if isinstance(i.get("name"), str) else "" for i in items]

    onames = names(objs)
    for i, o in enumerate(objs):
        k = f"object.{onames[i] or i}"
        if _get(o, T["object"], "method") == "marker" and _is_int(o.get("marker_id")):
            d = _get(o, T["object"], "marker_dictionary")
            size = sch.get("marker_dictionaries", {}).get(d)
            if isinstance(size, int) and o["marker_id"] >= size:
                chk.add(L.key("object", i, "marker_id"), k + ".marker_id",
                        f"expected 0 to {size - 1} (dictionary {d} has {size} markers), found {o['marker_id']}")
        if _get(o, T["object"], "method") != "hsv" or "hsv_min" not in o or "hsv_max" not in o:
            continue
        for r, x in enumerate(o.get("hsv_ranges", []) if isinstance(o.get("hsv_ranges"), list) else []):
            if isinstance(x, list) and len(x) == 6 and all(_is_int(y) for y in x) and (x[1] > x[4] or x[2] > x[5]):
                chk.add(L.key("object", i, "hsv_ranges"), f"{k}.hsv_ranges[{r}]",
                        "saturation or value range is inverted (min above max)")
        lo, hi = o["hsv_min"], o["hsv_max"]
        if isinstance(lo, list) and isinstance(hi, list) and len(lo) == 3 and len(hi) == 3 and \
                all(_is_num(x) for x in lo + hi):
            if lo[1] > hi[1]:
                chk.add(L.key("object", i, "hsv_min"), k + ".hsv_min", "saturation range is inverted (min above max)")
            if lo[2] > hi[2]:
                chk.add(L.key("object", i, "hsv_min"), k + ".hsv_min", "value range is inverted (min above max)")
    mqtt = outputs.get("mqtt") if isinstance(outputs.get("mqtt"), dict) else None
    if mqtt is not None:
        # An unknown scheme is the schema's problem ("schemes"); the rest of the URL is checked here.
        b = mqtt.get("broker")
        if isinstance(b, str) and (b.startswith("mqtt://") or b.startswith("mqtts://")):
            why = broker_problem(b)
            if why:
                chk.add(L.key("outputs.mqtt", -1, "broker"), "outputs.mqtt.broker", why)
        if not (isinstance(b, str) and b.startswith("mqtts://")):
            for k in ("ca_file", "cert_file", "key_file"):
                if k in mqtt:
                    chk.add(L.key("outputs.mqtt", -1, k), f"outputs.mqtt.{k}",
                            f"TLS files need an mqtts:// broker (the broker is {b if isinstance(b, str) else ''})")
    gpio = outputs.get("gpio") if isinstance(outputs.get("gpio"), dict) else None
    users: dict[int, str] = {}

    def claim(g: Any, user: str, line: int) -> None:
        if not _is_int(g):
            return
        if g in users:
            chk.add(line, user, f"gpio line {g} is already used by {users[g]}")
        else:
            users[g] = user

    znames = names(zones)
    for i, z in enumerate(zones):
        if _is_num(z.get("gpio_line")):
            claim(z.get("gpio_line"), f"zone.{znames[i] or i}.gpio_line", L.key("zone", i, "gpio_line"))
    if gpio is not None:
        for key in ("fault_line", "heartbeat_line", "reset_line", "count_reset_line"):
            if _is_num(gpio.get(key)):
                claim(gpio.get(key), f"outputs.gpio.{key}", L.key("outputs.gpio", -1, key))
    # A warn zone at or inside a stop zone that watches the same things never warns first: allowed, but said.
    def watched(z: dict) -> tuple[Any, Any, Any]:
        return _get(z, T["zone"], "source"), z.get("region_px"), z.get("objects")

    for i, w in enumerate(zones):
        if _get(w, T["zone"], "kind") != "warn" or not _is_num(w.get("distance_m")):
            continue
        for s in zones:
            if _get(s, T["zone"], "kind") != "stop" or not _is_num(s.get("distance_m")):
                continue
            (ws, wr, wo), (ss, sr, so) = watched(w), watched(s)
            shared = not wo or not so or bool(set(wo) & set(so))
            if ws != ss or (wr or []) != (sr or []) or not shared or w["distance_m"] > s["distance_m"]:
                continue
            chk.warn(L.key("zone", i, "distance_m"), f"zone.{znames[i]}.distance_m",
                     f"the warn zone ({w['distance_m']:.3f} m) is not beyond stop zone \"{s.get('name')}\" "
                     f"({s['distance_m']:.3f} m): the stop alarm comes first and this zone never warns; set "
                     f"distance_m above {s['distance_m']:.3f}")
            break
    lnames = names(lines)
    for i, ln in enumerate(lines):
        a, b = _get(ln, T["line"], "from_px"), _get(ln, T["line"], "to_px")
        pa = a if isinstance(a, list) and len(a) == 2 else [0, 0]
        pb = b if isinstance(b, list) and len(b) == 2 else [0, 0]
        if pa == pb:
            chk.add(L.table("line", i), f"line.{lnames[i]}.to_px", "a line needs two different points")


def _too_deep(text: str, limit: int) -> int | None:
    """The line where arrays and inline tables nest deeper than `limit` (toml++'s TOML_MAX_NESTED_VALUES, which
    the daemon enforces), or None. tomllib has no such limit: it recurses until Python's stack runs out."""
    depth, line, i, n, in_value = 0, 1, 0, len(text), False
    while i < n:
        c = text[i]
        if c == "\n":
            line += 1
            in_value = in_value and depth > 0
        elif c == "#":
            while i < n and text[i] != "\n":
                i += 1
            continue
        elif c in "\"'":
            close = c * 3 if text.startswith(c * 3, i) else c
            j = i + len(close)
            while j < n and not text.startswith(close, j) and (len(close) == 3 or text[j] != "\n"):
                j += 2 if c == '"' and text[j] == "\\" else 1
            line += text.count("\n", i, j)
            i = j + len(close)
            continue
        elif c == "=" and depth == 0:
            in_value = True
        elif c in "[{" and in_value:
            depth += 1
            if depth > limit:
                return line
        elif c in "]}" and depth > 0:
            depth -= 1
        i += 1
    return None


def check_text(text: str, file: str) -> list[Problem]:
    sch = schema()
    T = sch["tables"]
    text = text.removeprefix("\ufeff")  # a UTF-8 byte order mark (Windows editors write one), as toml++ allows
    deep = _too_deep(text, sch["limits"]["nesting_depth"])
    if deep is not None:
        return [Problem(file, deep, "(syntax)",
                        f"values nested deeper than {sch['limits']['nesting_depth']} (arrays and inline tables)")]
    try:
        root = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        m = re.search(r"line (\d+)", str(e))
        return [Problem(file, int(m.group(1)) if m else 0, "(syntax)", str(e))]
    except RecursionError:  # nesting the scan above did not see; never a traceback
        return [Problem(file, 0, "(syntax)", "values nested too deeply")]
    lines = Lines(text)
    chk = Checker(file, lines)
    for name, v in root.items():
        tline = lines.table(name) or lines.table(name, 0) or lines.key("", -1, name)
        if name == "outputs":
            if not isinstance(v, dict):
                chk.add(tline, name, "expected a table [outputs.*]")
                continue
            for sub, sv in v.items():
                full = f"outputs.{sub}"
                sline = lines.table(full) or lines.key("outputs", -1, sub)
                if full not in T:
                    known = ", ".join(sorted(t for t in T if t.startswith("outputs.")))
                    chk.add(sline, full, f"unknown table (known: {known})")
                elif not isinstance(sv, dict):
                    chk.add(sline, full, f"expected a table [{full}]")
                else:
                    chk.table(sv, T[full], full, full, -1)
            continue
        if name not in T:
            chk.add(tline, name, "unknown table")
            continue
        spec = T[name]
        if spec["kind"] == "table":
            if not isinstance(v, dict):
                chk.add(tline, name, f"expected a table [{name}]")
                continue
            chk.table(v, spec, name, name, -1)
        else:
            if not isinstance(v, list) or not all(isinstance(x, dict) for x in v) or not v:
                chk.add(tline, name, f"expected one or more [[{name}]] tables")
                continue
            if len(v) > spec.get("max_items", 1000):
                chk.add(tline, name, f"at most {spec['max_items']} [[{name}]] tables are allowed, found {len(v)}")
            for i, item in enumerate(v):
                label = item["name"] if isinstance(item.get("name"), str) else str(i)
                chk.table(item, spec, f"{name}.{label}", name, i)
    _apply_rules(root, chk, sch)
    _rules(root, chk, sch)
    return sorted(chk.problems, key=lambda p: p.line)


_STOL = re.compile(r"[ \t\n\v\f\r]*[+-]?[0-9]+")  # what std::stol reads whole (the daemon's parse_int)


def source_problem(uri: str) -> tuple[str | None, str | None, tuple[int, int] | None]:
    """What the daemon's check_source_uri says of a source URI without opening it: (error, not present now, the
    size of one view the URI asks for)."""
    if uri.startswith("file:"):
        path = uri[5:]
        if any(c in path for c in "*?["):
            import glob
            return (None if glob.glob(path) else f"file:{path}: no image matches the pattern"), None, None
        try:
            mode = os.stat(path).st_mode
        except OSError:
            return f"file:{path}: no such file", None, None
        if not (stat.S_ISREG(mode) or stat.S_ISFIFO(mode) or stat.S_ISCHR(mode)):
            return f"file:{path}: not a file, a FIFO or a device", None, None
        return None, None, None
    if uri.startswith("sbs:"):
        err, absent, size = source_problem(uri[4:])
        return err, absent, (size[0] // 2, size[1]) if size else None
    scheme = next((s for s in ("v4l2", "libcamera") if uri.startswith(s + ":")), None)
    if scheme is None:
        return f'"{uri}": unknown source; expected file:PATH, sbs:URI, v4l2:DEVICE or libcamera:INDEX', None, None
    spec = uri[len(scheme) + 1:]
    table = schema()["source_uris"][scheme]
    options = table["options"]
    head, q, query = spec.partition("?")
    values: dict[str, int] = {}
    if q:
        for item in query.split("&"):
            key, _, value = item.partition("=")
            opt = next((o for o in options if o["key"] == key), None)
            if opt is None:
                keys = [o["key"] for o in options]
                return (f'{uri}: unknown option "{key}"; expected {", ".join(keys[:-1])} or {keys[-1]}', None, None)
            if opt["type"] == "integer":
                ok = bool(_STOL.fullmatch(value)) and opt["min"] <= int(value) <= opt["max"]
                if ok:
                    values[key] = int(value)
            elif opt["type"] == "number":
                # Digits with one optional fraction (1, 2.5), as the daemon's reader takes them.
                ok = bool(re.fullmatch(r"[0-9]+(\.[0-9]+)?", value)) and opt["min"] <= float(value) <= opt["max"]
            else:
                ok = value in opt["values"]
            if not ok:
                return f"{uri}: option {key}={value}: expected {opt['expected']}", None, None
    if not head:
        return f"{scheme}:{spec}: {table['no_head']}", None, None
    size = (values.get("width", 640), values.get("height", 480)) if "width" in values or "height" in values else None
    if scheme == "libcamera":
        return None, None, size
    device = "/dev/video" + head if head.isdigit() and head.isascii() else head
    try:
        mode = os.stat(device).st_mode
    except OSError:
        return None, f"{device}: no such device now", size
    if not stat.S_ISCHR(mode):
        return f"{uri}: {device} is not a device", None, size
    return None, None, size


def check_files(text: str, file: str) -> list[Problem]:
    """What --check-config also checks (check_referenced_files in the daemon): the source URIs, the calibration
    files the config names, the stereo minimum range, the state folder."""
    import cv2

    root = tomllib.loads(text)
    lines = Lines(text)
    base = Path(file).resolve().parent
    out: list[Problem] = []

    def path_of(v: str) -> Path:
        p = Path(v)
        return p if p.is_absolute() else base / p

    def add(table: str, key: str, message: str, warning: bool = False, idx: int = -1, name: str = "") -> None:
        out.append(Problem(file, lines.key(table, idx, key), f"{table}.{name + '.' if name else ''}{key}", message,
                           warning))

    def source(table: str, key: str, t: dict) -> tuple[int, int] | None:
        if not isinstance(t.get(key), str) or not t[key]:
            return None
        err, absent, size = source_problem(t[key])
        if err:
            add(table, key, err)
        elif absent:
            add(table, key, f"{absent}; the daemon starts with fault camera_lost (outputs off) and opens it when it "
                            "appears; check the cable, and name it by /dev/v4l/by-id/ (ls -l /dev/v4l/by-id)", True)
        return size

    def missing(table: str, p: Path, next_step: str) -> bool:
        if p.exists():
            return False
        add(table, "calibration", f"{p}: calibration file not made yet; the daemon starts with fault no_calibration "
                                  f"(outputs off) until it exists: {next_step}", True)
        return True

    def size_matches(table: str, p: Path, calibrated: tuple[int, int], source_key: str,
                     asked: tuple[int, int] | None) -> None:
        if asked and asked != calibrated:
            add(table, "calibration", f"{p}: calibrated for {calibrated[0]}x{calibrated[1]} but {source_key} asks for "
                                      f"{asked[0]}x{asked[1]}; calibrate at that size or change the URI's width and "
                                      "height")

    mono_px: tuple[tuple[int, int], str] | None = None
    stereo_px: tuple[tuple[int, int], str] | None = None
    cam = root.get("camera", {})
    if isinstance(cam, dict) and cam:
        asked = source("camera", "source", cam)
        if asked:
            mono_px = (asked, "camera.source asks for it")
        if isinstance(cam.get("calibration"), str):
            p = path_of(cam["calibration"])
            if not missing("camera", p, "run `rangecfg calibrate mono` or `rangecfg focal`"):
                cal = read_mono_calibration(p, cv2)
                if isinstance(cal, str):
                    add("camera", "calibration", cal)
                else:
                    size_matches("camera", p, cal, "camera.source", asked)
                    mono_px = (cal, "the size camera.calibration is for")
    st = root.get("stereo", {})
    if isinstance(st, dict) and st:
        asked = source("stereo", "source", st)
        left, right = source("stereo", "left", st), source("stereo", "right", st)
        asked = asked or left or right
        if asked:
            stereo_px = (asked, "the stereo source asks for it")
        if isinstance(st.get("calibration"), str):
            p = path_of(st["calibration"])
            if not missing("stereo", p, "run `rangecfg calibrate stereo`"):
                sc = read_stereo_calibration(p, cv2)
                if isinstance(sc, str):
                    add("stereo", "calibration", sc)
                else:
                    size, focal_px, baseline_m = sc
                    size_matches("stereo", p, size, "stereo.left" if not st.get("source") else "stereo.source", asked)
                    stereo_min_range(root, focal_px, baseline_m, add)
                    stereo_px = (size, "the size stereo.calibration is for")
    regions_inside(root, mono_px, stereo_px, add)
    outputs = root.get("outputs", {})
    gpio = outputs.get("gpio") if isinstance(outputs, dict) else None
    if isinstance(gpio, dict):
        # A chip named by path or as gpiochipN must be there (a label is looked up by libgpiod at start).
        chip = gpio.get("chip", schema()["tables"]["outputs.gpio"]["keys"]["chip"].get("default", "gpiochip0"))
        if isinstance(chip, str):
            numbered = re.fullmatch(r"gpiochip[0-9]+", chip) is not None
            node = chip if chip.startswith("/") else f"/dev/{chip}" if numbered else ""
            if node and not os.path.exists(node):
                out.append(Problem(file, lines.key("outputs.gpio", -1, "chip"), "outputs.gpio.chip",
                                   f'"{chip}": no such GPIO chip on this machine ({node}); gpiodetect lists the chips'))
    ser = outputs.get("serial") if isinstance(outputs, dict) else None
    if isinstance(ser, dict) and isinstance(ser.get("device"), str) and not os.path.exists(ser["device"]):
        out.append(Problem(file, lines.key("outputs.serial", -1, "device"), "outputs.serial.device",
                           f"{ser['device']}: no such serial device on this machine (ls -l /dev/serial/by-id lists "
                           "USB adapters by name)"))
    state = root.get("state", {})
    if isinstance(state, dict) and isinstance(state.get("path"), str):
        p = path_of(state["path"])
        if p.exists() and not p.is_dir():
            out.append(Problem(file, lines.key("state", -1, "path"), "state.path", f"{p}: exists and is not a folder"))
    return out


def regions_inside(root: dict, mono_px: tuple[tuple[int, int], str] | None,
                   stereo_px: tuple[tuple[int, int], str] | None, add: Any) -> None:
    """Every point of a region or line inside the image (its edges included), where its size is known now: a zone
    partly off the image never sees that part, a line off it never counts."""
    camera_px = mono_px or stereo_px
    T = schema()["tables"]

    def inside(table: str, key: str, points: Any, px: tuple[tuple[int, int], str], i: int, name: str) -> None:
        (w, h), whose = px
        for q in points if isinstance(points, list) else []:
            if not (isinstance(q, list) and len(q) == 2 and all(isinstance(v, (int, float)) for v in q)):
                continue
            if q[0] < 0 or q[1] < 0 or q[0] > w or q[1] > h:
                add(table, key, f"point [{q[0]:.0f}, {q[1]:.0f}] lies outside the {w}x{h} image ({whose}); x runs 0 "
                                f"to {w}, y 0 to {h}", idx=i, name=name)
                return

    def tables(name: str) -> list[tuple[int, dict]]:
        items = root.get(name)
        return [(i, t) for i, t in enumerate(items) if isinstance(t, dict)] if isinstance(items, list) else []

    for i, z in tables("zone"):
        stereo = _get(z, T["zone"], "source") == "stereo"
        px = stereo_px if stereo else camera_px
        if px:
            inside("zone", "region_px", z.get("region_px"), px, i, str(z.get("name", i)))
    if camera_px:
        for i, o in tables("object"):
            inside("object", "region_px", o.get("region_px"), camera_px, i, str(o.get("name", i)))
        for i, line in tables("line"):
            for key in ("from_px", "to_px"):
                inside("line", key, [line.get(key)], camera_px, i, str(line.get("name", i)))


def stereo_min_range(root: dict, focal_px: float, baseline_m: float, add: Any) -> None:
    """Nothing nearer than f * B / (min_disparity + num_disparities) can be matched: such a zone would never see
    what it guards."""
    T = schema()["tables"]
    st = root["stereo"]
    d = _get(st, T["stereo"], "min_disparity") + _get(st, T["stereo"], "num_disparities")
    min_m = focal_px * abs(baseline_m) / max(1, d)
    zones = root.get("zone") if isinstance(root.get("zone"), list) else []
    for i, z in enumerate(zones):
        if _get(z, T["zone"], "source") != "stereo" or _get(z, T["zone"], "distance_m") >= min_m:
            continue
        add("zone", "distance_m", f"{z['distance_m']:.3f} m is nearer than the matcher's minimum range {min_m:.3f} m "
                                  "(f*B / (min_disparity + num_disparities)); raise num_disparities or the distance",
            idx=i, name=z.get("name", str(i)))
    objects = root.get("object") if isinstance(root.get("object"), list) else []
    for i, o in enumerate(objects):
        m = o.get("max_distance_m") if isinstance(o, dict) else None
        if not isinstance(m, (int, float)) or isinstance(m, bool) or m > min_m:
            continue
        add("object", "max_distance_m", f"{m:.3f} m is not beyond the matcher's minimum range {min_m:.3f} m: the "
                                        "class could never be ranged; raise num_disparities or it",
            idx=i, name=o.get("name", str(i)))


def _open_calibration(p: Path, cv2: Any) -> Any:
    """The calibration file opened as the daemon opens it (open_calibration_file), or why not: OpenCV
    FileStorage (YAML, XML, JSON), or a ROS camera_info YAML, which has no "%YAML" line."""
    limit = 1 << 20
    try:
        size = p.stat().st_size
        if size > limit:
            return f"{p}: {size} bytes; a calibration file is at most {limit} bytes"
        text = p.read_bytes().decode("utf-8", errors="replace")
    except OSError as e:
        return f"{p}: cannot be read ({e.strerror})"
    # A ROS camera_info file is YAML with camera_matrix as a top-level key; anything else is parsed as it is.
    if not text.startswith("%YAML") and re.search(r"^camera_matrix:", text, re.MULTILINE):
        text = "%YAML:1.0\n---\n" + text
    try:
        fs = cv2.FileStorage(text, cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY)
    except (cv2.error, SystemError) as e:
        # OpenCV's parser error (the daemon prints the same words); the Python binding wraps it in SystemError.
        err = e if isinstance(e, cv2.error) else e.__cause__ or e.__context__
        why = getattr(err, "err", None) or "unreadable"
        return f"{p}: not a readable calibration file ({why})"
    if not fs.isOpened():
        return f"{p}: not an OpenCV FileStorage file"
    return fs


def _is_ros(fs: Any) -> bool:
    k = fs.getNode("camera_matrix")
    return k.isMap() and not k.getNode("data").empty() and k.getNode("dt").empty()


def _matrix(node: Any) -> Any:
    """A matrix as OpenCV writes it (!!opencv-matrix) or as ROS does ({rows, cols, data: [...]}); a str: why not."""
    import numpy as np

    if node.empty():
        return None
    if not node.isMap() or node.getNode("data").empty() or not node.getNode("dt").empty():
        return node.mat()
    rows, cols, data = int(node.getNode("rows").real()), int(node.getNode("cols").real()), node.getNode("data")
    values = []
    for i in range(data.size()):
        v = data.at(i)
        if not (v.isReal() or v.isInt()):
            return "data: a value is not a number"
        values.append(v.real())
    if rows <= 0 or cols <= 0 or rows * cols != len(values):
        return f"rows x cols ({rows}x{cols}) does not match the {len(values)} data values"
    return np.array(values, dtype=np.float64).reshape(rows, cols)


def read_mono_calibration(p: Path, cv2: Any) -> tuple[int, int] | str:
    """The image size a mono calibration holds for, or why the daemon cannot use it (load_mono_calibration)."""
    import numpy as np

    fs = _open_calibration(p, cv2)
    if isinstance(fs, str):
        return fs
    k, d = _matrix(fs.getNode("camera_matrix")), _matrix(fs.getNode("distortion_coefficients"))
    for m in (k, d):
        if isinstance(m, str):
            return f"{p}: malformed calibration ({m})"
    model = fs.getNode("distortion_model").string() if not fs.getNode("distortion_model").empty() else ""
    if model and model not in ("plumb_bob", "rational_polynomial"):
        return f'{p}: distortion_model: "{model}" is not supported; expected plumb_bob or rational_polynomial'
    if k is None:
        return f"{p}: camera_matrix: missing"
    if k.shape != (3, 3):
        return f"{p}: camera_matrix: expected a 3x3 matrix, found {k.shape[0]}x{k.shape[1]}"
    if not np.all(np.isfinite(k)) or k[0, 0] <= 0 or k[1, 1] <= 0:
        return f"{p}: camera_matrix: fx and fy must be finite and positive"
    if d is not None:
        if d.size not in (4, 5, 8, 12, 14):
            return f"{p}: distortion_coefficients: expected 4, 5, 8, 12 or 14 values, found {d.size}"
        if not np.all(np.isfinite(d)):
            return f"{p}: distortion_coefficients: values must be finite"
    w, h = fs.getNode("image_width").real(), fs.getNode("image_height").real()
    if not (w > 0 and h > 0):
        return f"{p}: image_width, image_height: missing or not positive"
    return int(w), int(h)


def read_stereo_calibration(p: Path, cv2: Any) -> tuple[tuple[int, int], float, float] | str:
    """(image size, rectified focal length in px, baseline in m) of a stereo calibration, or why the daemon
    cannot use it (load_stereo_calibration)."""
    import numpy as np

    fs = _open_calibration(p, cv2)
    if isinstance(fs, str):
        return fs
    if _is_ros(fs):
        return (f"{p}: a ROS camera_info file holds one camera; a stereo calibration is one file with M1, D1, M2, D2, "
                "R, T, R1, R2, P1, P2 and Q (rangecfg calibrate stereo writes it)")
    m: dict[str, Any] = {}
    for key, rows, cols in (("M1", 3, 3), ("D1", 1, 0), ("M2", 3, 3), ("D2", 1, 0), ("R", 3, 3), ("T", 3, 1),
                            ("R1", 3, 3), ("R2", 3, 3), ("P1", 3, 4), ("P2", 3, 4), ("Q", 4, 4)):
        x = fs.getNode(key).mat() if not fs.getNode(key).empty() else None
        if x is None or x.size == 0:
            return f"{p}: {key}: missing"
        if cols == 0:
            if x.size not in (4, 5, 8, 12, 14):
                return f"{p}: {key}: expected 4, 5, 8, 12 or 14 values, found {x.size}"
        elif x.ndim != 2 or x.shape != (rows, cols):
            shape = x.shape if x.ndim == 2 else (x.size, 1)
            return f"{p}: {key}: expected a {rows}x{cols} matrix, found {shape[0]}x{shape[1]}"
        if not np.all(np.isfinite(x)) or np.any(np.abs(x) > 1e12):
            return f"{p}: {key}: values must be finite"
        m[key] = x.astype(np.float64)
    w, h = fs.getNode("image_width").real(), fs.getNode("image_height").real()
    if not (w > 0 and h > 0):
        return f"{p}: image_width, image_height: missing or not positive"
    focal = m["P1"][0, 0]
    if not focal > 0:
        return f"{p}: P1: the rectified focal length must be positive"
    baseline = -m["P2"][0, 3] / m["P2"][0, 0] if m["P2"][0, 0] != 0 else float("nan")
    if not abs(baseline) > 1e-4:
        return f"{p}: P2: the baseline is zero (the two cameras are at one place)"
    return (int(w), int(h)), float(focal), float(baseline)


def _file_kind(mode: int) -> str:
    for test, kind in ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return kind
    return "not a regular file"


def read_config_bytes(path: str) -> bytes | str:
    """The file's bytes, read as the daemon reads them (read_config_file in loader.cpp), or why not: a regular
    file of at most limits.config_bytes, opened without blocking (a FIFO is refused, not waited on)."""
    limit = schema()["limits"]["config_bytes"]
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as e:
        return f"cannot open the config file: {e.strerror}"
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            return f"expected a regular file, found {_file_kind(st.st_mode)}"
        if st.st_size > limit:
            return f"{st.st_size} bytes; a config file is at most {limit} bytes"
        data = b""
        while True:
            chunk = os.read(fd, 8192)
            if not chunk:
                return data
            data += chunk
            if len(data) > limit:
                return f"over {limit} bytes; a config file is at most {limit} bytes"
    except OSError as e:
        return f"cannot read the config file: {e.strerror}"
    finally:
        os.close(fd)


def check_file(path: str) -> list[Problem]:
    data = read_config_bytes(path)
    if isinstance(data, str):
        return [Problem(path, 0, "(file)", data)]
    try:
        text = data.decode("utf-8").removeprefix("\ufeff")
    except UnicodeDecodeError as e:
        line = data.count(b"\n", 0, e.start) + 1
        return [Problem(path, line, "(syntax)", f"not UTF-8 text (byte {e.start + 1})")]
    problems = check_text(text, path)
    if not any(not p.warning for p in problems):
        problems += check_files(text, path)
    # Sorted by line as the daemon's check_config_file sorts them.
    return sorted(problems, key=lambda p: p.line)
