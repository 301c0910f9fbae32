"""Electric-car power model of the seed paper, eqs (1)–(3), and the Tesla Model S preset.

The model turns a driving condition (speed ``v``, road slope ``θ``, acceleration ``a``) into the
electrical power the powertrain draws from the battery side (the "motor-side" power that
:func:`planner.battery.simulate_power` takes; positive = discharge, negative = regeneration):

* eq (1)  ``P_dyna = (α + β·sin θ + γ·a + δ·v²)·m·v``  — power at the wheels [W]
* eq (2)  ``P_EV = P_dyna + C0 + C1·v + C2·v² + C3·T²``  — traction (``P_dyna ≥ 0``)
* eq (3)  ``P_regen = ε·T·ω + ζ``  — braking (``P_dyna < 0``), see "Torque" below

Torque
------
The paper does not say how the motor torque ``T`` follows from the power demand. Here it is the
motor-shaft torque of an ideal single-speed drivetrain::

    ω_m = G·v / r_w                 motor angular speed [rad/s]
    T   = P_dyna / ω_m = F·r_w / G  F = P_dyna / v, the tractive force [N]

with the gear ratio ``G`` and the wheel radius ``r_w`` of :class:`CarParams` (assumptions for the
Model S, see the preset). At ``v = 0`` the torque is taken from the force alone
(``T = (γ·a + α + β·sin θ)·m·r_w/G``), so it stays finite.

Eq (3) writes ``ε·T·v``. With ``ε = 0.7642`` (dimensionless, efficiency-like) this only makes
sense as a power, so ``T·v`` is read as torque × shaft speed, ``T·ω_m``, i.e. mechanical braking
power; ``ε`` is then the generator-to-battery efficiency and ``ζ = 2832.9 W`` the power still
drawn while braking (auxiliaries, constant losses). The paper's "20 % of the kinetic energy is
converted to electric energy" (section V-C1) is applied as the share of the braking torque that
the motor takes (the rest goes to the friction brakes)::

    T_regen = η_rec · T,     P_regen = ε · T_regen · ω_m + ζ = ε·η_rec·P_dyna + ζ

so with the preset 15.3 % of the braking power reaches the battery, less ζ; the battery is
charged (``P_regen < 0``) once ``−P_dyna > ζ / (ε·η_rec) ≈ 18.5 kW``. This composition is an
interpretation (labelled "assumption" in ``docs/car.md``): the paper prints both numbers but
not how they combine.

References
----------
.. [1] Seed paper, IEEE Trans. Vehicular Technology 2019, section V-A, eqs (1)–(3); section V-C1
   and Table III (Model S coefficients), the 20 % regeneration efficiency.
.. [2] J. Wu et al., "Electric vehicle power model" as cited by the seed ([11]) for eq (2).
"""

from __future__ import annotations

import numpy as np

from planner.car.params import CAR_PRESETS, MODEL_S, CarParams, car_from_dict, car_to_dict, get_car
from planner.errors import InfeasibleError, ParameterError
from planner.types import FloatArray

__all__ = [
    "CAR_PRESETS",
    "MODEL_S",
    "CarParams",
    "car_from_dict",
    "car_to_dict",
    "dynamic_power_w",
    "ev_power_w",
    "get_car",
    "motor_speed_rad_s",
    "motor_torque_nm",
    "regen_power_w",
    "traction_power_w",
]

_ArrayOrFloat = FloatArray | float


def _out(x: FloatArray | float, scalar: bool) -> _ArrayOrFloat:
    return float(np.asarray(x)) if scalar else np.asarray(x, dtype=np.float64)


def _is_scalar(*xs: object) -> bool:
    return all(np.ndim(x) == 0 for x in xs)  # type: ignore[arg-type]


def dynamic_power_w(
    car: CarParams,
    speed_mps: _ArrayOrFloat,
    slope_rad: _ArrayOrFloat = 0.0,
    accel_mps2: _ArrayOrFloat = 0.0,
) -> _ArrayOrFloat:
    """Power at the wheels against the four road resistances, seed eq (1). [W]

    Parameters
    ----------
    car : CarParams
        Vehicle constants.
    speed_mps : float or array
        Vehicle speed v (≥ 0). [m/s]
    slope_rad : float or array
        Road slope θ, positive uphill. [rad]
    accel_mps2 : float or array
        Acceleration a. [m/s²]

    Returns
    -------
    float or array
        ``(α + β·sin θ + γ·a + δ·v²)·m·v``; negative when the car is braking. [W]

    Examples
    --------
    >>> round(dynamic_power_w(MODEL_S, 20.0), 1)  # flat road, 72 km/h
    7233.6
    """
    scalar = _is_scalar(speed_mps, slope_rad, accel_mps2)
    v = np.asarray(speed_mps, dtype=np.float64)
    th = np.asarray(slope_rad, dtype=np.float64)
    a = np.asarray(accel_mps2, dtype=np.float64)
    if np.any(v < 0) or not np.all(np.isfinite(v)):
        raise ParameterError("speed_mps must be finite and >= 0")
    force_per_kg = car.alpha_m_s2 + car.beta_m_s2 * np.sin(th) + car.gamma * a
    p = (force_per_kg + car.delta_per_m * v**2) * car.mass_kg * v
    return _out(p, scalar)


def motor_speed_rad_s(car: CarParams, speed_mps: _ArrayOrFloat) -> _ArrayOrFloat:
    """Motor angular speed ``ω_m = G·v / r_w`` of the single-speed drivetrain. [rad/s]"""
    scalar = _is_scalar(speed_mps)
    v = np.asarray(speed_mps, dtype=np.float64)
    return _out(car.gear_ratio * v / car.wheel_radius_m, scalar)


def motor_torque_nm(
    car: CarParams,
    speed_mps: _ArrayOrFloat,
    slope_rad: _ArrayOrFloat = 0.0,
    accel_mps2: _ArrayOrFloat = 0.0,
) -> _ArrayOrFloat:
    """Motor-shaft torque that delivers the power of eq (1): ``T = F·r_w/G``. [N·m]

    ``F = P_dyna / v = (α + β·sin θ + γ·a + δ·v²)·m`` is the tractive force, which is also the
    limit at ``v = 0``; negative torque means braking.

    Examples
    --------
    >>> round(motor_torque_nm(MODEL_S, 20.0), 3)  # F = 361.68 N on a flat road
    13.084
    """
    scalar = _is_scalar(speed_mps, slope_rad, accel_mps2)
    v = np.asarray(speed_mps, dtype=np.float64)
    th = np.asarray(slope_rad, dtype=np.float64)
    a = np.asarray(accel_mps2, dtype=np.float64)
    force_n = (
        car.alpha_m_s2 + car.beta_m_s2 * np.sin(th) + car.gamma * a + car.delta_per_m * v**2
    ) * car.mass_kg
    return _out(force_n * car.wheel_radius_m / car.gear_ratio, scalar)


def ev_power_w(
    car: CarParams,
    speed_mps: _ArrayOrFloat,
    slope_rad: _ArrayOrFloat = 0.0,
    accel_mps2: _ArrayOrFloat = 0.0,
) -> _ArrayOrFloat:
    """Powertrain electrical power while driving, seed eq (2). [W]

    ``P_EV = P_dyna + C0 + C1·v + C2·v² + C3·T²`` with ``P_dyna`` from eq (1) and ``T`` from
    :func:`motor_torque_nm`. Valid for ``P_dyna ≥ 0``; :func:`traction_power_w` picks eq (2) or
    eq (3) by the sign of ``P_dyna``.

    Examples
    --------
    >>> round(ev_power_w(MODEL_S, 20.0), 1)
    11546.6
    """
    scalar = _is_scalar(speed_mps, slope_rad, accel_mps2)
    v = np.asarray(speed_mps, dtype=np.float64)
    p_dyna = np.asarray(dynamic_power_w(car, v, slope_rad, accel_mps2))
    torque = np.asarray(motor_torque_nm(car, v, slope_rad, accel_mps2))
    p = p_dyna + car.c0_w + car.c1_w_s_m * v + car.c2_w_s2_m2 * v**2 + car.c3_w_per_nm2 * torque**2
    return _out(p, scalar)


def regen_power_w(
    car: CarParams,
    speed_mps: _ArrayOrFloat,
    slope_rad: _ArrayOrFloat = 0.0,
    accel_mps2: _ArrayOrFloat = 0.0,
) -> _ArrayOrFloat:
    """Battery-side power while braking, seed eq (3): ``ε·T_regen·ω_m + ζ``. [W]

    ``T_regen = η_rec·T`` is the motor's share of the (negative) braking torque and
    ``ω_m = G·v/r_w`` (module notes); the result equals ``ε·η_rec·P_dyna + ζ``. Negative values
    charge the battery. Valid for ``P_dyna < 0``.

    Examples
    --------
    >>> round(regen_power_w(MODEL_S, 25.0, slope_rad=-0.08), 1)  # 8 % downhill at 90 km/h
    -2107.9
    """
    scalar = _is_scalar(speed_mps, slope_rad, accel_mps2)
    v = np.asarray(speed_mps, dtype=np.float64)
    torque = np.asarray(motor_torque_nm(car, v, slope_rad, accel_mps2))
    omega = np.asarray(motor_speed_rad_s(car, v))
    p = car.epsilon * (car.regen_recovery_frac * torque) * omega + car.zeta_w
    return _out(p, scalar)


def traction_power_w(
    car: CarParams,
    speed_mps: _ArrayOrFloat,
    slope_rad: _ArrayOrFloat = 0.0,
    accel_mps2: _ArrayOrFloat = 0.0,
) -> _ArrayOrFloat:
    """Motor-side electrical power of the car: eq (2) when ``P_dyna ≥ 0``, else eq (3). [W]

    This is the ``power_w`` that :func:`planner.battery.simulate_power` takes (positive =
    discharge, negative = regeneration). A standing car (``v = 0``) draws ``C0``.

    Raises
    ------
    InfeasibleError
        If the wheel power of eq (1) exceeds ``car.max_power_w`` anywhere.

    Examples
    --------
    >>> p = traction_power_w(MODEL_S, np.array([20.0, 25.0]), np.array([0.0, -0.08]))
    >>> [round(float(x), 1) for x in p]
    [11546.6, -2107.9]
    """
    scalar = _is_scalar(speed_mps, slope_rad, accel_mps2)
    v, th, a = np.broadcast_arrays(
        np.asarray(speed_mps, dtype=np.float64),
        np.asarray(slope_rad, dtype=np.float64),
        np.asarray(accel_mps2, dtype=np.float64),
    )
    p_dyna = np.asarray(dynamic_power_w(car, v, th, a))
    if np.any(p_dyna > car.max_power_w):
        worst = float(np.max(p_dyna))
        raise InfeasibleError(
            f"car {car.name!r}: the route needs {worst / 1e3:.1f} kW at the wheels, more than "
            f"max_power_w = {car.max_power_w / 1e3:.1f} kW"
        )
    p = np.where(
        p_dyna >= 0,
        np.asarray(ev_power_w(car, v, th, a)),
        np.asarray(regen_power_w(car, v, th, a)),
    )
    return _out(p, scalar)
