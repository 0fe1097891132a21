"""`rangecfg cameras`: the cameras a board has, as the daemon's own capture code sees them.

The listing is `ranged --list-cameras --json` (V4L2 ioctls and libcamera's CameraManager, the libraries the
sources open cameras with), so a URI shown here is one the daemon can open. This module only presents it.
"""

from __future__ import annotations

import json
import subprocess
from typing import Any

from rangecfg.errors import Failure

# Listing asks every driver (each size's frame rates, each control) and starts libcamera's camera manager:
# well under a second on a board, about a minute under the test VM's software emulation. A driver that
# never answers is what the limit is for.
LIST_TIMEOUT_S = 240


def listing(daemon: str) -> dict[str, Any]:
    try:
        r = subprocess.run([daemon, "--list-cameras", "--json"], capture_output=True, text=True,
                           timeout=LIST_TIMEOUT_S, check=False)
    except OSError as e:
        raise Failure(f"{daemon}: cannot run: {e.strerror}") from e
    except subprocess.TimeoutExpired as e:
        raise Failure(f"{daemon} --list-cameras: no answer in {LIST_TIMEOUT_S} s (a camera driver that hangs?)") \
            from e
    if r.returncode != 0:
        last = (r.stderr.strip().splitlines() or ["no message"])[-1]
        raise Failure(f"{daemon} --list-cameras failed (exit {r.returncode}): {last}")
    try:
        return json.loads(r.stdout)
    except json.JSONDecodeError as e:
        raise Failure(f"{daemon} --list-cameras: not JSON ({e}); is it an older daemon?") from e


def _rates(fps: list[Any]) -> str:
    out = []
    for f in fps:
        if isinstance(f, dict):
            out.append(f"{f.get('min', '?')}-{f.get('max', '?')}")
        else:
            out.append(f"{f:g}")
    return "/".join(out)


def _sizes(fmt: dict[str, Any], limit: int = 6) -> str:
    if "size_range" in fmt:
        r = fmt["size_range"]
        return f"{r['min_width']}x{r['min_height']} to {r['max_width']}x{r['max_height']}"
    sizes = [f"{s['width']}x{s['height']}" + (f"@{_rates(s['fps'])}" if s.get("fps") else "")
             for s in fmt["sizes"]]
    more = len(sizes) - limit
    return ", ".join(sizes[:limit]) + (f" (+{more} more: --json)" if more > 0 else "")


def show(data: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    console = Console()
    v4l2 = data.get("v4l2", [])
    if not v4l2:
        console.print("V4L2: no capture device (no /dev/video* node here captures video)")
    t = Table(title=f"V4L2 capture devices: {len(v4l2)}", show_lines=True)
    for col in ("device", "camera", "stable names", "formats (sizes@fps)", "controls"):
        t.add_column(col, overflow="fold")
    for c in v4l2:
        if "error" in c:
            t.add_row(c["device"], f"[red]{c['error']}[/red]", "", "", "")
            continue
        names = "\n".join(c["by_id"] + c["by_path"]) or "[yellow]none (no udev link): name it by its node[/yellow]"
        formats = "\n".join(f"{f['fourcc']}: {_sizes(f)}" for f in c["formats"]) or "none"
        controls = ", ".join(k["name"] for k in c["controls"]) or "none"
        uri = f"uri: [bold]{c['uri']}[/bold]" if c.get("uri") else c.get("note", "")
        t.add_row(c["device"], f"{c['card']}\n{c['driver']}, {c['bus_info']}\n{uri}", names, formats, controls)
    if v4l2:
        console.print(t)
    lc = data.get("libcamera", {})
    if not lc.get("available"):
        console.print(f"libcamera: {lc.get('note', 'not available')}")
        return
    if not lc["cameras"]:
        console.print("libcamera: no camera (a CSI camera not connected, or its overlay not in config.txt?)")
        return
    t2 = Table(title=f"libcamera cameras: {len(lc['cameras'])}", show_lines=True)
    for col in ("uri", "model", "location", "formats (sizes)"):
        t2.add_column(col, overflow="fold")
    for c in lc["cameras"]:
        formats = "\n".join(f"{f['pixel_format']}: " + ", ".join(f"{s['width']}x{s['height']}" for s in f["sizes"][:6])
                            for f in c["formats"]) or "none"
        t2.add_row(f"[bold]{c['uri']}[/bold]", c.get("model", ""), c.get("location", ""), formats)
    console.print(t2)


def run(daemon: str, as_json: bool) -> int:
    data = listing(daemon)
    if as_json:
        print(json.dumps(data, indent=2))
    else:
        show(data)
    return 0
