"""The ``ecker3s1p`` pack preset is the pack the DFN reference was run as (docs/validation.md)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from planner.battery import get_cell, get_pack

DFN = Path(__file__).resolve().parents[2] / "data" / "dfn" / "ecker2015_5ah_profiles.json"


def test_ecker3s1p_is_the_reference_pack_of_the_dfn_flights() -> None:
    ref = json.loads(DFN.read_text(encoding="utf-8"))["pack"]
    pack = get_pack("ecker3s1p")
    assert pack.n_series == ref["n_series"] == 3
    assert pack.n_parallel == ref["n_parallel"] == 1
    assert pack.cell == get_cell("ecker2015_5ah")
    # Ideal scaling (seed section IV): 3 × the cell's 3.0 V cut-off is the seed's 9.0 V.
    assert pack.v_cutoff_v == pytest.approx(9.0, abs=1e-12)
    assert pack.capacity_ah == pytest.approx(pack.cell.capacity_ah, rel=1e-12)
    assert pack.converter_efficiency == pytest.approx(0.9)  # seed section VI-D1
