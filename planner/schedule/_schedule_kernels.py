"""numba kernels of :mod:`planner.schedule.task_ends_compiled` (imported only when numba is
installed; see that module for what they compute and why their answers are the numpy path's)."""

from __future__ import annotations

import numpy as np

from planner.schedule._numba_jit import jit as _jit
from planner.types import BoolArray, FloatArray, IntArray


@_jit
def _last_at_or_below(ts: FloatArray, lo: int, hi: int, x: float) -> int:
    """The last index in ``[lo, hi)`` with ``ts[i] <= x`` (``ts[lo] <= x`` is given)."""
    a, b = lo, hi
    while a < b:
        mid = (a + b) // 2
        if ts[mid] <= x:
            a = mid + 1
        else:
            b = mid
    return a - 1


@_jit
def layer_queries(
    layer: IntArray, value: FloatArray, n: int, finite_only: bool, jj: IntArray, src: IntArray
) -> int:
    """The transitions ``(j, S)`` of one DP layer, task by task, then in layer order (the
    order of the task-by-task loop); with ``finite_only`` the subsets of value −inf are left
    out. Returns how many were written."""
    c = 0
    for j in range(n):
        bit = np.int64(1) << j
        for e in range(layer.shape[0]):
            s = layer[e]
            if s & bit:
                continue
            if finite_only and not np.isfinite(value[s]):
                continue
            jj[c] = j
            src[c] = s
            c += 1
    return c


@_jit
def reduce_layer(
    jj: IntArray,
    src: IntArray,
    end: FloatArray,
    value: FloatArray,
    last: IntArray,
    ends_table: FloatArray,
    is_max: bool,
) -> None:
    """Each transition in turn replaces its target's value by a strictly better one (the
    task-by-task loop of the subset DP); every end SOC is kept in ``ends_table``."""
    for e in range(jj.shape[0]):
        j, s, x = jj[e], src[e], end[e]
        ends_table[j, s] = x
        d = s | (np.int64(1) << j)
        if (x > value[d]) if is_max else (x < value[d]):
            value[d] = x
            last[d] = j


@_jit
def locate(
    q: IntArray,
    s: FloatArray,
    rows: IntArray,
    gs: FloatArray,
    pid_table: IntArray,
    pair_start: IntArray,
    seg_t: FloatArray,
    seg_wid: IntArray,
    k_out: IntArray,
    fs_out: FloatArray,
    seg_out: IntArray,
    status: IntArray,
) -> None:
    """Per query: its SOC interval and blend weight (``bracket``) and scan segment. ``status``
    0: found; 1: outside the SOC axis (fails); 2: exactly on a node; 3: its (task, interval)
    pair not gathered yet; 4: its refinement window not gathered yet (``seg_out`` is set)."""
    nk = gs.shape[0]
    for e in range(q.shape[0]):
        x = s[e]
        if not (x >= gs[0] and x <= gs[nk - 1]):
            status[e] = 1
            continue
        i = min(_last_at_or_below(gs, 0, nk, x), nk - 2)
        f = (x - gs[i]) / (gs[i + 1] - gs[i])
        k_out[e] = i
        fs_out[e] = f
        if not (f > 0.0 and f < 1.0):
            status[e] = 2
            continue
        p = pid_table[rows[q[e]], i]
        if p < 0:
            status[e] = 3
            continue
        g = _last_at_or_below(seg_t, pair_start[p], pair_start[p + 1], f)
        seg_out[e] = g
        status[e] = 4 if seg_wid[g] < 0 else 0


@_jit
def end_socs(
    status: IntArray,
    s: FloatArray,
    q: IntArray,
    k: IntArray,
    fs: FloatArray,
    seg: IntArray,
    seg_f0: FloatArray,
    seg_f1: FloatArray,
    seg_v: FloatArray,
    seg_wid: IntArray,
    win_active: BoolArray,
    win_start: IntArray,
    win_t: FloatArray,
    win_v: FloatArray,
    win_f0: FloatArray,
    win_f1: FloatArray,
    gv: FloatArray,
    u: FloatArray,
    m: FloatArray,
    cut: BoolArray,
    out: FloatArray,
) -> None:
    """End SOC (−inf on failure) of the queries of status 0: ``TableEnds._inner``'s scan
    winner, refinement and interpolant, element by element, then ``s − ΔSOC``; status 1 gets
    −inf; the others are left to the caller."""
    for e in range(status.shape[0]):
        st = status[e]
        if st == 1:
            out[e] = -np.inf
        elif st != 0:
            continue
        else:
            qq, kk, x, g = q[e], k[e], fs[e], seg[e]
            f_best = (1.0 - x) * seg_f0[g] + x * seg_f1[g]
            v = seg_v[g]
            w = seg_wid[g]
            if win_active[w]:
                s2 = _last_at_or_below(win_t, win_start[w], win_start[w + 1], x)
                f2p = (1.0 - x) * win_f0[s2] + x * win_f1[s2]
                if f2p <= f_best:
                    v = win_v[s2]
            # bracket(gv, v): the last speed node at or below v, clipped to the inner intervals
            i = _last_at_or_below(gv, 0, gv.shape[0], v) if gv[0] <= v else -1
            i = min(max(i, 0), gv.shape[0] - 2)
            i1 = i + 1
            t = (v - gv[i]) / (gv[i1] - gv[i])
            k1 = kk + 1
            lo_w, hi_w = 1.0 - x, x
            u0 = lo_w * u[qq, kk, i] + hi_w * u[qq, k1, i]
            u1 = lo_w * u[qq, kk, i1] + hi_w * u[qq, k1, i1]
            m0 = lo_w * m[qq, kk, i] + hi_w * m[qq, k1, i]
            m1 = lo_w * m[qq, kk, i1] + hi_w * m[qq, k1, i1]
            h = gv[i1] - gv[i]
            t2 = t * t
            t3 = t * t * t
            out_ = (
                (2 * t3 - 3 * t2 + 1) * u0
                + (t3 - 2 * t2 + t) * h * m0
                + (-2 * t3 + 3 * t2) * u1
                + (t3 - t2) * h * m1
            )
            cut0 = cut[qq, kk, i] or cut[qq, k1, i]
            cut1 = cut[qq, kk, i1] or cut[qq, k1, i1]
            hit = (cut0 and t < 1) or (cut1 and t > 0)
            end = s[e] - out_ / v
            out[e] = -np.inf if hit or not np.isfinite(end) else end
