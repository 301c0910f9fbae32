"""numba kernels of a task never seen: its whole preparation in one call, and its first scalar
best-speed queries strictly inside a SOC interval (imported only when numba is installed; see
:func:`planner.schedule.table_kernels.task_kernels` for what they compute and why their answers
are the other paths')."""

from __future__ import annotations

import math

import numpy as np

from planner.schedule._numba_jit import jit as _jit
from planner.schedule._table_kernels import _herm, _interval, blend_min, direct, refine, scan
from planner.types import BoolArray, FloatArray, IntArray


@_jit
def prepare(
    u_all: FloatArray,
    m_all: FloatArray,
    classic_top: FloatArray,
    cut: BoolArray,
    iw: int,
    i_d: int,
    fw: float,
    fd: float,
    gv: FloatArray,
    scan_v: FloatArray,
    n_refine: int,
) -> tuple[FloatArray, FloatArray, FloatArray, BoolArray, IntArray, IntArray, float, float, float]:
    """``TableCurves._prepare``'s arithmetic for the task in table cell ``(iw, i_d)`` at
    fractions ``fw``, ``fd``: (u, m, the scan of every SOC node and of the classic columns as a
    last row, its cut-off flags, each row's winner, each scan speed's interval, the classic
    best speed and ΔSOC, the lowest scan ΔSOC of the SOC nodes).

    ``u``, ``m`` (K, V) are the payload/distance blend of the cell's corners in the einsum's
    order (``einsum("abvk,ab->kv")``: a sum from 0 over the corners a, b in C order, each
    term the node value times the weight ``ww[a]·wd[b]``); the classic columns are
    ``TableCurves._classic_columns``'s; then :func:`scan` of the SOC nodes' rows and the classic
    columns, and for the classic best speed :func:`direct` on the classic columns at weight 0
    with no cut-off cell (the refinement window of ``TableBest._best_direct``, the table's
    classic answer); the lowest ΔSOC is ``numpy.min``'s (NaN when one is NaN).
    """
    n_v, n_k = u_all.shape[2], u_all.shape[3]
    n_s = scan_v.shape[0]
    a0, b0 = 1.0 - fw, 1.0 - fd
    w00, w01, w10, w11 = a0 * b0, a0 * fd, fw * b0, fw * fd  # ww[:, None] * wd[None, :]
    rows_u = np.empty((n_k + 1, n_v))
    rows_m = np.empty((n_k + 1, n_v))
    for k in range(n_k):
        for v in range(n_v):
            for r in range(2):
                x = u_all if r == 0 else m_all
                acc = 0.0
                acc = acc + x[iw, i_d, v, k] * w00
                acc = acc + x[iw, i_d + 1, v, k] * w01
                acc = acc + x[iw + 1, i_d, v, k] * w10
                acc = acc + x[iw + 1, i_d + 1, v, k] * w11
                if r == 0:
                    rows_u[k, v] = acc
                else:
                    rows_m[k, v] = acc
    for r in range(2):  # TableCurves._classic_columns
        row = rows_u[n_k] if r == 0 else rows_m[n_k]
        for v in range(n_v):
            row[v] = (
                (w00 * classic_top[iw, i_d, r, v] + w01 * classic_top[iw, i_d + 1, r, v])
                + w10 * classic_top[iw + 1, i_d, r, v]
            ) + w11 * classic_top[iw + 1, i_d + 1, r, v]
    rows_cut = np.zeros((n_k + 1, n_v), dtype=np.bool_)
    rows_cut[:n_k] = cut
    scan_i = np.empty(n_s, dtype=np.int64)
    t = np.empty(n_s)
    f_all = np.empty((n_k + 1, n_s))
    bad_all = np.empty((n_k + 1, n_s), dtype=np.bool_)
    best_all = np.empty(n_k + 1, dtype=np.int64)
    scan(rows_u, rows_m, rows_cut, gv, scan_v, scan_i, t, f_all, bad_all, best_all)
    j = int(best_all[n_k])
    none = np.zeros(n_v, dtype=np.bool_)
    col_u, col_m = rows_u[n_k], rows_m[n_k]
    classic_v, classic_d, _ = direct(
        col_u, col_u, col_m, col_m, none, none, 0.0, float(scan_v[j]), float(f_all[n_k, j]),
        float(scan_v[0]), float(scan_v[n_s - 1]), n_s, gv, np.empty(n_refine), np.empty(n_refine),
    )  # fmt: skip
    low = math.inf
    for k in range(n_k):
        for p in range(n_s):
            x = f_all[k, p]
            if x != x:
                low = x
                break
            if x < low:
                low = x
        if low != low:
            break
    u = np.ascontiguousarray(rows_u[:n_k])
    m = np.ascontiguousarray(rows_m[:n_k])
    return u, m, f_all, bad_all, best_all, scan_i, classic_v, classic_d, low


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
