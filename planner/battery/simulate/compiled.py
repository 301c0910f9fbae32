"""The end-state loop compiled with numba (optional extra ``fast``): one run at a time.

The same step as :mod:`~planner.battery.simulate.grid` — the same floating-point operations in
the same order per run — written for one run (scalars) and compiled by numba without
``fastmath`` (IEEE arithmetic, no reassociation), so it gives the numpy loop's numbers to the
last bit (tested over the whole 4× grid). It covers the SOC lookup table with a Kim-Qiao term
or none; anything else (the exact curves, the usable-capacity table) takes the numpy loop, as
does everything when numba is not installed.

Where numpy's loop decides per step for the whole working set (the fast current formula when
every run can deliver its power; the regeneration steps' extra clamps), this loop decides per
run; the values are the same because each choice is a no-op for the runs it does not concern
(see the numpy loop's comments).

The compiled code is cached on disk (numba's ``cache=True``, in ``__pycache__``): the first
call in a fresh environment compiles it (a few seconds, :func:`compile_seconds`), later
processes load it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from planner.battery.parameters import KimQiaoRateCapacity, PackParams
from planner.battery.simulate.exact import exact_params
from planner.types import BoolArray, FloatArray, IntArray


def _runs(
    drive: FloatArray,
    by_power: bool,
    lengths: IntArray,
    soc0: FloatArray,
    cu0: FloatArray,
    vts0: FloatArray,
    vtl0: FloatArray,
    values: FloatArray,
    slopes: FloatArray,
    consts: FloatArray,
    se_end: FloatArray,
    hit: BoolArray,
) -> None:
    """S × M runs; writes SOC_eff at each run's end and whether it stopped (see module)."""
    inv_q, v_cut, dt_over_q, kq_decay, kq_gain, two_inv_eta, two_eta, grid_m = consts
    n_s, n_m = soc0.shape
    for s in range(n_s):
        for j in range(n_m):
            soc, cu, vts, vtl = soc0[s, j], cu0[s, j], vts0[s, j], vtl0[s, j]
            stopped = False
            se = cu * (-inv_q) + soc
            for k in range(lengths[j]):
                p = drive[j, k]
                if by_power:
                    p = p * two_inv_eta if p > 0.0 else p * two_eta  # 2·P_batt
                se = cu * (-inv_q) + soc
                x = se if se > 0.0 else 0.0
                x = x if x < 1.0 else 1.0
                x = x * grid_m
                ig = int(x)
                w = x - ig
                voc = slopes[0, ig] * w + values[0, ig]
                r0 = slopes[1, ig] * w + values[1, ig]
                d_ts = slopes[2, ig] * w + values[2, ig]
                g_ts = slopes[3, ig] * w + values[3, ig]
                d_tl = slopes[4, ig] * w + values[4, ig]
                g_tl = slopes[5, ig] * w + values[5, ig]
                e = voc - vts
                e = e - vtl
                ok = True
                if by_power:
                    disc = e * e - r0 * (p * 2.0)
                    if disc >= 0.0 and e > 0.0:
                        i = p / (math.sqrt(disc) + e)
                    else:
                        i = e / (2.0 * r0)
                        ok = False
                else:
                    i = p
                v = e - i * r0
                stop = (v < v_cut or se <= 0.0) and i >= 0.0
                if stop or not ok:
                    stopped = True
                    break
                vts = vts * d_ts + i * g_ts
                vtl = vtl * d_tl + i * g_tl
                soc = soc - i * dt_over_q
                if soc > 1.0:
                    soc = 1.0
                if soc < 0.0:
                    soc = 0.0
                cu = cu * kq_decay + kq_gain * (i if i > 0.0 else 0.0)
            if not stopped:
                se = soc - cu * inv_q
            se_end[s, j] = se
            hit[s, j] = stopped


_compiled: Callable[..., None] | None = None
_compile_s: float | None = None


def _load() -> Callable[..., None] | None:
    """numba's compiled ``_runs`` (compiled or loaded from the cache on first use), or None."""
    global _compiled, _compile_s
    if _compiled is None and _compile_s is None:
        try:
            import numba  # type: ignore[import-untyped,unused-ignore]
        except ImportError:
            _compile_s = math.nan
            return None
        jit: Any = numba.njit(cache=True, fastmath=False, nogil=True)
        fn = jit(_runs)
        t0 = time.perf_counter()
        z = np.zeros((1, 1))
        fn(
            np.ones((1, 1)),
            True,
            np.ones(1, dtype=np.int64),
            z + 1.0,
            z,
            z,
            z,
            np.ones((6, 2)),
            np.zeros((6, 2)),
            np.ones(8),
            np.zeros((1, 1)),
            np.zeros((1, 1), dtype=np.bool_),
        )
        _compile_s = time.perf_counter() - t0
        _compiled = fn
    return _compiled


def available() -> bool:
    """Whether numba is installed (the compiled loop is used)."""
    return _load() is not None


def compile_seconds() -> float:
    """Time the first call in this process took to compile or load the kernel (NaN without
    numba) [s]."""
    _load()
    return float(_compile_s) if _compile_s is not None else math.nan


def applies(pack: PackParams, rate_capacity: bool, grid_points: int | None) -> bool:
    """The compiled loop covers this case (a lookup table; Kim-Qiao or no rate capacity)."""
    rc = pack.cell.rate_capacity if rate_capacity else None
    return grid_points is not None and (rc is None or isinstance(rc, KimQiaoRateCapacity))


def delta_soc_compiled(
    pack: PackParams,
    power_w: FloatArray,
    lengths: IntArray,
    soc: FloatArray,
    dt_s: float,
    *,
    rate_capacity: bool,
    grid_points: int,
) -> tuple[FloatArray, BoolArray] | None:
    """ΔSOC and cut-off of S rested start SOCs × M power profiles, shape (S, M); None when
    numba is not installed or the case is not covered (:func:`applies`)."""
    fn = _load()
    if fn is None or not applies(pack, rate_capacity, grid_points):
        return None
    s = np.linspace(0.0, 1.0, grid_points)
    values = np.stack([np.asarray(c, dtype=np.float64) for c in exact_params(pack, s, dt_s)])
    slopes = np.concatenate([np.diff(values, axis=1), np.zeros((6, 1))], axis=1)
    rc = pack.cell.rate_capacity if rate_capacity else None
    kq_decay, kq_gain = 1.0, 0.0
    if isinstance(rc, KimQiaoRateCapacity):
        d, g = rc.step_coefficients(dt_s)
        kq_decay, kq_gain = float(d), float(g)
    inv_q = 1.0 / pack.capacity_as
    eta = pack.converter_efficiency
    consts = np.array(
        [
            inv_q,
            pack.v_cutoff_v,
            dt_s * inv_q,
            kq_decay,
            kq_gain,
            2.0 * (1.0 / eta),
            2.0 * eta,
            float(grid_points - 1),
        ]
    )
    start = np.ascontiguousarray(
        np.repeat(np.asarray(soc, dtype=np.float64)[:, None], power_w.shape[0], axis=1)
    )
    zero = np.zeros_like(start)
    se_end = np.empty_like(start)
    hit = np.zeros(start.shape, dtype=np.bool_)
    fn(
        np.ascontiguousarray(power_w, dtype=np.float64),
        True,
        np.asarray(lengths, dtype=np.int64),
        start,
        zero,
        zero,
        zero,
        np.ascontiguousarray(values),
        np.ascontiguousarray(slopes),
        consts,
        se_end,
        hit,
    )
    return start - se_end, hit
