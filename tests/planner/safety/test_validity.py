"""Validity of a planned task (issue 13 item 1): the cheap peak-current bound the planner uses
against the simulated peak of the same delivery (independent computation), and the NO-GO it
causes outside the envelope."""

from __future__ import annotations

import numpy as np
import pytest

from planner.battery import simulate_power
from planner.battery.envelope import CellEnvelope, check_current
from planner.drone.profile import delivery_profile
from planner.safety import SafetyInputs, peak_cell_c_rate_bound, task_validity
from planner.schedule import AnalyticCostModel, go_no_go
from planner.table import DroneModel


@pytest.mark.parametrize(
    ("payload", "distance", "speed", "soc0"),
    [(0.1, 300.0, 5.0, 1.0), (0.4, 900.0, 8.0, 0.7), (0.3, 1000.0, 3.0, 0.5), (0.0, 600, 10, 0.4)],
)
def test_the_bound_is_above_the_simulated_peak_and_close_to_it(
    payload: float, distance: float, speed: float, soc0: float
) -> None:
    model = DroneModel.default()
    prof = delivery_profile(model.airframe, payload, distance, speed, model.mission, model.dt_s)
    res = simulate_power(model.pack, prof.power_w, prof.dt_s, soc0)
    end = int(res.end_index[0])
    sim_peak = float(np.max(res.current_a[0, :end])) / (
        model.pack.n_parallel * model.pack.cell.capacity_ah
    )
    s_end = float(res.soc_eff[0, end])
    bound, ok = peak_cell_c_rate_bound(model, payload, distance, speed, s_end)
    assert ok
    assert bound >= sim_peak * (1.0 - 1e-9)
    assert bound <= 1.15 * sim_peak  # the steady-state bound is not far above the transient


def test_out_of_range_is_a_no_go_with_the_reason() -> None:
    model = DroneModel.default()
    cell = model.pack.cell
    import dataclasses

    narrow = dataclasses.replace(
        model,
        pack=dataclasses.replace(
            model.pack, cell=dataclasses.replace(cell, envelope=CellEnvelope(1.0, source="test"))
        ),
    )
    v = task_validity(narrow, 0.3, 800.0, 6.0, 0.5)
    assert not v.in_range and "beyond the 1.00C" in v.reason
    d = go_no_go(AnalyticCostModel(), 0.3, 800.0, 0.9, safety=SafetyInputs(model=narrow))
    assert not d.go and d.reason.startswith("model out of range:")
    assert d.validity is not None and d.validity.fitted_c_rate_max == 1.0


def test_a_cell_without_a_range_is_not_in_range() -> None:
    v = check_current(None, "chen2006", [1.0, 2.0], 1.0, 0.85)
    assert not v.in_range and v.fitted_c_rate_max is None
    assert v.peak_cell_c_rate == pytest.approx(2.0 / 0.85)


def test_remembered_validities_equal_a_fresh_computation() -> None:
    # task_validities remembers rows per model by their exact inputs: a mix of new and
    # repeated rows, in two calls and with another consumption multiplier, gives what the
    # vectorised bound computes for the same rows from scratch.
    from planner.safety import validity as mod

    model = DroneModel.default()
    rng = np.random.default_rng(4)
    rows = [
        (float(rng.uniform(0.1, 0.4)), float(rng.uniform(100, 1000)), float(rng.uniform(3, 9)),
         float(rng.uniform(0.05, 0.9)))
        for _ in range(12)
    ]  # fmt: skip
    for mult, picks in ((1.0, [0, 1, 2, 3, 4, 5]), (1.0, [3, 6, 0, 7, 7, 11]), (1.3, [0, 1])):
        sel = [rows[i] for i in picks]
        cols = [list(c) for c in zip(*sel, strict=True)]
        got = mod.task_validities(model, *cols, mult)
        want = mod._validities(model, *cols, mult)
        assert got == want
