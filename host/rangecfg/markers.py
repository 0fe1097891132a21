"""ArUco marker dictionaries by their short names, shared by the synthesized scenes and the printed targets.

A name is OpenCV's DICT_ constant lower-cased without DICT_: 4x4_50, 5x5_100, aruco_original, apriltag_36h11.
"""

from __future__ import annotations

import cv2
import numpy as np

# Those OpenCV 4.6 has as well (the daemon's, on Debian): a marker printed or rendered here is one it can read.
DICTIONARIES: tuple[str, ...] = tuple(
    [f"{n}x{n}_{count}" for n in (4, 5, 6, 7) for count in (50, 100, 250, 1000)]
    + ["aruco_original", "apriltag_16h5", "apriltag_25h9", "apriltag_36h10", "apriltag_36h11"])


def dictionary_name(name: str) -> str | None:
    """The short name of a dictionary given as 4x4_50 or DICT_4X4_50 (any case); None when there is none."""
    short = name.strip().lower()
    short = short.removeprefix("dict_")
    return short if short in DICTIONARIES else None


def dictionary(name: str) -> cv2.aruco.Dictionary:
    """The dictionary of a short name that dictionary_name() accepted."""
    short = dictionary_name(name)
    if short is None:
        raise KeyError(name)
    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, "DICT_" + short.upper()))


def marker_count(name: str) -> int:
    return int(dictionary(name).bytesList.shape[0])


def marker_cells(name: str, marker_id: int) -> np.ndarray:
    """The marker as one pixel a cell, its one-cell black border included (OpenCV's marker length): 0 black,
    255 white, (bits + 2) pixels square."""
    d = dictionary(name)
    return cv2.aruco.generateImageMarker(d, marker_id, d.markerSize + 2, borderBits=1)
