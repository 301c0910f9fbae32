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
def _locate_one(
    x: float,
    row: int,
    gs: FloatArray,
    pid_table: IntArray,
    pair_start: IntArray,
    seg_t: FloatArray,
    seg_wid: IntArray,
) -> tuple[int, int, float, int]:
    """One query of :func:`locate`: (status, SOC interval, blend weight, scan segment)."""
    st, i, f = _bracket(x, gs)
    if st != 0:
        return st, i, f, 0
    st, g = _segment(row, i, f, pid_table, pair_start, seg_t, seg_wid)
    return st, i, f, g


@_jit
def _bracket(x: float, gs: FloatArray) -> tuple[int, int, float]:
    """The SOC interval of ``x`` and its blend weight: (status, interval, weight); status 1
    outside the SOC axis (or not a number), 2 exactly on a node, else 0."""
    nk = gs.shape[0]
    if not (x >= gs[0] and x <= gs[nk - 1]):
        return 1, 0, 0.0
    i = min(_last_at_or_below(gs, 0, nk, x), nk - 2)
    f = (x - gs[i]) / (gs[i + 1] - gs[i])
    return (0 if (f > 0.0 and f < 1.0) else 2), i, f


@_jit
def _segment(
    row: int,
    i: int,
    f: float,
    pid_table: IntArray,
    pair_start: IntArray,
    seg_t: FloatArray,
    seg_wid: IntArray,
) -> tuple[int, int]:
    """The scan segment of blend weight ``f`` in the task row's SOC interval ``i``:
    (status, segment); status 3 when the (task, interval) pair is not gathered yet, 4 when
    the segment's refinement window is not, else 0."""
    p = pid_table[row, i]
    if p < 0:
        return 3, 0
    g = _last_at_or_below(seg_t, pair_start[p], pair_start[p + 1], f)
    return (4 if seg_wid[g] < 0 else 0), g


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
    for e in range(q.shape[0]):
        st, i, f, g = _locate_one(s[e], rows[q[e]], gs, pid_table, pair_start, seg_t, seg_wid)
        status[e] = st
        if st == 1:
            continue
        k_out[e] = i
        fs_out[e] = f
        if st == 0 or st == 4:
            seg_out[e] = g


@_jit
def _end_one(
    s: float,
    qq: int,
    kk: int,
    x: float,
    g: int,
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
) -> float:
    """The end SOC of one query of status 0 (:func:`end_socs`)."""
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
    end = s - out_ / v
    return -np.inf if hit or not np.isfinite(end) else end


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
        elif st == 0:
            out[e] = _end_one(
                s[e], q[e], k[e], fs[e], seg[e], seg_f0, seg_f1, seg_v, seg_wid, win_active,
                win_start, win_t, win_v, win_f0, win_f1, gv, u, m, cut,
            )  # fmt: skip


@_jit
def dp_layers(
    order: IntArray,
    cuts: IntArray,
    k0: int,
    n: int,
    is_max: bool,
    value: FloatArray,
    last: IntArray,
    ends_table: FloatArray,
    rows: IntArray,
    gs: FloatArray,
    pid_table: IntArray,
    pair_start: IntArray,
    seg_t: FloatArray,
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
    all_cut: BoolArray,
    jj: IntArray,
    src: IntArray,
    end: FloatArray,
    pos: IntArray,
    b_st: IntArray,
    b_k: IntArray,
    b_f: FloatArray,
) -> tuple[int, int]:
    """The subset DP's layers from ``k0`` on, each listed (as :func:`layer_queries` lists
    them), answered (as :func:`locate` and :func:`end_socs` answer them; the SOC interval and
    blend weight of a source once for all its transitions) and reduced (:func:`reduce_layer`)
    here, until a layer has a query this cannot answer (on a SOC node, or a pair or window not
    gathered yet). Returns ``(k, c)``: that layer, with its ``c`` transitions listed in ``jj``
    / ``src`` and nothing of it reduced, for the caller to answer; ``k = n`` when every layer
    is done (a ``"max"`` DP stops at its first empty layer). ``all_cut[j, k]``: every speed
    node of task j at SOC node k reaches cut-off. ``pos``, ``b_st``, ``b_k`` and ``b_f`` are
    scratch (per transition, per source)."""
    for k in range(k0, n):
        layer = order[cuts[k] : cuts[k + 1]]
        for p in range(layer.shape[0]):  # each source's bracket (locate's first part)
            b_st[p], b_k[p], b_f[p] = _bracket(value[layer[p]], gs)
        c = 0
        for j in range(n):  # layer_queries' order: task by task, then layer order
            bit = np.int64(1) << j
            for p in range(layer.shape[0]):
                s = layer[p]
                if s & bit:
                    continue
                if is_max and not np.isfinite(value[s]):
                    continue
                jj[c] = j
                src[c] = s
                pos[c] = p
                c += 1
        if c == 0:
            if is_max:
                return n, 0
            continue
        for e in range(c):
            p = pos[e]
            st = b_st[p]
            if st == 1:  # outside the SOC axis, or (min DP) a source that failed
                end[e] = -np.inf
                continue
            if st == 2:
                return k, c
            i, f = b_k[p], b_f[p]
            if all_cut[jj[e], i] or all_cut[jj[e], i + 1]:
                # every speed of one of the interval's nodes reaches cut-off: whatever speed
                # the window gives, _end_one's cut-off flag is set (its answer is −inf)
                end[e] = -np.inf
                continue
            st, g = _segment(rows[jj[e]], i, f, pid_table, pair_start, seg_t, seg_wid)
            if st != 0:
                return k, c
            end[e] = _end_one(
                value[src[e]], jj[e], i, f, g, seg_f0, seg_f1, seg_v, seg_wid, win_active,
                win_start, win_t, win_v, win_f0, win_f1, gv, u, m, cut,
            )  # fmt: skip
        reduce_layer(jj[:c], src[:c], end[:c], value, last, ends_table, is_max)
    return n, 0
