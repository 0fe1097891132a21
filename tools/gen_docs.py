#!/usr/bin/env python3
"""Writes the generated parts of docs/ from their one definition in the daemon.

docs/config.md  from firmware/schema/config.json (the schema both readers use)
docs/faults.md  from `ranged --print-fault-table`
docs/modbus.md  from `ranged --print-register-map`
docs/man/, host/completion/  from rangecfg's parser and `ranged --help` (tools/gen_man.py, tools/gen_completion.py)
With --check, writes nothing and exits 1 when a file differs (the tests run that).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import gen_completion
import gen_man

ROOT = Path(__file__).resolve().parents[1]


def config_md(schema: dict) -> str:
    out = ["# Configuration reference", "",
           "Generated from `firmware/schema/config.json` by `tools/gen_docs.py`; do not edit by hand.",
           "The daemon (`ranged --check-config`) and `rangecfg config check` read this same schema.", "",
           "Every key carries its unit in its name (`_m`, `_ms`, `_px`, `_s`). An unknown key is an error: a typo",
           "in a safety setting must never pass silently. Paths are relative to the config file's folder.", "",
           f"The file itself: {schema['limits']['doc'][0].lower()}{schema['limits']['doc'][1:]} Here: "
           f"{schema['limits']['config_bytes']} bytes, {schema['limits']['nesting_depth']} levels, "
           f"{schema['limits']['pixel_max']} px. UTF-8, with or without a byte order mark. A file that breaks "
           "one is refused as `FILE:0: (file): why` (a folder, a FIFO, a device, too large) or `FILE:LINE: "
           "(syntax): why`, exit 2.", "",
           "Rules across keys (checked by both readers):", "",
           "- exactly one of `[camera]` and `[stereo]`;",
           "- `[stereo]` takes `source` (side by side) or both `left` and `right`, and needs `calibration`;",
           "- with `[[object]]` classes, `[camera]` needs `calibration` or `focal_px` (not both);",
           "- `method = \"hsv\"` needs `hsv_min` and `hsv_max`; their S and V ranges must not be inverted "
           "(a min H above the max H wraps through red); `method = \"difference\"` takes no HSV range;",
           "- names are unique within `[[object]]`, `[[zone]]` and `[[line]]`; a zone's `objects` name "
           "existing classes;",
           "- a zone with `source = \"objects\"` needs at least one `[[object]]`; `source = \"stereo\"` needs "
           "`[stereo]`;",
           "- every GPIO line is used once; `gpio_line` needs `[outputs.gpio]`;",
           "- a `[[line]]` needs two different points, and counting lines need `[motion] enabled = true`;",
           "- `min_area_px` is not above `max_area_px`;",
           "- a warning, not a refusal: a `kind = \"warn\"` zone at or nearer than a `kind = \"stop\"` zone that "
           "watches the same source, region and classes (it would never warn first).", "",
           "Those that are data are the schema's `rules`, listed below. " + schema["rules_doc"], "",
           "| rule | message |", "| --- | --- |"]
    out += [f"| `{json.dumps({k: v for k, v in r.items() if k != 'message'})}` | {r['message']} |"
            for r in schema["rules"]]
    out.append("")
    for name, t in schema["tables"].items():
        head = f"[[{name}]]" if t["kind"] == "array" else f"[{name}]"
        out += [f"## `{head}`", "", t["doc"] + (f" At most {t['max_items']}." if "max_items" in t else ""), "",
                "| key | type | default | range | meaning |", "| --- | --- | --- | --- | --- |"]
        for key, spec in t["keys"].items():
            rng = []
            if "values" in spec:
                rng.append(", ".join(json.dumps(v) for v in spec["values"]))
            if "min" in spec:
                rng.append(f">= {spec['min']}")
            if "min_exclusive" in spec:
                rng.append(f"> {spec['min_exclusive']}")
            if "max" in spec:
                rng.append(f"<= {spec['max']}")
            if "multiple_of" in spec:
                rng.append(f"multiple of {spec['multiple_of']}")
            if spec.get("odd"):
                rng.append("odd")
            if "length" in spec:
                rng.append(f"{spec['length']} items")
            if "item_max" in spec:
                rng.append(f"items {spec.get('item_min', '')} to {spec['item_max']}")
            default = "required" if spec.get("required") else json.dumps(spec["default"]) if "default" in spec else ""
            out.append(f"| `{key}` | {spec['type']} | {default} | {'; '.join(rng)} | {spec['doc']} |")
        out.append("")
    uris = schema["source_uris"]
    out += ["## Source URI options", "", uris["doc"], ""]
    for scheme, t in uris.items():
        if scheme == "doc":
            continue
        out += [f"`{scheme}:NAME?key=value&...` (without a NAME: {t['no_head']})", "", "| option | expected |",
                "| --- | --- |"]
        out += [f"| `{o['key']}` | {o['expected']} |" for o in t["options"]]
        out.append("")
    out += ["What both checkers and start-up also check of the files and devices a config names: a `file:` "
            "recording must be there (refused otherwise); a camera not there now is a warning (start-up waits for "
            "it with fault `camera_lost`); a calibration file not made yet is a warning (start-up runs with fault "
            "`no_calibration`); a calibration file that is there must be readable (rangecfg's OpenCV YAML, or ROS "
            "camera_info for a mono camera) and hold for the size a URI asks for; a stereo zone must be beyond the "
            "matcher's minimum range; an `[outputs.gpio] chip` named by path or as gpiochipN and the "
            "`[outputs.serial] device` must be there. Warnings print as `FILE:LINE: key: warning: message` and "
            "leave the exit status 0.", ""]
    return "\n".join(out)


def faults_md(table: list[dict]) -> str:
    out = ["# Fault table", "",
           "Generated from the daemon's fault table (`ranged --print-fault-table`) by `tools/gen_docs.py`.", "",
           "One table for the JSON record (`faults`), the serial line (`<fault_bits>`) and Modbus input register 7.",
           "Bit k is set while fault k is active. Any fault de-energizes every zone output and the fault output;",
           "each clears by itself when its cause goes away. Bits are never renumbered; new codes are appended.", "",
           "| code | bit | meaning |", "| --- | --- | --- |"]
    out += [f"| `{f['code']}` | {f['bit']} | {f['meaning']} |" for f in table]
    return "\n".join(out) + "\n"


def modbus_md(regmap: dict) -> str:
    out = ["# Modbus register map", "",
           "Generated from the daemon's one definition (`ranged --print-register-map`, `rangecfg registers`) by",
           "`tools/gen_docs.py`; do not edit by hand.", "",
           f"Map version {regmap['map_version']} (input register 0). Addresses are 0-based protocol addresses "
           "(mbpoll's `-r` is 1-based: add 1). A 32-bit value takes two registers, high word first; a request "
           "is served from one frame's snapshot, so it never mixes two frames and a 32-bit count never tears.", "",
           "Servers: Modbus TCP (`[outputs.modbus] tcp`, several clients, `max_clients`, `idle_timeout_ms`) and "
           "RTU (`rtu`, `baud`, `parity`, `stop_bits`, `unit_id`; RS-485 mode where the port supports it).", "",
           "No TCP client can hold the server or lock a PLC out: replies are never waited for (a client whose "
           "unread replies pass 4 KB is not read from, and is closed if it has not caught up within 1 s); a "
           "request must be complete within 1 s of its first byte; a client is served at most 32 requests per "
           "round; with `max_clients` connected, a new client takes the place of the one that has waited "
           "longest without a request (first a connection its peer has closed, then one that has asked nothing "
           "for 1 s), so a PLC that polls keeps its place. `tcp` may name an IPv4 address, an IPv6 address in "
           "brackets (`[::]:502` takes IPv4 clients too) or a host name, resolved when the config is checked; "
           "every address the name resolves to is bound. `make bench` prints a PLC's round trip under each "
           "attack (`tools/modbus_attacks.py`).", "",
           "Functions: 01 read coils, 02 read discrete inputs, 03 read holding registers, 04 read input registers, "
           "05/15 write coils, 06/16 write holding registers, 17 report server id, 43/14 read device "
           "identification (basic, regular and individual access: vendor, product code, revision, vendor URL, "
           "product name, model name). Writes need `write_enable = true`; otherwise, and for 22 (mask write) and "
           "23 (read/write), the answer is exception 01. A value outside its limits is refused with exception 03 "
           "and nothing is written (a multiple write is all or nothing); an address of an unconfigured zone or line "
           "or outside the map, exception 02; a frame of the wrong length, exception 03. Accepted zone settings "
           "take effect at the next frame and are overrides of the config: kept with their origin, time and the "
           "config's values they replace in the `[state]` folder (`settings.json`), applied over the config at "
           "start and named in its log, except where the config was edited since (the file is the newer intent). "
           "`rangecfg config overrides FILE` lists them, `--clear` drops them, `--apply` writes them into the "
           "config; the coil `clear_overrides` (98) sets every zone back to the config's values at once.", ""]
    tables = [("input", "Input registers (function 04)"), ("holding", "Holding registers (functions 03, 06, 16)"),
              ("coil", "Coils (functions 01, 05, 15)"), ("discrete", "Discrete inputs (function 02)")]
    for key, title in tables:
        out += [f"## {title}", "", "| address | words | name | unit | meaning | limits |",
                "| --- | --- | --- | --- | --- | --- |"]
        for r in regmap["registers"]:
            if r["table"] == key:
                lim = f"{r['limits'][0]}..{r['limits'][1]}" if "limits" in r else ""
                out.append(f"| {r['address']} | {r['words']} | `{r['name']}` | {r['unit']} | {r['meaning']} | {lim} |")
        out.append("")
    out += ["## Fault bits (input register 7)", "", "See `faults.md`; bit k is set while fault k is active.", ""]
    return "\n".join(out)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ranged", default=str(ROOT / "build" / "ranged"))
    ap.add_argument("--check", action="store_true")
    args = ap.parse_args()
    schema = json.loads((ROOT / "firmware" / "schema" / "config.json").read_text())
    faults = json.loads(subprocess.run([args.ranged, "--print-fault-table"], capture_output=True, text=True,
                                       check=True).stdout)
    regmap = json.loads(subprocess.run([args.ranged, "--print-register-map"], capture_output=True, text=True,
                                       check=True).stdout)
    files = {ROOT / "docs" / "config.md": config_md(schema), ROOT / "docs" / "faults.md": faults_md(faults),
             ROOT / "docs" / "modbus.md": modbus_md(regmap),
             # rangecfg monitor and registers read this copy where no daemon is installed.
             ROOT / "host" / "rangecfg" / "register_map.json": json.dumps(regmap, indent=2) + "\n"}
    files |= gen_man.generated(args.ranged) | gen_completion.generated(args.ranged)
    stale = [p for p, text in files.items() if not p.is_file() or p.read_text() != text]
    if args.check:
        for p in stale:
            print(f"{p.relative_to(ROOT)} is out of date: run tools/gen_docs.py", file=sys.stderr)
        return 1 if stale else 0
    for p in stale:
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(files[p])
        print(f"wrote {p.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
