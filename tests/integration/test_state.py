"""The [state] folder as an attacker or a careless user leaves it: saved values are checked like a Modbus write,
a refused file is kept aside and raises state_invalid (every output off), never "all clear" at a wrong value."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from conftest import mono_config
from ranged_test import read_jsonl, run_ranged


@pytest.mark.parametrize("distance_m", [0, -1, 1e300])
def test_saved_zone_settings_outside_the_write_rules_are_refused(distance_m: float, recordings,
                                                                 tmp_path: Path) -> None:
    rec = recordings("approach", frames=240)  # 8 s: reaches 0.5 m at 5 s
    state = tmp_path / "state"
    state.mkdir()
    (state / "settings.json").write_text(json.dumps(
        {"zones": [{"name": "stop", "distance_m": distance_m, "hysteresis_m": 0}]}))
    cfg = mono_config(tmp_path, rec["source"], rec["calibration"], extra=f'[state]\npath = "{state}"\n')
    out = tmp_path / "records.jsonl"
    r = run_ranged(["-c", str(cfg), "--fast", "--jsonl", str(out)])
    assert r.returncode == 0, r.stderr
    assert "settings.json" in r.stderr and "state_invalid" in r.stderr and "the config's zone values apply" in r.stderr
    records = read_jsonl(out)
    assert all("state_invalid" in x["faults"] for x in records)
    assert all(z["output"] == "off" for x in records for z in x["zones"])
    assert (state / "settings.json.refused").exists()
    # The config's 0.80 m stays in force: the zone alarms on the same frames as with no saved file at all (on
    # ba42b4d a distance of 0 never alarmed).
    plain = tmp_path / "plain.jsonl"
    cfg_plain = mono_config(tmp_path, rec["source"], rec["calibration"])
    assert run_ranged(["-c", str(cfg_plain), "--fast", "--jsonl", str(plain)]).returncode == 0
    want = [x["zones"][0]["alarm"] for x in read_jsonl(plain)]
    assert any(want)
    assert [x["zones"][0]["alarm"] for x in records] == want


@pytest.mark.parametrize("count", ["-1", "4294967296", "1e20"])
def test_out_of_range_saved_counts_are_refused_and_kept(count: str, recordings, tmp_path: Path) -> None:
    rec = recordings("crossing")
    scene = json.loads((Path(rec["dir"]) / "scene.json").read_text())
    line = scene["lines"][0]
    state = tmp_path / "state"
    state.mkdir()
    bad = f'{{"lines": [{{"name": "{line["name"]}", "in": {count}, "out": 0}}]}}'
    (state / "counts.json").write_text(bad)
    cfg = tmp_path / "count.toml"
    cfg.write_text(f'[camera]\nsource = "{rec["source"]}"\n[motion]\nenabled = true\n'
                   f'[[line]]\nname = "{line["name"]}"\nfrom_px = {line["from_px"]}\nto_px = {line["to_px"]}\n'
                   f'[state]\npath = "{state}"\n')
    out = tmp_path / "records.jsonl"
    r = run_ranged(["-c", str(cfg), "--fast", "--frames", "10", "--jsonl", str(out)])
    assert r.returncode == 0, r.stderr
    assert "counts.json" in r.stderr and "not a count" in r.stderr and "state_invalid" in r.stderr
    records = read_jsonl(out)
    assert all("state_invalid" in x["faults"] for x in records)
    assert all(x["lines"][0]["in"] == 0 for x in records), "neither wrapped nor restored"
    assert (state / "counts.json.refused").read_text() == bad
