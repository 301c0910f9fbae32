"""The ΔSOC table's interpolant prepared per task for :class:`TableCostModel` (issue 4).

:class:`TableCurves` holds the table's axes and node arrays and prepares each task's curves
(:class:`planner.schedule.table_envelope.Curves`: the interpolant blended over payload and
distance, its dense speed scan, the cut-off flags), kept in a bounded cache; the per-interval
scan envelopes and refinement windows the best-speed queries use are made here on demand. The
queries are in :mod:`planner.schedule.table_best`, the :class:`planner.schedule.CostModel`
protocol in :mod:`planner.schedule.table_cost`. Pure computation.
"""

from __future__ import annotations

import bisect
import math
from collections import OrderedDict
from typing import Any

import numpy as np

from planner.errors import InfeasibleError, OutOfTableError, ParameterError
from planner.schedule.table_envelope import (
    Curves,
    Refine,
    RefineLines,
    allowed,
    bracket,
    lower_envelope,
)
from planner.schedule.table_kernels import kernels, task_kernels
from planner.table import SocTable
from planner.table.interp import hermite_value
from planner.types import BoolArray, FloatArray, IntArray

__all__ = ["TableCurves"]

_SCAN_POINTS = 801  # the table's dense speed scan
_REFINE_POINTS = 201  # and its refinement around the minimum
_CACHE_SIZE = 128  # prepared tasks per table (≈ 80–150 kB each)
_REFINE_CACHE = 8192  # refinement windows kept per table (≈ 5 kB each)
_LINES_CACHE = 4096  # their lines' envelopes for scalar queries (≤ 6.5 kB each)


def _bracket1(axis: list[float], x: float) -> tuple[int, float]:
    """:func:`bracket` of one value on an axis given as floats (the same interval and
    fraction: ``bisect_right`` is ``searchsorted(side="right")``, the same IEEE arithmetic)."""
    i = min(max(bisect.bisect_right(axis, x) - 1, 0), len(axis) - 2)
    return i, (x - axis[i]) / (axis[i + 1] - axis[i])


def _table_nodes(table: SocTable) -> tuple[FloatArray, FloatArray]:
    """(u, du/dv) of the battery-aware interpolant at every table node, shape (W, D, V, S)."""
    u, m = table.interpolant_nodes(classic=False)
    return np.asarray(u, dtype=np.float64), np.asarray(m, dtype=np.float64)


class TableCurves:
    """The table's nodes and each task's prepared :class:`Curves` (the state of
    :class:`planner.schedule.table_cost.TableCostModel`; its internals, read by
    :mod:`planner.schedule.task_ends`)."""

    def __init__(self, table: SocTable) -> None:
        if not isinstance(table, SocTable):
            raise ParameterError(f"table must be a SocTable, got {type(table).__name__}")
        self.table = table
        axes = table.axes
        self._gw = np.asarray(axes.payload_kg, dtype=np.float64)
        self._gd = np.asarray(axes.distance_m, dtype=np.float64)
        self._gv = np.asarray(axes.speed_mps, dtype=np.float64)
        self._gs = np.asarray(axes.soc, dtype=np.float64)
        self._gs_list = [float(x) for x in self._gs]
        self._gw_list = [float(x) for x in self._gw]
        self._gd_list = [float(x) for x in self._gd]
        self._gv_list = [float(x) for x in self._gv]
        # The interpolant's node values u = v·ΔSOC and speed slopes du/dv per table cell (the
        # slopes treat cut-off cells specially, so they are taken from the table, not redone).
        self._u_all, self._m_all = _table_nodes(table)
        self._cut_all = np.asarray(table.hit_cutoff, dtype=bool)
        # the classic interpolant's nodes at the top of the SOC axis (W, D, V): its columns
        # at the top SOC are their payload/distance blend (_classic_columns)
        uc, mc = table.interpolant_nodes(classic=True)
        top = np.stack([np.asarray(uc, dtype=np.float64), np.asarray(mc, dtype=np.float64)])
        self._classic_top = np.ascontiguousarray(np.moveaxis(top[..., -1], 0, 2))  # (W, D, 2, V)
        self._cut_kv: tuple[BoolArray, BoolArray] | None = None  # (_cut_all, it as (W, D, K, V))
        # per table cell (payload, distance interval): its four corners' cut-off flags OR-ed,
        # (K, V), for the tasks strictly inside it (made from _cut_kv's _cut_all; shared by
        # their curves, which never write it: writeable, as the compiled kernels are typed)
        self._cut_cells: dict[tuple[int, int], BoolArray] = {}
        self._scan_v: dict[float, FloatArray] = {}  # payload → its scan speeds (read-only)
        self._cache: OrderedDict[tuple[float, float], Curves] = OrderedDict()
        # payload → the table's max speed, or the error it raised (a pure function of the
        # payload that solves the power model; asked by every check_task)
        self._vmax: dict[float, float | Exception] = {}
        self._refine_count = 0  # refinement windows held by the cached curves
        self._lines_count = 0  # and their envelopes for scalar queries

    # ---- internals -----------------------------------------------------------------------

    def _max_speed(self, payload_kg: float) -> float:
        """``table.max_speed_mps(payload_kg)``, remembered per payload (it raises the same)."""
        w = float(payload_kg)
        hit = self._vmax.get(w)
        if hit is None:
            try:
                hit = float(self.table.max_speed_mps(w))
            except (InfeasibleError, OutOfTableError) as exc:
                hit = exc
            if len(self._vmax) < 4096:
                self._vmax[w] = hit
        if isinstance(hit, Exception):
            raise type(hit)(*hit.args)  # a fresh one: a re-raised instance keeps its tracebacks
        return hit

    def _check_soc(self, soc: float) -> None:
        if not (math.isfinite(soc) and self._gs_list[0] <= soc <= self._gs_list[-1]):
            raise OutOfTableError(
                f"soc = {soc:g} is outside the table's soc axis [{self._gs[0]:g}, {self._gs[-1]:g}]"
            )

    def _curves(self, payload_kg: float, distance_m: float) -> Curves:
        key = (float(payload_kg), float(distance_m))
        hit = self._cache.get(key)
        if hit is not None:
            self._cache.move_to_end(key)
            return hit
        curves = self._prepare(*key)
        self._cache[key] = curves
        if len(self._cache) > _CACHE_SIZE:
            _, old = self._cache.popitem(last=False)
            self._refine_count -= len(old.refines)
            self._lines_count -= sum(1 for x in old.refine_lines.values() if x is not None)
        return curves

    def _prepare(self, w: float, d: float) -> Curves:
        table = self.table
        v_max = self._max_speed(w)  # OutOfTableError / InfeasibleError as the table
        if not self._gd[0] <= d <= self._gd[-1]:
            raise OutOfTableError(
                f"distance_m = {d:g} is outside the table's distance_m axis "
                f"[{self._gd[0]:g}, {self._gd[-1]:g}]"
            )
        v_min = float(self._gv[0])
        iw, fw = _bracket1(self._gw_list, w)  # bracket's arithmetic on floats
        i_d, fd = _bracket1(self._gd_list, d)
        scan_v = self._scan_v.get(w)  # a function of the payload (its maximum speed)
        if scan_v is None:
            scan_v = np.linspace(v_min, v_max, _SCAN_POINTS)
            scan_v.flags.writeable = False
            if len(self._scan_v) >= 4096:
                self._scan_v.clear()
            self._scan_v[w] = scan_v
        task_kern = task_kernels()
        if task_kern is not None:  # the whole preparation below in one compiled call
            return self._prepare_compiled(task_kern, iw, fw, i_d, fd, scan_v, v_min, v_max)
        # numba missing or disabled: the numpy path (the compiled call's numbers)
        ww = np.array([1.0 - fw, fw])
        wd = np.array([1.0 - fd, fd])
        weights = ww[:, None] * wd[None, :]  # (2, 2)
        block = self._u_all[iw : iw + 2, i_d : i_d + 2]  # (2, 2, V, K)
        # C order: the compiled kernels read the rows (the values are the einsum's)
        u = np.ascontiguousarray(np.einsum("abvk,ab->kv", block, weights))
        m = np.ascontiguousarray(
            np.einsum("abvk,ab->kv", self._m_all[iw : iw + 2, i_d : i_d + 2], weights)
        )
        cut = self._cut_of(iw, i_d, weights > 0)  # (K, V)
        scan_i, t = bracket(self._gv, scan_v)
        scan_f = self._hermite(u, m, scan_v[None, :], scan_i[None, :])
        scan_bad = (cut[:, scan_i] & (t < 1)[None, :]) | (cut[:, scan_i + 1] & (t > 0)[None, :])
        classic = table.best_speed(w, d, float(self._gs[-1]), classic=True, max_speed_mps=v_max)
        classic_v, classic_d = float(classic.speed_mps), float(classic.delta_soc)
        n_nodes = scan_f.shape[0]
        node_best = np.array(
            [
                int(np.argmin(np.where(allowed(scan_bad[k]), scan_f[k], np.inf)))
                for k in range(n_nodes)
            ],
            dtype=np.int64,
        )
        floor = float(np.min(scan_f)) - 1e-6  # the refinement gains far less than 1e-6
        return Curves(
            u,
            m,
            cut,
            scan_v,
            scan_f,
            scan_bad,
            scan_i,
            v_min,
            v_max,
            classic_v,
            classic_d,
            node_best,
            {},
            floor,
            {},
            {},
            {},
        )

    def _prepare_compiled(
        self,
        kern: Any,
        iw: int,
        fw: float,
        i_d: int,
        fd: float,
        scan_v: FloatArray,
        v_min: float,
        v_max: float,
    ) -> Curves:
        """:meth:`_prepare` by :func:`planner.schedule.table_kernels.task_kernels`' ``prepare``
        (the same numbers: ``tests/planner/test_table_kernels.py``)."""
        a, b = 1.0 - fw, 1.0 - fd
        used = np.array([[a * b > 0, a * fd > 0], [fw * b > 0, fw * fd > 0]])  # weights > 0
        cut = self._cut_of(iw, i_d, used)
        u, m, f_all, bad_all, best_all, scan_i, classic_v, classic_d, low = kern.prepare(
            self._u_all, self._m_all, self._classic_top, cut, iw, i_d, fw, fd, self._gv,
            scan_v, _REFINE_POINTS,
        )  # fmt: skip
        n_nodes = u.shape[0]
        return Curves(
            u, m, cut, scan_v, f_all[:n_nodes], bad_all[:n_nodes], scan_i, v_min, v_max,
            float(classic_v), float(classic_d), best_all[:n_nodes], {}, float(low) - 1e-6,
            {}, {}, {},
        )  # fmt: skip

    def _cut_of(self, iw: int, i_d: int, used: BoolArray) -> BoolArray:
        """(K, V) C-ordered: a payload/distance corner in use (``used`` (2, 2)) hit cut-off."""
        if used.all():  # a task strictly inside its cell: the four corners' OR, once per cell
            kv = self._cut_kv
            if kv is None or kv[0] is not self._cut_all:  # the flags transposed, once
                kv = self._cut_kv = (
                    self._cut_all,
                    np.ascontiguousarray(np.swapaxes(self._cut_all, 2, 3)),
                )
                self._cut_cells = {}
            out: BoolArray | None = self._cut_cells.get((iw, i_d))
            if out is None:
                b = kv[1][iw : iw + 2, i_d : i_d + 2]  # (2, 2, K, V)
                out = ((b[0, 0] | b[0, 1]) | b[1, 0]) | b[1, 1]
                self._cut_cells[(iw, i_d)] = out
            return out
        block = self._cut_all[iw : iw + 2, i_d : i_d + 2]  # (2, 2, V, K)
        return np.ascontiguousarray(np.any(block & used[:, :, None, None], axis=(0, 1)).T)

    def _classic_columns(
        self, iw: int, fw: float, i_d: int, fd: float
    ) -> tuple[FloatArray, FloatArray]:
        """The classic interpolant's columns ``(u, du/dv)`` at the top of the SOC axis
        (:meth:`SocTable.speed_columns` with ``classic=True``, the same numbers): the payload
        and distance corners' columns blended in the einsum's order (the SOC corner below the
        top has weight 0; ``tests/planner/test_table_kernels.py`` compares them with ``==``).
        The written-out order that :func:`planner.schedule._task_kernels.prepare` repeats; the
        numpy path takes the table's own classic answer instead."""
        a, b = 1.0 - fw, 1.0 - fd
        w00, w01, w10, w11 = a * b, a * fd, fw * b, fw * fd
        x = self._classic_top[iw : iw + 2, i_d : i_d + 2]  # (2, 2, 2, V): corners, (u, m)
        out = ((w00 * x[0, 0] + w01 * x[0, 1]) + w10 * x[1, 0]) + w11 * x[1, 1]
        return out[0], out[1]

    def _hermite(self, u: FloatArray, m: FloatArray, v: FloatArray, i: IntArray) -> FloatArray:
        """ΔSOC = u(v)/v; ``u``, ``m`` (R, V) node values and slopes, ``v``, ``i`` (R, P) speeds
        and their intervals per row (a row of ``u`` with a single row of ``v`` broadcasts)."""
        gv = self._gv
        h = gv[i + 1] - gv[i]
        t = (v - gv[i]) / h
        if v.shape[0] == u.shape[0]:
            ui, ui1 = np.take_along_axis(u, i, axis=1), np.take_along_axis(u, i + 1, axis=1)
            mi, mi1 = np.take_along_axis(m, i, axis=1), np.take_along_axis(m, i + 1, axis=1)
        else:  # one row of speeds for every row of u
            ui, ui1, mi, mi1 = u[:, i[0]], u[:, i[0] + 1], m[:, i[0]], m[:, i[0] + 1]
        out = hermite_value(ui, mi, ui1, mi1, h, t)
        return np.asarray(out / v, dtype=np.float64)

    def _hermite_window(
        self,
        u: FloatArray,
        m: FloatArray,
        cut: BoolArray,
        v: FloatArray,
        i: IntArray,
        ia: IntArray,
    ) -> tuple[FloatArray, BoolArray, BoolArray]:
        """:meth:`_hermite` (and the cut flags at both interval ends) when every row's speeds
        lie in interval ``ia`` or ``ia + 1``."""
        gv = self._gv
        rows = np.arange(u.shape[0])
        last = u.shape[1] - 1
        a0, a1, a2 = ia, ia + 1, np.minimum(ia + 2, last)
        nxt = i != ia[:, None]

        def pick(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            x0, x1, x2 = x[rows, a0][:, None], x[rows, a1][:, None], x[rows, a2][:, None]
            return np.where(nxt, x1, x0), np.where(nxt, x2, x1)

        ui, ui1 = pick(u)
        mi, mi1 = pick(m)
        ci, ci1 = pick(cut)
        h = gv[i + 1] - gv[i]
        t = (v - gv[i]) / h
        out = hermite_value(ui, mi, ui1, mi1, h, t)
        return np.asarray(out / v, dtype=np.float64), ci, ci1

    def _lines(self, c: Curves, kk: int, j: int, ref: Refine) -> RefineLines | None:
        """The envelope of an active refinement window, made now (within :data:`_LINES_CACHE`)."""
        if self._lines_count >= _LINES_CACHE:
            return None
        lines = c.refine_lines[(kk, j)] = RefineLines.of(ref)
        self._lines_count += 1
        return lines

    def _scan_envelope(self, c: Curves, kk: int) -> tuple[FloatArray, IntArray]:
        env = c.envelopes.get(kk)
        if env is None:
            kern = kernels()
            if kern is not None:  # the same lines and walk compiled
                n = c.scan_f.shape[1]
                ts, js = np.empty(n + 1), np.empty(n + 1, dtype=np.int64)
                got = kern.scan_envelope(
                    c.scan_f[kk], c.scan_f[kk + 1], c.scan_bad[kk], c.scan_bad[kk + 1], ts, js
                )
                if got >= 0:
                    env = c.envelopes[kk] = (ts[:got], js[:got])
                    return env
            ok = allowed(c.scan_bad[kk] | c.scan_bad[kk + 1])
            env = lower_envelope(c.scan_f[kk], c.scan_f[kk + 1] - c.scan_f[kk], ok)
            c.envelopes[kk] = env
        return env

    def _refined(self, c: Curves, kk: int, j: int) -> Refine:
        """The refinement window around scan speed ``j`` in SOC interval ``kk`` (cached)."""
        key = (kk, j)
        hit = c.refines.get(key)
        if hit is not None:
            return hit
        step = (c.v_max - c.v_min) / (_SCAN_POINTS - 1)
        v_best = float(c.scan_v[j])
        lo, hi = max(c.v_min, v_best - step), min(c.v_max, v_best + step)
        if not hi > lo:
            empty = np.zeros(0)
            ref = Refine(empty, empty, empty, False)
        else:
            # the same points as _best_direct: lo + i·(hi − lo)/(n − 1), the last one hi
            kern = kernels()
            if kern is not None:  # the same arithmetic compiled
                v2, f = np.empty(_REFINE_POINTS), np.empty((2, _REFINE_POINTS))
                kern.refine(
                    c.u[kk],
                    c.u[kk + 1],
                    c.m[kk],
                    c.m[kk + 1],
                    c.cut[kk],
                    c.cut[kk + 1],
                    self._gv,
                    lo,
                    hi,
                    v2,
                    f,
                )
                return self._keep(c, key, Refine(v2, f[0], f[1], True))
            v2 = np.asarray(
                lo + np.arange(_REFINE_POINTS) * ((hi - lo) / (_REFINE_POINTS - 1)), np.float64
            )
            v2[-1] = hi
            i2, t2 = bracket(self._gv, v2)
            rows = c.u[kk : kk + 2]
            f = self._hermite(rows, c.m[kk : kk + 2], v2[None, :], i2[None, :])  # (2, P)
            cut = c.cut[kk] | c.cut[kk + 1]  # strictly inside: both nodes in use
            bad2 = (cut[i2] & (t2 < 1)) | (cut[i2 + 1] & (t2 > 0))
            if not bad2.all():
                f[:, bad2] = np.inf
            ref = Refine(v2, f[0], f[1], True)
        return self._keep(c, key, ref)

    def _keep(self, c: Curves, key: tuple[int, int], ref: Refine) -> Refine:
        """``ref`` kept as the window ``key`` of ``c`` (within :data:`_REFINE_CACHE`)."""
        if self._refine_count < _REFINE_CACHE:
            c.refines[key] = ref
            self._refine_count += 1
        return ref
