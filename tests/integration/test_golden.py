"""Golden records, in the way of gpsd's regression files: short synthesized recordings run through the daemon,
every record (less its wall-clock latency) compared with a stored file. A change that moves a single distance,
box, count or fault shows here, frame by frame.

The stored files are regenerated only by an explicit command, after a change meant to alter the records:
`make golden` (RANGED_UPDATE_GOLDEN=1 for this module); review the diff before committing it.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from conftest import mono_config
from ranged_test import ROOT, read_jsonl, run_ranged, write_config

GOLDEN = ROOT / "tests" / "data" / "golden"
UPDATE = os.environ.get("RANGED_UPDATE_GOLDEN") == "1"


def canonical(record: dict) -> dict:
    """The record without what depends on the machine's speed (latency); everything else is the contract."""
    return {k: v for k, v in record.items() if k != "latency_ms"}


def counting_toml(tmp: Path, rec: dict) -> Path:
    scene = json.loads((Path(rec["dir"]) / "scene.json").read_text())
    lines = "".join(f'[[line]]\nname = "{ln["name"]}"\nfrom_px = {ln["from_px"]}\nto_px = {ln["to_px"]}\n'
                    for ln in scene["lines"])
    return write_config(tmp / "count.toml",
                        f'[camera]\nsource = "{rec["source"]}"\n[motion]\nenabled = true\n{lines}')


CASES = {
    # A red box approaching through a 0.8 m stop zone: distances, boxes, extents, zone alarms.
    "approach-mono": ("approach", 240, lambda tmp, rec: mono_config(tmp, rec["source"], rec["calibration"])),
    # People-sized blobs crossing a line both ways: counts per frame.
    "crossing-count": ("crossing", None, counting_toml),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_records_match_the_golden_file(case: str, recordings, tmp_path: Path) -> None:
    preset, frames, make_config = CASES[case]
    rec = recordings(preset, frames=frames)
    out = tmp_path / "records.jsonl"
    r = run_ranged(["-c", str(make_config(tmp_path, rec)), "--fast", "--jsonl", str(out)])
    assert r.returncode == 0, r.stderr
    got = [canonical(x) for x in read_jsonl(out)]
    golden = GOLDEN / f"{case}.jsonl"
    if UPDATE:
        golden.write_text("".join(json.dumps(x, sort_keys=True) + "\n" for x in got), encoding="utf-8")
        pytest.skip(f"{golden} written ({len(got)} records)")
    if not golden.exists():
        pytest.fail(f"{golden} is missing: make golden writes it")
    want = read_jsonl(golden)
    assert len(got) == len(want), f"{len(got)} records, the golden file has {len(want)}"
    for g, w in zip(got, want, strict=True):
        assert g == w, (f"frame {w.get('frame')} differs from {golden.name}:\n  got    {json.dumps(g, sort_keys=True)}"
                        f"\n  golden {json.dumps(w, sort_keys=True)}")
