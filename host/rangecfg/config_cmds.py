"""rangecfg config init / check / show / set."""

from __future__ import annotations

import contextlib
import json
import os
import sys
import tempfile
from pathlib import Path

import tomlkit

from rangecfg import config as cfgcheck
from rangecfg.demo_object import red_box
from rangecfg.errors import UsageError, file_error
from rangecfg.files import output_file, read_text, write_text

# The mono template's class: the demo class, with the V floor of 70 the template has had since it was
# written (the demo's 50 is what the synthesized box needs at low exposure).
TEMPLATE_OBJECT = red_box(v_min=70)

TEMPLATES = {
    "mono": '''# ranged: mono distance to objects of known size (pinhole model, Z = f * L / w).
# Every key is in docs/config.md; check with: rangecfg config check FILE (or ranged --check-config -c FILE).

[camera]
source = "{camera}"
calibration = "calib/mono.yaml"   # from: rangecfg calibrate mono ... (or: focal_px = 612.0 from rangecfg focal)

[[object]]                        # a class of objects of known size
name = "{object_name}"
hsv_min = {hsv_min}          # OpenCV HSV: H 0-179; a min H above the max H wraps through red
hsv_max = {hsv_max}
size_m = {size_m:.2f}                     # its known width, metres
dimension = "width"               # width | height | max

[[zone]]
name = "warn"
kind = "warn"
distance_m = 1.50
hysteresis_m = 0.05

[[zone]]
name = "stop"
kind = "stop"
distance_m = 0.80                 # alarm nearer than this; released beyond distance_m + hysteresis_m
hysteresis_m = 0.05
# gpio_line = 17                  # its relay output on [outputs.gpio] chip

[outputs.modbus]
tcp = "0.0.0.0:502"

[state]
path = "/var/lib/ranged"          # counts and settings written over Modbus survive restarts
''',
    "stereo": '''# ranged: stereo zone: the nearest obstacle of any colour in an image region (Z = f * B / d).

[stereo]
left = "{camera}"
right = "v4l2:/dev/video2"
calibration = "calib/stereo.yaml"   # from: rangecfg calibrate stereo ...
matcher = "bm"                      # bm (SAD block matching) | sgbm
num_disparities = 96                # multiple of 16; the minimum range is f * B / 96
block_size = 15
search = "needed"                   # needed: each region over the depths its outputs need (start-up log) | full
threads = 1                         # the matcher's threads; a Pi 4 has four cores

[[zone]]
name = "stop"
kind = "stop"
source = "stereo"
distance_m = 0.80
region_px = [[100, 80], [540, 80], [540, 400], [100, 400]]
min_area_px = 400                   # so that one noisy pixel never trips it

[outputs.modbus]
tcp = "0.0.0.0:502"
''',
    "count": '''# ranged: count moving objects that cross a line, in each direction.

[camera]
source = "{camera}"

[motion]
enabled = true
anchor = "bottom"                 # centre | bottom (feet, for people)

[[line]]
name = "door"                     # "in": (to - from) x (p - from) goes from < 0 to > 0; here right to left
from_px = [320, 0]
to_px = [320, 479]

[outputs.modbus]
tcp = "0.0.0.0:502"

[state]
path = "/var/lib/ranged"          # counts survive restarts (saved every save_interval_s and on exit)
save_interval_s = 5
''',
}


def _print_problems(problems: list[cfgcheck.Problem]) -> int:
    for p in problems:
        print(p.format())
    return 2 if problems else 0


def cmd_init(args) -> int:
    o = TEMPLATE_OBJECT
    text = TEMPLATES[args.use].format(camera=args.camera, object_name=o["name"], hsv_min=o["hsv_min"],
                                      hsv_max=o["hsv_max"], size_m=o["size_m"])
    if args.output in (None, "-"):
        sys.stdout.write(text)
        return 0
    out = output_file(args.output, "-o")
    if out.exists() and not args.force:
        raise UsageError(f"{out}: exists (use --force to replace it)")
    write_text(out, text, "-o")
    print(f"wrote {out}")
    return 0


def cmd_check(args) -> int:
    problems = cfgcheck.check_file(args.file)
    for p in problems:
        print(p.format())
    if any(not p.warning for p in problems):
        return 2
    # Warnings only: what the daemon runs with as a fault, or likely mistakes; the config is valid.
    print(f"{args.file}: ok")
    return 0


def _load(path: str) -> tomlkit.TOMLDocument:
    text = read_text(path, "a ranged config (TOML)")
    try:
        return tomlkit.parse(text)
    except tomlkit.exceptions.ParseError as e:
        raise UsageError(f"{path}: not valid TOML: {e}") from e


def _tables(doc: tomlkit.TOMLDocument, name: str, path: str) -> list:
    """The [[name]] tables of a config; a config whose `name` is something else is refused with the next step."""
    items = doc.get(name, [])
    if not isinstance(items, list) or not all(isinstance(t, dict) for t in items):
        raise UsageError(f"{path}: {name}: expected [[{name}]] tables (rangecfg config check {path} says more)")
    return items


def _write_atomic(target: Path, text: str) -> None:
    """A config half-written at a power cut would stop the sensor from starting: temporary file, fsync, rename."""
    tmp: str | None = None
    try:
        with tempfile.NamedTemporaryFile("w", dir=target.parent, prefix=f".{target.name}.", delete=False,
                                         encoding="utf-8") as f:
            tmp = f.name
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, target)
    except OSError as e:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        raise file_error(target, e, "write") from e


def _overrides_file(path: str, doc: tomlkit.TOMLDocument) -> Path | None:
    """The state folder's settings.json, where the daemon keeps values changed at run time; None: no [state]."""
    state = doc.get("state")
    if not isinstance(state, dict) or "path" not in state:
        return None
    folder = Path(str(state["path"]))
    if not folder.is_absolute():
        folder = Path(path).resolve().parent / folder
    return folder / "settings.json"


def _read_overrides(settings: Path) -> dict:
    """settings.json's zones, lines and objects (lines and objects are absent in files from before they were kept)."""
    try:
        data = json.loads(settings.read_text(encoding="utf-8"))
        out = {}
        for part, required in (("zones", True), ("lines", False), ("objects", False)):
            items = data[part] if required else data.get(part, [])
            if not isinstance(items, list) or not all(isinstance(z, dict) and isinstance(z.get("name"), str)
                                                      for z in items):
                raise ValueError(f"{part}: expected a list of objects with a name")
            out[part] = items
        camera = data.get("camera")
        if camera is not None and not isinstance(camera, dict):
            raise ValueError("camera: expected {exposure_us, gain}")
        out["camera"] = camera
        return out
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError, ValueError) as e:
        raise UsageError(f"{settings}: damaged ({e}); the daemon refuses it (fault state_invalid)") from e


# The keys a class taught on the web page sets (vision: apply_class_setting), in the order they are written.
TAUGHT_KEYS = ("method", "hsv_min", "hsv_max", "hsv_ranges", "size_m", "other_size_m", "shape")


# The daemon's ObjectClass defaults for the taught keys a config leaves out (a marker class has no HSV).
TAUGHT_DEFAULTS = {"method": "hsv", "hsv_min": [0, 0, 0], "hsv_max": [179, 255, 255], "size_m": 0.0, "shape": "any"}


def _taught(table: dict) -> dict:
    """A config class's taught keys as the daemon keeps them in settings.json (state_store taught_json): the
    schema's defaults, else the daemon's, where left out; hsv_ranges and other_size_m only when there."""
    spec = cfgcheck.schema()["tables"]["object"]
    out = {}
    for k in TAUGHT_KEYS:
        v = table.get(k)
        if v is None:
            v = spec["keys"][k].get("default", TAUGHT_DEFAULTS.get(k))
        if v is not None and not (k == "hsv_ranges" and v == []):
            out[k] = v
    return out


def overrides(path: str, doc: tomlkit.TOMLDocument) -> tuple[Path | None, list[dict], list[str]]:
    """The overrides the daemon applies at its next start, as (file, [{key, value, config, origin, time}], notes),
    with the daemon's rules (Session::restore_settings): an override of a zone or line no longer in the config is
    ignored; one the config was edited under since (its values are no longer those it replaced) is dropped. A
    class taught on the web page is dropped when the config's class of that name changed since, or appeared."""
    settings = _overrides_file(path, doc)
    if settings is None:
        return None, [], ["no [state] path: nothing changed at run time is kept"]
    if not settings.is_file():
        return settings, [], [f"{settings}: no overrides"]
    saved = _read_overrides(settings)
    found: list[dict] = []
    notes: list[str] = []

    def dropped(what: str, o: dict) -> None:
        notes.append(f"{what}: the override from {o.get('origin', 'modbus')} at {o.get('time', '?')} is "
                     "dropped at the next start: the config was changed since")

    def add(key: str, value, config, o: dict, **extra) -> None:
        found.append({"key": key, "value": value, "config": config, "origin": o.get("origin", "modbus"),
                      "time": o.get("time", "unknown"), **extra})

    def keyed(kind: str, entries: list[dict], config_of) -> None:
        """Zone and line overrides: ignored for a table the config lacks, dropped when the config changed under
        them, else each key that differs from the config's."""
        tables = {str(t.get("name")): t for t in _tables(doc, kind, path)}
        for o in entries:
            name = o["name"]
            target = tables.get(name)
            if target is None:
                notes.append(f"{kind} {name}: in {settings} but not in the config (ignored)")
                continue
            cfg = config_of(target)
            was = o.get("config", {}) if isinstance(o.get("config"), dict) else {}
            if any(k in was and was[k] != cfg[k] for k in cfg):
                dropped(f"{kind} {name}", o)
                continue
            for key, value in cfg.items():
                if key in o and o[key] != value:
                    add(f"{kind}.{name}.{key}", o[key], value, o)

    spec = cfgcheck.schema()["tables"]["zone"]
    # The config's values, its schema's defaults where a key is left out (as the daemon reads them).
    keyed("zone", saved["zones"], lambda t: {"distance_m": cfgcheck._get(t, spec, "distance_m"),
                                             "hysteresis_m": cfgcheck._get(t, spec, "hysteresis_m"),
                                             "region_px": cfgcheck._get(t, spec, "region_px") or []})
    keyed("line", saved["lines"], lambda t: {"from_px": t.get("from_px"), "to_px": t.get("to_px")})
    objects = {str(t.get("name")): t for t in _tables(doc, "object", path)}
    for o in saved["objects"]:
        name = o["name"]
        target = objects.get(name)
        was = o.get("config")
        if (target is None) != (was is None) or (target is not None and _taught(target) != was):
            dropped(f"object {name}", o)
            continue
        cfg = _taught(target) if target is not None else {}
        for key in TAUGHT_KEYS:
            value = o.get(key) if key != "method" else "hsv"
            if value is None:
                # The taught class has none: the daemon drops the config's (its extra hue ranges, its other side).
                if key in cfg:
                    add(f"object.{name}.{key}", None, cfg[key], o, new_class=target is None)
                continue
            if value == cfg.get(key):
                continue
            add(f"object.{name}.{key}", value, cfg.get(key), o, new_class=target is None)
    camera = saved.get("camera")
    if isinstance(camera, dict) and ("exposure_us" in camera or "gain" in camera):
        # Exposure and gain set from the page are the camera URI's options.
        for table in ("camera", "stereo"):
            t = doc.get(table)
            if not isinstance(t, dict):
                continue
            for key in ("source", "left", "right"):
                if isinstance(t.get(key), str):
                    add(f"{table}.{key}", uri_with_camera_setting(str(t[key]), camera), str(t[key]), camera)
    return settings, found, notes


def uri_with_camera_setting(uri: str, camera: dict) -> str:
    """A camera URI with exposure_us and gain set in its options (as the daemon's uri_with_camera_setting)."""
    head, q, query = uri.partition("?")
    keep = [kv for kv in (query.split("&") if q else []) if kv and not (
        (kv.partition("=")[0] == "exposure_us" and "exposure_us" in camera)
        or (kv.partition("=")[0] == "gain" and "gain" in camera))]
    if "exposure_us" in camera:
        keep.append(f"exposure_us={int(camera['exposure_us'])}")
    if "gain" in camera:
        g = float(camera["gain"])
        keep.append(f"gain={int(g)}" if g.is_integer() else f"gain={g:g}")
    return head + ("?" + "&".join(keep) if keep else "")


def _pixels(value):
    """Points as a person writes them: whole pixels as integers (the daemon keeps them as doubles)."""
    if isinstance(value, list):
        return [_pixels(v) for v in value]
    if isinstance(value, float) and value.is_integer():
        return int(value)
    return value


def _apply(doc: tomlkit.TOMLDocument, found: list[dict], target: str, settings: Path | None,
           annotate: bool) -> None:
    """Writes the overrides into `doc`: each key into its [[zone]], [[line]] or [[object]] table; a class taught
    on the page that the config lacks becomes a new [[object]] table."""
    for o in found:
        parts = o["key"].split(".")
        if len(parts) == 2:  # a plain table's key: camera.source
            kind, key = parts
            doc[kind][key] = o["value"]
            if annotate:
                doc[kind][key].comment(f"override from {o['origin']} at {o['time']} (the config has "
                                       f"{o['config']}); in {settings}")
            continue
        kind, name, key = parts
        tables = {str(t.get("name")): t for t in _tables(doc, kind, target)}
        table = tables.get(name)
        if table is None:
            if kind != "object":
                raise UsageError(f"{target}: no [[{kind}]] named '{name}' to apply {o['key']} to")
            if "object" not in doc:
                doc.append("object", tomlkit.aot())
            table = tomlkit.table()
            table["name"] = name
            doc["object"].append(table)
        if o["value"] is None:
            table.pop(key, None)
            continue
        table[key] = _pixels(o["value"]) if key.endswith("_px") else o["value"]
        if annotate:
            had = "a class the config does not have" if o.get("new_class") else f"the config has {o['config']}"
            table[key].comment(f"override from {o['origin']} at {o['time']} ({had}); in {settings}")


def effective(path: str) -> tuple[str, list[str]]:
    """The config with the overrides (values changed at run time, kept in the state folder) applied."""
    doc = _load(path)
    settings, found, notes = overrides(path, doc)
    _apply(doc, found, path, settings, annotate=True)
    for o in found:
        value = json.dumps(_pixels(o["value"]))
        notes.append(f"{o['key']} = {value} (override from {o['origin']} at {o['time']}; the config has "
                     f"{json.dumps(o['config'])})")
    return tomlkit.dumps(doc), notes


def cmd_overrides(args) -> int:
    """Lists the overrides; --clear drops them; --apply writes them into a config file (comments kept)."""
    doc = _load(args.file)
    settings, found, notes = overrides(args.file, doc)
    for n in notes:
        print(f"# {n}")
    if not args.clear and args.apply is None:
        for o in found:
            value = "(removed)" if o["value"] is None else json.dumps(_pixels(o["value"]))
            print(f"{o['key']} = {value}  # from {o['origin']} at {o['time']}; the config has "
                  f"{json.dumps(o['config']) if o['config'] is not None else '(no such class)'}")
        return 0
    if args.apply is not None:
        target = args.apply or args.file
        out = _load(target)
        _apply(out, found, target, settings, annotate=False)
        text = tomlkit.dumps(out)
        problems = [p for p in cfgcheck.check_text(text, target) if not p.warning]
        if problems:
            print(f"rangecfg: {target} not changed: the overrides would make it invalid:", file=sys.stderr)
            _print_problems(problems)
            return 2
        _write_atomic(Path(target), text)
        print(f"wrote {len(found)} override(s) into {target}")
    if settings is not None and settings.exists():
        try:
            settings.unlink()
        except OSError as e:
            raise UsageError(f"{settings}: cannot remove: {e.strerror} (run as the daemon's user or root)") from e
        print(f"removed {settings}: a running daemon keeps its values until it restarts or the Modbus coil "
              "clear_overrides is written")
    return 0


def cmd_show(args) -> int:
    if args.effective:
        text, notes = effective(args.file)
        for n in notes:
            print(f"# {n}")
        sys.stdout.write(text)
        return 0
    sys.stdout.write(tomlkit.dumps(_load(args.file)))
    return 0


def _parse_value(raw: str):
    try:
        return tomlkit.parse(f"v = {raw}")["v"]
    except tomlkit.exceptions.ParseError:
        return raw  # a bare word is a string: rangecfg config set F camera.source v4l2:/dev/video0


def cmd_set(args) -> int:
    doc = _load(args.file)
    parts = args.key.split(".")
    value = _parse_value(args.value)
    # KEY: table.key, outputs.sub.key, or array.NAME.key for [[object]], [[zone]] and [[line]].
    if parts[0] in ("object", "zone", "line"):
        if len(parts) != 3:
            raise UsageError(f"{args.key}: expected {parts[0]}.NAME.KEY, e.g. zone.stop.distance_m")
        items = [t for t in _tables(doc, parts[0], args.file) if t.get("name") == parts[1]]
        if not items:
            raise UsageError(f"{args.key}: no [[{parts[0]}]] named '{parts[1]}' in {args.file}")
        items[0][parts[2]] = value
    elif parts[0] == "outputs":
        if len(parts) != 3:
            raise UsageError(f"{args.key}: expected outputs.TABLE.KEY, e.g. outputs.modbus.tcp")
        outputs = doc.setdefault("outputs", tomlkit.table(is_super_table=True))
        sub = outputs.setdefault(parts[1], tomlkit.table()) if isinstance(outputs, dict) else None
        if not isinstance(sub, dict):
            raise UsageError(f"{args.key}: {args.file} has outputs{'' if sub is None else '.' + parts[1]} as a "
                             "value, not a table")
        sub[parts[2]] = value
    else:
        if len(parts) != 2:
            raise UsageError(f"{args.key}: expected TABLE.KEY, e.g. camera.source")
        table = doc.setdefault(parts[0], tomlkit.table())
        if not isinstance(table, dict):
            raise UsageError(f"{args.key}: {args.file} has {parts[0]} as a value, not a table")
        table[parts[1]] = value
    text = tomlkit.dumps(doc)
    problems = cfgcheck.check_text(text, args.file)
    if problems:
        print(f"rangecfg: not changed: {args.key} = {args.value} would make {args.file} invalid:", file=sys.stderr)
        _print_problems(problems)
        return 2
    _write_atomic(Path(args.file), text)
    print(f"{args.file}: {args.key} = {args.value}")
    return 0
