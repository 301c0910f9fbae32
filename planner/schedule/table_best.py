"""Best-speed queries on the prepared curves of :class:`TableCostModel` (issue 4).

:class:`TableBest` answers the best speed, ΔSOC and cut-off flag from any start SOC: a node
of the SOC axis by its own dense scan and refinement (:meth:`TableBest._best_direct`), a SOC
strictly inside an interval by the scan's and the refinement's lower envelopes, scalar or
vectorised with the same arithmetic element by element (module docstring of
:mod:`planner.schedule.table_cost`). Pure computation.
"""

from __future__ import annotations

import bisect
import itertools
from typing import Any

import numpy as np

from planner.schedule.table_curves import _REFINE_POINTS, _SCAN_POINTS, TableCurves
from planner.schedule.table_envelope import Curves, RefineLines, bracket
from planner.schedule.table_kernels import kernels, task_kernels
from planner.table.interp import hermite_value
from planner.types import BoolArray, FloatArray, IntArray

__all__ = ["TableBest"]

#: A refinement window's lines' envelope is made on its this-many-th scalar query: the blend
#: of its 201 points costs about 1/50 of making the envelope, and a plan of new tasks asks
#: most of its windows once to a few times (a re-plan of known tasks, tens of times).
_LINES_AFTER = 8
#: A SOC interval's scan envelope is made on its this-many-th scalar query; the queries before
#: it are answered by one compiled pass (:func:`planner.schedule.table_kernels.task_kernels`,
#: about 8 µs, where the envelope and its lists cost about 20 µs to make and 4 µs per query):
#: a plan of tasks never seen asks most of its intervals once or twice.
_ENVELOPE_AFTER = 4


class TableBest(TableCurves):
    """The best-speed queries of :class:`planner.schedule.table_cost.TableCostModel`."""

    #: Up to this many interior queries a vectorised call answers them one by one in Python
    #: (cheaper than the array set-up); more share one vectorised evaluation.
    _ONE_BY_ONE = 16

    def _best(self, c: Curves, s: FloatArray) -> tuple[FloatArray, FloatArray, BoolArray]:
        """Best speed, ΔSOC and cut-off flag for start SOCs ``s`` (all inside the SOC axis).

        A start SOC strictly inside a SOC interval takes the scan's and the refinement's
        winners from prepared lower envelopes (:meth:`_inner_speed`); one exactly on a node
        uses that node alone and is computed once per node (:meth:`_best_direct`). The
        interpolant is then evaluated at the chosen speed.
        """
        k, fs = bracket(self._gs, s)
        n = s.shape[0]
        v_star, delta, hits = np.empty(n), np.empty(n), np.empty(n, dtype=bool)
        inner = (fs > 0.0) & (fs < 1.0)
        for r in np.flatnonzero(~inner).tolist():
            v_star[r], delta[r], hits[r] = self._node(c, int(k[r]) + (fs[r] >= 1.0))
        rows = np.flatnonzero(inner)
        if rows.size <= self._ONE_BY_ONE:
            for r in rows.tolist():
                v_star[r], delta[r], hits[r] = self._interior(c, int(k[r]), float(fs[r]))
        else:
            v_in = self._inner_speeds(c, k[rows], fs[rows])
            _, delta[rows], hits[rows] = self._at_speeds(c, k[rows], fs[rows], v_in)
            v_star[rows] = v_in
        return v_star, delta, hits

    def _one(self, c: Curves, s: float) -> tuple[float, float, bool]:
        """:meth:`_best` for one start SOC."""
        gs = self._gs_list
        k = bisect.bisect_right(gs, s) - 1
        if k < 0:
            k = 0
        elif k > len(gs) - 2:
            k = len(gs) - 2
        fs = (s - gs[k]) / (gs[k + 1] - gs[k])
        if fs <= 0.0:
            return self._node(c, k)
        if fs >= 1.0:
            return self._node(c, k + 1)
        return self._interior(c, k, fs)

    def _node(self, c: Curves, node: int) -> tuple[float, float, bool]:
        hit = c.at_node.get(node)
        if hit is None:
            kern = kernels()
            if kern is None:
                v, d, h = self._best_direct(c, np.array([self._gs_list[node]]))
                hit = (float(v[0]), float(d[0]), bool(h[0]))
            else:
                hit = self._node_compiled(kern, c, node)
            c.at_node[node] = hit
        return hit

    def _node_compiled(self, kern: Any, c: Curves, node: int) -> tuple[float, float, bool]:
        """:meth:`_best_direct` at SOC node ``node``, compiled (the same arithmetic: the node
        is the start (weight 0) of its interval, or the end (weight 1) of the last one)."""
        gs = self._gs_list
        k = min(node, len(gs) - 2)
        fs = (gs[node] - gs[k]) / (gs[k + 1] - gs[k])
        j = int(c.node_best[k] if fs <= 0.0 else c.node_best[k + 1])
        f_best = (1.0 - fs) * float(c.scan_f[k, j]) + fs * float(c.scan_f[k + 1, j])
        v, d, h = kern.direct(
            c.u[k],
            c.u[k + 1],
            c.m[k],
            c.m[k + 1],
            c.cut[k],
            c.cut[k + 1],
            fs,
            float(c.scan_v[j]),
            f_best,
            c.v_min,
            c.v_max,
            _SCAN_POINTS,
            self._gv,
            np.empty(_REFINE_POINTS),
            np.empty(_REFINE_POINTS),
        )
        return float(v), float(d), bool(h)

    def _interior(self, c: Curves, k: int, fs: float) -> tuple[float, float, bool]:
        """(speed, ΔSOC, cut-off) strictly inside SOC interval ``k`` (weight ``fs``), in
        scalars; the same arithmetic as :meth:`_at_speeds`.

        The best speed is the scan's winner at ``fs`` (its envelope's segment, with the
        winner's two node values and speed as Python floats: :meth:`_scan_lists`), replaced
        by the refinement window's winner when that is as low (:meth:`_refine_speed`); written
        as one function, since a plan asks tens of these queries and each call costs.
        An interval asked fewer than :data:`_ENVELOPE_AFTER` times has no envelope yet: the
        compiled pass answers (:meth:`_interior_first`)."""
        env = c.envelope_lists.get(k)
        if env is None:
            if k not in c.envelopes:
                asks = c.interval_asks.get(k, 0) + 1
                if asks < _ENVELOPE_AFTER:
                    c.interval_asks[k] = asks
                    first = self._interior_first(c, k, fs)
                    if first is not None:
                        return first
            env = self._scan_lists(c, k)  # n breakpoints, then n winners, ΔSOCs, ΔSOCs, speeds
        n = len(env) // 5
        p = bisect.bisect_right(env, fs, 0, n) - 1
        j = int(env[n + p])
        f_best = (1.0 - fs) * env[2 * n + p] + fs * env[3 * n + p]
        v_scan = env[4 * n + p]
        lines = c.refine_lines.get((k, j))
        if lines is not None:  # a window asked before: its lines' lower envelope
            q = bisect.bisect_right(lines.env_t, fs) - 1
            f2 = (1.0 - fs) * lines.f0[q] + fs * lines.f1[q]
            v = lines.v[q] if f2 <= f_best else v_scan
        else:
            v = self._refine_speed(c, k, j, fs, f_best, v_scan)
        gv = self._gv_list
        i = bisect.bisect_right(gv, v) - 1
        if i < 0:
            i = 0
        elif i > len(gv) - 2:
            i = len(gv) - 2
        if not c.node_lists:  # u, m and cut as flat Python lists (no numpy scalar indexing;
            # one list each, not one per SOC node: fewer objects for the garbage collector)
            c.node_lists.extend(
                (c.u.ravel().tolist(), c.m.ravel().tolist(), c.cut.ravel().tolist())
            )
        cu, cm, cc = c.node_lists
        a = 1.0 - fs
        p0 = k * len(gv) + i  # node k, speed node i; node k + 1 is len(gv) further
        p1 = p0 + len(gv)
        u0 = a * cu[p0] + fs * cu[p1]
        u1 = a * cu[p0 + 1] + fs * cu[p1 + 1]
        m0 = a * cm[p0] + fs * cm[p1]
        m1 = a * cm[p0 + 1] + fs * cm[p1 + 1]
        h = gv[i + 1] - gv[i]
        t = (v - gv[i]) / h
        value = hermite_value(u0, m0, u1, m1, h, t) / v
        cut0 = bool(cc[p0] or cc[p1])
        cut1 = bool(cc[p0 + 1] or cc[p1 + 1])
        return v, value, (cut0 and t < 1) or (cut1 and t > 0)

    def _interior_first(self, c: Curves, k: int, fs: float) -> tuple[float, float, bool] | None:
        """:meth:`_interior` by the compiled pass without the scan envelope, or None (numba
        missing, or a scan value not finite: the envelope's path answers)."""
        kern = task_kernels()
        if kern is None:
            return None
        done, v, value, hits = kern.interior(
            c.scan_f, c.scan_bad, c.scan_v, c.u, c.m, c.cut, self._gv, k, fs, c.v_min,
            c.v_max, _REFINE_POINTS,
        )  # fmt: skip
        if not done:
            return None
        return float(v), float(value), bool(hits)

    def _scan_lists(self, c: Curves, kk: int) -> list[float]:
        """SOC interval ``kk``'s scan envelope for scalar queries, in one flat list (one object
        for the garbage collector, not six): its n breakpoints, the winning scan index of each
        segment, that winner's ΔSOC at both nodes and its speed (floats of the arrays' own
        values; the winners as ints), made on first use."""
        flat = c.envelope_lists.get(kk)
        if flat is None:
            env_t, env_j = self._scan_envelope(c, kk)
            flat = env_t.tolist()
            flat += env_j.tolist()
            flat += c.scan_f[kk, env_j].tolist()
            flat += c.scan_f[kk + 1, env_j].tolist()
            flat += c.scan_v[env_j].tolist()
            c.envelope_lists[kk] = flat
        return flat

    def _refine_speed(self, c: Curves, kk: int, j: int, t: float, f_best: float, v: float) -> float:
        """The refinement of scan winner ``j`` (speed ``v``, ΔSOC ``f_best`` at blend weight
        ``t``) when its window has no lines' envelope yet: made on the window's
        :data:`_LINES_AFTER`-th scalar query (within the cache), the blend of its points before
        (the same answer: the lines' envelope is the blend's minimum at every ``t``). [m/s]"""
        key = (kk, j)
        ref = self._refined(c, kk, j)
        if ref.active:
            asks = c.window_asks.get(key, 0) + 1
            if asks >= _LINES_AFTER:
                lines = self._lines(c, kk, j, ref)
                if lines is not None:
                    v2, f2 = lines.best(t)
                    return v2 if f2 <= f_best else v
            if key in c.refines:
                c.window_asks[key] = asks
            kern = kernels()
            if kern is not None:  # the same blend and argmin compiled
                p, f2p = kern.blend_min(ref.f0, ref.f1, t)
                if f2p <= f_best:
                    v = float(ref.v[p])
                return v
            f2a = (1.0 - t) * ref.f0 + t * ref.f1
            p = int(np.argmin(f2a))
            if f2a[p] <= f_best:
                v = float(ref.v[p])
        return v

    def _inner_speeds(self, c: Curves, k: IntArray, fs: FloatArray) -> FloatArray:
        """:meth:`_inner_speed` for many start SOCs at once (``k`` their SOC intervals, ``fs``
        their blend weights, all strictly inside): the scan's envelope look-ups per interval,
        then per refinement window in use a look-up of all its queries in its lines' envelope
        (:class:`RefineLines`). The same arithmetic element by element, so the same speeds.
        [m/s]"""
        j = np.empty(k.shape[0], dtype=np.int64)
        for kk in np.unique(k).tolist():
            sel = np.flatnonzero(k == kk)
            ts, js = self._scan_envelope(c, kk)
            j[sel] = js[np.searchsorted(ts, fs[sel], side="right") - 1]
        f_best = (1.0 - fs) * c.scan_f[k, j] + fs * c.scan_f[k + 1, j]
        v = np.array(c.scan_v[j], dtype=np.float64)
        pair = k * _SCAN_POINTS + j
        order = np.argsort(pair, kind="stable")
        ps = pair[order]
        cuts = [0, *(np.flatnonzero(ps[1:] != ps[:-1]) + 1).tolist(), ps.shape[0]]
        found: list[RefineLines] = []
        found_rows: list[IntArray] = []
        for a, b in itertools.pairwise(cuts):
            kk, jj = divmod(int(ps[a]), _SCAN_POINTS)
            rows = order[a:b]
            lines = c.refine_lines.get((kk, jj))
            if lines is None:
                ref = self._refined(c, kk, jj)
                if not ref.active:
                    continue
                lines = self._lines(c, kk, jj, ref)
                if lines is None:  # beyond the cache: the blend of the window's points
                    t = fs[rows]
                    f2 = (1.0 - t[:, None]) * ref.f0 + t[:, None] * ref.f1
                    pos = np.argmin(f2, axis=1)
                    f2p = f2[np.arange(rows.shape[0]), pos]
                    take = f2p <= f_best[rows]
                    v[rows[take]] = ref.v[pos[take]]
                    continue
            found.append(lines)
            found_rows.append(rows)
        if found:
            # every window's breakpoints in one sorted array of keys (window number, t): one
            # search for all queries (complex numbers order by real, then imaginary part)
            env = [x.env_t_np for x in found]
            keys = np.empty(sum(e.shape[0] for e in env), dtype=np.complex128)
            keys.real = np.repeat(np.arange(len(env)), [e.shape[0] for e in env])
            keys.imag = np.concatenate(env)
            rows = np.concatenate(found_rows)
            t = fs[rows]
            q = np.empty(rows.shape[0], dtype=np.complex128)
            q.real = np.repeat(np.arange(len(env)), [r.shape[0] for r in found_rows])
            q.imag = t
            seg = np.searchsorted(keys, q, side="right") - 1
            f0 = np.concatenate([x.f0_np for x in found])
            f1 = np.concatenate([x.f1_np for x in found])
            f2p = (1.0 - t) * f0[seg] + t * f1[seg]
            take = f2p <= f_best[rows]
            v[rows[take]] = np.concatenate([x.v_np for x in found])[seg[take]]
        return v

    def _at_speeds(
        self, c: Curves, k: IntArray, fs: FloatArray, v_star: FloatArray
    ) -> tuple[FloatArray, FloatArray, BoolArray]:
        """(speed, ΔSOC, cut-off flag) of the interpolant at the chosen speeds: the stencil's
        two speed nodes of each query blended over SOC (element by element the arithmetic of
        blending the whole rows and evaluating :meth:`_hermite`, without the (M, V) rows)."""
        lo_w, hi_w = 1.0 - fs, fs
        lo_used, hi_used = fs < 1.0, fs > 0.0
        i, t = bracket(self._gv, v_star)
        i1, k1 = i + 1, k + 1
        u0 = lo_w * c.u[k, i] + hi_w * c.u[k1, i]
        u1 = lo_w * c.u[k, i1] + hi_w * c.u[k1, i1]
        m0 = lo_w * c.m[k, i] + hi_w * c.m[k1, i]
        m1 = lo_w * c.m[k, i1] + hi_w * c.m[k1, i1]
        h = self._gv[i1] - self._gv[i]
        out = hermite_value(u0, m0, u1, m1, h, t)
        delta = np.asarray(out / v_star, dtype=np.float64)
        cut0 = (lo_used & c.cut[k, i]) | (hi_used & c.cut[k1, i])
        cut1 = (lo_used & c.cut[k, i1]) | (hi_used & c.cut[k1, i1])
        hits = (cut0 & (t < 1)) | (cut1 & (t > 0))
        return v_star, delta, hits

    def _best_direct(self, c: Curves, s: FloatArray) -> tuple[FloatArray, FloatArray, BoolArray]:
        """:meth:`_best` evaluating the 201 refinement points of every query."""
        k, fs = bracket(self._gs, s)
        lo_w, hi_w = (1.0 - fs)[:, None], fs[:, None]
        lo_used, hi_used = (fs < 1.0)[:, None], (fs > 0.0)[:, None]
        # the stencil of each query: node values, slopes and cut flags blended over SOC
        u = lo_w * c.u[k] + hi_w * c.u[k + 1]
        m = lo_w * c.m[k] + hi_w * c.m[k + 1]
        cut = (lo_used & c.cut[k]) | (hi_used & c.cut[k + 1])
        # the scan's argmin, from each SOC interval's lower envelope (no (M, 801) arrays)
        j = np.empty(s.shape[0], dtype=np.int64)
        at_lo, at_hi = fs <= 0.0, fs >= 1.0
        j[at_lo] = c.node_best[k[at_lo]]
        j[at_hi] = c.node_best[k[at_hi] + 1]
        inner = np.flatnonzero(~at_lo & ~at_hi)
        for kk in np.unique(k[inner]):
            sel = inner[k[inner] == kk]
            env = self._scan_envelope(c, int(kk))
            pos = np.searchsorted(env[0], fs[sel], side="right") - 1
            j[sel] = env[1][pos]
        rows = np.arange(s.shape[0])
        f_best = (1.0 - fs) * c.scan_f[k, j] + fs * c.scan_f[k + 1, j]
        v_best = c.scan_v[j]
        step = (c.v_max - c.v_min) / (_SCAN_POINTS - 1)
        lo = np.maximum(c.v_min, v_best - step)
        hi = np.minimum(c.v_max, v_best + step)
        # np.linspace(lo, hi, n) computes lo + i·(hi − lo)/(n − 1); keep its rounding
        v2 = (
            lo[:, None]
            + np.arange(_REFINE_POINTS)[None, :] * ((hi - lo) / (_REFINE_POINTS - 1))[:, None]
        )
        v2[:, -1] = hi
        i2, t2 = bracket(self._gv, v2)
        ia = i2[:, 0]
        if int((i2 - ia[:, None]).max()) <= 1:
            # The window spans at most two speed intervals (it is 2 scan steps wide): pick each
            # point's Hermite coefficients from the two candidates instead of gathering.
            f2, cut_i, cut_i1 = self._hermite_window(u, m, cut, v2, i2, ia)
        else:
            f2 = self._hermite(u, m, v2, i2)
            cut_i = np.take_along_axis(cut, i2, axis=1)
            cut_i1 = np.take_along_axis(cut, i2 + 1, axis=1)
        bad2 = (cut_i & (t2 < 1)) | (cut_i1 & (t2 > 0))
        f2 = np.where(bad2 & ~bad2.all(axis=1, keepdims=True), np.inf, f2)
        j2 = np.argmin(f2, axis=1)
        take = (hi > lo) & (f2[rows, j2] <= f_best)
        v_star = np.where(take, v2[rows, j2], v_best)
        i_star, t_star = bracket(self._gv, v_star)
        delta = self._hermite(u, m, v_star[:, None], i_star[:, None])[:, 0]
        hits = (cut[rows, i_star] & (t_star < 1)) | (cut[rows, i_star + 1] & (t_star > 0))
        return v_star, delta, hits
