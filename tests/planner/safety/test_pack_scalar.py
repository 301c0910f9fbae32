"""The validity bound's pack figures in plain floats (planner.safety.pack_scalar) against the
numpy path they replace: tolerance 0 (the same IEEE operations in the same order)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from planner.battery.presets import get_pack
from planner.safety import validity as validity_mod
from planner.safety.pack_scalar import c_rate_bounds, interp
from planner.safety.validity import peak_cell_c_rate_bounds, task_validities
from planner.table import DroneModel


def test_interp_is_numpys_interp_bit_for_bit() -> None:
    rng = np.random.default_rng(8)
    model = DroneModel.default()
    cell = model.pack.cell
    tables = [cell.voc_v, cell.r_series_ohm, cell.r_ts_ohm, cell.r_tl_ohm]
    # a table of its own with repeated values and steep pieces
    xs = tuple(np.sort(rng.uniform(0.0, 1.0, 12)).tolist())
    ys = tuple(rng.choice([0.0, 1.0, -3.5, 1e-9, 7.25], 12).tolist())
    pairs = [(t.soc, t.values) for t in tables] + [(xs, ys)]
    for kx, ky in pairs:
        pts = [*kx, -0.1, 1.1, 0.0, 1.0, -0.0, *rng.uniform(-0.05, 1.05, 3000).tolist()]
        pts += [np.nextafter(x, 2.0) for x in kx] + [np.nextafter(x, -2.0) for x in kx]
        want = np.interp(np.asarray(pts), kx, ky).tolist()
        got = [interp(float(x), kx, ky) for x in pts]
        assert got == want  # tolerance 0
    assert np.isnan(interp(float("nan"), xs, ys))


@pytest.mark.parametrize("pack_name", [None, "lipo3s5000"])
@pytest.mark.parametrize("growth", [0.0, 0.37])
def test_c_rate_bounds_are_the_numpy_bounds(pack_name: str | None, growth: float) -> None:
    rng = np.random.default_rng(17)
    model = DroneModel.default()
    pack = model.pack if pack_name is None else get_pack(pack_name)
    pack = dataclasses.replace(pack, resistance_growth_frac=growth)
    model = dataclasses.replace(model, pack=pack)
    n = 400
    w = rng.uniform(0.0, 0.5, n).tolist()
    d = rng.uniform(100.0, 1500.0, n).tolist()
    v = rng.uniform(2.0, 14.0, n).tolist()
    s = [*rng.uniform(-0.05, 1.05, n - 4).tolist(), 0.0, 1.0, cell_floor(pack), 0.5]
    mult = 1.12
    want_c, want_ok = peak_cell_c_rate_bounds(model, w, d, v, s, mult)
    p_motor = validity_mod._peak_motor_power_w(model, w, d, v).tolist()
    found = c_rate_bounds(pack, [p * mult / pack.converter_efficiency for p in p_motor], s)
    if any(type(c).__name__ != "SocTable" for c in (pack.cell.voc_v, pack.cell.r_ts_ohm)):
        assert found is None  # not bounded in plain floats: numpy keeps it
        return
    assert found is not None
    assert found[0] == want_c.tolist()
    assert found[1] == want_ok.tolist()
    # powers from nothing to far beyond the maximum-power point (not deliverable: numpy's
    # maximum-power current), at SOCs outside [0, 1] too
    p = [0.0, *np.geomspace(1.0, 1e9, 60).tolist()]
    s2 = rng.uniform(-0.1, 1.1, len(p)).tolist()
    big = c_rate_bounds(pack, p, s2)
    assert big is not None and not all(big[1]) and any(big[1])
    assert big == _numpy_pack_part(pack, p, s2)


def cell_floor(pack: object) -> float:
    return float(pack.cell.rc_soc_floor)  # type: ignore[attr-defined]


def _numpy_pack_part(pack: object, p: list[float], s_low: list[float]) -> tuple[list, list]:
    """peak_cell_c_rate_bounds after its battery power, as written there (numpy)."""
    from planner.battery.ecm import current_from_power

    p_batt = np.asarray(p)
    s = np.clip(np.asarray(s_low), 0.0, 1.0)
    r_ts, _, r_tl, _ = pack.rc(s)  # type: ignore[attr-defined]
    r = np.asarray(pack.r_series_ohm(s)) + np.asarray(r_ts) + np.asarray(r_tl)  # type: ignore[attr-defined]
    current, ok = current_from_power(p_batt, np.asarray(pack.voc_v(s)), r)  # type: ignore[attr-defined]
    c = np.asarray(current) / (pack.n_parallel * pack.cell.capacity_ah)  # type: ignore[attr-defined]
    return c.tolist(), np.asarray(ok, dtype=bool).tolist()


def test_task_validities_are_the_same_on_either_path(monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(3)
    model = DroneModel.default()
    rows = [
        (rng.uniform(0, 0.5, 6).tolist(), rng.uniform(100, 1500, 6).tolist(),
         rng.uniform(2, 14, 6).tolist(), rng.uniform(0.0, 1.0, 6).tolist())
        for _ in range(30)
    ]  # fmt: skip
    validity_mod._MEMO.clear()
    scalar = [task_validities(model, *r, power_multiplier=1.12) for r in rows]
    monkeypatch.setattr(validity_mod, "SCALAR_ROWS", 0)
    validity_mod._MEMO.clear()
    vector = [task_validities(model, *r, power_multiplier=1.12) for r in rows]
    assert scalar == vector
