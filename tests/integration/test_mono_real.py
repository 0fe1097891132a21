"""Mono ranging on real photos: OpenCV's chessboard views (webcam, 640x480, strong barrel distortion), whose
distances are known independently from the board's pose (tests/data/chessboard-views/truth.csv). The board is
ranged by method edges and by a colour class through the daemon, with the reference calibration and defaults."""
from __future__ import annotations

import math
import sys
from pathlib import Path

from conftest import shared_data
from ranged_test import RANGED

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools"))
import chessboard_views as cbv  # noqa: E402


def test_edges_ranges_the_near_frontal_views_to_their_pose(tmp_path: Path) -> None:
    results = cbv.range_views(RANGED, "edges", shared_data("opencv-stereo-calib"), tmp_path)
    print("\n".join(cbv.table({"edges": results})))
    frontal = [r for r in results if r.view.tilt_deg <= cbv.FRONTAL_DEG]
    assert len(frontal) == 4
    for r in frontal:
        assert r.distance_m is not None, r.view.file
        # The measurement itself: within 1.5 % of what a perfect pinhole measurement reads at this tilt.
        assert abs(r.error_pct(r.view.pinhole_m)) < 1.5, (r.view.file, r.distance_m)
        # Against the truth, the foreshortening of a board tilted by t (1 / cos t) comes on top.
        bound = 1.5 + 100 * (1 / math.cos(math.radians(r.view.tilt_deg)) - 1)
        assert abs(r.error_pct(r.view.z_m)) < bound, (r.view.file, r.distance_m)
        # The board cut by the image's edge is said to be.
        assert r.cut_off == (not r.view.inside), r.view.file
    # Every whole view up to 30 degrees of tilt is found and measured to 1.5 % of the pinhole ideal (left02, at
    # 41 degrees, is the one whole view beyond).
    for r in results:
        if r.view.inside and r.view.tilt_deg <= 30:
            assert r.distance_m is not None and abs(r.error_pct(r.view.pinhole_m)) < 1.5, r.view.file


def test_a_colour_class_for_the_white_paper_ranges_the_level_views(tmp_path: Path) -> None:
    results = cbv.range_views(RANGED, "hsv", shared_data("opencv-stereo-calib"), tmp_path)
    print("\n".join(cbv.table({"hsv": results})))
    frontal = [r for r in results if r.view.tilt_deg <= cbv.FRONTAL_DEG]
    # Views whose board is level (roll near 0): the paper's white is one region; measured to 2 % of the pinhole
    # ideal. (left07, turned 71 degrees, has its white squares cut apart by the black ones along a margin
    # under a pixel wide: no colour class sees it as one object; method edges does.)
    level = [r for r in frontal if abs(r.view.roll_deg) < 30]
    assert len(level) == 3
    for r in level:
        assert r.distance_m is not None, r.view.file
        assert abs(r.error_pct(r.view.pinhole_m)) < 2.0, (r.view.file, r.distance_m)
