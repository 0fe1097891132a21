"""Files named on the command line, read and written with one-line reasons (rangecfg.errors) in place of
tracebacks: every reason names the file and the option that named it."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from rangecfg.errors import UsageError, file_error


@contextlib.contextmanager
def opencv_quiet() -> Iterator[None]:
    """OpenCV's own log lines ("[ WARN:0@0.08] global cap_v4l.cpp:914 open ...") silenced where rangecfg says
    the reason itself in one line: opening a capture or a file."""
    import cv2

    level = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
    try:
        yield
    finally:
        cv2.utils.logging.setLogLevel(level)


def _file_above(p: Path) -> Path | None:
    """The regular file a path runs through ("a.png/x"), where "does not exist" would mislead."""
    for up in p.parents:
        if up.is_file():
            return up
    return None


def output_file(path: str | Path, option: str) -> Path:
    """An output file, checked before the work that fills it (a calibration takes a while): its folder
    exists and is a folder, and it is not a folder itself. What only the write can tell is caught there."""
    p = Path(path)
    parent = p.parent
    if p.is_dir():
        raise UsageError(f"{option} {p}: is a folder; expected a file name")
    if not parent.exists():
        above = _file_above(p)
        if above is not None:
            raise UsageError(f"{option} {p}: {above} is a file, not a folder")
        raise UsageError(f"{option} {p}: the folder {parent} does not exist")
    if not parent.is_dir():
        raise UsageError(f"{option} {p}: {parent} is a file, not a folder")
    if not os.access(parent, os.W_OK):
        raise UsageError(f"{option} {p}: the folder {parent} is not writable")
    return p


def output_image(path: str | Path, option: str) -> Path:
    """An output image: an output file whose extension names a format OpenCV writes (.png, .jpg)."""
    import cv2

    p = output_file(path, option)
    if not cv2.haveImageWriter(str(p)):
        raise UsageError(f"{option} {p}: not an image name OpenCV can write (an extension such as .png is needed)")
    return p


def output_folder(path: str | Path, option: str) -> Path:
    """An output folder, made (with its parents) when it does not exist yet."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise UsageError(f"{option} {p}: is a file; expected a folder")
    above = _file_above(p)
    if above is not None:
        raise UsageError(f"{option} {p}: {above} is a file, not a folder")
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise file_error(f"{option} {p}", e, "make the folder") from e
    if not os.access(p, os.W_OK):
        raise UsageError(f"{option} {p}: the folder is not writable")
    return p


def read_text(path: str | Path, what: str) -> str:
    """A text file a person wrote (a config, a scene), UTF-8; `what` says what it was expected to be."""
    p = Path(path)
    if p.is_dir():
        raise UsageError(f"{p}: is a folder; expected {what}")
    try:
        return p.read_text(encoding="utf-8")
    except FileNotFoundError as e:
        raise UsageError(f"{p}: no such file; expected {what}") from e
    except OSError as e:
        raise file_error(p, e, "read") from e
    except UnicodeDecodeError as e:
        raise UsageError(f"{p}: not a text file (not UTF-8 at byte {e.start}); expected {what}") from e


def write_text(path: str | Path, text: str, option: str) -> None:
    try:
        Path(path).write_text(text, encoding="utf-8")
    except OSError as e:
        raise file_error(f"{option} {path}", e, "write") from e


def write_image(path: str | Path, img: Any, option: str, params: list[int] | None = None) -> None:
    """An image encoded in memory, then written as bytes: cv2.imwrite says only False, where a write says why
    (a folder that went away, a disk full). The format is the name's extension."""
    import cv2

    suffix = Path(path).suffix
    try:
        ok, data = cv2.imencode(suffix or ".none", img, params or [])
    except cv2.error:
        ok = False
    if not ok:
        raise UsageError(f"{option} {path}: not an image name OpenCV can write (an extension such as .png is "
                         "needed)")
    try:
        Path(path).write_bytes(data.tobytes())
    except OSError as e:
        raise file_error(f"{option} {path}", e, "write") from e


def storage_for_writing(path: str | Path, option: str) -> Any:
    """An OpenCV FileStorage open for writing: a path it cannot open gives a FileStorage that raises a cryptic
    cv2.error ("Emitter is not available") at the first write."""
    import cv2

    try:
        with opencv_quiet():
            fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
        opened = fs.isOpened()
    except cv2.error:
        opened = False
    if not opened:
        raise UsageError(f"{option} {path}: cannot write a calibration file there (a .yaml, .yml, .xml or .json "
                         "name in a writable folder is needed)")
    return fs
