"""rangecfg snapshot / view: the sensor's web page ([outputs.http], docs/http.md) from the host."""

from __future__ import annotations

import argparse
import http.client
import json
import os
import tomllib
import urllib.error
import urllib.parse
import urllib.request
import webbrowser

from rangecfg.errors import Failure, UsageError
from rangecfg.files import output_image, read_text

DEFAULT_URL = "http://127.0.0.1:8080"


def page_url(args: argparse.Namespace) -> str:
    """--url, else the config's [outputs.http] listen (a wildcard address is reached on loopback), else
    $RANGECFG_URL, else the default loopback page."""
    if args.url:
        url = args.url if "://" in args.url else "http://" + args.url
    elif args.config:
        text = read_text(args.config, "a ranged config (TOML)")
        try:
            cfg = tomllib.loads(text)
        except tomllib.TOMLDecodeError as e:
            raise UsageError(f"-c {args.config}: not valid TOML: {e}") from e
        outputs = cfg.get("outputs")
        http = outputs.get("http") if isinstance(outputs, dict) else None
        listen = http.get("listen") if isinstance(http, dict) else None
        if not isinstance(listen, str):
            raise UsageError(f"-c {args.config}: no [outputs.http] listen = \"HOST:PORT\": the sensor serves no page")
        host, _, port = listen.rpartition(":")
        host = {"0.0.0.0": "127.0.0.1", "[::]": "[::1]", "": "127.0.0.1"}.get(host, host)
        url = f"http://{host}:{port}"
    else:
        url = os.environ.get("RANGECFG_URL", DEFAULT_URL)
    parts = urllib.parse.urlsplit(url)
    if parts.scheme not in ("http", "https") or not parts.netloc:
        raise UsageError(f"--url {url}: expected http://HOST:PORT")
    return url.rstrip("/")


def _get(url: str, timeout_s: float = 10) -> tuple[bytes, dict[str, str]]:
    try:
        with urllib.request.urlopen(url, timeout=timeout_s) as r:
            return r.read(), dict(r.headers)
    except urllib.error.HTTPError as e:
        body = e.read()
        try:
            why = json.loads(body).get("error", "")
        except ValueError:
            why = body[:200].decode(errors="replace")
        raise Failure(f"{url}: the sensor answered {e.code}: {why}") from e
    except urllib.error.URLError as e:
        reason = getattr(e.reason, "strerror", None) or str(e.reason)
        raise Failure(f"{url}: no sensor answers ({reason}); is ranged running with [outputs.http], and is this "
                      "its address? (an SSH tunnel: ssh -L 8080:127.0.0.1:8080 BOARD)") from e
    except (TimeoutError, OSError, http.client.HTTPException) as e:
        raise Failure(f"{url}: no answer a sensor's page gives ({type(e).__name__}: {e}); is this the page's "
                      "address?") from e


def cmd_snapshot(args: argparse.Namespace) -> int:
    """Saves the live view's newest annotated frame (what the page shows) as an image."""
    import cv2
    import numpy as np

    out = output_image(args.output, "-o")
    base = page_url(args)
    jpeg, headers = _get(base + "/api/frame.jpg")
    image = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
    if image is None:
        raise Failure(f"{base}/api/frame.jpg: the answer is not an image ({len(jpeg)} bytes, "
                      f"{headers.get('Content-Type', 'no type')})")
    if not cv2.imwrite(str(out), image):
        raise Failure(f"-o {out}: OpenCV could not write it")
    frame = headers.get("X-Frame", "?")
    print(f"wrote {out}: frame {frame}, {image.shape[1]}x{image.shape[0]}, from {base}")
    return 0


def cmd_view(args: argparse.Namespace) -> int:
    """Checks that the page answers, then opens it in this machine's browser (or says how to reach it)."""
    base = page_url(args)
    body, _ = _get(base + "/api/status")
    try:
        status = json.loads(body)
    except ValueError as e:
        raise Failure(f"{base}/api/status: not the sensor's status (not JSON)") from e
    faults = ", ".join(status.get("faults", [])) or "none"
    print(f"{base}/: ranged {status.get('version', '?')}, {status.get('frames_processed', 0)} frames processed, "
          f"faults: {faults}; writes {'on (with the access token)' if status.get('write_enable') else 'off'}")
    if args.no_browser:
        return 0
    if webbrowser.open(base + "/"):
        print("opened in the browser")
    else:
        print("no browser here: open the address above in one (from another machine: ssh -L 8080:127.0.0.1:8080 "
              "BOARD, then http://127.0.0.1:8080/)")
    return 0
