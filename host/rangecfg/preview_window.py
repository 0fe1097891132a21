"""rangecfg's preview window: a helper process run by an interpreter whose OpenCV has a GUI backend.

The venv's opencv-python-headless has cv2.imshow but no GUI behind it, so rangecfg (rangecfg.preview) runs this
file with an interpreter whose OpenCV has one (Debian's python3-opencv for /usr/bin/python3). It imports
nothing of rangecfg, and only what that interpreter has: cv2 and numpy.

Protocol, on standard input: frames, each a 16-byte header (b"RFRM", height, width, channels as big-endian
32-bit unsigned) and then height * width * channels bytes of 8-bit BGR (or grey) pixels. Standard output gets
one line, "ready", once the window is open; an error before that is on standard error and the exit status is
not 0. End of input closes the window.
"""

from __future__ import annotations

import os
import select
import struct
import sys

import cv2
import numpy as np

HEADER = struct.Struct("!4sIII")
MAGIC = b"RFRM"
# Waiting for the next frame, the window is repainted this often (its event loop runs in cv2.waitKey).
IDLE_MS = 30


def read_exact(fd: int, n: int) -> bytes | None:
    """n bytes from the pipe, unbuffered (a buffer read ahead would hide a frame from select); None at its end."""
    parts, left = [], n
    while left:
        chunk = os.read(fd, min(left, 1 << 20))
        if not chunk:
            return None
        parts.append(chunk)
        left -= len(chunk)
    return b"".join(parts)


def main() -> int:
    title = sys.argv[1] if len(sys.argv) > 1 else "rangecfg preview"
    # No toolbar or status bar (Qt adds them by default): the frame alone.
    cv2.namedWindow(title, cv2.WINDOW_AUTOSIZE | cv2.WINDOW_GUI_NORMAL)
    # Something to show at once, so that the window is mapped before the first frame arrives.
    waiting = np.full((120, 480, 3), 40, np.uint8)
    cv2.putText(waiting, "waiting for frames", (20, 70), cv2.FONT_HERSHEY_SIMPLEX, 0.8, (220, 220, 220), 2)
    cv2.imshow(title, waiting)
    cv2.waitKey(1)
    print("ready", flush=True)
    fd = sys.stdin.fileno()
    while True:
        ready, _, _ = select.select([fd], [], [], IDLE_MS / 1000)
        if not ready:
            cv2.waitKey(1)
            continue
        head = read_exact(fd, HEADER.size)
        if head is None:
            break  # rangecfg closed the pipe: calibration over
        magic, h, w, c = HEADER.unpack(head)
        if magic != MAGIC or c not in (1, 3) or not (0 < h <= 8192 and 0 < w <= 8192):
            print(f"preview_window: bad frame header {head!r}", file=sys.stderr)
            return 3
        data = read_exact(fd, h * w * c)
        if data is None:
            break
        img = np.frombuffer(data, np.uint8).reshape((h, w, c) if c == 3 else (h, w))
        cv2.imshow(title, img)
        cv2.waitKey(1)
    cv2.destroyAllWindows()
    return 0


if __name__ == "__main__":
    sys.exit(main())
