"""Car power model, seed eqs (1)–(3), against hand calculations with Table III's coefficients."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.car.power import (
    MODEL_S,
    CarParams,
    car_from_dict,
    car_to_dict,
    dynamic_power_w,
    ev_power_w,
    get_car,
    motor_speed_rad_s,
    motor_torque_nm,
    regen_power_w,
    traction_power_w,
)
from planner.errors import InfeasibleError, ParameterError

# Table III: α 0.098, β 9.8794, γ 0.9911, δ 0.000166, C0 2300, C1 11.927, C2 4.4359,
# C3 0.000321, ε 0.7642, ζ 2832.9; m = 2200 kg (section V-C1). r_w 0.352 m, G 9.73 (assumptions).


def test_model_s_preset_has_table_iii_coefficients() -> None:
    car = get_car("model_s")
    assert (car.alpha_m_s2, car.beta_m_s2, car.gamma, car.delta_per_m) == (
        0.098,
        9.8794,
        0.9911,
        0.000166,
    )
    assert (car.c0_w, car.c1_w_s_m, car.c2_w_s2_m2, car.c3_w_per_nm2) == (
        2300.0,
        11.927,
        4.4359,
        0.000321,
    )
    assert (car.epsilon, car.zeta_w, car.regen_recovery_frac) == (0.7642, 2832.9, 0.2)
    assert car.mass_kg == 2200.0 and car.max_power_w == 270e3
    assert all(isinstance(a, str) and a for a in car.assumptions)


def test_eq1_flat_constant_speed_hand_calculation() -> None:
    # (0.098 + 0.000166·20²)·2200·20 = 0.1644·44000 = 7233.6 W
    assert dynamic_power_w(MODEL_S, 20.0) == pytest.approx(7233.6, rel=1e-12)


def test_eq2_flat_constant_speed_hand_calculation() -> None:
    # F = 0.1644·2200 = 361.68 N; T = F·r_w/G = 361.68·0.352/9.73 = 13.084415 N·m
    # P_EV = 7233.6 + 2300 + 11.927·20 + 4.4359·400 + 0.000321·13.084415² = 11546.5550 W
    assert motor_torque_nm(MODEL_S, 20.0) == pytest.approx(361.68 * 0.352 / 9.73, rel=1e-12)
    expected = 7233.6 + 2300 + 238.54 + 1774.36 + 0.000321 * (361.68 * 0.352 / 9.73) ** 2
    assert ev_power_w(MODEL_S, 20.0) == pytest.approx(expected, rel=1e-12)
    assert expected == pytest.approx(11546.555, abs=1e-3)


def test_eq1_eq2_uphill_accelerating_hand_calculation() -> None:
    # 3 % grade (sin θ = 0.03/√1.0009 = 0.0299865), v = 25 m/s, a = 0.5 m/s²:
    # force/kg = 0.098 + 9.8794·0.0299865 + 0.9911·0.5 + 0.000166·625 = 0.9935487
    # P_dyna = 0.9935487·2200·25 = 54645.18 W; T = 0.9935487·2200·0.352/9.73 = 79.0754 N·m
    # P_EV = 54645.18 + 2300 + 298.175 + 2772.4375 + 0.000321·79.0754² = 60017.80 W
    theta = math.atan(0.03)
    assert dynamic_power_w(MODEL_S, 25.0, theta, 0.5) == pytest.approx(54645.18, rel=1e-6)
    assert motor_torque_nm(MODEL_S, 25.0, theta, 0.5) == pytest.approx(79.0754, rel=1e-5)
    assert ev_power_w(MODEL_S, 25.0, theta, 0.5) == pytest.approx(60017.80, rel=1e-6)
    assert traction_power_w(MODEL_S, 25.0, theta, 0.5) == pytest.approx(60017.80, rel=1e-6)


def test_eq3_downhill_segment_regenerates_hand_calculation() -> None:
    # 8 % downhill (sin θ = −0.0797452) at 25 m/s, a = 0:
    # force/kg = 0.098 − 9.8794·0.0797452 + 0.000166·625 = −0.5860849
    # P_dyna = −0.5860849·2200·25 = −32234.67 W (braking), T = −46.6459 N·m,
    # ω_m = 9.73·25/0.352 = 691.051 rad/s, T·ω_m = P_dyna;
    # P_regen = ε·(0.2·T)·ω_m + ζ = 0.7642·0.2·(−32234.67) + 2832.9 = −2093.85 W (< 0: charging)
    theta = math.atan(-0.08)
    p_dyna = dynamic_power_w(MODEL_S, 25.0, theta)
    assert p_dyna == pytest.approx(-32234.67, rel=1e-6)
    torque = motor_torque_nm(MODEL_S, 25.0, theta)
    omega = motor_speed_rad_s(MODEL_S, 25.0)
    assert torque == pytest.approx(-46.6459, rel=1e-5)
    assert omega == pytest.approx(691.051136, rel=1e-8)
    assert torque * omega == pytest.approx(p_dyna, rel=1e-12)  # T·ω_m is the wheel power
    assert regen_power_w(MODEL_S, 25.0, theta) == pytest.approx(-2093.85, rel=1e-5)
    p = traction_power_w(MODEL_S, 25.0, theta)
    assert p == pytest.approx(-2093.85, rel=1e-5)
    assert p < 0  # the battery is charged


def test_gentle_downhill_brakes_but_does_not_charge() -> None:
    # 3 % down at 25 m/s: P_dyna = (0.098 − 9.8794·0.0299865 + 0.10375)·2200·25
    #   = −0.0944987·55000 = −5197.43 W;
    # P_regen = 0.7642·0.2·(−5197.43) + 2832.9 = 2038.52 W: braking (eq 3) yet still a draw.
    theta = math.atan(-0.03)
    assert dynamic_power_w(MODEL_S, 25.0, theta) == pytest.approx(-5197.43, rel=1e-5)
    assert traction_power_w(MODEL_S, 25.0, theta) == pytest.approx(2038.52, rel=1e-5)


def test_recovery_share_scales_only_the_torque_term() -> None:
    # With η_rec = 1 eq (3) is the fitted line ε·P_dyna + ζ: 0.7642·(−32234.67) + 2832.9.
    full = CarParams(
        **{
            **car_to_dict(MODEL_S),
            "regen_recovery_frac": 1.0,
            "assumptions": MODEL_S.assumptions,
            "max_power_w": MODEL_S.max_power_w,
        }
    )
    theta = math.atan(-0.08)
    assert regen_power_w(full, 25.0, theta) == pytest.approx(0.7642 * -32234.672 + 2832.9, rel=1e-6)


def test_vectorised_matches_scalar_and_branches_by_sign() -> None:
    v = np.array([0.0, 10.0, 20.0, 25.0, 30.0])
    th = np.arctan(np.array([0.0, 0.02, 0.0, -0.08, -0.01]))
    p = traction_power_w(MODEL_S, v, th)
    assert isinstance(p, np.ndarray) and p.shape == (5,)
    for i in range(5):
        assert p[i] == pytest.approx(traction_power_w(MODEL_S, float(v[i]), float(th[i])))
    p_dyna = np.asarray(dynamic_power_w(MODEL_S, v, th))
    eq2 = np.asarray(ev_power_w(MODEL_S, v, th))
    eq3 = np.asarray(regen_power_w(MODEL_S, v, th))
    np.testing.assert_allclose(p, np.where(p_dyna >= 0, eq2, eq3), rtol=1e-15)
    # standing car: P_dyna = 0, so eq (2): C0 + C3·(α·m·r_w/G)² = 2300 + 0.000321·7.8027²
    assert p[0] == pytest.approx(2300.0 + 0.000321 * (0.098 * 2200 * 0.352 / 9.73) ** 2)


def test_power_limit_raises_infeasible() -> None:
    # 20 % grade at 36 m/s: (0.098 + 9.8794·0.196 + 0.000166·1296)·2200·36 ≈ 177 kW < 270 kW;
    # plus 1.5 m/s² of acceleration: ≈ 295 kW > 270 kW.
    theta = math.atan(0.2)
    assert traction_power_w(MODEL_S, 36.0, theta) > 0
    with pytest.raises(InfeasibleError, match="max_power_w"):
        traction_power_w(MODEL_S, 36.0, theta, 1.5)


def test_bad_inputs_raise_parameter_error() -> None:
    with pytest.raises(ParameterError, match="speed_mps"):
        dynamic_power_w(MODEL_S, -1.0)
    with pytest.raises(ParameterError, match="mass_kg"):
        CarParams(**{**car_to_dict(MODEL_S), "mass_kg": 0.0, "assumptions": ()})
    with pytest.raises(ParameterError, match="regen_recovery_frac"):
        CarParams(
            **{
                **car_to_dict(MODEL_S),
                "regen_recovery_frac": 1.5,
                "assumptions": (),
                "max_power_w": 1e5,
            }
        )
    with pytest.raises(ParameterError, match="unknown preset"):
        get_car("model_x")
    with pytest.raises(ParameterError, match="unknown field"):
        car_from_dict({**car_to_dict(MODEL_S), "colour": "red"})


def test_dict_round_trip_is_lossless() -> None:
    assert car_from_dict(car_to_dict(MODEL_S)) == MODEL_S
    inf_car = CarParams(**{**car_to_dict(MODEL_S), "max_power_w": math.inf, "assumptions": ()})
    d = car_to_dict(inf_car)
    assert d["max_power_w"] is None
    assert car_from_dict(d) == inf_car
