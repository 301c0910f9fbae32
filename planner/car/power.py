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

import math
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np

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


def _finite(name: str, value: object, *, positive: bool = False, nonneg: bool = False) -> None:
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    if ok and positive and not value > 0:  # type: ignore[operator]
        ok = False
    if ok and nonneg and not value >= 0:  # type: ignore[operator]
        ok = False
    if not ok:
        cond = "> 0" if positive else ">= 0" if nonneg else "finite"
        raise ParameterError(f"{name} must be a finite number {cond}, got {value!r}")


@dataclass(frozen=True, slots=True)
class CarParams:
    """Constants of the car power model (seed eqs 1–3), SI units.

    Parameters
    ----------
    name : str
        Preset or user name.
    mass_kg : float
        Vehicle mass m of eq (1). [kg]
    alpha_m_s2 : float
        α of eq (1), rolling resistance per unit mass (C_rr·g). [m/s²]
    beta_m_s2 : float
        β of eq (1), gradient term (≈ g). [m/s²]
    gamma : float
        γ of eq (1), inertia factor of the acceleration term. [-]
    delta_per_m : float
        δ of eq (1), aerodynamic term ½ρC_dA/m. [1/m]
    c0_w : float
        C0 of eq (2), constant loss. [W]
    c1_w_s_m : float
        C1 of eq (2), iron and friction loss per unit speed. [W·s/m]
    c2_w_s2_m2 : float
        C2 of eq (2), drivetrain loss per squared speed. [W·s²/m²]
    c3_w_per_nm2 : float
        C3 of eq (2), copper loss per squared motor torque. [W/(N·m)²]
    epsilon : float
        ε of eq (3), generator-to-battery efficiency (see the module notes). [-]
    zeta_w : float
        ζ of eq (3), power drawn while braking. [W]
    regen_recovery_frac : float
        Share of the braking torque taken by the motor (the paper's 20 %). [-]
    wheel_radius_m : float
        Dynamic wheel radius r_w, used for the torque. [m]
    gear_ratio : float
        Motor-to-wheel reduction G, used for the torque. [-]
    max_power_w : float
        Largest wheel power (eq 1) the car can deliver; more raises InfeasibleError. [W]
    source : str
        Where the numbers come from.
    assumptions : tuple of str
        Every value not printed by the source, with its reasoning.
    """

    name: str
    mass_kg: float
    alpha_m_s2: float
    beta_m_s2: float
    gamma: float
    delta_per_m: float
    c0_w: float
    c1_w_s_m: float
    c2_w_s2_m2: float
    c3_w_per_nm2: float
    epsilon: float
    zeta_w: float
    regen_recovery_frac: float = 0.2
    wheel_radius_m: float = 0.35
    gear_ratio: float = 9.73
    max_power_w: float = math.inf
    source: str = ""
    assumptions: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.name, str):
            raise ParameterError(f"name must be a string, got {self.name!r}")
        for key in ("mass_kg", "wheel_radius_m", "gear_ratio", "beta_m_s2"):
            _finite(key, getattr(self, key), positive=True)
        for key in ("alpha_m_s2", "gamma", "delta_per_m", "c3_w_per_nm2", "epsilon"):
            _finite(key, getattr(self, key), nonneg=True)
        for key in ("c0_w", "c1_w_s_m", "c2_w_s2_m2", "zeta_w"):
            _finite(key, getattr(self, key))
        _finite("regen_recovery_frac", self.regen_recovery_frac, nonneg=True)
        if self.regen_recovery_frac > 1:
            raise ParameterError(
                f"regen_recovery_frac must be in [0, 1], got {self.regen_recovery_frac!r}"
            )
        if self.epsilon > 1:
            raise ParameterError(f"epsilon must be in [0, 1], got {self.epsilon!r}")
        mp = self.max_power_w
        if not (isinstance(mp, int | float) and not math.isnan(mp) and mp > 0):
            raise ParameterError(f"max_power_w must be a number > 0 (inf allowed), got {mp!r}")
        if not isinstance(self.assumptions, tuple):
            raise ParameterError("assumptions must be a tuple of str")


def car_to_dict(car: CarParams) -> dict[str, Any]:
    """JSON-safe dict of a :class:`CarParams` (``max_power_w = inf`` becomes ``None``)."""
    data = asdict(car)
    data["assumptions"] = list(car.assumptions)
    if math.isinf(car.max_power_w):
        data["max_power_w"] = None
    return data


def car_from_dict(data: dict[str, Any]) -> CarParams:
    """Inverse of :func:`car_to_dict`; unknown keys raise :class:`ParameterError`."""
    if not isinstance(data, dict):
        raise ParameterError(f"car must be a mapping, got {type(data).__name__}")
    known = {f.name for f in fields(CarParams)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ParameterError(f"car: unknown field(s) {unknown}; expected some of {sorted(known)}")
    kwargs = dict(data)
    if kwargs.get("max_power_w", 0.0) is None:
        kwargs["max_power_w"] = math.inf
    kwargs["assumptions"] = tuple(kwargs.get("assumptions", ()))
    try:
        return CarParams(**kwargs)
    except TypeError as exc:
        raise ParameterError(f"car: {exc}") from None


#: Tesla Model S, seed section V-C1: curb weight 2200 kg and Table III's coefficients.
MODEL_S = CarParams(
    name="model_s",
    mass_kg=2200.0,
    alpha_m_s2=0.098,
    beta_m_s2=9.8794,
    gamma=0.9911,
    delta_per_m=0.000166,
    c0_w=2300.0,
    c1_w_s_m=11.927,
    c2_w_s2_m2=4.4359,
    c3_w_per_nm2=0.000321,
    epsilon=0.7642,
    zeta_w=2832.9,
    regen_recovery_frac=0.2,
    wheel_radius_m=0.352,
    gear_ratio=9.73,
    max_power_w=270e3,
    source=(
        "Seed paper section V-C1: curb weight 2200 kg, C_d 0.24, max power 270 kW; Table III "
        "(α…ζ fitted with ADVISOR); 20 % regenerative charging efficiency"
    ),
    assumptions=(
        "wheel_radius_m = 0.352: 245/45 R19 tyre, (19·25.4 mm + 2·0.45·245 mm)/2 = 0.3516 m "
        "(tyre size unverified, not printed by the paper)",
        "gear_ratio = 9.73: Model S single-speed reduction (widely reported, unverified)",
        "eq (3) T·v read as T·ω_m (mechanical braking power); 20 % = share of the braking "
        "torque taken by the motor (module notes of planner.car.power)",
        "max_power_w = 270 kW checked against the wheel power of eq (1); the 441 N·m torque "
        "limit is not enforced (it never binds on road gradients and 1 m/s² ramps)",
        "mass = curb weight only (no driver or load), as the paper's specification",
    ),
)

#: Named car presets (name → :class:`CarParams`).
CAR_PRESETS: dict[str, CarParams] = {"model_s": MODEL_S}


def get_car(name: str) -> CarParams:
    """Return a named car preset.

    Raises
    ------
    ParameterError
        If ``name`` is not in :data:`CAR_PRESETS` (the message lists the choices).
    """
    try:
        return CAR_PRESETS[name]
    except (KeyError, TypeError):
        raise ParameterError(
            f"car: unknown preset {name!r}; choose one of {sorted(CAR_PRESETS)}"
        ) from None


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
