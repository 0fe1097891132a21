"""Counting on the two hand-annotated real recordings (tests/data/crossings/*): the daemon with its default
motion settings (only the scene's line and anchor), scored per crossing event against the truth: direction, and
the frame within 5.

Issue #21's bar is F1 >= 0.97 and the totals within 1 of the truth on both; the daemon does not meet it yet. That
is a strict xfail, so the day it passes the mark has to go. Beside it, the floors of what was measured when the
counter learnt pieces, shared blobs and settled crossings (crowd_topdown F1 0.84, hallway 0.40): a change that
counts worse on real footage fails here.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from conftest import shared_data
from ranged_test import run_ranged

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools"))
import score_crossings as sc  # noqa: E402

# The floors (measured: crowd_topdown F1 0.844, 19 of 23 with 3 extra; hallway 0.400, 1 of 2 with 2 extra).
FLOORS = {"crowd_topdown": {"f1": 0.82, "recall": 0.78}, "hallway": {"f1": 0.4, "recall": 0.5}}


def score_scene(name: str, tmp_path: Path) -> dict:
    video = shared_data(*sc.SCENES[name]["video"])
    cfg = tmp_path / f"{name}.toml"
    cfg.write_text(sc.scene_config(name, video), encoding="utf-8")
    out = tmp_path / f"{name}.jsonl"
    r = run_ranged(["-c", str(cfg), "--fast", "--jsonl", str(out)], timeout=600)
    assert r.returncode == 0, r.stderr
    s = sc.score(sc.truth_events(sc.truth_path(name), sc.SCENES[name]["in_is"]),
                 sc.counted_events(out, sc.LINE_NAME), 5)
    print(f"{name}: F1 {s['f1']:.3f} precision {s['precision']:.3f} recall {s['recall']:.3f}; "
          f"{s['hits']} of {s['truth']} found, {s['counted']} counted "
          f"(in {s['counted_in']}/{s['truth_in']}, out {s['counted_out']}/{s['truth_out']})")
    return s


@pytest.mark.parametrize("name", sorted(sc.SCENES))
def test_real_recording_counts_no_worse_than_measured(name: str, tmp_path: Path) -> None:
    s = score_scene(name, tmp_path)
    assert s["f1"] >= FLOORS[name]["f1"], s
    assert s["recall"] >= FLOORS[name]["recall"], s


@pytest.mark.xfail(strict=True, reason="issue #21: F1 0.84 (crowd_topdown) and 0.40 (hallway) against the bar of 0.97")
def test_real_recordings_meet_the_issue_bar(tmp_path: Path) -> None:
    for name in sorted(sc.SCENES):
        s = score_scene(name, tmp_path)
        assert s["f1"] >= 0.97, (name, s)
        assert abs(s["counted_in"] - s["truth_in"]) + abs(s["counted_out"] - s["truth_out"]) <= 1, (name, s)
