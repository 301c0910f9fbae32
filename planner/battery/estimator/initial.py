"""The starting SOC from one voltage sample: a rested pack (OCV inverted) or one under load."""

from __future__ import annotations

import numpy as np

from planner.battery.parameters import PackParams
from planner.battery.parameters.checks import finite
from planner.errors import ParameterError

#: Finite-difference step for dVoc/dSOC and dR/dSOC [-].
DSOC = 1e-4


def soc_from_rest_voltage(pack: PackParams, voltage_v: float) -> float:
    """Invert the open-circuit voltage of a rested pack: the SOC with ``Voc(SOC) = V`` [-].

    Voltages outside ``[Voc(0), Voc(1)]`` give 0 or 1.

    Raises
    ------
    ParameterError
        If the voltage is not finite or not > 0, or Voc is not increasing in SOC.
    """
    v = finite("voltage_v", voltage_v)
    if v <= 0.0:
        raise ParameterError(f"voltage_v must be > 0, got {v}")
    s = np.linspace(0.0, 1.0, 10001)
    voc = np.asarray(pack.voc_v(s))
    if np.any(np.diff(voc) < 0.0) or voc[-1] <= voc[0]:
        raise ParameterError(f"pack {pack.name!r}: Voc is not increasing in SOC; cannot invert")
    voc_u, first = np.unique(voc, return_index=True)  # a flat stretch maps to its low end
    x = float(np.interp(v, voc_u, s[first]))
    # one Newton polish on the exact curve
    for _ in range(2):
        f = float(pack.voc_v(x)) - v
        df = (float(pack.voc_v(min(x + DSOC, 1.0))) - float(pack.voc_v(max(x - DSOC, 0.0)))) / (
            min(x + DSOC, 1.0) - max(x - DSOC, 0.0)
        )
        if 0.0 < x < 1.0 and df > 0.0:
            x = min(max(x - f / df, 0.0), 1.0)
    return x


def soc_from_loaded_voltage(pack: PackParams, voltage_v: float, current_a: float) -> float:
    """SOC from one sample under load, ignoring the RC voltages: ``Voc(s) = V + I·R_series(s)``
    solved by bisection [-] (a starting point only; the RC polarisation is unknown)."""
    v = finite("voltage_v", voltage_v)
    i = finite("current_a", current_a)
    if v <= 0.0:
        raise ParameterError(f"voltage_v must be > 0, got {v}")
    lo, hi = 0.0, 1.0
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        if float(pack.voc_v(mid)) < v + i * float(pack.r_series_ohm(mid)):
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)
