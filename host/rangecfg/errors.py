"""Errors a user can cause: the CLI prints them as one line, "rangecfg: reason", without a traceback.

Exit 2 (UsageError): the command line or a file it names is wrong: a bad argument, a value out of range,
a file missing, unreadable or garbage, an output path that cannot be written.
Exit 1 (Failure): the command line was right but the world was not: a device absent or busy, the network
or the daemon gone, a disk full.
"""

from __future__ import annotations

import errno


class UsageError(Exception):
    """Bad input from the user (argument, file, value); exit code 2."""


class Failure(Exception):
    """The command could not do its work (device, network); exit code 1."""


# What an OSError on a file the user named means when the path was fine but the machine was not.
_MACHINE_ERRNOS = {errno.ENOSPC, errno.EDQUOT, errno.EIO, errno.EROFS, errno.ENOMEM}


def file_error(path: object, e: OSError, doing: str) -> UsageError | Failure:
    """The error to raise for an OSError on a file named on the command line: "PATH: cannot DOING: reason".
    A disk full or failing is a Failure; a path that is wrong (missing, a folder, under a file) a UsageError."""
    why = e.strerror or str(e)
    if e.errno == errno.ENOTDIR:
        why += " (a part of the path is a file)"
    message = f"{path}: cannot {doing}: {why}"
    return Failure(message) if e.errno in _MACHINE_ERRNOS else UsageError(message)


def one_line(message: str) -> str:
    """A message made one line: library messages (OpenCV's, TOML parsers') may span several."""
    return " ".join(part.strip() for part in str(message).splitlines() if part.strip())
