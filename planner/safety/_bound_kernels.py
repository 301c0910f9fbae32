"""The rested voltage bound's walk on SOC tables compiled with numba (imported only when numba
is installed, through :mod:`planner.safety.voltage_bound_compiled`).

:func:`walk` is :func:`planner.safety.voltage_ranges.lower_bound_walk` with the ranges of
:func:`planner.safety.voltage_bound_tables.bound_on_tables` and
:func:`planner.safety.voltage_ranges.unavailable_max_as`: the same IEEE operations in the same
order, written out one by one (no ``fastmath``: no reassociation, no fused multiply-adds), so
its numbers are those of the Python walk to the last bit
(``tests/planner/safety/test_voltage_bound_compiled.py`` compares them with ``==``).
"""

from __future__ import annotations

import math

import numpy as np

from planner.schedule._numba_jit import jit

__all__ = ["walk"]


@jit
def _lo(xs: np.ndarray, ys: np.ndarray, lo: float) -> tuple[float, int]:
    # _Ends._lo: the value at lo and the first knot above it (bisect_right)
    k = int(np.searchsorted(xs, lo, side="right"))
    last = xs.shape[0] - 1
    if lo <= xs[0]:
        return ys[0], k
    if lo >= xs[last]:
        return ys[last], k
    x0, x1, y0, y1 = xs[k - 1], xs[k], ys[k - 1], ys[k]
    return y0 + (y1 - y0) * (lo - x0) / (x1 - x0), k


@jit
def _low(xs: np.ndarray, ys: np.ndarray, hi_value: float, hi_index: int, lo: float) -> float:
    # _Ends.low: min of (the value at lo, the value at hi, the knots inside)
    m, k = _lo(xs, ys, lo)
    if hi_value < m:
        m = hi_value
    if k < hi_index:
        y = ys[k]
        for j in range(k + 1, hi_index):
            if ys[j] < y:
                y = ys[j]
        if y < m:
            m = y
    return m


@jit
def _high(xs: np.ndarray, ys: np.ndarray, hi_value: float, hi_index: int, lo: float) -> float:
    # _Ends.high: max of (the value at lo, the value at hi, the knots inside)
    m, k = _lo(xs, ys, lo)
    if hi_value > m:
        m = hi_value
    if k < hi_index:
        y = ys[k]
        for j in range(k + 1, hi_index):
            if ys[j] > y:
                y = ys[j]
        if y > m:
            m = y
    return m


@jit
def _interp_linear(x: float, xs: np.ndarray, ys: np.ndarray) -> float:
    last = xs.shape[0] - 1
    if x <= xs[0]:
        return float(ys[0])
    if x >= xs[last]:
        return float(ys[last])
    k = int(np.searchsorted(xs, x, side="right"))
    x0, x1, y0, y1 = xs[k - 1], xs[k], ys[k - 1], ys[k]
    return float(y0 + (y1 - y0) * (x - x0) / (x1 - x0))


@jit
def _unavailable(
    kind: int, c: float, k_per_s: float, cx: np.ndarray, cy: np.ndarray, cap_ah: float,
    cap_as: float, current_a: float,
) -> float:  # fmt: skip
    # unavailable_max_as: 0 none, 1 Kim-Qiao, 2 a usable-capacity table
    if kind == 0:
        return 0.0
    if kind == 1:
        return (1.0 - c) / c * current_a / k_per_s
    r_max = current_a / cap_ah
    m = _interp_linear(0.0, cx, cy)
    f = _interp_linear(r_max, cx, cy)
    if f < m:
        m = f
    for j in range(cx.shape[0]):
        if cx[j] <= r_max and cy[j] < m:
            m = cy[j]
    return (1.0 - m) * cap_as


def _max(a: float, b: float) -> float:  # Python's max(a, b): a unless b is larger
    return b if b > a else a


_max = jit(_max)


@jit
def walk(
    power_w: np.ndarray, duration_s: np.ndarray, s0: float, b: float, multiplier: float,
    target_v: float, probe_s: float, q: float, r_scale: float, floor_rc: float,
    floor_ohm: float, inv_eta: float, n_series: float, slack_v: float,
    ocv_x: np.ndarray, ocv_y: np.ndarray, r0_x: np.ndarray, r0_y: np.ndarray,
    ts_x: np.ndarray, ts_y: np.ndarray, tl_x: np.ndarray, tl_y: np.ndarray,
    kind: int, c: float, k_per_s: float, cx: np.ndarray, cy: np.ndarray, cap_ah: float,
    cap_as: float,
) -> tuple[bool, float, int, float]:  # fmt: skip
    """(bounded, ``min_voltage_v`` [V], index of the piece it is lowest in, ``soc_low`` [1])
    of the walk; not bounded where the Python walk returns None. ``b``: ``s0`` clamped to
    the RC curves' floor (the upper end of their ranges); ``kind``, ``c``, ``k_per_s``,
    ``cx``, ``cy``, ``cap_ah``, ``cap_as``: the unavailable charge (:func:`_unavailable`)."""
    ocv_hv, ocv_hi = _interp_linear(s0, ocv_x, ocv_y), int(np.searchsorted(ocv_x, s0))
    r0_hv, r0_hi = _interp_linear(s0, r0_x, r0_y), int(np.searchsorted(r0_x, s0))
    ts_hv, ts_hi = _interp_linear(b, ts_x, ts_y), int(np.searchsorted(ts_x, b))
    tl_hv, tl_hi = _interp_linear(b, tl_x, tl_y), int(np.searchsorted(tl_x, b))
    charge = 0.0
    i_prev = 0.0
    v_low = math.inf
    where = -1
    s_lo = s0
    for j in range(power_w.shape[0]):
        d = duration_s[j]
        if d <= 0.0:
            continue
        p = power_w[j] * multiplier * inv_eta
        if not (math.isfinite(p) and p >= 0.0):
            return False, 0.0, -1, 0.0
        i_j = p / target_v
        i_prev = _max(i_prev, i_j)
        charge += p * (d + probe_s) / target_v
        unavail = _unavailable(kind, c, k_per_s, cx, cy, cap_ah, cap_as, i_prev)
        s_lo = s0 - (charge + unavail) / q
        if not s_lo > 0.0:
            return False, 0.0, -1, 0.0
        a = min(max(s_lo, floor_rc), 1.0)
        ocv_low = _low(ocv_x, ocv_y, ocv_hv, ocv_hi, s_lo)
        r0_high = _high(r0_x, r0_y, r0_hv, r0_hi, s_lo)
        rts_high = _high(ts_x, ts_y, ts_hv, ts_hi, a)
        rtl_high = _high(tl_x, tl_y, tl_hv, tl_hi, a)
        ocv_min = n_series * ocv_low
        r0_max = r_scale * _max(r0_high, floor_ohm)
        rrc_max = r_scale * (_max(rts_high, floor_ohm) + _max(rtl_high, floor_ohm))
        e = ocv_min - i_prev * rrc_max
        disc = e * e - 4.0 * r0_max * p
        if not (e > 0.0 and disc >= 0.0):
            return False, 0.0, -1, 0.0
        v_j = 0.5 * (e + math.sqrt(disc))
        if not v_j >= target_v + slack_v:
            return False, 0.0, -1, 0.0
        if p > 0.0 and v_j < v_low:
            v_low, where = v_j, j
    if not math.isfinite(v_low):
        return False, 0.0, -1, 0.0
    return True, v_low - slack_v, where, s_lo
