"""Parameters, presets and their (de)serialisation."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from planner.battery import (
    CELL_PRESETS,
    PACK_PRESETS,
    ChenExpFit,
    FrequencyLossTable,
    KimQiaoRateCapacity,
    PackParams,
    SocTable,
    UsableCapacityTable,
    cell_from_dict,
    cell_to_dict,
    get_cell,
    get_pack,
    load_cell,
    pack_from_dict,
    pack_to_dict,
    save_cell,
)
from planner.battery import presets as presets_mod
from planner.errors import ParameterError

# Reference (shared/reference/battery-and-drone-models.md) section 2.3: values derived from the
# published Chen & Rincón-Mora fits, printed to 3–4 significant digits.
# columns: SOC, Voc [V], R_series [Ω], R_TS [Ω], C_TS [F], R_TL [Ω], C_TL [F]
DERIVED_TABLE = [
    (1.00, 4.103, 0.0745, 0.0467, 703.6, 0.0498, 4475),
    (0.50, 3.803, 0.0745, 0.0467, 702.7, 0.0498, 4475),
    (0.20, 3.725, 0.0757, 0.0476, 653.1, 0.0498, 4448),
    (0.10, 3.675, 0.0881, 0.0641, 508.6, 0.0498, 4073),
    (0.05, 3.516, 0.1206, 0.1214, 320.4, 0.0527, 2914),
    (0.02, 3.177, 0.1704, 0.2258, 129.0, 0.3461, 954),
    (0.00, 2.654, 0.2307, 0.3675, -49.3, 6.653, -1581),
]


@pytest.mark.parametrize("row", DERIVED_TABLE, ids=lambda r: f"soc{r[0]}")
def test_chen2006_fits_match_the_derived_table(row: tuple[float, ...]) -> None:
    soc, voc, r0, rts, cts, rtl, ctl = row
    cell = get_cell("chen2006")
    # Tolerance: half a unit of the last printed digit (the table is rounded).
    assert cell.voc_v(soc) == pytest.approx(voc, abs=5e-4)
    assert cell.r_series_ohm(soc) == pytest.approx(r0, abs=5e-5)
    assert cell.r_ts_ohm(soc) == pytest.approx(rts, abs=5e-5)
    assert cell.c_ts_f(soc) == pytest.approx(cts, abs=0.05)
    assert cell.r_tl_ohm(soc) == pytest.approx(rtl, abs=5e-4 if soc == 0 else 5e-5)
    assert cell.c_tl_f(soc) == pytest.approx(ctl, abs=0.5)


def test_chen2006_voc_formula_written_out() -> None:
    # Reference 2.2: Voc = −1.031·e^(−35·SOC) + 3.685 + 0.2156·SOC − 0.1178·SOC² + 0.3201·SOC³
    s = np.linspace(0, 1, 11)
    expected = -1.031 * np.exp(-35 * s) + 3.685 + 0.2156 * s - 0.1178 * s**2 + 0.3201 * s**3
    np.testing.assert_allclose(get_cell("chen2006").voc_v(s), expected, rtol=1e-12)


def test_low_soc_capacitances_are_kept_positive() -> None:
    # Reference 2.4: C_TS < 0 below SOC 0.0050 and C_TL < 0 below 0.0112; the RC elements are
    # evaluated at max(SOC, rc_soc_floor) = 0.02, where both are positive.
    pack = get_pack("chen2006_cell")
    s = np.array([0.0, 0.004, 0.01, 0.02])
    _, c_ts, _, c_tl = pack.rc(s)
    assert np.all(c_ts > 0) and np.all(c_tl > 0)
    np.testing.assert_allclose(c_ts, get_cell("chen2006").c_ts_f(0.02), rtol=1e-12)
    np.testing.assert_allclose(c_tl, 954.0, atol=0.5)  # table 2.3 at SOC 0.02


def test_cell_with_negative_capacitance_in_use_range_is_rejected() -> None:
    cell = get_cell("chen2006")
    with pytest.raises(ParameterError, match="c_ts_f"):
        dataclasses.replace(cell, rc_soc_floor=0.0)


def test_table_ii_model_s_pack() -> None:
    # Seed Table II: 74p96s NCR18650B → 251.6 Ah, 345.6 V nominal, 264.0 V cut-off.
    pack = get_pack("model_s")
    assert pack.n_series == 96 and pack.n_parallel == 74
    assert pack.capacity_ah == pytest.approx(251.6, abs=1e-9)
    assert pack.v_nominal_v == pytest.approx(345.6, abs=1e-9)
    assert pack.v_cutoff_v == pytest.approx(264.0, abs=1e-9)
    # Seed Table II module (74p6s): 251.6 Ah, 21.6 V, 16.5 V.
    module = pack.with_changes(n_series=6)
    assert (module.capacity_ah, module.v_nominal_v, module.v_cutoff_v) == pytest.approx(
        (251.6, 21.6, 16.5)
    )


def test_ncr18650b_cell_ratings_and_labelled_assumptions() -> None:
    cell = get_cell("ncr18650b")
    assert (cell.capacity_ah, cell.v_nominal_v, cell.v_cutoff_v) == (3.4, 3.6, 2.75)
    assert "Table II" in cell.source
    text = " ".join(cell.assumptions)
    for word in ("voc_v", "r_series_ohm", "RC", "rate_capacity", "frequency_loss"):
        assert word in text


def test_lipo3s5000_is_the_seed_drone_pack() -> None:
    # Seed section VI: 5000 mAh, 11.1 V, 9.0 V cut-off, 90 % converter.
    pack = get_pack("lipo3s5000")
    assert pack.capacity_ah == pytest.approx(5.0, rel=1e-12)
    assert pack.v_nominal_v == pytest.approx(11.1)
    assert pack.v_cutoff_v == pytest.approx(9.0)
    assert pack.converter_efficiency == 0.9
    assert pack.energy_wh == pytest.approx(55.5)
    # ideal scaling: R × Ns/Np, C × Np/Ns, τ unchanged (reference section 3)
    cell = pack.cell
    np_ = 5.0 / 0.85
    assert pack.r_series_ohm(0.5) == pytest.approx(3 / np_ * cell.r_series_ohm(0.5))
    assert pack.voc_v(0.5) == pytest.approx(3 * cell.voc_v(0.5))
    r_ts, c_ts, _, _ = pack.rc(0.5)
    assert float(r_ts * c_ts) == pytest.approx(cell.r_ts_ohm(0.5) * cell.c_ts_f(0.5))
    assert cell.rate_capacity == KimQiaoRateCapacity(c=0.9248, k_per_s=0.0008)
    assert cell.frequency_loss is None


def test_fade_and_growth_scale_the_pack() -> None:
    pack = get_pack("lipo3s5000")
    aged = pack.with_changes(capacity_fade_frac=0.15, resistance_growth_frac=0.3)
    assert aged.capacity_ah == pytest.approx(0.85 * pack.capacity_ah)
    assert aged.nominal_capacity_ah == pytest.approx(pack.capacity_ah)
    assert aged.energy_wh == pytest.approx(pack.energy_wh)  # nominal, for the classic model
    assert aged.r_series_ohm(0.5) == pytest.approx(1.3 * pack.r_series_ohm(0.5))
    r1, c1, _, _ = aged.rc(0.5)
    r0, c0, _, _ = pack.rc(0.5)
    assert float(r1 * c1) == pytest.approx(float(r0 * c0))


def test_every_preset_has_a_source() -> None:
    for name in CELL_PRESETS:
        cell = get_cell(name)
        assert cell.source and cell.name == name
    for name in PACK_PRESETS:
        assert presets_mod.PACK_SOURCES[name]
        assert get_pack(name).name == name


def test_soc_table_interpolates_and_clamps() -> None:
    t = SocTable((0.2, 0.6), (1.0, 3.0))
    assert t(0.4) == pytest.approx(2.0)
    np.testing.assert_allclose(t(np.array([0.0, 1.0])), [1.0, 3.0])
    assert isinstance(t(0.4), float)


@pytest.mark.parametrize(
    ("make", "argument"),
    [
        (lambda: SocTable((0.0, 0.5), (1.0,)), "SocTable.values"),
        (lambda: SocTable((0.5, 0.2), (1.0, 2.0)), "SocTable.soc"),
        (lambda: SocTable((0.0, 1.5), (1.0, 2.0)), "SocTable.soc"),
        (lambda: ChenExpFit(float("nan"), 1.0, 1.0), "ChenExpFit.a0"),
        (lambda: KimQiaoRateCapacity(c=1.2, k_per_s=1e-3), "KimQiaoRateCapacity.c"),
        (lambda: KimQiaoRateCapacity(c=0.9, k_per_s=-1.0), "KimQiaoRateCapacity.k_per_s"),
        (lambda: UsableCapacityTable((0.0, 1.0), (1.0, 0.0)), "usable_frac"),
        (lambda: FrequencyLossTable((0.0, 1.0), (0.0, 1.5)), "loss_frac"),
        (lambda: FrequencyLossTable((0.0,), (0.0,), window_s=0.0), "window_s"),
        (lambda: dataclasses.replace(get_cell("chen2006"), capacity_ah=-1.0), "capacity_ah"),
        (lambda: dataclasses.replace(get_cell("chen2006"), v_cutoff_v=5.0), "v_cutoff_v"),
        (lambda: PackParams(get_cell("chen2006"), 0, 1.0), "n_series"),
        (lambda: PackParams(get_cell("chen2006"), 3, -2.0), "n_parallel"),
        (lambda: PackParams(get_cell("chen2006"), 3, 2.0, 1.5), "converter_efficiency"),
        (lambda: PackParams(get_cell("chen2006"), 3, 2.0, capacity_fade_frac=1.0), "fade"),
        (lambda: get_cell("no-such-cell"), "chen2006"),
        (lambda: get_pack("no-such-pack"), "lipo3s5000"),
    ],
)
def test_bad_parameters_raise_naming_the_argument(make: object, argument: str) -> None:
    with pytest.raises(ParameterError, match=argument):
        make()  # type: ignore[operator]


def test_parameter_error_is_a_value_error() -> None:
    with pytest.raises(ValueError, match="capacity_ah"):
        dataclasses.replace(get_cell("chen2006"), capacity_ah=0.0)


@pytest.mark.parametrize("name", sorted(CELL_PRESETS))
def test_cell_dict_round_trip_is_lossless_and_json_safe(name: str) -> None:
    cell = get_cell(name)
    d = json.loads(json.dumps(cell_to_dict(cell)))
    assert cell_from_dict(d) == cell


def test_cell_with_tables_round_trips() -> None:
    cell = dataclasses.replace(
        get_cell("chen2006"),
        rate_capacity=UsableCapacityTable((0.2, 1.0, 2.0), (1.0, 0.97, 0.93)),
        frequency_loss=FrequencyLossTable((0.0, 0.1), (0.0, 0.05), window_s=120.0),
    )
    assert cell_from_dict(json.loads(json.dumps(cell_to_dict(cell)))) == cell


@pytest.mark.parametrize("name", sorted(PACK_PRESETS))
def test_pack_dict_round_trip(name: str) -> None:
    pack = get_pack(name).with_changes(capacity_fade_frac=0.1)
    assert pack_from_dict(json.loads(json.dumps(pack_to_dict(pack)))) == pack


def test_pack_dict_with_a_cell_name() -> None:
    pack = get_pack({"cell": "ncr18650b", "n_series": 96, "n_parallel": 74, "name": "x"})
    assert pack.capacity_ah == pytest.approx(251.6)
    assert pack.converter_efficiency == 0.9  # documented default


def test_cell_and_pack_files(tmp_path: Path) -> None:
    cell = dataclasses.replace(get_cell("chen2006"), name="mine")
    path = tmp_path / "mine.json"
    save_cell(cell, path)
    assert load_cell(path) == cell
    assert get_cell(path) == cell
    assert get_cell(str(path)) == cell
    pack_path = tmp_path / "pack.json"
    pack_path.write_text(json.dumps({"cell": str(path), "n_series": 3, "n_parallel": 2}))
    assert get_pack(pack_path).cell == cell
    with pytest.raises(ParameterError, match="holds a cell"):
        get_pack(path)
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(ParameterError, match="not valid JSON"):
        get_cell(tmp_path / "bad.json")
    with pytest.raises(FileNotFoundError):
        get_cell(tmp_path / "missing.json")


def test_missing_field_is_named() -> None:
    d = cell_to_dict(get_cell("chen2006"))
    del d["c_tl_f"]
    with pytest.raises(ParameterError, match="c_tl_f"):
        cell_from_dict(d)


def test_data_directory_cells_are_registered(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    cell = dataclasses.replace(get_cell("chen2006"), name="fitted_cell_for_test")
    save_cell(cell, tmp_path / "fitted.json")
    (tmp_path / "junk.json").write_text("[1, 2]")
    monkeypatch.setattr(presets_mod, "DATA_DIR", tmp_path)
    monkeypatch.setattr(presets_mod, "CELL_PRESETS", dict(presets_mod.CELL_PRESETS))
    presets_mod._register_data_cells()
    assert presets_mod.get_cell("fitted_cell_for_test") == cell
    assert "junk" not in presets_mod.CELL_PRESETS


def test_kim_qiao_coefficients_closed_form() -> None:
    kq = KimQiaoRateCapacity(c=0.9248, k_per_s=0.0008)
    decay, gain = kq.step_coefficients(10.0)
    assert float(decay) == pytest.approx(math.exp(-0.008))
    assert float(gain) == pytest.approx((1 - 0.9248) / 0.9248 * (1 - math.exp(-0.008)) / 0.0008)
