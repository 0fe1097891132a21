"""The thin command line over rangecfg's library functions: one table maps each command to its handler."""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

from rangecfg import __version__
from rangecfg.errors import Failure, UsageError, one_line
from rangecfg.files import output_folder

Handler = Callable[[argparse.Namespace], int]
# The config focal and teach read and write when -c is not given.
INSTALLED_CONFIG = os.environ.get("RANGECFG_CONFIG", "/etc/ranged/ranged.toml")


def _daemon() -> str:
    """The ranged binary: $RANGED, the build tree, or PATH."""
    env = os.environ.get("RANGED")
    if env:
        return env
    built = Path(__file__).resolve().parents[2] / "build" / "ranged"
    if built.is_file():
        return str(built)
    found = shutil.which("ranged")
    if not found:
        raise Failure("cannot find the ranged daemon (set RANGED=/path/to/ranged)")
    return found


from rangecfg.synth import PRESETS, SceneError  # noqa: E402  (names only; cv2 loads with it)


def cmd_synth(args: argparse.Namespace) -> int:
    from rangecfg import synth

    scene = synth.load_scene(args.scene)
    if args.fps is not None:
        # The same motion (keyframes are in seconds) sampled at another rate: the length stays.
        if not 1 <= args.fps <= 240:
            raise UsageError(f"--fps: expected 1 to 240, found {args.fps}")
        scene.frames = max(1, round(scene.frames * args.fps / scene.fps))
        scene.fps = args.fps
    if args.frames is not None:
        if args.frames < 1:
            raise UsageError("--frames: expected at least 1")
        scene.frames = args.frames
    if args.exposure is not None:
        if not 0.01 <= args.exposure <= 100:
            raise UsageError(f"--exposure: expected 0.01 to 100, found {args.exposure}")
        scene.camera.exposure_gain = args.exposure
    if args.size:
        try:
            w, h = (int(v) for v in args.size.lower().split("x"))
        except ValueError as e:
            raise UsageError(f"--size: expected WIDTHxHEIGHT such as 640x480, found '{args.size}'") from e
        if w < 16 or h < 16:
            raise UsageError(f"--size: at least 16x16, found '{args.size}'")
        if w * h > synth.MAX_PIXELS:
            raise UsageError(f"--size: at most 1920x1080 pixels in all, found '{args.size}' (the renderer keeps "
                             "16 rays per pixel in memory)")
        synth.resize_scene(scene, w, h)
    if args.seed is not None:
        scene.seed = synth._seed(args.seed, "--seed")
    if args.baseline_m is not None:
        if not 0 < args.baseline_m <= 1:
            raise UsageError(f"--baseline-m: expected above 0 and up to 1 m, found {args.baseline_m}")
        scene.baseline_m = args.baseline_m
    out = output_folder(args.output, "-o")
    from rangecfg import progress

    with progress.bar(f"synth {scene.name}", scene.frames, "frames") as advance:
        info = synth.render_scene(scene, out, fmt=args.format, on_frame=advance)
    print(json.dumps(info))
    return 0


def cmd_registers(args: argparse.Namespace) -> int:
    from rangecfg.monitor import register_map

    # The daemon's own definition when it is here; else the copy generated from it into this package.
    data = None
    try:
        daemon = _daemon()
        out = subprocess.run([daemon, "--print-register-map"], capture_output=True, text=True, check=False)
        if out.returncode == 0:
            data = json.loads(out.stdout)
            if not (isinstance(data, dict) and isinstance(data.get("registers"), list)):
                raise ValueError("no registers")
    except (Failure, OSError):
        data = None  # no daemon here: the package's copy
    except ValueError:
        print(f"rangecfg: {daemon} --print-register-map gave no register map; showing rangecfg's copy",
              file=sys.stderr)
        data = None
    if data is None:
        data = register_map()
    if args.json:
        print(json.dumps(data, indent=2))
        return 0
    print(f"register map version {data['map_version']}")
    print(f"{'table':<9} {'addr':>5} {'words':>5}  {'name':<20} {'unit':<5} meaning")
    for r in data["registers"]:
        print(f"{r['table']:<9} {r['address']:>5} {r['words']:>5}  {r['name']:<20} {r['unit']:<5} {r['meaning']}")
    return 0


def cmd_calibrate(args: argparse.Namespace) -> int:
    from rangecfg import calib_cmds

    return calib_cmds.cmd_calibrate(args)


def cmd_focal(args: argparse.Namespace) -> int:
    from rangecfg import calib_cmds

    return calib_cmds.cmd_focal(args, _daemon())


def cmd_teach(args: argparse.Namespace) -> int:
    from rangecfg import teach

    return teach.cmd_teach(args, _daemon())


def cmd_pattern(args: argparse.Namespace) -> int:
    from rangecfg import calib_cmds

    return calib_cmds.cmd_pattern(args)


def cmd_monitor(args: argparse.Namespace) -> int:
    if args.mqtt:
        if args.modbus or args.serial:
            raise UsageError("--mqtt watches a fleet; it excludes --modbus and --serial")
        from rangecfg import fleet

        return fleet.run(args)
    from rangecfg import monitor

    return monitor.run(args)


def _web(name: str) -> Handler:
    """A handler of rangecfg.web, imported when it runs (cv2 loads with it)."""
    def run(args: argparse.Namespace) -> int:
        from rangecfg import web

        return getattr(web, name)(args)
    return run


def cmd_counts(args: argparse.Namespace) -> int:
    """Resets counts over Modbus (coil reset_all_lines, or reset_line<k> for line k); needs write_enable."""
    from pymodbus.client import ModbusTcpClient
    from pymodbus.exceptions import ModbusException

    from rangecfg.monitor import modbus_target, quiet_pymodbus, register, slots

    quiet_pymodbus()
    if not args.modbus:
        raise UsageError("--modbus HOST[:PORT] is needed (or set RANGECFG_MODBUS)")
    host, port = modbus_target(args.modbus)
    n_lines = slots("coil", "reset_line{k}")
    if args.line is not None and not 0 <= args.line < n_lines:
        raise UsageError(f"--line: expected 0 to {n_lines - 1}, found {args.line}")
    if not 0 <= args.unit <= 255:  # one byte in the Modbus frame
        raise UsageError(f"--unit: expected 0 to 255, found {args.unit}")
    c = ModbusTcpClient(host, port=port, timeout=2)
    if not c.connect():
        raise Failure(f"--modbus: cannot connect to {host}:{port}")
    try:
        name = "reset_all_lines" if args.line is None else f"reset_line{args.line}"
        try:
            r = c.write_coil(register("coil", name)["address"], True, device_id=args.unit)
        except (ModbusException, OSError) as e:
            # The connection dropped, or what answered is no Modbus server (or not the sensor).
            raise Failure(f"--modbus {host}:{port}: no valid answer to the count reset ({one_line(str(e))})") from e
        if r.isError():
            why = {1: "writes are off (set [outputs.modbus] write_enable = true)", 2: "no such line"}.get(
                getattr(r, "exception_code", 0), str(r))
            raise Failure(f"count reset refused: {why}")
    finally:
        c.close()
    print("counts reset" + ("" if args.line is None else f" for line {args.line}"))
    return 0


def cmd_cameras(args: argparse.Namespace) -> int:
    from rangecfg import cameras

    return cameras.run(_daemon(), args.json)


def cmd_config(args: argparse.Namespace) -> int:
    from rangecfg import config_cmds

    return {"init": config_cmds.cmd_init, "check": config_cmds.cmd_check, "show": config_cmds.cmd_show,
            "set": config_cmds.cmd_set, "overrides": config_cmds.cmd_overrides}[args.action](args)


def _board_options(p: argparse.ArgumentParser, pattern: bool = False) -> None:
    # pattern prints a board or one marker: there --board and --square-m are checked by the command.
    p.add_argument("--board", required=not pattern,
                   help="chess:COLSxROWS (inner corners) or charuco:COLSxROWS (squares)")
    p.add_argument("--square-m", type=float, required=not pattern, help="square size, metres")
    p.add_argument("--marker-m", type=float, help="ChArUco marker size, metres (default 0.75 x square)")
    if pattern:
        p.add_argument("--dictionary", help="ArUco dictionary, as 4x4_50 or DICT_4X4_50 (default DICT_5X5_100 for "
                                            "a ChArUco board, 4x4_50 for --marker)")
    else:
        p.add_argument("--dictionary", default="DICT_5X5_100",
                       help="ChArUco ArUco dictionary, as 5x5_100 or DICT_5X5_100 (default DICT_5X5_100)")


def build_parser() -> argparse.ArgumentParser:
    """The whole command tree; tools/gen_man.py builds the man page and the completions from it."""
    p = argparse.ArgumentParser(prog="rangecfg", description="Host tool for the ranged camera proximity sensor.",
                                epilog="example: rangecfg synth approach -o /tmp/approach")
    p.add_argument("--version", action="version", version=f"rangecfg {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    s = sub.add_parser("synth", help="render a synthesized recording with ground truth",
                       description="Render a scene (a preset or a JSON/TOML scene file) through a camera model "
                                   "into a lossless video (or PNG frames) with truth.jsonl and calib.yaml.",
                       epilog="example: rangecfg synth approach -o /tmp/approach --exposure 4")
    s.add_argument("scene", help="a preset (" + ", ".join(PRESETS) + ") or a JSON/TOML scene file")
    s.add_argument("-o", "--output", required=True, help="output folder")
    s.add_argument("--frames", type=int, help="number of frames (default: the scene's)")
    s.add_argument("--fps", type=float, help="frame rate; the scene keeps its length in seconds (default: the scene's)")
    s.add_argument("--exposure", type=float, help="exposure gain, 0.25 (dark) to 4 (bright)")
    s.add_argument("--size", help="image size WIDTHxHEIGHT (focal length scales with it)")
    s.add_argument("--seed", type=int, help="random seed for texture and noise")
    s.add_argument("--baseline-m", type=float, help="render a side-by-side stereo pair with this baseline")
    s.add_argument("--format", choices=["video", "png"], default="video", help="FFV1 video (default) or PNG frames")
    s.set_defaults(handler=cmd_synth)

    c = sub.add_parser("calibrate", help="calibrate a camera or a stereo pair from a checkerboard or ChArUco",
                       description="Calibrate from image files or a live camera. Views whose reprojection error "
                                   "stands far above the rest are rejected and named; the result with every view is "
                                   "reported too.",
                       epilog="example: rangecfg calibrate mono --images 'calib/left*.jpg' --board chess:9x6 "
                              "--square-m 0.025 -o calib/mono.yaml")
    csub = c.add_subparsers(dest="kind", metavar="mono|stereo", required=True)
    for kind in ("mono", "stereo"):
        k = csub.add_parser(kind, help=f"{kind} calibration",
                            epilog=("example: rangecfg calibrate mono --images 'calib/left*.jpg' --board chess:9x6 "
                                    "--square-m 0.025 -o calib/mono.yaml --report calib/mono.png") if kind == "mono"
                            else ("example: rangecfg calibrate stereo --left 'l*.jpg' --right 'r*.jpg' --board "
                                  "chess:9x6 --square-m 0.025 -o calib/stereo.yaml --report calib/stereo.png"))
        k.add_argument("--camera", action="append", help="live camera: V4L2 device or index (stereo: twice, or one "
                                                         "side-by-side camera)")
        if kind == "mono":
            k.add_argument("--images", help="image files (a glob, quoted)")
        else:
            k.add_argument("--left", help="left images (a glob, quoted)")
            k.add_argument("--right", help="right images (a glob, quoted), pairing with --left in sorted order")
        _board_options(k)
        k.add_argument("-o", "--output", required=True, help="calibration file to write (OpenCV FileStorage YAML)")
        k.add_argument("--report", help="PNG report: coverage, per-view errors (stereo: a rectified pair)")
        k.add_argument("--min-views", type=int, default=6, help="fewest views to calibrate from (default 6)")
        k.add_argument("--no-reject", action="store_true", help="keep every view (no outlier rejection)")
        k.add_argument("--preview", action="store_true", help="live: show a preview window where a display exists")
        k.add_argument("--max-frames", type=int, default=0, help="live: stop after this many frames")
        k.add_argument("--timeout-s", type=float, default=600, help="live: give up after this long (default 600)")
        k.set_defaults(handler=cmd_calibrate)

    f = sub.add_parser("focal", help="focal length in pixels from one image of an object at a known distance",
                       description="F = W * D / L (the first paper): W, the object's width in pixels measured by "
                                   "the daemon's sub-pixel edges; D the distance, L the class's size_m.",
                       epilog="example: rangecfg focal box_1m.png -c ranged.toml --object red_box --distance-m 1.0 "
                              "-o calib/focal.yaml")
    f.add_argument("image", help="image of the object at --distance-m")
    f.add_argument("-c", "--config", default=INSTALLED_CONFIG,
                   help="config with the object class (default $RANGECFG_CONFIG or /etc/ranged/ranged.toml)")
    f.add_argument("--object", required=True, help="the [[object]] name")
    f.add_argument("--distance-m", type=float, required=True, help="distance of the object from the camera, m")
    f.add_argument("-o", "--output", help="write a focal-only mono calibration file the daemon reads")
    f.set_defaults(handler=cmd_focal)

    t = sub.add_parser("teach", help="a colour class from a box drawn around the object in an image",
                       description="The daemon proposes the class (ranged --propose-class): the object's outline in "
                                   "the box, its paint's colour ranges with margins for other light, its shape. "
                                   "The class is written into the config only when it finds the object again; "
                                   "what it finds is drawn on --png.",
                       epilog="example: rangecfg teach box_1m.png -c ranged.toml --object red_box --box 250,180,140,"
                              "120 --size-m 0.20 --other-size-m 0.15 --distance-m 1.0 -o calib/focal.yaml")
    t.add_argument("image", help="an image of the object, from the sensor's camera")
    t.add_argument("-c", "--config", default=INSTALLED_CONFIG,
                   help="config to write the class into (default $RANGECFG_CONFIG or /etc/ranged/ranged.toml)")
    t.add_argument("--object", required=True, help="the class's name (an [[object]] of that name is replaced)")
    t.add_argument("--box", required=True, help="X,Y,W,H: the box around the object, pixels of the image")
    t.add_argument("--size-m", type=float, required=True, help="the object's width, m")
    t.add_argument("--other-size-m", type=float, help="its height, m: the class then knows its shape")
    t.add_argument("--distance-m", type=float, help="the object's distance in the image: also the focal length")
    t.add_argument("-o", "--output", help="with --distance-m: write the focal-only calibration file")
    t.add_argument("--png", help="the image with what the class finds drawn on it (default teach-OBJECT.png)")
    t.set_defaults(handler=cmd_teach)

    pt = sub.add_parser("pattern", help="a printable calibration target or ArUco marker at exact scale (PDF and PNG)",
                        description="A chessboard or ChArUco board (--board), or one ArUco marker (--marker) on white "
                                    "paper with its quiet zone, with a 100 mm scale bar to check the print.",
                        epilog="example: rangecfg pattern --board chess:9x6 --square-m 0.025 --paper a4 -o "
                               "board.pdf   or   rangecfg pattern --marker 7 --size-m 0.15 -o marker7.pdf")
    _board_options(pt, pattern=True)
    pt.add_argument("--marker", type=int, metavar="ID", help="one ArUco marker of this id instead of a board")
    pt.add_argument("--size-m", type=float, help="with --marker: the side of its black square, metres")
    pt.add_argument("--paper", default="a4", help="a4 or letter")
    pt.add_argument("-o", "--output", required=True, help="output file (.pdf; a .png is written beside it)")
    pt.set_defaults(handler=cmd_pattern)

    default_cfg = os.environ.get("RANGECFG_CONFIG")
    cf = sub.add_parser("config", help="write, check, show and edit a ranged config",
                        description="The same schema as the daemon's --check-config (firmware/schema/config.json).",
                        epilog="example: rangecfg config check /etc/ranged/ranged.toml")
    csub2 = cf.add_subparsers(dest="action", metavar="init|check|show|set|overrides", required=True)
    ci = csub2.add_parser("init", help="write a commented starting config",
                          epilog="example: rangecfg config init --use count --camera v4l2:/dev/video0 -o ranged.toml")
    ci.add_argument("--use", choices=["mono", "stereo", "count"], required=True,
                    help="mono: distance to objects of known size; stereo: the nearest obstacle in a region; "
                         "count: objects crossing a line")
    ci.add_argument("--camera", default="v4l2:/dev/video0", help="camera source URI (default v4l2:/dev/video0)")
    ci.add_argument("-o", "--output", help="file to write (default: standard output)")
    ci.add_argument("--force", action="store_true", help="replace an existing file")
    for name, helptext, example in (
            ("check", "check a config: FILE:LINE: key: message per problem, exit 2 if any",
             "example: rangecfg config check /etc/ranged/ranged.toml"),
            ("show", "print a config (--effective: with the overrides changed at run time applied)",
             "example: rangecfg config show --effective /etc/ranged/ranged.toml"),
            ("overrides", "list the values changed at run time (over Modbus) that the daemon applies over the config, "
             "with origin and time; --clear drops them, --apply writes them into the config",
             "example: rangecfg config overrides /etc/ranged/ranged.toml --apply"),
            ("set", "set one key, keeping comments and layout; refused when the result is invalid",
             "example: rangecfg config set ranged.toml zone.stop.distance_m 0.7")):
        c2 = csub2.add_parser(name, help=helptext, epilog=example)
        c2.add_argument("file", nargs="?" if default_cfg else None, default=default_cfg,
                        help="config file (default $RANGECFG_CONFIG)")
        if name == "show":
            c2.add_argument("--effective", action="store_true", help="apply the overrides changed at run time")
        if name == "overrides":
            g = c2.add_mutually_exclusive_group()
            g.add_argument("--clear", action="store_true", help="remove the overrides file (the config's values apply "
                                                                "at the next start; the Modbus coil clear_overrides "
                                                                "clears them at once)")
            g.add_argument("--apply", nargs="?", const="", metavar="FILE",
                           help="write the overrides into FILE (default: the config itself), comments kept, then "
                                "remove them")
        if name == "set":
            c2.add_argument("key", help="zone.NAME.KEY, object.NAME.KEY, line.NAME.KEY, TABLE.KEY, outputs.T.KEY")
            c2.add_argument("value", help="a TOML value (0.7, [320, 0], \"text\") or a bare word")
    cf.set_defaults(handler=cmd_config)

    mo = sub.add_parser("monitor", help="watch a running sensor over Modbus TCP or its serial line",
                        epilog="example: rangecfg monitor --modbus 192.0.2.10:502   or   rangecfg monitor --serial "
                               "/dev/ttyUSB0 --json   or   rangecfg monitor --mqtt mqtt://broker.local")
    mo.add_argument("--modbus", default=os.environ.get("RANGECFG_MODBUS"),
                    help="HOST[:PORT] (default $RANGECFG_MODBUS; port 502)")
    mo.add_argument("--serial", help="serial device carrying the $RNG or JSON lines")
    mo.add_argument("--mqtt", metavar="URL", help="mqtt://HOST[:PORT] or mqtts://: every sensor on this broker, a line "
                                                   "each (docs/mqtt.md)")
    mo.add_argument("--username", help="--mqtt: the broker's user name")
    mo.add_argument("--password-file", help="--mqtt: a file holding the password")
    mo.add_argument("--ca-file", help="--mqtt with mqtts://: the CA certificate (PEM) to check the broker against")
    mo.add_argument("-c", "--config", default=os.environ.get("RANGECFG_CONFIG"),
                    help="the sensor's config, for zone, class and line names, and the zone thresholds the serial "
                         "line does not carry (default $RANGECFG_CONFIG)")
    mo.add_argument("--baud", type=int, default=115200, help="serial baud rate (default 115200)")
    mo.add_argument("--json", action="store_true", help="print one JSON record per update, for scripts")
    mo.add_argument("--plot", metavar="FILE.png",
                    help="save a PNG at the end: the nearest distance against time, each zone's threshold (a line "
                         "named after its zone) and alarm state")
    mo.add_argument("--seconds", type=float, help="stop after this long")
    mo.add_argument("--count", type=int, help="stop after this many updates")
    mo.set_defaults(handler=cmd_monitor)

    cr = sub.add_parser("counts", help="reset line counts on a running sensor (over Modbus)",
                        epilog="example: rangecfg counts reset --modbus 192.0.2.10:502 --line 0")
    cr.add_argument("action", choices=["reset"], help="reset: set the counts to zero")
    cr.add_argument("--modbus", default=os.environ.get("RANGECFG_MODBUS"), help="HOST[:PORT] (default "
                                                                                "$RANGECFG_MODBUS)")
    cr.add_argument("--line", type=int, help="one line (config order); default every line")
    cr.add_argument("--unit", type=int, default=1, help="Modbus unit id (default 1)")
    cr.set_defaults(handler=cmd_counts)

    ca = sub.add_parser("cameras", help="list this board's cameras (V4L2 and libcamera) with the URI for each",
                        epilog="example: rangecfg cameras   or   rangecfg cameras --json")
    ca.add_argument("--json", action="store_true", help="print the listing as JSON (ranged --list-cameras --json)")
    ca.set_defaults(handler=cmd_cameras)

    for name, helptext, example in (
            ("snapshot", "save the live view's newest annotated frame from a running sensor's web page",
             "example: rangecfg snapshot -o frame.png   or   rangecfg snapshot --url http://127.0.0.1:8080 -o f.png"),
            ("view", "open a running sensor's web page in the browser (after checking that it answers)",
             "example: rangecfg view   or   rangecfg view -c /etc/ranged/ranged.toml")):
        w = sub.add_parser(name, help=helptext, epilog=example)
        w.add_argument("--url", help="the page, http://HOST:PORT (default: -c's [outputs.http] listen, else "
                                     "$RANGECFG_URL, else http://127.0.0.1:8080)")
        w.add_argument("-c", "--config", default=os.environ.get("RANGECFG_CONFIG"),
                       help="the sensor's config: its [outputs.http] listen is the page (default $RANGECFG_CONFIG)")
        if name == "snapshot":
            w.add_argument("-o", "--output", required=True, help="the image to write (.png or .jpg)")
            w.set_defaults(handler=_web("cmd_snapshot"))
        else:
            w.add_argument("--no-browser", action="store_true", help="only check the page and print its address")
            w.set_defaults(handler=_web("cmd_view"))

    r = sub.add_parser("registers", help="print the Modbus register map (from the daemon's one definition)",
                       epilog="example: rangecfg registers --json")
    r.add_argument("--json", action="store_true", help="print the map as JSON")
    r.set_defaults(handler=cmd_registers)
    return p


def _internal_error(e: BaseException) -> int:
    """The last line of defence: an exception no handler expected is a bug of rangecfg, said in one line
    (RANGECFG_TRACEBACK=1 shows the traceback for the report)."""
    if os.environ.get("RANGECFG_TRACEBACK"):
        import traceback

        traceback.print_exception(e)
    print(f"rangecfg: internal error: {type(e).__name__}: {one_line(str(e)) or 'no message'} (a bug: please "
          "report it with the command line; RANGECFG_TRACEBACK=1 shows where)", file=sys.stderr)
    return 1


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    handler: Handler | None = getattr(args, "handler", None)
    if handler is None:
        parser.print_help()
        return 2
    try:
        rc = handler(args)
        sys.stdout.flush()  # here, where a closed pipe is caught, not at exit
        return rc
    except (UsageError, SceneError) as e:  # a scene file is the user's input too
        print(f"rangecfg: {one_line(str(e))}", file=sys.stderr)
        return 2
    except Failure as e:
        print(f"rangecfg: {one_line(str(e))}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 1
    except BrokenPipeError:
        # The reader of standard output went away (rangecfg registers | head): nothing is left to tell it, and
        # Python's flush at exit must not fail again on the closed pipe.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except Exception as e:  # noqa: BLE001  (the last line of defence: one line, never a traceback)
        return _internal_error(e)


if __name__ == "__main__":
    sys.exit(main())
