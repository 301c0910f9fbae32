"""The table build's end-state path against the general build, over the whole 4× grid.

The end-state path (all profiles × start SOCs in one end-state loop, start SOCs sharing their
profile's power row) must give the general build's table (one battery-engine row per cell,
the general step loop) to the last bit: tolerance 0, the same content hash.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from planner.battery.parameters import FrequencyLossTable, PackParams
from planner.battery.presets import get_cell
from planner.errors import ParameterError
from planner.table import DroneModel, TableAxes, build_table
from planner.table._common import ARRAYS

#: Four times Algorithm 1's grid over the same ranges (benchmarks/bench_table.py --grid 4x).
AXES_4X = TableAxes(
    payload_kg=tuple(round(0.05 * i, 10) for i in range(1, 9)),
    distance_m=tuple(50.0 * i for i in range(1, 21)),
    speed_mps=TableAxes.paper().speed_mps,
    soc=TableAxes.paper().soc,
)


def test_4x_grid_equals_the_general_build() -> None:
    model = DroneModel.default()
    fast = build_table(model, AXES_4X)
    ref = build_table(model, AXES_4X, engine="general")
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(fast, name), getattr(ref, name), err_msg=name)
    assert fast.content_hash == ref.content_hash
    # the grid reaches cut-off, infeasible cells and ordinary ones
    assert 0 < int(fast.hit_cutoff.sum()) < AXES_4X.size
    assert 0 < int(fast.feasible.sum()) < AXES_4X.size


def test_paper_grid_on_the_seed_pack_equals_the_general_build() -> None:
    # lipo3s5000: SOC-dependent RC elements (the lookup's gathered parameters)
    from planner.battery.presets import get_pack

    model = dataclasses.replace(DroneModel.default(), pack=get_pack("lipo3s5000"))
    fast = build_table(model)
    ref = build_table(model, engine="general")
    assert fast.content_hash == ref.content_hash


def test_load_frequency_pack_builds_on_the_general_path() -> None:
    # The end-state loop carries no load-frequency history: such a pack takes the general
    # path, so "auto" and "general" are the same build.
    table = FrequencyLossTable((0.0, 0.005, 0.05), (0.0, 0.0, 0.02), window_s=120.0)
    cell = dataclasses.replace(get_cell("chen2006"), frequency_loss=table)
    pack = PackParams(cell, 3, 5000.0 / 850.0, converter_efficiency=0.9)
    model = dataclasses.replace(DroneModel.default(), pack=pack)
    axes = TableAxes(
        payload_kg=(0.1, 0.3), distance_m=(100.0, 400.0), speed_mps=(2.0, 5.0), soc=(0.5, 1.0)
    )
    off = dataclasses.replace(model, frequency_loss=False)
    with_f = build_table(model, axes)
    assert with_f.content_hash == build_table(model, axes, engine="general").content_hash
    assert (
        build_table(off, axes).content_hash == build_table(off, axes, engine="general").content_hash
    )


def test_unknown_engine_is_refused() -> None:
    with pytest.raises(ParameterError, match="engine"):
        build_table(DroneModel.default(), engine="fast")  # type: ignore[arg-type]
