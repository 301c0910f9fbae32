"""The voltage under load along a route (planner.safety.voltage, planner.safety.options)
against an independent direct ECM simulation: ``simulate_power`` at 1 s steps of the eq 11
profile on a pack whose resistances are ×N (``PackParams.resistance_growth_frac``), power ×m.

Tolerance: the rule's steps are up to 10 s long inside a constant-power piece (the current
solved at each step's start); against the 1 s simulation its minimum voltage is within 30 mV
(measured 13 mV over these cases), so "exactly when" holds outside a 30 mV band around the
cut-off.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest

from planner.battery import simulate_power
from planner.drone.power import hover_power_w
from planner.drone.profile import delivery_profile
from planner.safety import SafetyInputs, SafetyPolicy, inputs_from_state, resistance_from_state
from planner.safety.options import (
    RTL_HOLD_S,
    RTL_TURN_ACCEL_MPS2,
    OptionOutcome,
    assess_options,
    choose,
    land_pieces,
    open_options,
    remaining_pieces,
    rtl_pieces,
    rtl_rest_pieces,
    stay_pieces,
    voltage_screen,
)
from planner.safety.voltage import forecast_voltage, pieces_of, route_voltage
from planner.schedule import go_no_go
from planner.table import DroneModel

TOL_V = 0.03


@pytest.fixture(scope="module")
def model() -> Any:
    return DroneModel.default()


def _direct(model: Any, w: float, d: float, v: float, soc: float, r: float, m: float) -> Any:
    """(reached cut-off, minimum voltage while drawing) of a 1 s simulation."""
    pack = dataclasses.replace(model.pack, resistance_growth_frac=r - 1.0)
    prof = delivery_profile(model.airframe, w, d, v, model.mission, 1.0)
    res = simulate_power(pack, np.asarray(prof.power_w)[None, :] * m, 1.0, soc,
                         frequency_loss=False)  # fmt: skip
    drawing = res.current_a[0] > 0
    hit = bool(res.hit_cutoff[0])
    v_min = float(res.voltage_v[0][drawing].min()) if drawing.any() and not hit else -np.inf
    return hit, v_min


@pytest.mark.parametrize(("r", "m"), [(4.0, 1.0), (1.0, 3.0), (2.0, 1.5), (1.0, 1.0)])
def test_minimum_voltage_matches_a_direct_one_second_simulation(
    model: Any, r: float, m: float
) -> None:
    w, d, v = 0.1, 300.0, 8.0
    pieces = pieces_of(delivery_profile(model.airframe, w, d, v, model.mission).segments)
    cutoff = model.pack.v_cutoff_v
    seen = set()
    for soc in np.arange(0.15, 1.0, 0.05):
        f = forecast_voltage(model.pack, pieces, soc, multiplier=m, resistance_factor=r,
                             margin_v=0.0)  # fmt: skip
        hit, v_min = _direct(model, w, d, v, float(soc), r, m)
        seen.add(hit)
        if abs(v_min - cutoff) < TOL_V:
            continue  # inside the band: either answer is within the integration error
        assert f.ok == (not hit), (soc, f, v_min)
        if not hit:
            assert f.min_voltage_v == pytest.approx(v_min, abs=TOL_V)
    if (r, m) != (1.0, 1.0):
        assert seen == {True, False}  # the sweep crosses the cut-off


def test_no_go_exactly_when_the_direct_simulation_reaches_cut_off_with_r_times_four(
    model: Any, default_table: Any
) -> None:
    # a pack whose resistance the estimator saw at ×4; σ 0, margin 0 V: the rule's NO-GO by
    # voltage must coincide with a direct 1 s simulation of the flown task reaching cut-off
    policy = SafetyPolicy(k_sigma=0.0, model_error_abs_soc=0.0, voltage_margin_v=0.0)
    inputs = inputs_from_state({"resistance": {"factor": 4.0, "sigma": 0.05}}, 0.0,
                               policy=policy)  # fmt: skip
    assert inputs.resistance_factor == 4.0
    nominal = dataclasses.replace(inputs, resistance_factor=1.0)
    w, d = 0.2, 500.0
    answers = set()
    for soc in np.arange(0.30, 1.0, 0.02):
        if not go_no_go(default_table, w, d, float(soc), 0.10, safety=nominal).go:
            continue  # the SOC rule alone says NO-GO: not a voltage case
        dec = go_no_go(default_table, w, d, float(soc), 0.10, safety=inputs)
        assert dec.speed_mps is not None
        hit, v_min = _direct(model, w, d, float(dec.speed_mps), float(soc), 4.0, 1.0)
        if abs(v_min - model.pack.v_cutoff_v) < TOL_V:
            continue
        by_voltage = dec.reason.startswith("voltage:")
        answers.add(by_voltage)
        assert by_voltage == hit, (soc, dec.reason, v_min)
        assert dec.go == (not hit)
        assert dec.voltage is not None and dec.voltage.resistance_factor == 4.0
    assert answers == {True, False}
    # the reason names the voltage, the cut-off and the margin in words
    low = go_no_go(default_table, w, d, 0.40, 0.10, safety=inputs)
    assert "under load" in low.reason and "cut-off 9.00 V + 0.00 V margin" in low.reason
    assert not low.go
    # the same pack at its model's resistance: GO at that SOC
    assert go_no_go(default_table, w, d, 0.40, 0.10, safety=nominal).go


def test_margin_is_required_above_the_cut_off(model: Any) -> None:
    prof = delivery_profile(model.airframe, 0.1, 300.0, 8.0, model.mission)
    pieces = pieces_of(prof.segments)
    f = forecast_voltage(model.pack, pieces, 0.5, resistance_factor=4.0, margin_v=0.0)
    assert f.ok
    g = forecast_voltage(model.pack, pieces, 0.5, resistance_factor=4.0,
                         margin_v=f.min_voltage_v - model.pack.v_cutoff_v + 0.01)  # fmt: skip
    assert not g.ok and g.min_voltage_v == pytest.approx(f.min_voltage_v, abs=1e-9)
    # a resistance factor below 1 is taken as 1 (never better than the model)
    h = forecast_voltage(model.pack, pieces, 0.5, resistance_factor=0.5)
    assert h.resistance_factor == 1.0
    assert route_voltage(model, type("T", (), {"payload_kg": 0.1, "distance_m": 300.0})(),
                         8.0, 0.5, 1.0, 1.0) is not None  # fmt: skip


def test_resistance_from_state_takes_the_larger_of_the_estimate_and_the_latched_anomaly() -> None:
    assert resistance_from_state(None) == 1.0
    assert resistance_from_state({"resistance": {"factor": 0.8}}) == 1.0
    assert resistance_from_state({"resistance": {"factor": 2.5}}) == 2.5
    doc = {"resistance": {"factor": 1.2},
           "anomaly": {"kind": "resistance", "factor": 3.9, "acknowledged": True}}  # fmt: skip
    assert resistance_from_state(doc) == 3.9
    doc["anomaly"]["kind"] = "capacity"
    assert resistance_from_state(doc) == 1.2


def test_screen_is_never_clear_where_the_ecm_is_below_the_margin(model: Any) -> None:
    prof = delivery_profile(model.airframe, 0.3, 800.0, 7.0, model.mission)
    pieces = pieces_of(prof.segments)
    checked = 0
    for soc in np.arange(0.2, 1.0, 0.05):
        for r, m in ((1.0, 1.0), (2.0, 1.0), (1.0, 2.0), (4.0, 1.0)):
            f = forecast_voltage(model.pack, pieces, soc, multiplier=m, resistance_factor=r,
                                 loaded=True)  # fmt: skip
            if voltage_screen(model.pack, pieces, f.soc_end, soc, m, r):
                checked += 1
                assert f.ok, (soc, r, m, f)
    assert checked > 5


def test_options_turn_back_go_on_or_stay(model: Any) -> None:
    w, d, v = 0.2, 1000.0, 8.0
    segs = delivery_profile(model.airframe, w, d, v, model.mission).segments
    h, vv = model.mission.cruise_height_m, model.mission.vertical_speed_mps
    # in the air, in every stage, land where it is is offered (last); never on the ground
    assert open_options("outbound", 1, False) == ("continue", "rtl", "stay", "land")
    assert open_options("outbound", 0, True) == ("continue",)
    assert open_options("destination", 3, True) == ("continue", "stay")
    assert open_options("return", 4, False) == ("continue", "stay", "land")
    assert open_options("return", 5, False) == ("continue", "land")
    assert open_options("return", 6, True) == ("continue",)
    # land where it is: the descent from the height reached, loaded up to the destination,
    # empty after it
    land_out, land_back = land_pieces(segs, 1, h, vv), land_pieces(segs, 5, 20.0, vv)
    assert [p.name for p in land_out] == ["land_descent"]
    assert land_out[0].power_w == segs[2].power_w and land_back[0].power_w == segs[6].power_w
    assert land_out[0].duration_s == pytest.approx(h / vv)
    assert land_back[0].duration_s == pytest.approx(20.0 / vv)
    assert land_pieces(segs, 0, 0.0, vv) == []
    # the RTL route is flown with the parcel: the loaded cruise power over the way back; the
    # turn from the cruise out (braking, back past the point, stopping over home: 2.5·v/a)
    # and the hold over home at the loaded hover power
    hover = float(hover_power_w(model.airframe, w))
    rtl = rtl_pieces(segs, 900.0, h, v, h, vv, away_mps=v, hover_w=hover)
    assert [p.name for p in rtl] == [
        "rtl_turn", "rtl_cruise", "rtl_hold", "rtl_descent"
    ]  # fmt: skip
    turn, cruise, hold, down = rtl
    assert cruise.power_w == segs[1].power_w > segs[5].power_w
    assert cruise.duration_s == pytest.approx(900.0 / v)
    assert turn.duration_s == pytest.approx(2.5 * v / RTL_TURN_ACCEL_MPS2)
    assert hold.duration_s == RTL_HOLD_S and turn.power_w == hold.power_w == hover
    assert down.duration_s == pytest.approx(h / vv)
    # the rest of an RTL under way: the turn still to go first; over home below the cruise
    # height only the hold (again: the autopilot may be in it) and the descent from there
    rest = rtl_rest_pieces(segs, 300.0, h, v, h, vv, turn_left_s=4.0, over_home=False,
                           hover_w=hover)  # fmt: skip
    assert [(p.name, p.duration_s) for p in rest][:2] == [
        ("rtl_turn", 4.0),
        ("rtl_cruise", 300.0 / v),
    ]
    home = rtl_rest_pieces(segs, 2.0, 12.0, v, h, vv, turn_left_s=0.0, over_home=True,
                           hover_w=hover)  # fmt: skip
    assert [(p.name, p.duration_s) for p in home] == [
        ("rtl_hold", RTL_HOLD_S), ("rtl_descent", pytest.approx(12.0 / vv))
    ]  # fmt: skip
    assert home[1].power_w == segs[2].power_w  # the loaded descent
    # in the climb at base: no turn; without a hover power, the loaded climb's (larger)
    at_base = rtl_pieces(segs, 0.0, 2.0, v, h, vv)
    assert [p.name for p in at_base] == ["rtl_climb", "rtl_hold", "rtl_descent"]
    assert at_base[1].power_w == segs[0].power_w > hover
    # 90 % out at SOC 0.2 with R ×2: going on ends below the reserve, turning back with the
    # parcel reaches the cut-off; landing at the destination is what is left
    routes = {"continue": remaining_pieces(segs, 1, 0.9), "rtl": rtl,
              "stay": stay_pieces(segs, 1, 0.9, h, vv)}  # fmt: skip
    out = assess_options(("continue", "rtl", "stay"), model.pack, routes, 0.20, 0.02, 0.0,
                         1.0, 2.0, 0.10)  # fmt: skip
    by = {o.kind: o for o in out}
    assert not by["continue"].safe and by["continue"].soc_margin < 0, out
    assert by["rtl"].voltage is not None and by["rtl"].voltage.hit_cutoff, out
    assert by["stay"].safe, out
    assert choose(out).kind == "stay"
    # never optimistic against a direct 1 s simulation of each option's route from a rested
    # pack at the same SOC (the rule starts its RC branches loaded, at their steady state):
    # a direct cut-off is a predicted cut-off, and a safe option does not cut off directly
    for o in out:
        p = np.concatenate([np.full(round(q.duration_s), q.power_w) for q in routes[o.kind]])
        pack = dataclasses.replace(model.pack, resistance_growth_frac=1.0)
        res = simulate_power(pack, p[None, :], 1.0, 0.18, frequency_loss=False)
        assert o.voltage is not None
        if res.hit_cutoff[0]:
            assert o.voltage.hit_cutoff, o
        if o.safe:
            assert not res.hit_cutoff[0], o
    # a healthy pack: going on is safe and preferred
    ok = assess_options(("continue", "rtl", "stay"), model.pack, routes, 0.60, 0.02, 0.0,
                        1.0, 1.0, 0.10)  # fmt: skip
    assert choose(ok).kind == "continue"


def test_choose_prefers_completing_then_the_safest_and_a_landing_over_a_cut_off() -> None:
    def o(kind: str, safe: bool, score: float) -> OptionOutcome:
        return OptionOutcome(kind, 0.2, 0.1, None, safe, score)

    assert choose([o("continue", True, 0.1), o("rtl", True, 5.0)]).kind == "continue"
    safest = choose([o("continue", False, -1), o("rtl", True, 0.5), o("stay", True, 2)])
    assert safest.kind == "stay"
    cut = float("-inf")
    landing = choose([o("continue", False, cut), o("rtl", False, cut), o("stay", False, -0.5)])
    assert landing.kind == "stay"


def _oc(kind: str, safe: bool, score: float, margin: float = 0.1) -> OptionOutcome:
    return OptionOutcome(kind, 0.1 + margin, margin, None, safe, score)


CUT = float("-inf")


def test_choose_step_1_continue_when_safe_even_if_land_is_safer() -> None:
    out = [_oc("continue", True, 0.2), _oc("rtl", True, 3.0), _oc("land", True, 9.0)]
    assert choose(out).kind == "continue"


def test_choose_step_2_the_safest_safe_mission_option_not_a_safe_land() -> None:
    out = [_oc("continue", False, -0.5), _oc("rtl", True, 0.4), _oc("stay", True, 0.9),
           _oc("land", True, 5.0)]  # fmt: skip
    assert choose(out).kind == "stay"
    # equal scores: the larger SOC margin
    tie = [_oc("continue", False, -0.5), _oc("rtl", True, 0.4, 0.05), _oc("stay", True, 0.4, 0.2),
           _oc("land", True, 5.0)]  # fmt: skip
    assert choose(tie).kind == "stay"


def test_choose_step_3_low_keeps_to_a_mission_option_without_a_cut_off() -> None:
    # rtl eats the margin but reaches no cut-off; land is safe: the mission's spot (base) wins
    out = [_oc("continue", False, CUT), _oc("rtl", False, -0.9), _oc("stay", False, CUT),
           _oc("land", True, 0.5)]  # fmt: skip
    assert choose(out).kind == "rtl"
    out = [_oc("continue", False, -0.7), _oc("rtl", False, -0.9), _oc("stay", False, -0.2),
           _oc("land", False, -0.1)]  # fmt: skip
    assert choose(out).kind == "stay"


def test_choose_step_4_critical_lands_where_it_is() -> None:
    # every mission option reaches the cut-off: land, safe or not (the least there is to fly)
    out = [_oc("continue", False, CUT, -0.1), _oc("rtl", False, CUT, 0.2),
           _oc("stay", False, CUT, 0.3), _oc("land", True, 0.4, 0.35)]  # fmt: skip
    assert choose(out).kind == "land"
    out[-1] = _oc("land", False, CUT, 0.35)
    assert choose(out).kind == "land"
    # the old rule picked the largest SOC margin among the cut-offs, here "stay"
    assert choose(out[:-1]).kind == "stay"


def test_choose_step_5_no_land_offered_takes_the_largest_margin_as_before() -> None:
    out = [_oc("continue", False, CUT, 0.05), _oc("stay", False, CUT, 0.2)]
    assert choose(out).kind == "stay"
    assert choose([_oc("continue", False, CUT, -0.3)]).kind == "continue"
    with pytest.raises(ValueError, match="no option"):
        choose([])


def test_a_sagged_pack_in_the_climb_at_base_lands_where_it_is(model: Any) -> None:
    """R ×4, SOC 0.60, 2 m up at base in the climb of a 0.2 kg, 500 m delivery at 8 m/s: going
    on, turning back (the climb to cruise height with the parcel) and staying at the
    destination are all predicted to reach the cut-off under load; the descent from 2 m is not
    (the rule's ECM, RC branches loaded; a direct 1 s simulation from a rested pack agrees for
    the land)."""
    w, d, v, alt = 0.2, 500.0, 8.0, 2.0
    segs = delivery_profile(model.airframe, w, d, v, model.mission).segments
    h, vv = model.mission.cruise_height_m, model.mission.vertical_speed_mps
    within = alt / h
    kinds = open_options("outbound", 0, False)
    assert kinds == ("continue", "rtl", "stay", "land")
    routes = {
        "continue": remaining_pieces(segs, 0, within),
        "rtl": rtl_pieces(segs, 0.0, alt, v, h, vv),
        "stay": stay_pieces(segs, 0, within, alt, vv),
        "land": land_pieces(segs, 0, alt, vv),
    }
    out = assess_options(kinds, model.pack, routes, 0.60, 0.02, 0.0, 1.0, 4.0, 0.10)
    by = {o.kind: o for o in out}
    for k in ("continue", "rtl", "stay"):
        assert by[k].voltage is not None and by[k].voltage.hit_cutoff, by[k]
        assert by[k].score == CUT
    land = by["land"]
    assert land.voltage is not None and not land.voltage.hit_cutoff, land
    assert choose(out).kind == "land"
    p = np.concatenate([np.full(max(round(q.duration_s), 1), q.power_w) for q in routes["land"]])
    pack = dataclasses.replace(model.pack, resistance_growth_frac=3.0)
    res = simulate_power(pack, p[None, :], 1.0, 0.58, frequency_loss=False)
    assert not res.hit_cutoff[0]


def test_safety_inputs_reject_a_bad_resistance_factor() -> None:
    from planner.errors import ParameterError

    with pytest.raises(ParameterError, match="resistance_factor"):
        SafetyInputs(resistance_factor=float("nan"))
