"""Equations of the equivalent-circuit model (ECM): plain functions of arrays.

Sign convention: current ``i > 0`` discharges the battery. All functions broadcast.

References
----------
.. [1] M. Chen, G. A. Rincón-Mora, IEEE Trans. Energy Conversion 21(2), 2006.
.. [2] T. Kim, W. Qiao, IEEE Trans. Energy Conversion 26(4), 2011, eq. 17.
"""

from __future__ import annotations

import numpy as np

from planner.types import BoolArray, FloatArray


def rc_step(
    v_rc_v: FloatArray | float,
    current_a: FloatArray | float,
    r_ohm: FloatArray | float,
    c_f: FloatArray | float,
    dt_s: FloatArray | float,
) -> FloatArray:
    """Advance an RC-branch voltage over one constant-current step, exactly. [V]

    ``v ← R·i + (v − R·i)·e^(−dt/(R·C))`` — the solution of ``dv/dt = i/C − v/(R·C)``.

    Parameters
    ----------
    v_rc_v : RC voltage at the start of the step [V]
    current_a : current over the step, > 0 discharging [A]
    r_ohm, c_f : RC element [Ω], [F]
    dt_s : step length [s]

    >>> float(rc_step(0.0, 1.0, 0.1, 100.0, 1e6))
    0.1
    """
    ir = np.asarray(current_a, dtype=np.float64) * r_ohm
    decay = np.exp(-np.asarray(dt_s, dtype=np.float64) / (np.asarray(r_ohm) * c_f))
    return np.asarray(ir + (np.asarray(v_rc_v, dtype=np.float64) - ir) * decay)


def terminal_voltage(
    voc_v: FloatArray | float,
    current_a: FloatArray | float,
    r_series_ohm: FloatArray | float,
    v_ts_v: FloatArray | float,
    v_tl_v: FloatArray | float,
) -> FloatArray:
    """``V_batt = Voc − i·R_series − V_TS − V_TL`` [V] (Chen & Rincón-Mora Fig. 2)."""
    return np.asarray(
        np.asarray(voc_v, dtype=np.float64) - np.asarray(current_a) * r_series_ohm - v_ts_v - v_tl_v
    )


def battery_power_w(power_w: FloatArray | float, converter_efficiency: float) -> FloatArray:
    """Power at the battery terminals for a motor-side power [W].

    ``P/η`` when discharging (P > 0), ``P·η`` when regenerating (P < 0): the converter loses
    ``1 − η`` in both directions.
    """
    p = np.asarray(power_w, dtype=np.float64)
    return np.asarray(np.where(p > 0.0, p / converter_efficiency, p * converter_efficiency))


def current_from_power(
    battery_power_w: FloatArray | float, emf_v: FloatArray | float, r_series_ohm: FloatArray | float
) -> tuple[FloatArray, BoolArray]:
    """Battery current that delivers a terminal power, and whether it can be delivered. [A]

    Solves ``V·I = P`` with ``V = E − I·R`` (``E = Voc − V_TS − V_TL`` held over the step), i.e.
    ``R·I² − E·I + P = 0``, taking the physical (smaller) root in the cancellation-free form
    ``I = 2P / (E + sqrt(E² − 4·R·P))``. The power is deliverable iff ``E > 0`` and
    ``P ≤ E²/(4R)`` (the maximum-power point); where it is not, the returned current is the
    maximum-power current ``E/(2R)``.

    >>> i, ok = current_from_power(1.0, 4.0, 0.1)
    >>> round(float(i), 6), bool(ok)
    (0.251582, True)
    """
    p = np.asarray(battery_power_w, dtype=np.float64)
    e = np.asarray(emf_v, dtype=np.float64)
    r = np.asarray(r_series_ohm, dtype=np.float64)
    disc = e * e - 4.0 * r * p
    ok = (disc >= 0.0) & (e > 0.0)
    root = np.sqrt(np.maximum(disc, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        # E + root > 0 wherever ok; elsewhere the value is replaced below.
        current = 2.0 * p / (e + root)
    current = np.where(ok, current, e / (2.0 * r))
    return np.asarray(current), np.asarray(ok)


def kim_qiao_step(
    c_unavail_as: FloatArray | float,
    current_a: FloatArray | float,
    dt_s: FloatArray | float,
    c: float,
    k_per_s: float,
) -> FloatArray:
    """Advance the unavailable charge over one constant-current step (Kim & Qiao eq. 17). [A·s]

    Discharging: ``C ← C·e^(−k'dt) + ((1−c)/c)·I·(1 − e^(−k'dt))/k'``; resting or charging:
    ``C ← C·e^(−k'dt)`` (recovery).
    """
    dt = np.asarray(dt_s, dtype=np.float64)
    decay = np.exp(-k_per_s * dt)
    gain = (1.0 - c) / c * (-np.expm1(-k_per_s * dt)) / k_per_s
    return np.asarray(
        np.asarray(c_unavail_as, dtype=np.float64) * decay
        + gain * np.maximum(np.asarray(current_a, dtype=np.float64), 0.0)
    )


def effective_soc(
    soc: FloatArray | float,
    c_unavail_as: FloatArray | float,
    capacity_as: float,
    frequency_loss_frac: FloatArray | float = 0.0,
) -> FloatArray:
    """``SOC_eff = SOC − C_unavail/Q − Vlost(f)`` [-] (seed Fig. 3, the SOC node)."""
    return np.asarray(
        np.asarray(soc, dtype=np.float64)
        - np.asarray(c_unavail_as) / capacity_as
        - frequency_loss_frac
    )
