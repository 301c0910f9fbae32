"""The car power model's constants (:class:`CarParams`, seed eqs 1–3), their JSON form and the
named presets (the Tesla Model S of the seed paper, section V-C1 and Table III). The equations
that use them are :mod:`planner.car.power`, whose module notes explain the torque and
regeneration reading behind ``wheel_radius_m``, ``gear_ratio`` and ``regen_recovery_frac``."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any

from planner.errors import ParameterError

__all__ = ["CAR_PRESETS", "MODEL_S", "CarParams", "car_from_dict", "car_to_dict", "get_car"]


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
