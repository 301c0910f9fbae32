"""The power model the calibration fits (motor side, ``P_motor = η·V·I``)::

    level flight at v_h:  P = P0 + k_T·T^1.5,   T = sqrt(F_W² + (½·ρ·CdA·v_h²)²)
    climb at v_z > 0:     P = P0 + k_T·F_W^1.5 + k_climb·F_W·v_z
    descent at v_z < 0:   P = P0 + k_T·F_W^1.5 − k_descent·F_W·|v_z|

``F_W = m·g``. The fit itself is :func:`planner.calibrate.fit.fit_power`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.calibrate.samples import Regime
from planner.types import FloatArray

__all__ = ["COEFFICIENT_NAMES", "PowerCoefficients", "model_power_w"]

#: The coefficients in their order in arrays (:meth:`PowerCoefficients.as_array`).
COEFFICIENT_NAMES = (
    "base_w",
    "induced_w_per_n15",
    "cd_area_m2",
    "climb_w_per_n_mps",
    "descent_w_per_n_mps",
)


@dataclass(frozen=True, slots=True)
class PowerCoefficients:
    """The fitted coefficients (motor side).

    Attributes
    ----------
    base_w : float
        P0. [W]
    induced_w_per_n15 : float
        k_T. [W/N^1.5]
    cd_area_m2 : float
        C_d·A for level flight. [m²]
    climb_w_per_n_mps, descent_w_per_n_mps : float
        k_climb, k_descent. [W/(N·m/s)]
    """

    base_w: float
    induced_w_per_n15: float
    cd_area_m2: float
    climb_w_per_n_mps: float
    descent_w_per_n_mps: float

    def as_array(self) -> FloatArray:
        return np.array([getattr(self, n) for n in COEFFICIENT_NAMES], dtype=np.float64)

    def to_dict(self) -> dict[str, float]:
        return {n: float(getattr(self, n)) for n in COEFFICIENT_NAMES}


def model_power_w(
    c: PowerCoefficients | FloatArray,
    mass_kg: FloatArray,
    speed_h_mps: FloatArray,
    speed_v_mps: FloatArray,
    regime: np.ndarray,
    *,
    air_density_kg_m3: float = 1.225,
    gravity_m_s2: float = 9.81,
) -> FloatArray:
    """Motor-side power of the model for samples of a given regime (module docstring). [W]"""
    p = c.as_array() if isinstance(c, PowerCoefficients) else np.asarray(c, dtype=np.float64)
    p0, kt, cda, kc, kd = p
    w = np.asarray(mass_kg, dtype=np.float64) * gravity_m_s2
    drag = 0.5 * air_density_kg_m3 * cda * np.asarray(speed_h_mps) ** 2
    level = p0 + kt * np.sqrt(w**2 + drag**2) ** 1.5
    hover = p0 + kt * w**1.5
    vz = np.asarray(speed_v_mps, dtype=np.float64)
    out = np.where(
        regime == Regime.CLIMB,
        hover + kc * w * vz,
        np.where(regime == Regime.DESCENT, hover + kd * w * vz, level),
    )
    return np.asarray(out, dtype=np.float64)
