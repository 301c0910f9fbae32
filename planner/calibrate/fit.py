"""Bounded least squares of the power model's free coefficients on logged flights.

Model (motor side, ``P_motor = η·V·I`` with η the pack's converter efficiency)::

    level flight at v_h:  P = P0 + k_T·T^1.5,   T = sqrt(F_W² + (½·ρ·CdA·v_h²)²)
    climb at v_z > 0:     P = P0 + k_T·F_W^1.5 + k_climb·F_W·v_z
    descent at v_z < 0:   P = P0 + k_T·F_W^1.5 − k_descent·F_W·|v_z|

``F_W = m·g``; ``k_T·T^1.5`` is momentum theory's induced power (``1/(FM·η_motor·sqrt(2ρA))``
folded into one number) and P0 the avionics and profile losses. Free: P0, k_T, CdA, k_climb,
k_descent (all ≥ 0). When the flights do not vary the mass (span < 5 %), P0 and k_T cannot be
told apart by hover alone and P0 is fixed at 0 (pure momentum scaling with mass; the result
says so). The fitted coefficients map exactly onto the seed's airframe model: ``g(ω) = P0/n +
(k_T·K^1.5/n)·ω³`` with ``T = K·ω²`` (eq 6), ``cd_af_m2 = CdA`` (eq 4) and the calibrated
vertical model of :class:`~planner.drone.Airframe`.

Standard errors: from the Jacobian at the optimum, ``σ²·(JᵀJ)⁻¹``, on 1 s bin averages,
inflated for the residuals' lag-1 autocorrelation ρ by ``(1+ρ)/(1−ρ)`` (effective sample
count), so two logs of the same flight sampled differently agree within them.

The model itself is :mod:`planner.calibrate.model`; the calibrated airframe and the take-off and
landing overhead are made by :mod:`planner.calibrate.airframe`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from scipy.optimize import least_squares

from planner.calibrate.airframe import calibrated_airframe, transition_overhead_s
from planner.calibrate.model import COEFFICIENT_NAMES, PowerCoefficients, model_power_w
from planner.calibrate.samples import FlightSamples, Regime, classify
from planner.drone.airframe import Airframe
from planner.drone.validity import AirframeValidity
from planner.errors import ParameterError
from planner.types import FloatArray

__all__ = ["PowerCoefficients", "PowerFit", "fit_power", "model_power_w"]

#: Relative mass span below which P0 is fixed at 0 (see the module docstring).
MASS_SPAN_MIN = 0.05
#: Envelope margins (assumptions): mass ± 2 %, speeds ± 0.5 m/s.
MASS_MARGIN_FRAC = 0.02
SPEED_MARGIN_MPS = 0.5


@dataclass(frozen=True, slots=True)
class _Bins:
    mass_kg: FloatArray
    vh: FloatArray
    vz: FloatArray
    power_w: FloatArray  # motor side
    regime: np.ndarray
    flight: np.ndarray  # index of the flight


def _bin(flights: list[FlightSamples], eta: float, bin_s: float) -> tuple[_Bins, list[float]]:
    cols: dict[str, list[FloatArray]] = {k: [] for k in ("m", "vh", "vz", "p", "r", "f")}
    landed: list[float] = []
    for i, fl in enumerate(flights):
        reg = classify(fl)
        ground = reg == Regime.LANDED
        if ground.any():
            landed.append(float(np.median(fl.power_w[ground]) * eta))
        key = np.floor((fl.time_s - fl.time_s[0]) / bin_s).astype(np.int64)
        for r in (Regime.LEVEL, Regime.CLIMB, Regime.DESCENT):
            sel = reg == r
            if not sel.any():
                continue
            k = key[sel]
            _, inv, counts = np.unique(k, return_inverse=True, return_counts=True)
            full = counts >= max(1, int(np.median(counts) * 0.5))

            def mean(x: FloatArray, _inv: np.ndarray = inv, _n: np.ndarray = counts) -> FloatArray:
                return np.asarray(np.bincount(_inv, weights=x) / _n, dtype=np.float64)

            vh, vz = mean(fl.speed_h_mps[sel]), mean(fl.speed_v_mps[sel])
            p = mean(fl.power_w[sel]) * eta
            n = int(full.sum())
            cols["m"].append(np.full(n, fl.mass_kg))
            cols["vh"].append(vh[full])
            cols["vz"].append(vz[full])
            cols["p"].append(p[full])
            cols["r"].append(np.full(n, int(r)))
            cols["f"].append(np.full(n, i))
    if not cols["p"]:
        raise ParameterError("no steady flight found in the logs (level, climb or descent)")
    cat = {k: np.concatenate(v) for k, v in cols.items()}
    return _Bins(cat["m"], cat["vh"], cat["vz"], cat["p"], cat["r"], cat["f"]), landed


@dataclass(frozen=True)
class PowerFit:
    """Result of :func:`fit_power`.

    Attributes
    ----------
    coefficients : PowerCoefficients
    std_errors : PowerCoefficients
        One standard error per coefficient (0 for a fixed one).
    fixed : tuple of str
        Coefficients held fixed (with the reason in :attr:`notes`).
    residual_rms_w : float
        RMS of the binned residuals, all flights. [W]
    per_flight : list of dict
        ``source``, ``mass_kg``, ``bins``, ``rms_w``, ``bias_w``, ``energy_error_frac``.
    validity : AirframeValidity
    airframe : Airframe
        The base airframe with the fitted power model and the envelope.
    landed_power_w : float
        Median power armed on the ground (0 when no such samples). [W]
    transition_overhead_s : float
        The largest over the flights of the extra hover seconds per take-off and per landing
        (:func:`_transition_overhead_s`; the largest, not the mean, so that the plan is not
        optimistic for the flights that needed more), written into the airframe. [s]
    counts : dict
        Bins per regime.
    notes : tuple of str
    """

    coefficients: PowerCoefficients
    std_errors: PowerCoefficients
    fixed: tuple[str, ...]
    residual_rms_w: float
    per_flight: list[dict[str, Any]]
    validity: AirframeValidity
    airframe: Airframe
    landed_power_w: float
    counts: dict[str, int]
    notes: tuple[str, ...]
    transition_overhead_s: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe summary."""
        return {
            "coefficients": self.coefficients.to_dict(),
            "std_errors": self.std_errors.to_dict(),
            "fixed": list(self.fixed),
            "residual_rms_w": self.residual_rms_w,
            "per_flight": self.per_flight,
            "validity": self.validity.to_dict(),
            "landed_power_w": self.landed_power_w,
            "counts": self.counts,
            "notes": list(self.notes),
            "transition_overhead_s": self.transition_overhead_s,
        }


def fit_power(
    flights: list[FlightSamples],
    base: Airframe,
    *,
    converter_efficiency: float = 1.0,
    name: str | None = None,
    bin_s: float = 1.0,
) -> PowerFit:
    """Fit the power model's free coefficients to logged flights (module docstring).

    Parameters
    ----------
    flights : list of FlightSamples
    base : Airframe
        Geometry, masses, limits and environment kept as they are; its power model is
        replaced.
    converter_efficiency : float
        η of the pack the airframe will be planned with: motor power = η·V·I, so that the
        planner's battery power ``P/η`` is the logged ``V·I``. [-]
    name : str, optional
        Name of the calibrated airframe (default ``base.name + "-calibrated"``).
    bin_s : float
        Averaging bin of the steady samples. [s]

    Raises
    ------
    ParameterError
        No flights, or no steady samples, or no level flight to fit the hover power on.
    """
    if not flights:
        raise ParameterError("calibration needs at least one flight")
    if not 0 < converter_efficiency <= 1:
        raise ParameterError(f"converter_efficiency must be in (0, 1], got {converter_efficiency}")
    bins, landed = _bin(flights, converter_efficiency, bin_s)
    counts = {r.name.lower(): int((bins.regime == r).sum()) for r in Regime if r != Regime.UNUSED}
    counts["landed_flights"] = len(landed)
    if counts["level"] < 5:
        raise ParameterError(f"too little steady level flight to fit ({counts['level']} s)")
    rho, g = base.air_density_kg_m3, base.gravity_m_s2
    masses = np.array([f.mass_kg for f in flights])
    notes: list[str] = []
    free = np.ones(5, dtype=bool)
    if masses.max() / masses.min() - 1 < MASS_SPAN_MIN:
        free[0] = False
        notes.append(
            f"one mass flown ({masses.min():.3g}–{masses.max():.3g} kg): P0 fixed at 0, hover "
            "power scaled with mass by momentum theory (P ∝ m^1.5), an assumption"
        )
    if counts["climb"] < 3:
        free[3] = False
        notes.append("no steady climb: k_climb fixed at 1 (ideal climb power F_W·v_z)")
    if counts["descent"] < 3:
        free[4] = False
        notes.append("no steady descent: k_descent fixed at 0 (descent at hover power)")
    if np.ptp(bins.vh[bins.regime == Regime.LEVEL]) < 2.0:
        free[2] = False
        notes.append("one level speed flown: CdA kept from the base airframe")
    level = bins.regime == Regime.LEVEL
    w = bins.mass_kg * g
    kt0 = float(np.median(bins.power_w[level] / w[level] ** 1.5))
    x_all = np.array([0.0, kt0, base.cd_af_m2, 1.0, 0.0])
    lower = np.zeros(5)
    upper = np.array([np.max(bins.power_w), 100.0 * kt0, 10.0, 10.0, 10.0])

    def fun(xf: FloatArray) -> FloatArray:
        x = x_all.copy()
        x[free] = xf
        return (
            model_power_w(
                x,
                bins.mass_kg,
                bins.vh,
                bins.vz,
                bins.regime,
                air_density_kg_m3=rho,
                gravity_m_s2=g,
            )
            - bins.power_w
        )

    x0 = np.clip(x_all[free], lower[free], upper[free])
    res = least_squares(
        fun,
        x0,
        bounds=(lower[free], upper[free]),
        method="trf",
        x_scale=np.maximum(np.abs(x0), 1e-3),
    )
    x = x_all.copy()
    x[free] = res.x
    r = res.fun
    n, p = r.size, int(free.sum())
    sigma2 = float(r @ r) / max(n - p, 1)
    # lag-1 autocorrelation of the residuals within each flight
    num = den = 0.0
    for i in range(len(flights)):
        ri = r[bins.flight == i]
        if ri.size > 2:
            num += float(ri[1:] @ ri[:-1])
            den += float(ri @ ri)
    rho1 = min(max(num / den if den > 0 else 0.0, 0.0), 0.95)
    inflate = (1 + rho1) / (1 - rho1)
    std = np.zeros(5)
    try:
        cov = np.linalg.inv(res.jac.T @ res.jac) * sigma2 * inflate
        std[free] = np.sqrt(np.maximum(np.diag(cov), 0.0))
    except np.linalg.LinAlgError:
        std[free] = math.inf
        notes.append("singular Jacobian: the coefficients are not identified by these flights")
    coeffs = PowerCoefficients(*(float(v) for v in x))
    errors = PowerCoefficients(*(float(v) for v in std))

    per_flight = []
    for i, fl in enumerate(flights):
        sel = bins.flight == i
        ri = r[sel]
        meas = bins.power_w[sel]
        per_flight.append(
            {
                "source": fl.source,
                "mass_kg": fl.mass_kg,
                "bins": int(sel.sum()),
                "rms_w": float(np.sqrt(np.mean(ri**2))) if ri.size else math.nan,
                "bias_w": float(np.mean(ri)) if ri.size else math.nan,
                "energy_error_frac": float(ri.sum() / meas.sum()) if ri.size else math.nan,
                "drawn_ah": fl.drawn_ah,
            }
        )
    vh_level = bins.vh[level]
    vert = np.abs(bins.vz[bins.regime != Regime.LEVEL])
    validity = AirframeValidity(
        mass_kg=(float(masses.min()), float(masses.max())),
        speed_mps=(0.0, float(np.max(vh_level))),
        vertical_speed_mps=(float(vert.min()), float(vert.max())) if vert.size else (0.0, 0.0),
        mass_margin_kg=float(MASS_MARGIN_FRAC * masses.mean()),
        speed_margin_mps=SPEED_MARGIN_MPS,
        residual_rms_w=float(np.sqrt(np.mean(r**2))),
        source=f"socplan calibrate: {len(flights)} flight(s), {n} s of steady flight",
    )
    overheads = [transition_overhead_s(fl, x, converter_efficiency, rho, g) for fl in flights]
    for pf, oh in zip(per_flight, overheads, strict=True):
        pf["transition_overhead_s"] = oh
    known = [o for o in overheads if math.isfinite(o)]
    # the largest of the flights' overheads: a GO must not rest on the luckiest flight
    overhead = max(max(known), 0.0) if known else 0.0
    airframe = calibrated_airframe(base, coeffs, validity, landed, name, flights, notes)
    airframe = replace(airframe, transition_overhead_s=overhead)
    return PowerFit(
        coefficients=coeffs,
        std_errors=errors,
        fixed=tuple(n for n, f in zip(COEFFICIENT_NAMES, free, strict=True) if not f),
        residual_rms_w=validity.residual_rms_w,
        per_flight=per_flight,
        validity=validity,
        airframe=airframe,
        landed_power_w=float(np.median(landed)) if landed else 0.0,
        counts=counts,
        notes=tuple(notes),
        transition_overhead_s=overhead,
    )
