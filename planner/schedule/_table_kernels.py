"""numba kernels of :mod:`planner.schedule.table_kernels` (imported only when numba is
installed; see that module for what they compute and why their answers are the numpy path's)."""

from __future__ import annotations

import math

import numpy as np

from planner.schedule import envelope_walk
from planner.schedule._numba_jit import jit as _jit
from planner.types import BoolArray, FloatArray, IntArray


@_jit
def _interval(gv: FloatArray, x: float) -> int:
    """``clip(searchsorted(gv, x, side="right") − 1, 0, len − 2)``."""
    a, b = 0, gv.shape[0]
    while a < b:
        mid = (a + b) // 2
        if gv[mid] <= x:
            a = mid + 1
        else:
            b = mid
    i = a - 1
    if i < 0:
        i = 0
    if i > gv.shape[0] - 2:
        i = gv.shape[0] - 2
    return i


@_jit
def _herm(u0: float, m0: float, u1: float, m1: float, h: float, t: float) -> float:
    """:func:`planner.table.interp.hermite_value`, its order of operations."""
    t2 = t * t
    t3 = t * t * t
    return (
        (2 * t3 - 3 * t2 + 1) * u0
        + (t3 - 2 * t2 + t) * h * m0
        + (-2 * t3 + 3 * t2) * u1
        + (t3 - t2) * h * m1
    )


@_jit
def _argmin(f: FloatArray, n: int) -> int:
    """``numpy.argmin(f[:n])``: the first lowest, or the first NaN."""
    best = 0
    if f[0] != f[0]:
        return 0
    for p in range(1, n):
        x = f[p]
        if x != x:
            return p
        if x < f[best]:
            best = p
    return best


@_jit
def scan(
    u: FloatArray,
    m: FloatArray,
    cut: BoolArray,
    gv: FloatArray,
    scan_v: FloatArray,
    scan_i: IntArray,
    scan_t: FloatArray,
    scan_f: FloatArray,
    scan_bad: BoolArray,
    node_best: IntArray,
) -> None:
    """The dense scan of every SOC node (``_prepare``): fills ``scan_i``, ``scan_t`` with each
    scan speed's interval and position in it (``bracket``), ``scan_f`` (K, S) with
    ``hermite(u, m)(v)/v``, ``scan_bad`` with the cut-off cells in use and ``node_best`` with
    each node's argmin over the allowed scan speeds. The Hermite basis of each scan speed
    (:func:`_herm`'s factors, ``h`` folded in the order it multiplies) is the same in every
    row, so it is computed once per speed."""
    n_k, n_s = scan_f.shape
    b00, b10, b01, b11 = np.empty(n_s), np.empty(n_s), np.empty(n_s), np.empty(n_s)
    for p in range(n_s):
        i = _interval(gv, scan_v[p])  # bracket(gv, scan_v): written to scan_i, scan_t
        scan_i[p] = i
        h = gv[i + 1] - gv[i]
        t = (scan_v[p] - gv[i]) / h
        scan_t[p] = t
        t2 = t * t
        t3 = t * t * t
        b00[p] = 2 * t3 - 3 * t2 + 1
        b10[p] = (t3 - 2 * t2 + t) * h
        b01[p] = -2 * t3 + 3 * t2
        b11[p] = (t3 - t2) * h
    # the scan speeds are sorted: each speed interval holds one run of them, whose node
    # values are constants (the loop over a run's speeds has no gathers)
    starts = np.empty(n_s + 1, dtype=np.int64)
    runs = 0
    for p in range(n_s):
        if p == 0 or scan_i[p] != scan_i[p - 1]:
            starts[runs] = p
            runs += 1
    starts[runs] = n_s
    row = np.empty(n_s)
    for k in range(n_k):
        f = scan_f[k]
        bad_k = scan_bad[k]
        n_bad = 0
        for r in range(runs):
            a, b = starts[r], starts[r + 1]
            i = scan_i[a]
            _run(b00[a:b], b10[a:b], b01[a:b], b11[a:b], scan_v[a:b], f[a:b],
                 u[k, i], m[k, i], u[k, i + 1], m[k, i + 1])  # fmt: skip
            c0, c1 = cut[k, i], cut[k, i + 1]
            if c0 or c1:
                for p in range(a, b):
                    tb = scan_t[p]
                    bad = (c0 and tb < 1) or (c1 and tb > 0)
                    bad_k[p] = bad
                    if bad:
                        n_bad += 1
            else:
                bad_k[a:b] = False
        if n_bad == 0 or n_bad == n_s:  # no speed out of the competition: the row itself
            node_best[k] = _argmin(f, n_s)
            continue
        for p in range(n_s):
            row[p] = math.inf if bad_k[p] else f[p]
        node_best[k] = _argmin(row, n_s)


@_jit
def _run(
    b00: FloatArray,
    b10: FloatArray,
    b01: FloatArray,
    b11: FloatArray,
    sv: FloatArray,
    out: FloatArray,
    u0: float,
    m0: float,
    u1: float,
    m1: float,
) -> None:
    """``out = hermite(u0, m0, u1, m1)(v)/v`` over one run of scan speeds ``sv`` in one speed
    interval (basis ``b..`` per speed, as :func:`scan` makes it; views from index 0, so the
    loop compiles to vector operations, each element's unchanged)."""
    for q in range(sv.shape[0]):
        out[q] = (b00[q] * u0 + b10[q] * m0 + b01[q] * u1 + b11[q] * m1) / sv[q]


@_jit
def refine(
    u0: FloatArray,
    u1: FloatArray,
    m0: FloatArray,
    m1: FloatArray,
    c0: BoolArray,
    c1: BoolArray,
    gv: FloatArray,
    lo: float,
    hi: float,
    v2: FloatArray,
    f: FloatArray,
) -> None:
    """A refinement window (``_refined``): ``v2`` its points ``lo + i·(hi − lo)/(P − 1)`` (the
    last one ``hi``), ``f`` (2, P) ΔSOC on rows ``(u0, m0)`` and ``(u1, m1)``, ``inf`` where
    the cell reaches cut-off at either node (``c0 | c1``) unless every point's does."""
    n = v2.shape[0]
    step = (hi - lo) / (n - 1)
    bad = np.empty(n, dtype=np.bool_)
    n_bad = 0
    for p in range(n):
        v = lo + p * step if p < n - 1 else hi
        v2[p] = v
        i = _interval(gv, v)
        h = gv[i + 1] - gv[i]
        t = (v - gv[i]) / h
        f[0, p] = _herm(u0[i], m0[i], u0[i + 1], m0[i + 1], h, t) / v
        f[1, p] = _herm(u1[i], m1[i], u1[i + 1], m1[i + 1], h, t) / v
        b = ((c0[i] or c1[i]) and t < 1) or ((c0[i + 1] or c1[i + 1]) and t > 0)
        bad[p] = b
        if b:
            n_bad += 1
    if n_bad < n:
        for p in range(n):
            if bad[p]:
                f[0, p] = math.inf
                f[1, p] = math.inf


@_jit
def blend_min(f0: FloatArray, f1: FloatArray, t: float) -> tuple[int, float]:
    """``p = argmin((1 − t)·f0 + t·f1)`` and that value (``_refine_speed``)."""
    n = f0.shape[0]
    a = 1.0 - t
    best = 0
    best_f = a * f0[0] + t * f1[0]
    if best_f != best_f:
        return 0, best_f
    for p in range(1, n):
        x = a * f0[p] + t * f1[p]
        if x != x:
            return p, x
        if x < best_f:
            best, best_f = p, x
    return best, best_f


@_jit
def direct(
    uk: FloatArray,
    uk1: FloatArray,
    mk: FloatArray,
    mk1: FloatArray,
    ck: BoolArray,
    ck1: BoolArray,
    fs: float,
    v_best: float,
    f_best: float,
    v_min: float,
    v_max: float,
    n_scan: int,
    gv: FloatArray,
    v2: FloatArray,
    f2: FloatArray,
) -> tuple[float, float, bool]:
    """``_best_direct`` of one start SOC (SOC interval rows ``k``, ``k + 1``, weight ``fs``;
    the scan's winner ``v_best`` with ΔSOC ``f_best``): (speed, ΔSOC, cut-off)."""
    lo_w, hi_w = 1.0 - fs, fs
    lo_used, hi_used = fs < 1.0, fs > 0.0
    step = (v_max - v_min) / (n_scan - 1)
    lo = max(v_min, v_best - step)
    hi = min(v_max, v_best + step)
    n = v2.shape[0]
    dv = (hi - lo) / (n - 1)
    bad = np.empty(n, dtype=np.bool_)
    n_bad = 0
    for p in range(n):
        v = lo + p * dv if p < n - 1 else hi
        v2[p] = v
        i = _interval(gv, v)
        h = gv[i + 1] - gv[i]
        t = (v - gv[i]) / h
        a0 = lo_w * uk[i] + hi_w * uk1[i]
        a1 = lo_w * uk[i + 1] + hi_w * uk1[i + 1]
        b0 = lo_w * mk[i] + hi_w * mk1[i]
        b1 = lo_w * mk[i + 1] + hi_w * mk1[i + 1]
        f2[p] = _herm(a0, b0, a1, b1, h, t) / v
        c0 = (lo_used and ck[i]) or (hi_used and ck1[i])
        c1 = (lo_used and ck[i + 1]) or (hi_used and ck1[i + 1])
        b = (c0 and t < 1) or (c1 and t > 0)
        bad[p] = b
        if b:
            n_bad += 1
    if n_bad < n:
        for p in range(n):
            if bad[p]:
                f2[p] = math.inf
    j2 = _argmin(f2, n)
    v = v2[j2] if (hi > lo and f2[j2] <= f_best) else v_best
    i = _interval(gv, v)
    h = gv[i + 1] - gv[i]
    t = (v - gv[i]) / h
    a0 = lo_w * uk[i] + hi_w * uk1[i]
    a1 = lo_w * uk[i + 1] + hi_w * uk1[i + 1]
    b0 = lo_w * mk[i] + hi_w * mk1[i]
    b1 = lo_w * mk[i + 1] + hi_w * mk1[i + 1]
    delta = _herm(a0, b0, a1, b1, h, t) / v
    c0 = (lo_used and ck[i]) or (hi_used and ck1[i])
    c1 = (lo_used and ck[i + 1]) or (hi_used and ck1[i + 1])
    return v, delta, bool((c0 and t < 1) or (c1 and t > 0))


_walk = _jit(envelope_walk._walk)


@_jit
def scan_envelope(
    fa: FloatArray, fb: FloatArray, bad_a: BoolArray, bad_b: BoolArray, ts: FloatArray, js: IntArray
) -> int:
    """One SOC interval's scan envelope (``TableCurves._scan_envelope``): the lines
    ``fa + (fb − fa)·t`` of the scan speeds in competition (not hitting cut-off at either node,
    or all when every one does), walked as :func:`planner.schedule.envelope_walk.walk` walks
    them; writes the breakpoints into ``ts`` and the winning scan indices into ``js`` and
    returns how many, or −1 when a line is not finite (the numpy walk then runs)."""
    n = fa.shape[0]
    count = 0
    for p in range(n):
        if not (bad_a[p] or bad_b[p]):
            count += 1
    every = count == 0
    if every:
        count = n
    idx = np.empty(count, dtype=np.int64)
    a = np.empty(count)
    b = np.empty(count)
    q = 0
    for p in range(n):
        if every or not (bad_a[p] or bad_b[p]):
            idx[q] = p
            a[q] = fa[p]
            b[q] = fb[p] - fa[p]
            if not (math.isfinite(a[q]) and math.isfinite(b[q])):
                return -1
            q += 1
    local = np.empty(count + 1, dtype=np.int64)
    m = _walk(a, b, ts, local)
    for r in range(m):
        js[r] = idx[local[r]]
    return m


@_jit
def line_envelope(f0: FloatArray, f1: FloatArray, ts: FloatArray, js: IntArray) -> int:
    """:func:`planner.schedule.table_envelope.line_envelope`: writes the breakpoints into
    ``ts`` and the lowest lines into ``js``, returns how many lines (``ts`` holds one more
    breakpoint than that only when no line is finite: then 0 lines, ``ts[0] = 0``). The same
    order of the lines (by slope, steepest first, then value at 0, then index: ``lexsort``
    as three stable sorts), the same crossings, the same hull sweep when they do not
    increase."""
    n = f0.shape[0]
    a = np.empty(n)
    b = np.empty(n)
    idx = np.empty(n, dtype=np.int64)
    count = 0
    for i in range(n):
        a[i] = f0[i]
        b[i] = f1[i] - f0[i]
        if math.isfinite(a[i]) and math.isfinite(b[i]):
            idx[count] = i
            count += 1
    ts[0] = 0.0
    if count == 0:
        return 0
    idx = idx[:count]
    # lexsort((idx, a[idx], -b[idx])): stable sorts by the keys, the primary last
    order = idx[np.argsort(a[idx], kind="mergesort")]
    neg = np.empty(count)
    for q in range(count):
        neg[q] = -b[order[q]]
    order = order[np.argsort(neg, kind="mergesort")]
    hull = np.empty(count, dtype=np.int64)
    h = 0
    for q in range(count):
        if q == 0 or b[order[q]] != b[order[q - 1]]:
            hull[h] = order[q]
            h += 1
    cross = np.empty(max(h - 1, 0))
    for q in range(h - 1):
        cross[q] = (a[hull[q + 1]] - a[hull[q]]) / (b[hull[q]] - b[hull[q + 1]])
    increasing = True
    for q in range(1, h - 1):
        if not cross[q] > cross[q - 1]:
            increasing = False
            break
    if not increasing:  # the convex-hull sweep (table_envelope._hull_sweep)
        sweep = np.empty(h, dtype=np.int64)
        starts = np.empty(h)
        m = 0
        for q in range(h):
            i = hull[q]
            start = -math.inf
            while m > 0:
                j = sweep[m - 1]
                start = (a[i] - a[j]) / (b[j] - b[i])
                if start <= starts[m - 1]:
                    m -= 1
                    start = -math.inf
                    continue
                break
            sweep[m] = i
            starts[m] = start
            m += 1
        hull = sweep[:m].copy()
        h = m
        cross = starts[1:m].copy()
    # starts = [-inf, cross...]; k0 = last start <= 0, k1 = first start >= 1
    k0 = 0
    for q in range(h - 1):
        if cross[q] <= 0.0:
            k0 = q + 1
    k1 = h
    for q in range(h - 1):
        if cross[q] >= 1.0:
            k1 = q + 1
            break
    r = 1
    for q in range(k0 + 1, k1):
        ts[r] = cross[q - 1]
        r += 1
    for q in range(k0, k1):
        js[q - k0] = hull[q]
    return k1 - k0
