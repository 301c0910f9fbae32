"""What a power fit gives the airframe: the fitted coefficients mapped onto the seed's model
(:func:`calibrated_airframe`), and the time a real take-off and landing cost beyond an ideal
profile (:func:`transition_overhead_s`)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from planner.calibrate.model import PowerCoefficients, model_power_w
from planner.calibrate.samples import FlightSamples, Regime, classify
from planner.drone.airframe import Airframe
from planner.drone.validity import AirframeValidity
from planner.types import FloatArray

__all__ = ["calibrated_airframe", "transition_overhead_s"]


def transition_overhead_s(
    fl: FlightSamples, x: FloatArray, eta: float, rho: float, g: float
) -> float:
    """Seconds at hover power per take-off and per landing that the flight spent beyond an
    ideal profile of itself (legs at the steady climb, descent and cruise speeds). [s]

    Ideal energy: per take-off, climb and descent of the flight's height at the median steady
    vertical speed, plus the whole horizontal path flown at the median steady cruise speed,
    all at the fitted model's power. The measured energy (η·V·I while powered) minus the ideal
    one, over (2 × take-offs × hover power), is the overhead; NaN without level flight.
    """
    reg = classify(fl)
    t, p = fl.time_s, fl.power_w * eta
    dt = np.gradient(t)
    on = p > 5.0
    air = fl.alt_m > 1.0
    takeoffs = int(np.sum(np.diff(air.astype(np.int64)) == 1)) + int(air[0])
    vert = (reg == Regime.CLIMB) | (reg == Regime.DESCENT)
    level = (reg == Regime.LEVEL) & (fl.speed_h_mps > 1.0)
    if takeoffs == 0 or not vert.any() or not level.any():
        return math.nan
    vv = float(np.median(np.abs(fl.speed_v_mps[vert])))
    vc = float(np.median(fl.speed_h_mps[level]))
    m = np.array([fl.mass_kg])

    def power(r: Regime, vh: float, vz: float) -> float:
        out = model_power_w(
            x,
            m,
            np.array([vh]),
            np.array([vz]),
            np.array([int(r)]),
            air_density_kg_m3=rho,
            gravity_m_s2=g,
        )
        return float(out[0])

    h = float(fl.alt_m.max())
    path = float(np.sum((fl.speed_h_mps * dt)[on]))
    ideal = takeoffs * (h / vv) * (power(Regime.CLIMB, 0.0, vv) + power(Regime.DESCENT, 0.0, -vv))
    ideal += path / vc * power(Regime.LEVEL, vc, 0.0)
    measured = float(np.sum((p * dt)[on]))
    return (measured - ideal) / (2 * takeoffs * power(Regime.LEVEL, 0.0, 0.0))


def calibrated_airframe(
    base: Airframe,
    c: PowerCoefficients,
    validity: AirframeValidity,
    landed: list[float],
    name: str | None,
    flights: list[FlightSamples],
    notes: list[str],
) -> Airframe:
    """The base airframe with the fitted coefficients mapped onto the seed's model."""
    n = base.n_rotors
    k = base.thrust_constant
    poly = (c.base_w / n, 0.0, 0.0, c.induced_w_per_n15 * k**1.5 / n)
    sources = ", ".join(sorted({f.source.rsplit("/", 1)[-1] for f in flights if f.source}))
    return replace(
        base,
        name=name or f"{base.name}-calibrated",
        power_poly_w=poly,
        cd_af_m2=max(c.cd_area_m2, 1e-6),
        climb_w_per_n_mps=c.climb_w_per_n_mps,
        descent_w_per_n_mps=c.descent_w_per_n_mps,
        landed_power_w=float(np.median(landed)) if landed else 0.0,
        validity=validity,
        source=f"calibrated by socplan calibrate from {sources or 'flight logs'}; geometry, "
        f"masses and limits from {base.name}",
        assumptions=(*base.assumptions, *notes),
    )
