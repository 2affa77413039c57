"""On every map type with background traffic the expert drives random routes without
infractions (collisions, red lights run, stop signs not stopped at, getting blocked).

The full check (2 km per map) is `python bench/expert_drive.py`; here ~300 m per map."""

from __future__ import annotations

import pytest

from bench.expert_drive import TRAFFIC, drive_map


@pytest.mark.parametrize("map_name", sorted(TRAFFIC))
def test_drives_without_infractions(map_name: str) -> None:
    res = drive_map(map_name, km=0.3, seed=1)
    assert res["km"] >= 0.3
    assert (res["collisions"], res["red_lights"], res["stop_signs"], res["blocked"]) == (
        0, 0, 0, 0), res["details"]
