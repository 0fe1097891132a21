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
from rangecfg.errors import Failure, UsageError

Handler = Callable[[argparse.Namespace], int]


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


from rangecfg.synth import PRESETS  # noqa: E402  (names only; cv2 loads with it)


def cmd_synth(args: argparse.Namespace) -> int:
    from rangecfg import synth

    scene = synth.load_scene(args.scene)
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
        sx, sy = w / scene.camera.width_px, h / scene.camera.height_px
        scene.camera.width_px, scene.camera.height_px = w, h
        scene.camera.focal_px *= sx
        for ln in scene.lines:
            ln["from_px"] = [ln["from_px"][0] * sx, ln["from_px"][1] * sy]
            ln["to_px"] = [ln["to_px"][0] * sx, ln["to_px"][1] * sy]
    if args.seed is not None:
        scene.seed = args.seed
    if args.baseline_m is not None:
        scene.baseline_m = args.baseline_m
    info = synth.render_scene(scene, Path(args.output), fmt=args.format)
    print(json.dumps(info))
    return 0


def cmd_registers(args: argparse.Namespace) -> int:
    out = subprocess.run([_daemon(), "--print-register-map"], capture_output=True, text=True, check=False)
    if out.returncode != 0:
        raise Failure(f"ranged --print-register-map failed: {out.stderr.strip()}")
    if args.json:
        print(out.stdout, end="")
        return 0
    data = json.loads(out.stdout)
    print(f"register map version {data['map_version']}")
    print(f"{'table':<9} {'addr':>5} {'words':>5}  {'name':<20} {'unit':<5} meaning")
    for r in data["registers"]:
        print(f"{r['table']:<9} {r['address']:>5} {r['words']:>5}  {r['name']:<20} {r['unit']:<5} {r['meaning']}")
    return 0


def _parser() -> argparse.ArgumentParser:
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
    s.add_argument("--exposure", type=float, help="exposure gain, 0.25 (dark) to 4 (bright)")
    s.add_argument("--size", help="image size WIDTHxHEIGHT (focal length scales with it)")
    s.add_argument("--seed", type=int, help="random seed for texture and noise")
    s.add_argument("--baseline-m", type=float, help="render a side-by-side stereo pair with this baseline")
    s.add_argument("--format", choices=["video", "png"], default="video", help="FFV1 video (default) or PNG frames")
    s.set_defaults(handler=cmd_synth)

    r = sub.add_parser("registers", help="print the Modbus register map (from the daemon's one definition)",
                       epilog="example: rangecfg registers --json")
    r.add_argument("--json", action="store_true", help="print the map as JSON")
    r.set_defaults(handler=cmd_registers)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    handler: Handler | None = getattr(args, "handler", None)
    if handler is None:
        parser.print_help()
        return 2
    try:
        return handler(args)
    except UsageError as e:
        print(f"rangecfg: {e}", file=sys.stderr)
        return 2
    except Failure as e:
        print(f"rangecfg: {e}", file=sys.stderr)
        return 1
    except ValueError as e:  # SceneError and other input errors of the library
        print(f"rangecfg: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 1


if __name__ == "__main__":
    sys.exit(main())
