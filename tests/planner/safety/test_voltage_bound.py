"""The closed-form bounds of the voltage under load (planner.safety.voltage_bound) against the
ECM forecast they stand in for (planner.safety.voltage.forecast_voltage).

The lower bound must never be optimistic: wherever it answers, the ECM simulation of the same
route reaches no cut-off and its minimum voltage is at or above the bound; the upper bound is
at or above the ECM's minimum (a cut-off where it is below the cut-off) — checked with
tolerance 0
on random routes (constant-power pieces up to 4C per cell, 1 s to 10 min each), on five packs
(two SOC-table cells, the Chen fit cell, a 96S TEV pack; Kim–Qiao, usable-capacity table and no
rate-capacity term), power multipliers ×1–×3, resistance factors ×1–×6, margins 0–0.5 V,
start SOCs 0.05–1, at the forecast's own steps and at 1 s steps. The decisions of whole plans
are compared with and without the screen in tests/planner/test_schedule_fast.py.
"""

from __future__ import annotations

import dataclasses
import math
import random
from typing import Any

import numpy as np
import pytest

from planner.battery.parameters import (
    ChenExpFit,
    PackParams,
    SocTable,
    UsableCapacityTable,
)
from planner.battery.presets import get_cell, get_pack
from planner.drone.profile import delivery_profile
from planner.errors import InfeasibleError
from planner.safety.voltage import (
    PROBE_STEP_S,
    LoadAnchor,
    Piece,
    forecast_voltage,
    pieces_of,
    scaled_pack,
)
from planner.safety.voltage_bound import curve_range, rested_voltage_bound, rested_voltage_upper
from planner.table import DroneModel


def _packs() -> dict[str, PackParams]:
    ecker = get_pack("ecker3s1p")
    return {
        "ecker3s1p": ecker,
        "lipo3s5000": get_pack("lipo3s5000"),
        "model_s": get_pack("model_s"),
        "lgm50_3s2p": PackParams(
            cell=get_cell("chen2020_lgm50"),
            n_series=3,
            n_parallel=2.0,
            converter_efficiency=0.9,
            name="lgm50_3s2p",
        ),
        "ecker_usable_table": dataclasses.replace(
            ecker,
            cell=dataclasses.replace(
                ecker.cell,
                rate_capacity=UsableCapacityTable((0.5, 1.0, 2.0, 4.0), (0.99, 0.97, 0.93, 0.85)),
            ),
        ),
        "ecker_no_rate_capacity": dataclasses.replace(
            ecker, cell=dataclasses.replace(ecker.cell, rate_capacity=None)
        ),
    }


PACKS = _packs()


def _route(rng: random.Random, pack: PackParams) -> list[Piece]:
    """Random constant-power pieces, up to 4C per cell at the nominal voltage."""
    scale = pack.capacity_ah * pack.v_nominal_v  # W at 1C
    return [
        Piece(
            f"p{k}",
            rng.uniform(0.0, 4.0) * scale * rng.choice([1.0, 1.0, 0.2]),
            rng.choice([rng.uniform(1.0, 30.0), rng.uniform(30.0, 300.0)]),
        )
        for k in range(rng.randint(1, 7))
    ]


@pytest.mark.parametrize("name", sorted(PACKS))
def test_bound_is_never_above_the_ecm_minimum(name: str) -> None:
    pack = PACKS[name]
    rng = random.Random(sum(map(ord, name)))
    answered = caught = not_ok = 0
    runs = 80
    for case in range(runs):
        pieces = _route(rng, pack)
        soc = rng.choice([1.0, rng.uniform(0.05, 1.0)])
        mult = rng.choice([1.0, rng.uniform(1.0, 3.0)])
        rf = rng.choice([1.0, 1.0, rng.uniform(1.0, 6.0)])
        margin = rng.choice([0.0, 0.2, rng.uniform(0.0, 0.5)])
        step = rng.choice([10.0, 10.0, 10.0, 2.0])
        ecm = forecast_voltage(
            pack,
            pieces,
            soc,
            multiplier=mult,
            resistance_factor=rf,
            margin_v=margin,
            max_step_s=step,
        )
        b = rested_voltage_bound(
            scaled_pack(pack, rf), pieces, soc, mult, pack.v_cutoff_v + margin, PROBE_STEP_S
        )
        u = rested_voltage_upper(scaled_pack(pack, rf), pieces, soc, mult)
        if u is not None:  # the upper bound: at or above the ECM's minimum
            if not ecm.hit_cutoff:
                assert ecm.min_voltage_v <= u.min_voltage_v, (case, u, ecm)
                assert ecm.soc_end <= u.soc_low, (case, u, ecm)
            if u.min_voltage_v < pack.v_cutoff_v:
                assert ecm.hit_cutoff, (case, u, ecm)
            if u.min_voltage_v < pack.v_cutoff_v + margin:  # the screen's NO-GO
                assert not ecm.ok, (case, u, ecm)
                caught += 1
        not_ok += not ecm.ok
        if b is None:
            continue
        answered += 1
        where = (case, soc, mult, rf, margin, b, ecm)
        assert ecm.ok and not ecm.hit_cutoff, where
        assert b.min_voltage_v >= pack.v_cutoff_v + margin, where
        assert b.min_voltage_v <= ecm.min_voltage_v, where  # tolerance 0: a bound
        assert 0.0 < b.soc_low <= ecm.soc_end, where
    # the bound is a screen, not a formality: it answers for a good part of these routes
    # (measured 22–46 of 80 per pack)
    assert answered >= runs // 5, answered
    # the upper bound decides most of the routes the ECM says NO-GO to (measured 19–38 of
    # 24–44 per pack)
    assert caught >= not_ok // 2, (caught, not_ok)


def test_bound_on_delivery_profiles_of_the_default_model() -> None:
    model = DroneModel.default()
    rng = random.Random(11)
    answered = tight = ok = 0
    for _ in range(120):
        w, d, v = rng.uniform(0.0, 0.5), rng.uniform(100.0, 2500.0), rng.uniform(5.0, 14.0)
        try:
            prof = delivery_profile(model.airframe, w, d, v, model.mission)
        except InfeasibleError:
            continue  # beyond the airframe: no profile, no forecast
        pieces = pieces_of(prof.segments)
        soc, mult = rng.uniform(0.15, 1.0), rng.choice([1.0, 1.0, 1.12, 1.5, 2.5])
        rf = rng.choice([1.0, 1.0, 1.5, 4.0])
        ecm = forecast_voltage(model.pack, pieces, soc, multiplier=mult, resistance_factor=rf)
        b = rested_voltage_bound(
            scaled_pack(model.pack, rf),
            pieces,
            soc,
            mult,
            model.pack.v_cutoff_v + 0.2,
            PROBE_STEP_S,
        )
        ok += ecm.ok
        if b is None:
            continue
        answered += 1
        assert ecm.ok and b.min_voltage_v <= ecm.min_voltage_v, (b, ecm)
        tight += ecm.min_voltage_v - b.min_voltage_v < 0.5
    # on these profiles the bound answers for most routes the ECM clears (measured 31 of 33),
    # most within 0.5 V of the simulation (measured 28 of 31)
    assert ok >= 20 and answered >= 0.8 * ok and tight >= answered // 2, (ok, answered, tight)


def test_screened_forecast_says_the_bound_and_decides_as_the_ecm() -> None:
    model = DroneModel.default()
    pieces = pieces_of(delivery_profile(model.airframe, 0.2, 800.0, 10.0, model.mission).segments)
    ecm = forecast_voltage(model.pack, pieces, 0.8)
    scr = forecast_voltage(model.pack, pieces, 0.8, screen=True)
    assert scr.bound == "lower" and not ecm.bound
    assert scr.ok == ecm.ok and scr.min_voltage_v <= ecm.min_voltage_v
    text = scr.describe()
    assert "(closed-form bound)" in text and "V under load" in text
    # printed rounded down: never a higher number than the bound
    shown = float(text.split("≥ ")[1].split(" V")[0])
    assert shown <= scr.min_voltage_v < shown + 0.01
    # near the cut-off the bound does not answer and the ECM decides (here a NO-GO)
    low = forecast_voltage(
        model.pack, pieces, 0.8, resistance_factor=6.0, multiplier=3.0, screen=True
    )
    assert not low.ok and low.bound != "lower"
    # the upper bound's NO-GO, printed rounded up, and the ECM's NO-GO of the same route
    sag = forecast_voltage(model.pack, pieces, 0.3, resistance_factor=4.0, screen=True)
    assert sag.bound == "upper" and not sag.ok, sag
    assert not forecast_voltage(model.pack, pieces, 0.3, resistance_factor=4.0).ok
    text = sag.describe()
    assert "(closed-form bound)" in text
    if not sag.hit_cutoff:
        shown = float(text.split("≤ ")[1].split(" V")[0])
        assert shown - 0.01 < sag.min_voltage_v <= shown


def test_screen_is_not_used_where_it_cannot_bound() -> None:
    # in flight (RC built up, unavailable charge, the vehicle's anchor) and with a negative
    # margin the forecast is the ECM's, bit for bit
    model = DroneModel.default()
    pieces = pieces_of(delivery_profile(model.airframe, 0.2, 800.0, 10.0, model.mission).segments)
    anchors = [None, LoadAnchor(-0.3, 20.0, 10.5), LoadAnchor(0.2, 20.0, 11.4)]
    for kw in (
        {"loaded": True},
        {"unavailable_soc": 0.02},
        {"margin_v": -0.1},
        *({"anchor": a, "loaded": True} for a in anchors),
    ):
        a = forecast_voltage(model.pack, pieces, 0.8, screen=True, **kw)  # type: ignore[arg-type]
        b = forecast_voltage(model.pack, pieces, 0.8, screen=False, **kw)  # type: ignore[arg-type]
        assert a == b and not a.bound, kw


def _dense(curve: Any, lo: float, hi: float) -> np.ndarray:
    return np.asarray(curve(np.linspace(lo, hi, 20001)))


def test_curve_range_holds_every_value_of_the_curve() -> None:
    rng = random.Random(5)
    curves: list[Any] = []
    for name in ("ecker2015_5ah", "chen2006", "chen2020_lgm50", "ncr18650b"):
        cell = get_cell(name)
        curves += [cell.voc_v, cell.r_series_ohm, cell.r_ts_ohm, cell.r_tl_ohm]
    for _ in range(40):  # cubics with stationary points inside [0, 1]
        curves.append(ChenExpFit(*(rng.uniform(-2.0, 2.0) for _ in range(6))))
    for _ in range(20):
        xs = sorted(rng.sample([i / 50 for i in range(51)], rng.randint(2, 12)))
        curves.append(SocTable(tuple(xs), tuple(rng.uniform(-1.0, 1.0) for _ in xs)))
    for c in curves:
        for _ in range(10):
            lo = rng.uniform(0.0, 1.0)
            hi = rng.choice([lo, rng.uniform(lo, 1.0)])
            got = curve_range(c, lo, hi)
            assert got is not None
            ys = _dense(c, lo, hi)
            eps = 1e-12 * max(1.0, float(np.abs(ys).max()))  # the sum's rounding
            assert got[0] <= ys.min() + eps and got[1] >= ys.max() - eps, (c, lo, hi, got)
            if isinstance(c, SocTable):  # tight for a table (the grid misses a knot by ≤ 5e-5)
                assert got[0] >= ys.min() - 1e-3 and got[1] <= ys.max() + 1e-3, (c, lo, hi)
    assert curve_range(object(), 0.0, 1.0) is None


def test_bound_refuses_what_it_cannot_bound() -> None:
    pack = PACKS["ecker3s1p"]
    piece = [Piece("cruise", 150.0, 100.0)]
    assert rested_voltage_bound(pack, piece, 0.9, 1.0, 9.2, PROBE_STEP_S) is not None
    assert (
        rested_voltage_bound(pack, [Piece("regen", -50.0, 10.0)], 0.9, 1.0, 9.2, PROBE_STEP_S)
        is None
    )
    assert rested_voltage_bound(pack, piece, 0.9, 1.0, 0.0, PROBE_STEP_S) is None
    assert rested_voltage_bound(pack, [], 0.9, 1.0, 9.2, PROBE_STEP_S) is None
    # a route longer than the charge: the SOC can reach 0, no bound
    assert (
        rested_voltage_bound(pack, [Piece("long", 150.0, 1e6)], 0.9, 1.0, 9.2, PROBE_STEP_S) is None
    )
    assert math.isfinite(PROBE_STEP_S)


def test_route_pieces_of_a_plan_are_each_delivery_profile_s() -> None:
    # one segment table for all the rows of a plan: the same pieces, bit for bit, as each
    # delivery's own profile, and None exactly where that profile is infeasible
    from planner.safety.voltage import route_pieces

    model = DroneModel.default()
    rng = random.Random(23)
    rows = [(rng.uniform(0.0, 0.6), rng.uniform(0.0, 3000.0), rng.uniform(1.0, 16.0))
            for _ in range(300)]  # fmt: skip
    got = route_pieces(model, *zip(*rows, strict=True))
    infeasible = 0
    for (w, d, v), pieces in zip(rows, got, strict=True):
        try:
            want = pieces_of(delivery_profile(model.airframe, w, d, v, model.mission).segments)
        except InfeasibleError:
            infeasible += 1
            assert pieces is None, (w, d, v)
            continue
        assert pieces is not None and list(pieces) == want, (w, d, v)
    assert 0 < infeasible < len(rows)
    # a model without an airframe: nothing batched (each forecast profiles its row alone)
    assert route_pieces(object(), [0.1], [100.0], [5.0]) == [None]


class _Table(SocTable):
    """A SOC table the fast path does not take (its type is not SocTable): the generic
    ``curve_range`` loop of ``rested_voltage_bound``."""


def _generic(pack: PackParams) -> PackParams:
    cell = pack.cell
    wrapped = {
        k: _Table(getattr(cell, k).soc, getattr(cell, k).values)
        for k in ("voc_v", "r_series_ohm", "r_ts_ohm", "r_tl_ohm")
    }
    return dataclasses.replace(pack, cell=dataclasses.replace(cell, **wrapped))


@pytest.mark.parametrize(
    "name", ["ecker3s1p", "ecker_usable_table", "ecker_no_rate_capacity", "model_s"]
)
def test_bound_on_soc_tables_is_the_generic_bound(name: str) -> None:
    """The SOC-table path (each curve's end at the start SOC found once per route, one side of
    each range) gives the very numbers of the generic per-piece ``curve_range`` loop:
    tolerance 0, on random routes, SOCs (knots, ends and the RC floor among them), multipliers
    and resistance factors."""
    base = PACKS[name]
    if not all(
        type(getattr(base.cell, k)) is SocTable
        for k in ("voc_v", "r_series_ohm", "r_ts_ohm", "r_tl_ohm")
    ):
        pytest.skip(f"{name}: not a SOC-table cell")
    rng = random.Random(41 + len(name))
    knots = list(base.cell.voc_v.soc) + list(base.cell.r_ts_ohm.soc)  # type: ignore[union-attr]
    answered = 0
    for _ in range(300):
        rf = rng.choice([1.0, rng.uniform(1.0, 6.0)])
        pack = scaled_pack(base, rf)
        generic = _generic(pack)
        pieces = _route(rng, pack)
        soc = rng.choice(
            [1.0, rng.uniform(0.05, 1.0), rng.choice(knots), float(base.cell.rc_soc_floor)]
        )
        mult = rng.choice([1.0, rng.uniform(1.0, 3.0)])
        target = pack.v_cutoff_v + rng.choice([0.0, 0.2, rng.uniform(0.0, 0.5)])
        fast = rested_voltage_bound(pack, pieces, soc, mult, target, PROBE_STEP_S)
        slow = rested_voltage_bound(generic, pieces, soc, mult, target, PROBE_STEP_S)
        assert fast == slow, (soc, mult, rf, pieces)
        answered += fast is not None
    assert answered >= 30, answered  # the bound answered, not only refused
