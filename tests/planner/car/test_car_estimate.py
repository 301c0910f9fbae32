"""Range estimates: closed-form checks, then the paper's qualitative results (Tables IV–VII) on
the shipped SYNTHETIC benchmark routes.

The synthetic routes are not the paper's, so the tests check signs and trends, not the paper's
numbers. Route #4 (615 km) is simulated at dt = 5 s (its segments last minutes; against dt = 1 s
the ranges differ by < 0.01 %, see test_dt_convergence); the others at dt = 1–2 s.
"""

from __future__ import annotations

import itertools
import math
from functools import cache

import numpy as np
import pytest

from planner.battery import classic_delta_soc, get_pack, simulate_power
from planner.car import (
    MODEL_S,
    DriveResult,
    Route,
    Segment,
    compare_routes,
    estimate_drive,
    estimate_drives,
    load_benchmark_route,
    route_power_profile,
    traction_power_w,
)
from planner.errors import ParameterError

PACK = get_pack("model_s")
# Table II pack: 251.6 Ah × 345.6 V = 86,952.96 Wh nominal; η = 0.9 (battery preset).
E_NOM_J = 251.6 * 345.6 * 3600.0
ETA = PACK.converter_efficiency

TABLE_IV_SOCS = (1.0, 0.9, 0.8, 0.7, 0.6, 0.55, 0.5)
BUDGETS = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6)  # Tables V–VI


@cache
def _table_iv() -> tuple[DriveResult, ...]:
    return estimate_drives(load_benchmark_route(1), list(TABLE_IV_SOCS), dt_s=1.0)


@cache
def _ranges(soc0: float) -> DriveResult:
    return estimate_drive(load_benchmark_route(4), soc0, budgets=BUDGETS, dt_s=5.0)


def _flat_route(distance_m: float, speed_mps: float) -> Route:
    return Route((Segment(speed_mps, 0.0, distance_m / speed_mps),), name=f"flat{speed_mps}")


# ------------------------------------------------------------------ closed forms and cross-checks


def test_classic_soc_is_energy_over_nominal_energy() -> None:
    # 90 km flat at 25 m/s: P = eq (2) constant, ΔSOC = P·T / (η·E_nom) (seed's conventional model).
    route = _flat_route(90_000.0, 25.0)
    res = estimate_drive(route, 0.9, dt_s=10.0)
    p = float(traction_power_w(MODEL_S, 25.0))
    expected = p * 3600.0 / (ETA * E_NOM_J)
    assert res.classic.soc_end == pytest.approx(0.9 - expected, rel=1e-12)
    # and it is the battery package's own classic_delta_soc of the same profile
    prof = res.profile
    dsoc = float(classic_delta_soc(PACK, prof.power_w, prof.dt_s)[0])
    assert res.classic.soc_end == pytest.approx(0.9 - dsoc, rel=1e-12)
    # range for a budget b on a constant load: d = b·η·E_nom / P · v
    res_b = estimate_drive(route, 0.9, budgets=(0.05,), dt_s=10.0)
    d_b = 0.05 * ETA * E_NOM_J / p * 25.0
    assert res_b.classic.ranges[0].distance_m == pytest.approx(d_b, rel=1e-9)
    assert res_b.classic.ranges[0].limited_by == "budget"


def test_aware_soc_is_the_battery_simulation_of_the_profile() -> None:
    route = load_benchmark_route(3)
    res = estimate_drive(route, 0.7, dt_s=2.0)
    prof = route_power_profile(MODEL_S, route, 2.0)
    sim = simulate_power(PACK, prof.power_w, 2.0, 0.7)
    np.testing.assert_allclose(res.aware.soc, sim.soc_eff[0], rtol=0, atol=1e-12)
    assert res.aware.soc_end == pytest.approx(float(sim.soc_eff[0, -1]), abs=1e-9)


def test_run_out_point_is_where_the_battery_stops() -> None:
    route = _flat_route(300_000.0, 25.0)  # 300 km: longer than a 30 % charge lasts
    res = estimate_drive(route, 0.3, dt_s=5.0)
    assert res.aware.ran_out and res.aware.soc_end is None
    assert 0 < res.aware.distance_reached_m < 300_000.0
    # constant speed: distance = v·t at the run-out time
    assert res.aware.distance_reached_m == pytest.approx(25.0 * res.aware.driving_time_s)
    # the classic model runs out where its SOC reaches 0: t = 0.3·η·E_nom / P
    p = float(traction_power_w(MODEL_S, 25.0))
    assert res.classic.ran_out
    assert res.classic.driving_time_s == pytest.approx(0.3 * ETA * E_NOM_J / p, rel=1e-9)
    assert res.classic.soc_end is None


def test_dt_convergence_on_benchmark_1() -> None:
    fine = estimate_drive(load_benchmark_route(1), 0.8, budgets=(0.3,), dt_s=1.0)
    coarse = estimate_drive(load_benchmark_route(1), 0.8, budgets=(0.3,), dt_s=5.0)
    assert coarse.aware.soc_end == pytest.approx(fine.aware.soc_end, abs=2e-4)
    d_f, d_c = fine.aware.ranges[0].distance_m, coarse.aware.ranges[0].distance_m
    assert d_f is not None and d_c is not None
    assert d_c == pytest.approx(d_f, rel=1e-3)


def test_route_end_before_budget_gives_no_range() -> None:
    res = estimate_drive(_flat_route(10_000.0, 25.0), 0.9, budgets=(0.5,), dt_s=5.0)
    for est in (res.aware, res.classic):
        assert est.ranges[0].distance_m is None and est.ranges[0].limited_by == "route_end"


def test_budget_beyond_run_out_is_limited_by_cutoff() -> None:
    res = estimate_drive(_flat_route(400_000.0, 30.0), 0.4, budgets=(0.1, 0.45), dt_s=5.0)
    r10, r45 = res.aware.ranges
    assert r10.limited_by == "budget"
    assert r45.limited_by == "cutoff" and r45.distance_m == res.aware.distance_reached_m


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"initial_soc": 0.0}, "initial_soc "),
        ({"initial_soc": 1.2}, "initial_soc "),
        ({"initial_soc": 0.5, "budgets": (0.1, -0.2)}, r"budgets\[1\]"),
        ({"initial_soc": 0.5, "dt_s": -1.0}, "dt_s"),
    ],
)
def test_bad_arguments_raise_parameter_error(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        estimate_drive(_flat_route(1000.0, 20.0), **kwargs)  # type: ignore[arg-type]


def test_to_dict_has_the_documented_keys() -> None:
    d = estimate_drive(_flat_route(50_000.0, 25.0), 0.8, budgets=(0.1,), dt_s=5.0).to_dict()
    for key in ("soc_end", "distance_reached_m", "driving_time_s", "ranges", "classic"):
        assert key in d
    assert set(d["classic"]) == {
        "soc_end",
        "distance_reached_m",
        "driving_time_s",
        "ranges",
        "delta_soc",
    }
    assert d["ranges"][0]["budget"] == 0.1


def test_pareto_marking_on_constructed_routes() -> None:
    # fast: 50 km at 30 m/s (1667 s, 23.0 kW); slow: 50 km at 20 m/s (2500 s, 11.5 kW, less
    # energy); long: 60 km at 20 m/s (3000 s) — slower than "slow" and uses more: dominated
    # by it, but not by "fast" (less energy than fast: 34.6 MJ < 38.3 MJ).
    fast = Route((Segment(30.0, 0.0, 50_000 / 30),), name="fast")
    slow = Route((Segment(20.0, 0.0, 2500.0),), name="slow")
    long_ = Route((Segment(20.0, 0.0, 3000.0),), name="long")
    rows = {c.name: c for c in compare_routes([fast, slow, long_], 0.8, dt_s=10.0)}
    assert not rows["fast"].dominated and not rows["slow"].dominated
    assert rows["long"].dominated and rows["long"].dominated_by == ("slow",)
    assert rows["slow"].delta_soc < rows["long"].delta_soc < rows["fast"].delta_soc


def test_infeasible_route_is_dominated() -> None:
    ok = Route((Segment(25.0, 0.0, 2000.0),), name="ok")
    far = Route((Segment(25.0, 0.0, 20_000.0),), name="far")  # 500 km
    rows = {c.name: c for c in compare_routes([ok, far], 0.5, dt_s=10.0)}
    assert rows["far"].feasible is False and rows["far"].soc_end is None
    assert rows["far"].dominated and rows["far"].dominated_by == ("ok",)
    with pytest.raises(ParameterError, match="unique names"):
        compare_routes([ok, ok], 0.5)


# ---------------------------------------------- the paper's qualitative results (synthetic routes)


def test_table_iv_gap_grows_as_initial_soc_falls() -> None:
    # Table IV: the conventional over-estimate grows from 6.41 % (SOC_ini 100 %) to 8.21 % (60 %).
    rows = [r for r in _table_iv() if r.aware.soc_end is not None]
    gaps = [r.classic.soc_end - r.aware.soc_end for r in rows]  # type: ignore[operator]
    assert len(gaps) >= 5
    assert all(b > a for a, b in itertools.pairwise(gaps)), gaps


def test_table_iv_low_soc_aware_cannot_finish_but_classic_can() -> None:
    # Table IV, SOC_ini 50 %: "insufficient to complete the route, despite being considered
    # sufficient by the traditional estimator". On synthetic route #1 that happens at 55 %.
    res = dict(zip(TABLE_IV_SOCS, _table_iv(), strict=True))[0.55]
    assert res.aware.ran_out and res.aware.soc_end is None
    assert res.aware.distance_reached_m < res.route_distance_m
    assert not res.classic.ran_out and res.classic.soc_end is not None
    assert res.classic.soc_end > 0


@pytest.mark.parametrize("soc0", [0.6])
def test_table_iv_classic_ends_higher_at_low_initial_soc(soc0: float) -> None:
    res = dict(zip(TABLE_IV_SOCS, _table_iv(), strict=True))[soc0]
    assert res.aware.soc_end is not None and res.classic.soc_end is not None
    assert res.classic.soc_end > res.aware.soc_end


@pytest.mark.xfail(
    strict=True,
    reason=(
        "Not reproduced with the current ncr18650b preset: its OCV averages 3.95 V between SOC 1 "
        "and 0.5 (3.75 V over 0–1) against the 3.6 V nominal the classic model divides by, and it "
        "has no load-frequency loss, so from a high SOC the linear classic estimate is the "
        "pessimistic one (see docs/car.md). Fails loudly (XPASS) once the battery model changes."
    ),
)
@pytest.mark.parametrize("soc0", [1.0, 0.9, 0.8])
def test_table_iv_classic_ends_higher_at_high_initial_soc(soc0: float) -> None:
    res = dict(zip(TABLE_IV_SOCS, _table_iv(), strict=True))[soc0]
    assert res.aware.soc_end is not None and res.classic.soc_end is not None
    assert res.classic.soc_end > res.aware.soc_end


@pytest.mark.parametrize("soc0", [1.0, 0.8])
def test_tables_v_vi_ranges_are_monotonic_in_the_budget(soc0: float) -> None:
    res = _ranges(soc0)
    for est in (res.aware, res.classic):
        dist = [r.distance_m for r in est.ranges]
        assert all(d is not None for d in dist)
        assert all(b > a for a, b in itertools.pairwise(dist)), dist  # type: ignore[operator]
        assert all(r.limited_by == "budget" for r in est.ranges)


def test_tables_v_vi_ranges_shrink_with_initial_soc() -> None:
    # Table VI vs V: "All ranges computed by both estimators are smaller [from 80 %]".
    hi, lo = _ranges(1.0), _ranges(0.8)
    for a, b in zip(hi.aware.ranges, lo.aware.ranges, strict=True):
        assert b.distance_m is not None and a.distance_m is not None
        assert b.distance_m < a.distance_m


def test_classic_ranges_longer_from_a_low_initial_soc() -> None:
    # From SOC 0.4 (below the OCV/nominal crossover) the classic ranges are the longer ones.
    res = estimate_drive(load_benchmark_route(4), 0.4, budgets=(0.1, 0.2, 0.3), dt_s=5.0)
    for a, c in zip(res.aware.ranges, res.classic.ranges, strict=True):
        assert a.distance_m is not None and c.distance_m is not None
        assert c.distance_m > a.distance_m, (a, c)


@pytest.mark.xfail(
    strict=True,
    reason=(
        "Tables V–VI (SOC_ini 100 % and 80 %): not reproduced with the current ncr18650b preset, "
        "for the reason of test_table_iv_classic_ends_higher_at_high_initial_soc."
    ),
)
@pytest.mark.parametrize("soc0", [1.0, 0.8])
def test_tables_v_vi_classic_ranges_longer(soc0: float) -> None:
    res = _ranges(soc0)
    for a, c in zip(res.aware.ranges, res.classic.ranges, strict=True):
        assert a.distance_m is not None and c.distance_m is not None
        assert c.distance_m > a.distance_m


def test_table_vii_comparison_on_the_three_alternatives() -> None:
    routes = [load_benchmark_route(i) for i in (1, 2, 3)]
    rows = {c.name: c for c in compare_routes(routes, 0.8, dt_s=2.0)}
    # driving times are those of Table VII by construction of the synthetic routes
    for name, t in (("benchmark_1", 9387), ("benchmark_2", 10248), ("benchmark_3", 9747)):
        assert rows[name].driving_time_s == pytest.approx(t, abs=1.0)
        assert rows[name].feasible
    # Table VII: #2 (longest, slowest) is Pareto-dominated; #1 (fastest) is not.
    assert rows["benchmark_2"].dominated and "benchmark_1" in rows["benchmark_2"].dominated_by
    assert not rows["benchmark_1"].dominated
    for row in rows.values():
        assert math.isclose(row.delta_soc, 0.8 - row.soc_end, abs_tol=1e-9)  # type: ignore[operator]
