"""The numba kernel of a scalar best-speed query strictly inside a SOC interval, for a task's
first queries (imported only when numba is installed; see
:func:`planner.schedule.table_kernels.interior_kernel` for what it computes and why its answer
is the envelope path's)."""

from __future__ import annotations

import math

import numpy as np

from planner.schedule._numba_jit import jit as _jit
from planner.schedule._table_kernels import _herm, _interval, blend_min, refine
from planner.types import BoolArray, FloatArray


@_jit
def interior(
    scan_f: FloatArray,
    scan_bad: BoolArray,
    scan_v: FloatArray,
    u: FloatArray,
    m: FloatArray,
    cut: BoolArray,
    gv: FloatArray,
    k: int,
    fs: float,
    v_min: float,
    v_max: float,
    n_refine: int,
) -> tuple[bool, float, float, bool]:
    """``TableBest._interior(c, k, fs)`` without the interval's scan envelope: (done, speed,
    ΔSOC, cut-off); done is False when a scan value in competition is not finite (the caller
    then takes the envelope's path, which handles it).

    1. The scan's winner at blend weight ``fs``: the first lowest of ``(1 − fs)·f_k +
       fs·f_{k+1}`` over the scan speeds in competition (not reaching cut-off at either node, or
       all when every one does), the value the envelope's winner is read with.
    2. Its refinement window: :func:`refine`'s points and rows, :func:`blend_min` at ``fs``,
       taken when it is as low (``TableBest._refine_speed``).
    3. The interpolant at that speed, blended over the two SOC nodes in the order of
       ``TableBest._interior``.
    """
    fa, fb = scan_f[k], scan_f[k + 1]
    bad_a, bad_b = scan_bad[k], scan_bad[k + 1]
    n = fa.shape[0]
    every = True
    for p in range(n):
        if not (bad_a[p] or bad_b[p]):
            every = False
            break
    a = 1.0 - fs
    j = -1
    f_best = math.inf
    for p in range(n):
        if every or not (bad_a[p] or bad_b[p]):
            if not (math.isfinite(fa[p]) and math.isfinite(fb[p])):
                return False, 0.0, 0.0, False
            x = a * fa[p] + fs * fb[p]
            if j < 0 or x < f_best:
                j, f_best = p, x
    v = scan_v[j]
    step = (v_max - v_min) / (n - 1)
    lo, hi = max(v_min, v - step), min(v_max, v + step)
    if hi > lo:
        v2 = np.empty(n_refine)
        f = np.empty((2, n_refine))
        refine(u[k], u[k + 1], m[k], m[k + 1], cut[k], cut[k + 1], gv, lo, hi, v2, f)
        q, f2 = blend_min(f[0], f[1], fs)
        if f2 <= f_best:
            v = v2[q]
    i = _interval(gv, v)
    u0 = a * u[k, i] + fs * u[k + 1, i]
    u1 = a * u[k, i + 1] + fs * u[k + 1, i + 1]
    m0 = a * m[k, i] + fs * m[k + 1, i]
    m1 = a * m[k, i + 1] + fs * m[k + 1, i + 1]
    h = gv[i + 1] - gv[i]
    t = (v - gv[i]) / h
    value = _herm(u0, m0, u1, m1, h, t) / v
    cut0 = cut[k, i] or cut[k + 1, i]
    cut1 = cut[k, i + 1] or cut[k + 1, i + 1]
    return True, v, value, bool((cut0 and t < 1) or (cut1 and t > 0))
