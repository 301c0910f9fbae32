"""The table build's end-state path against the general build, over the whole 4× grid.

The end-state paths (all profiles × start SOCs in one end-state loop: numba's compiled one, or
numpy's with shared prefixes) must give the general build's table (one battery-engine row per
cell, the general step loop) to the last bit: tolerance 0, the same content hash.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from planner.battery.parameters import FrequencyLossTable, PackParams
from planner.battery.presets import get_cell
from planner.battery.simulate import compiled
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
    # auto: the compiled loop when numba is installed (CI installs the extra `fast`), numpy:
    # numpy's end-state loop with shared prefixes; general: one row per cell, the general loop
    model = DroneModel.default()
    ref = build_table(model, AXES_4X, engine="general")
    for engine in ("auto", "numpy"):
        fast = build_table(model, AXES_4X, engine=engine)  # type: ignore[arg-type]
        for name in ARRAYS:
            np.testing.assert_array_equal(
                getattr(fast, name), getattr(ref, name), err_msg=f"{engine}: {name}"
            )
        assert fast.content_hash == ref.content_hash
    # the grid reaches cut-off, infeasible cells and ordinary ones
    assert 0 < int(ref.hit_cutoff.sum()) < AXES_4X.size
    assert 0 < int(ref.feasible.sum()) < AXES_4X.size


def test_compiled_loop_is_installed_and_used() -> None:
    # CI installs the extra `fast` (.ci/run): the compiled loop must be there, not silently
    # replaced by numpy's
    pytest.importorskip("numba", reason="numba (extra `fast`) is not installed")
    assert compiled.available()
    assert compiled.compile_seconds() >= 0.0
    model = DroneModel.default()
    axes = TableAxes.paper()
    out = compiled.delta_soc_compiled(
        model.pack,
        np.full((2, 5), 20.0),
        np.array([5, 3]),
        np.array([0.5, 1.0]),
        1.0,
        rate_capacity=True,
        grid_points=4001,
    )
    assert out is not None and out[0].shape == (2, 2)
    assert (
        build_table(model, axes).content_hash
        == build_table(model, axes, engine="numpy").content_hash
    )


def test_without_numba_the_build_falls_back_to_numpy(monkeypatch: pytest.MonkeyPatch) -> None:
    model = DroneModel.default()
    with_numba = build_table(model)
    monkeypatch.setattr(compiled, "_load", lambda: None)
    assert not compiled.available()
    assert build_table(model).content_hash == with_numba.content_hash


def test_compiled_loop_declines_what_it_does_not_cover() -> None:
    # the usable-capacity table and the exact curves take numpy's loop
    from planner.battery.parameters import UsableCapacityTable

    table = UsableCapacityTable(c_rate=(0.2, 1.0, 4.0), usable_frac=(1.0, 0.97, 0.85))
    cell = dataclasses.replace(get_cell("chen2006"), rate_capacity=table)
    pack = PackParams(cell, 3, 5000.0 / 850.0, converter_efficiency=0.9)
    assert not compiled.applies(pack, True, 4001)
    assert compiled.applies(pack, False, 4001)
    assert not compiled.applies(DroneModel.default().pack, True, None)
    model = dataclasses.replace(DroneModel.default(), pack=pack)
    axes = TableAxes(
        payload_kg=(0.1, 0.3), distance_m=(100.0, 400.0), speed_mps=(2.0, 5.0), soc=(0.5, 1.0)
    )
    assert (
        build_table(model, axes).content_hash
        == build_table(model, axes, engine="general").content_hash
    )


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
