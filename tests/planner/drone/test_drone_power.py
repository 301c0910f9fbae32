"""Drone power model, seed eqs (4)–(10), against hand-derived values and physical bounds."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.drone import (
    ARDRONE2,
    Airframe,
    get_airframe,
    horizontal_power_w,
    hover_power_w,
    is_feasible_horizontal,
    is_feasible_vertical,
    max_horizontal_speed_mps,
    omega_horizontal_rad_s,
    omega_vertical_rad_s,
    rotor_power_w,
    rotor_thrust_n,
    vertical_power_w,
)
from planner.errors import ParameterError

AF = ARDRONE2


def test_thrust_constant_by_hand() -> None:
    # K = ½·ρ·A_p·C_t·r² = 0.5 · 1.225 · (4π·0.1²) · 0.05 · 0.1² = 3.8484510e-5 (eq 6)
    assert AF.thrust_constant == pytest.approx(3.8484510e-5, rel=1e-7)
    assert rotor_thrust_n(AF, 500.0) == pytest.approx(3.8484510e-5 * 500.0**2, rel=1e-7)


def test_eq7_hand_derived_value() -> None:
    # Payload 0.1 kg at 5 m/s, by hand through eqs 4–6 rather than the closed form of eq 7:
    # W = 0.52 · 9.81 = 5.1012 N; D_h = ½ · 1.225 · 0.10 · 5² = 1.53125 N;
    # F_T = sqrt(W² + D²) = 5.326065 N; ω = sqrt(F_T / K) = sqrt(5.326065 / 3.848451e-5)
    # = 372.0148 rad/s.
    assert omega_horizontal_rad_s(AF, 0.1, 5.0) == pytest.approx(372.0148, rel=1e-6)


def test_eq8_hand_derived_value() -> None:
    # Payload 0.1 kg climbing at 3 m/s: D_v = ½ · 1.225 · 0.20 · 3² = 1.1025 N;
    # ω = sqrt((5.1012 + 1.1025) / 3.848451e-5) = 401.4971 rad/s.
    assert omega_vertical_rad_s(AF, 0.1, 3.0) == pytest.approx(401.4971, rel=1e-6)
    # eq 8 uses v_v²: descent needs the same rotor speed (the paper's quirk, kept on purpose)
    assert omega_vertical_rad_s(AF, 0.1, -3.0) == omega_vertical_rad_s(AF, 0.1, 3.0)


def test_eq7_and_eq8_agree_at_hover() -> None:
    # Both reduce to ω = sqrt(W / K) at zero speed.
    hover = math.sqrt((0.42 + 0.2) * 9.81 / AF.thrust_constant)
    assert omega_horizontal_rad_s(AF, 0.2, 0.0) == pytest.approx(hover, rel=1e-12)
    assert omega_vertical_rad_s(AF, 0.2, 0.0) == pytest.approx(hover, rel=1e-12)


def test_eq9_values_of_the_reference_table() -> None:
    # battery-and-drone-models.md §8.2 (eq 9 evaluated): 2.62, 7.00, 13.75, 25.33, 43.11 W
    omega = np.array([0.0, 200.0, 300.0, 400.0, 500.0])
    np.testing.assert_allclose(
        rotor_power_w(AF, omega), [2.62, 7.00, 13.75, 25.33, 43.11], atol=0.006
    )


def test_hover_power_of_a_420_g_quad_is_plausible() -> None:
    # Ideal (momentum-theory) hover power W^1.5 / sqrt(2ρA) = (0.42·9.81)^1.5 / sqrt(2·1.225·
    # 0.1257) = 15.07 W mechanical is a hard lower bound. Small quads reach a figure of merit
    # × motor/ESC efficiency of ≈ 0.2–0.5, i.e. 30–75 W electrical; the real AR.Drone 2.0 draws
    # ≈ 50–55 W (reference §8.4). Model: 4 · g(327 rad/s) ≈ 65 W.
    p = hover_power_w(AF, 0.0)
    assert isinstance(p, float)
    assert 15.07 < p
    assert 30.0 <= p <= 80.0


def test_power_is_total_of_all_rotors() -> None:
    omega = omega_horizontal_rad_s(AF, 0.3, 6.0)
    assert horizontal_power_w(AF, 0.3, 6.0) == pytest.approx(4 * rotor_power_w(AF, omega))
    two = replace(AF, name="bi", n_rotors=2)
    assert horizontal_power_w(two, 0.3, 6.0) == pytest.approx(2 * rotor_power_w(AF, omega))


def test_overloaded_cases_are_infeasible_not_clipped() -> None:
    # Max thrust K·ω_max² = 9.621 N lifts 0.981 kg: 0.6 kg payload cannot hover.
    assert AF.max_hover_payload_kg == pytest.approx(9.6211 / 9.81 - 0.42, rel=1e-4)
    assert math.isnan(hover_power_w(AF, 0.6))
    assert is_feasible_horizontal(AF, 0.6, 0.0) is False
    # 0.5 kg hovers (9.025 N < 9.621 N) but cannot climb at 3 m/s (9.025 + 1.1025 N > 9.621 N).
    assert is_feasible_horizontal(AF, 0.5, 0.0) is True
    assert is_feasible_vertical(AF, 0.5, 3.0) is False
    assert math.isnan(vertical_power_w(AF, 0.5, 3.0))
    # too fast: 0.4 kg at 10 m/s needs 512.6 rad/s
    assert omega_horizontal_rad_s(AF, 0.4, 10.0) > 500.0
    assert math.isnan(horizontal_power_w(AF, 0.4, 10.0))
    # ... and the power just below the limit is finite and below n·g(ω_max)
    ok = horizontal_power_w(AF, 0.4, 9.0)
    assert math.isfinite(ok) and ok < 4 * rotor_power_w(AF, 500.0)


def test_max_speed_is_the_feasibility_boundary_and_falls_with_payload() -> None:
    payload = np.array([0.0, 0.1, 0.2, 0.3, 0.4])
    vmax = max_horizontal_speed_mps(AF, payload)
    assert np.all(np.diff(vmax) < 0)
    np.testing.assert_allclose(omega_horizontal_rad_s(AF, payload, vmax), 500.0, rtol=1e-12)
    assert np.all(is_feasible_horizontal(AF, payload, vmax * (1 - 1e-9)))
    assert not np.any(is_feasible_horizontal(AF, payload, vmax * (1 + 1e-9)))
    assert math.isnan(max_horizontal_speed_mps(AF, 0.7))


def test_array_input_broadcasts() -> None:
    p = horizontal_power_w(AF, np.array([[0.1], [0.4]]), np.arange(1.0, 12.0))
    assert isinstance(p, np.ndarray) and p.shape == (2, 11)
    assert np.isnan(p[1, -2:]).all() and np.isfinite(p[0]).all()
    # power grows with payload at every feasible speed and is flat-ish at low speed (Fig 9)
    assert np.all(p[1, :9] > p[0, :9])
    assert p[0, 1] - p[0, 0] < 0.01 * p[0, 0]


def test_bad_input_names_the_argument() -> None:
    with pytest.raises(ParameterError, match="payload_kg"):
        horizontal_power_w(AF, -0.1, 3.0)
    with pytest.raises(ParameterError, match="speed_mps"):
        horizontal_power_w(AF, 0.1, float("nan"))
    with pytest.raises(ParameterError, match="thrust_coefficient"):
        replace(AF, thrust_coefficient=0.0)
    with pytest.raises(ParameterError, match="n_rotors"):
        replace(AF, n_rotors=0)


def test_airframe_registry_and_dict_round_trip() -> None:
    af = get_airframe("ardrone2")
    assert af is ARDRONE2
    back = Airframe.from_dict(af.to_dict())
    assert back == af
    assert all("assumption" not in a or a for a in af.assumptions)
    assert len(af.assumptions) >= 6
    with pytest.raises(ParameterError, match="ardrone2"):
        get_airframe("no-such-drone")
    with pytest.raises(ParameterError, match="unknown field"):
        Airframe.from_dict({**af.to_dict(), "wingspan_m": 1.0})


def test_docstring_examples_run() -> None:
    import doctest

    import planner.drone.airframe
    import planner.drone.power
    import planner.drone.profile

    for module in (planner.drone.airframe, planner.drone.power, planner.drone.profile):
        result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
        assert result.failed == 0, module.__name__


payloads = st.floats(min_value=0.0, max_value=0.6, allow_nan=False)
speeds = st.floats(min_value=0.0, max_value=15.0, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(payloads, payloads, speeds)
def test_power_invariants(w1: float, w2: float, v: float) -> None:
    lo, hi = sorted((w1, w2))
    p_lo, p_hi = horizontal_power_w(AF, lo, v), horizontal_power_w(AF, hi, v)
    # feasibility is monotone: a heavier drone is never feasible where a lighter one is not
    if is_feasible_horizontal(AF, hi, v):
        assert is_feasible_horizontal(AF, lo, v)
        assert p_lo <= p_hi
    for w, p in ((lo, p_lo), (hi, p_hi)):
        if is_feasible_horizontal(AF, w, v):
            # at least the idle draw n·g(0), at most n·g(ω_max)
            assert 4 * 2.62 < p <= 4 * rotor_power_w(AF, 500.0) * (1 + 1e-12)
            assert v <= max_horizontal_speed_mps(AF, w) * (1 + 1e-12)
        else:
            assert math.isnan(p)
