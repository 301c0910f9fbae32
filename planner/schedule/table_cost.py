"""The ΔSOC table (:class:`planner.table.SocTable`) as the scheduler's :class:`CostModel`.

Scalar and vectorised best-speed queries evaluate the table's documented interpolant (see
:mod:`planner.table`): ``u = v·ΔSOC`` blended multilinearly over the payload, distance and SOC
corners, a cubic Hermite spline in speed with central-difference slopes (3-point one-sided at
the ends), the dense speed scan over ``[v_min, v_max(payload)]`` with its local refinement, and a
cut-off flag taken from every stencil cell in use. The blend is linear, so each task's curves
are prepared once per SOC node and a query at any SOC is a weighted sum of two rows; this makes
the subset DP of the ``optimal`` policy and a plan of a few tasks cheap.
``tests/planner/test_schedule_table.py`` checks these answers against
:meth:`SocTable.best_speed` at random points, so the two cannot drift apart unnoticed.

The classic ΔSOC does not depend on SOC (it is stored constant along the SOC axis); it is asked
from the table once per task, at the top of the SOC axis. (The table's cut-off-aware speed
slopes make its classic interpolant vary with SOC by up to ~1e-3 between nodes; the scheduler
uses the SOC-independent value.)
"""

from __future__ import annotations

import bisect
import itertools
import math
from collections import OrderedDict

import numpy as np

from planner.errors import InfeasibleError, OutOfTableError, ParameterError
from planner.schedule.cost import TaskCost
from planner.schedule.recovery import (
    TaskSplit,
    relaxation_time_s,
    unavailable_fraction,
    unavailable_fractions,
)
from planner.schedule.table_envelope import (
    Curves,
    Refine,
    RefineLines,
    allowed,
    bracket,
    lower_envelope,
)
from planner.schedule.tasks import Task
from planner.table import SocTable
from planner.types import BoolArray, FloatArray, IntArray

__all__ = ["TableCostModel"]

_SCAN_POINTS = 801  # the table's dense speed scan
_REFINE_POINTS = 201  # and its refinement around the minimum
_CACHE_SIZE = 128  # prepared tasks per table (≈ 80–150 kB each)
_REFINE_CACHE = 8192  # refinement windows kept per table (≈ 5 kB each)
_LINES_CACHE = 4096  # their lines' envelopes for scalar queries (≤ 6.5 kB each)
#: Task splits kept per table (≈ 0.2 kB each): a fleet search of 5 vehicles × 30 tasks asks
#: about 4000 distinct (task, speed) pairs, each a delivery-profile computation of ~1 ms.
_SPLIT_CACHE = 16384
_SPLIT_BLOCK = 16  # window speeds whose splits are computed together
_WINDOW_SPLIT_CACHE = 4096  # blocks of splits kept per table (≈ 3 kB each)


def _table_nodes(table: SocTable) -> tuple[FloatArray, FloatArray]:
    """(u, du/dv) of the battery-aware interpolant at every table node, shape (W, D, V, S)."""
    u, m = table.interpolant_nodes(classic=False)
    return np.asarray(u, dtype=np.float64), np.asarray(m, dtype=np.float64)


class TableCostModel:
    """A :class:`planner.schedule.CostModel` backed by a :class:`planner.table.SocTable`.

    Parameters
    ----------
    table : SocTable
        The built ΔSOC table.
    """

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
        self._gv_list = [float(x) for x in self._gv]
        # The interpolant's node values u = v·ΔSOC and speed slopes du/dv per table cell (the
        # slopes treat cut-off cells specially, so they are taken from the table, not redone).
        self._u_all, self._m_all = _table_nodes(table)
        self._cut_all = np.asarray(table.hit_cutoff, dtype=bool)
        self._cache: OrderedDict[tuple[float, float], Curves] = OrderedDict()
        self._splits: OrderedDict[tuple[float, float, float], TaskSplit] = OrderedDict()
        self._relax_s: float | None = None
        self._window_splits: OrderedDict[tuple[float, float, int, int], list[TaskSplit | None]] = (
            OrderedDict()
        )
        self._speeds_of_window: dict[tuple[float, float, int], FloatArray] = {}
        # payload → the table's max speed, or the error it raised (a pure function of the
        # payload that solves the power model; asked by every check_task)
        self._vmax: dict[float, float | Exception] = {}
        self._refine_count = 0  # refinement windows held by the cached curves
        self._lines_count = 0  # and their envelopes for scalar queries

    # ---- protocol ------------------------------------------------------------------------

    @property
    def content_hash(self) -> str:
        return str(self.table.content_hash)

    @property
    def soc_range(self) -> tuple[float, float]:
        return (self._gs_list[0], self._gs_list[-1])

    def check_task(self, task: Task) -> None:
        axes = self.table.axes
        if not axes.payload_kg[0] <= task.payload_kg <= axes.payload_kg[-1]:
            raise OutOfTableError(
                f"task {task.id!r}: payload_kg {task.payload_kg:g} kg is outside the table's "
                f"payload range [{axes.payload_kg[0]:g}, {axes.payload_kg[-1]:g}] kg"
            )
        if not axes.distance_m[0] <= task.distance_m <= axes.distance_m[-1]:
            raise OutOfTableError(
                f"task {task.id!r}: distance_m {task.distance_m:g} m is outside the table's "
                f"distance range [{axes.distance_m[0]:g}, {axes.distance_m[-1]:g}] m"
            )
        try:
            self._max_speed(task.payload_kg)
        except InfeasibleError as exc:
            raise InfeasibleError(
                f"task {task.id!r}: payload_kg {task.payload_kg:g} kg cannot be lifted by "
                f"airframe {self.table.model.airframe.name!r} ({exc})"
            ) from None
        dwell = self.table.model.mission.dwell_s
        if task.dwell_s != 0.0 and task.dwell_s != dwell:
            raise ParameterError(
                f"task {task.id!r}: dwell_s {task.dwell_s:g} s differs from the dwell of the "
                f"table's mission ({dwell:g} s); build a table for that mission"
            )
        height = self.table.model.mission.cruise_height_m
        if task.cruise_alt_m is not None and not math.isclose(
            task.cruise_alt_m, height, abs_tol=1e-9
        ):
            # never plan a task at the table's height when it flies at another: the caller
            # plans it by exact simulation (planner.schedule.mission_cost.cost_model_for)
            raise ParameterError(
                f"task {task.id!r}: cruise_alt_m {task.cruise_alt_m:g} m differs from the "
                f"table's cruise height ({height:g} m); plan with "
                "planner.schedule.mission_cost.cost_model_for"
            )

    def best_speed(
        self, payload_kg: float, distance_m: float, soc: float, *, classic: bool = False
    ) -> TaskCost:
        curves = self._curves(payload_kg, distance_m)
        if classic:
            d = curves.classic_delta_soc
            return TaskCost(curves.classic_speed_mps, d, soc - d, d >= soc)
        self._check_soc(soc)
        speed, delta, hits = self._one(curves, float(soc))
        return TaskCost(speed, delta, soc - delta, hits)

    def at_speed(
        self, payload_kg: float, distance_m: float, speed_mps: float, soc: float
    ) -> TaskCost:
        """Battery-aware ΔSOC of a task flown at ``speed_mps`` (the table's ``at_speed``; the
        payload's maximum speed, which it would solve the power model for again, is the one
        remembered per payload)."""
        vmax = self._max_speed(payload_kg)
        c = self.table.at_speed(payload_kg, distance_m, speed_mps, soc, max_speed_mps=vmax)
        return TaskCost(
            float(c.speed_mps), float(c.delta_soc), float(c.soc_end), bool(c.hits_cutoff)
        )

    def unavailable_split(
        self, payload_kg: float, distance_m: float, speed_mps: float
    ) -> TaskSplit:
        """How much of the task's table ΔSOC is unavailable charge at its end, and how fast it
        recovers (:func:`planner.schedule.recovery.unavailable_fraction`; used by the chain to
        carry that charge instead of writing it off)."""
        key = (float(payload_kg), float(distance_m), float(speed_mps))
        hit = self._splits.get(key)
        if hit is None:
            if self._relax_s is None:
                self._relax_s = relaxation_time_s(self.table.model)  # the pack's, once
            hit = self._window_split(*key)
            if hit is None:
                hit = unavailable_fraction(self.table.model, *key, relax_s=self._relax_s)
            self._splits[key] = hit
            if len(self._splits) > _SPLIT_CACHE:
                self._splits.popitem(last=False)
        return hit

    def _window_split(self, w: float, d: float, v: float) -> TaskSplit | None:
        """The split at ``v`` when ``v`` is a speed of a refinement window of the prepared task
        (every best speed is a scan speed or a refinement point): the splits of the block of
        :data:`_SPLIT_BLOCK` neighbouring window speeds are computed at once
        (:func:`unavailable_fractions`, for about the cost of two single ones) and kept, since
        a search asks many nearby speeds of the same window (5 vehicles × 30 tasks: ~10 speeds
        in ~3 blocks per window). None when ``v`` is no window speed."""
        c = self._cache.get((w, d))
        if c is None or not c.v_max > c.v_min:
            return None
        step = (c.v_max - c.v_min) / (_SCAN_POINTS - 1)
        j0 = round((v - c.v_min) / step)
        for j in (j0, j0 - 1, j0 + 1):
            if not 0 <= j < _SCAN_POINTS:
                continue
            speeds = self._speeds_of_window.get((w, d, j))
            if speeds is None:
                speeds = self._speeds_of_window[(w, d, j)] = self._window_speeds(c, j)
                if len(self._speeds_of_window) > _WINDOW_SPLIT_CACHE:
                    self._speeds_of_window.pop(next(iter(self._speeds_of_window)))
            pos = int(np.searchsorted(speeds, v))
            if pos < speeds.shape[0] and speeds[pos] == v:
                first = pos - pos % _SPLIT_BLOCK
                key = (w, d, j, first)
                got = self._window_splits.get(key)
                if got is None:
                    assert self._relax_s is not None
                    got = unavailable_fractions(
                        self.table.model,
                        w,
                        d,
                        speeds[first : first + _SPLIT_BLOCK],
                        relax_s=self._relax_s,
                    )
                    self._window_splits[key] = got
                    if len(self._window_splits) > _WINDOW_SPLIT_CACHE:
                        self._window_splits.popitem(last=False)
                return got[pos - first]
        return None

    def _window_speeds(self, c: Curves, j: int) -> FloatArray:
        """Scan speed ``j`` and its refinement points (as :meth:`_refined` makes them), sorted."""
        step = (c.v_max - c.v_min) / (_SCAN_POINTS - 1)
        v_best = float(c.scan_v[j])
        lo, hi = max(c.v_min, v_best - step), min(c.v_max, v_best + step)
        if not hi > lo:
            return np.array([v_best])
        v2 = np.asarray(
            lo + np.arange(_REFINE_POINTS) * ((hi - lo) / (_REFINE_POINTS - 1)), np.float64
        )
        v2[-1] = hi
        return np.unique(np.append(v2, v_best))

    def delta_lower_bound(self, payload_kg: float, distance_m: float) -> float:
        """A lower bound of the task's best battery-aware ΔSOC from any SOC (quick rejects). [1]"""
        return self._curves(payload_kg, distance_m).delta_floor

    def speed_cap_mps(
        self, payload_kg: float, distance_m: float, reserve_soc: float, guard_soc: float
    ) -> float:
        """An upper bound of every best speed :meth:`best_speed` returns for the task from a
        start SOC at which it can be GO with ``reserve_soc`` (the fleet search's lower bound of
        a task's flight time, :mod:`planner.fleet.bounds`). [m/s]

        Every best speed is the scan's winner or a point of the refinement window around it
        (at most one scan step above it, never above the payload's maximum speed); from a SOC
        inside interval k the winner is a line of that interval's lower envelope, at a node
        that node's own winner. A SOC interval (or node) counts when a start SOC in it can end
        at or above the reserve without cut-off: its top SOC minus the lowest ΔSOC of the
        speeds that do not reach cut-off there (scan speeds and speed nodes, less the 1e-6 the
        refinement may gain) is at least ``reserve_soc − guard_soc``. The bound is the largest
        winner of the intervals that count, plus one scan step (the maximum speed when none
        counts). ``tests/planner/test_fleet.py`` checks it against :meth:`best_speed`.
        """
        c = self._curves(payload_kg, distance_m)
        gs, gv = self._gs_list, self._gv
        need = float(reserve_soc) - float(guard_soc)
        f_node = c.u / gv[None, :]  # (K, V) ΔSOC at the speed nodes

        def floor(rows: slice, bad: BoolArray, cut: BoolArray) -> float:
            f = np.where(bad[None, :], np.inf, c.scan_f[rows]).min()
            g = np.where(cut[None, :], np.inf, f_node[rows]).min()
            return float(min(f, g)) - 1e-6

        winners: list[int] = []
        for k in range(len(gs)):
            if gs[k] - floor(slice(k, k + 1), c.scan_bad[k], c.cut[k]) >= need:
                winners.append(int(c.node_best[k]))
        for kk in range(len(gs) - 1):
            bad = c.scan_bad[kk] | c.scan_bad[kk + 1]
            cut = c.cut[kk] | c.cut[kk + 1]
            if gs[kk + 1] - floor(slice(kk, kk + 2), bad, cut) >= need:
                winners.extend(int(j) for j in self._scan_envelope(c, kk)[1])
        if not winners:
            return c.v_max
        step = (c.v_max - c.v_min) / (_SCAN_POINTS - 1)
        return min(c.v_max, max(float(c.scan_v[j]) for j in winners) + step)

    def best_end_soc(
        self, payload_kg: float, distance_m: float, soc: FloatArray
    ) -> tuple[FloatArray, BoolArray]:
        s = np.asarray(soc, dtype=np.float64)
        curves = self._curves(payload_kg, distance_m)
        inside = (s >= self._gs[0]) & (s <= self._gs[-1])
        end = np.full(s.shape, np.nan)
        hits = np.ones(s.shape, dtype=bool)
        if inside.any():
            _, delta, h = self._best(curves, s[inside])
            end[inside] = s[inside] - delta
            hits[inside] = h
        return end, hits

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
        (iw,), (fw,) = bracket(self._gw, np.array([w]))
        (i_d,), (fd,) = bracket(self._gd, np.array([d]))
        ww = np.array([1.0 - fw, fw])
        wd = np.array([1.0 - fd, fd])
        weights = ww[:, None] * wd[None, :]  # (2, 2)
        block = self._u_all[iw : iw + 2, i_d : i_d + 2]  # (2, 2, V, K)
        u = np.einsum("abvk,ab->kv", block, weights)
        m = np.einsum("abvk,ab->kv", self._m_all[iw : iw + 2, i_d : i_d + 2], weights)
        used = weights > 0
        cut = np.any(
            self._cut_all[iw : iw + 2, i_d : i_d + 2] & used[:, :, None, None], axis=(0, 1)
        ).T  # (K, V)
        scan_v = np.linspace(v_min, v_max, _SCAN_POINTS)
        scan_i, t = bracket(self._gv, scan_v)
        scan_f = self._hermite(u, m, scan_v[None, :], scan_i[None, :])
        scan_bad = (cut[:, scan_i] & (t < 1)[None, :]) | (cut[:, scan_i + 1] & (t > 0)[None, :])
        classic = table.best_speed(w, d, float(self._gs[-1]), classic=True)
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
            float(classic.speed_mps),
            float(classic.delta_soc),
            node_best,
            {},
            floor,
            {},
            {},
            {},
        )

    def _hermite(self, u: FloatArray, m: FloatArray, v: FloatArray, i: IntArray) -> FloatArray:
        """ΔSOC = u(v)/v; ``u``, ``m`` (R, V) node values and slopes, ``v``, ``i`` (R, P) speeds
        and their intervals per row (a row of ``u`` with a single row of ``v`` broadcasts)."""
        gv = self._gv
        h = gv[i + 1] - gv[i]
        t = (v - gv[i]) / h
        t2, t3 = t * t, t * t * t
        if v.shape[0] == u.shape[0]:
            ui, ui1 = np.take_along_axis(u, i, axis=1), np.take_along_axis(u, i + 1, axis=1)
            mi, mi1 = np.take_along_axis(m, i, axis=1), np.take_along_axis(m, i + 1, axis=1)
        else:  # one row of speeds for every row of u
            ui, ui1, mi, mi1 = u[:, i[0]], u[:, i[0] + 1], m[:, i[0]], m[:, i[0] + 1]
        out = (
            (2 * t3 - 3 * t2 + 1) * ui
            + (t3 - 2 * t2 + t) * h * mi
            + (-2 * t3 + 3 * t2) * ui1
            + (t3 - t2) * h * mi1
        )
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
        t2, t3 = t * t, t * t * t
        out = (
            (2 * t3 - 3 * t2 + 1) * ui
            + (t3 - 2 * t2 + t) * h * mi
            + (-2 * t3 + 3 * t2) * ui1
            + (t3 - t2) * h * mi1
        )
        return np.asarray(out / v, dtype=np.float64), ci, ci1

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
        k = min(max(bisect.bisect_right(gs, s) - 1, 0), len(gs) - 2)
        fs = (s - gs[k]) / (gs[k + 1] - gs[k])
        if fs <= 0.0:
            return self._node(c, k)
        if fs >= 1.0:
            return self._node(c, k + 1)
        return self._interior(c, k, fs)

    def _node(self, c: Curves, node: int) -> tuple[float, float, bool]:
        hit = c.at_node.get(node)
        if hit is None:
            v, d, h = self._best_direct(c, np.array([self._gs_list[node]]))
            hit = (float(v[0]), float(d[0]), bool(h[0]))
            c.at_node[node] = hit
        return hit

    def _interior(self, c: Curves, k: int, fs: float) -> tuple[float, float, bool]:
        """(speed, ΔSOC, cut-off) strictly inside SOC interval ``k`` (weight ``fs``), in
        scalars; the same arithmetic as :meth:`_at_speeds`."""
        v = self._inner_speed(c, k, fs)
        gv = self._gv_list
        i = min(max(bisect.bisect_right(gv, v) - 1, 0), len(gv) - 2)
        if not c.node_lists:  # u, m and cut as Python lists (no numpy scalar indexing)
            c.node_lists.extend((c.u.tolist(), c.m.tolist(), c.cut.tolist()))
        cu, cm, cc = c.node_lists
        a = 1.0 - fs
        u0 = a * cu[k][i] + fs * cu[k + 1][i]
        u1 = a * cu[k][i + 1] + fs * cu[k + 1][i + 1]
        m0 = a * cm[k][i] + fs * cm[k + 1][i]
        m1 = a * cm[k][i + 1] + fs * cm[k + 1][i + 1]
        h = gv[i + 1] - gv[i]
        t = (v - gv[i]) / h
        t2, t3 = t * t, t * t * t
        value = (
            (2 * t3 - 3 * t2 + 1) * u0
            + (t3 - 2 * t2 + t) * h * m0
            + (-2 * t3 + 3 * t2) * u1
            + (t3 - t2) * h * m1
        ) / v
        cut0 = bool(cc[k][i] or cc[k + 1][i])
        cut1 = bool(cc[k][i + 1] or cc[k + 1][i + 1])
        return v, value, (cut0 and t < 1) or (cut1 and t > 0)

    def _inner_speed(self, c: Curves, kk: int, t: float) -> float:
        """The best speed (scan, then refinement) from a start SOC strictly inside SOC interval
        ``kk`` at blend weight ``t``: two envelope look-ups. [m/s]"""
        lists = c.envelope_lists.get(kk)
        if lists is None:
            env = self._scan_envelope(c, kk)
            lists = ([float(x) for x in env[0]], [int(x) for x in env[1]])
            c.envelope_lists[kk] = lists
        j = lists[1][bisect.bisect_right(lists[0], t) - 1]
        f_best = (1.0 - t) * float(c.scan_f[kk, j]) + t * float(c.scan_f[kk + 1, j])
        v = float(c.scan_v[j])
        key = (kk, j)
        lines = c.refine_lines.get(key)
        if lines is not None:  # a window asked before: its lines' lower envelope
            v2, f2 = lines.best(t)
            return v2 if f2 <= f_best else v
        ref = self._refined(c, kk, j)
        if ref.active:
            if key in c.refine_lines:
                lines = self._lines(c, kk, j, ref)
                if lines is not None:
                    v2, f2 = lines.best(t)
                    return v2 if f2 <= f_best else v
            if key in c.refines:
                c.refine_lines[key] = None  # seen once
            f2a = (1.0 - t) * ref.f0 + t * ref.f1
            p = int(np.argmin(f2a))
            if f2a[p] <= f_best:
                v = float(ref.v[p])
        return v

    def _lines(self, c: Curves, kk: int, j: int, ref: Refine) -> RefineLines | None:
        """The envelope of an active refinement window, made now (within :data:`_LINES_CACHE`)."""
        if self._lines_count >= _LINES_CACHE:
            return None
        lines = c.refine_lines[(kk, j)] = RefineLines.of(ref)
        self._lines_count += 1
        return lines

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

    def _scan_envelope(self, c: Curves, kk: int) -> tuple[FloatArray, IntArray]:
        env = c.envelopes.get(kk)
        if env is None:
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
        if self._refine_count < _REFINE_CACHE:
            c.refines[key] = ref
            self._refine_count += 1
        return ref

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
        t2, t3 = t * t, t * t * t
        out = (
            (2 * t3 - 3 * t2 + 1) * u0
            + (t3 - 2 * t2 + t) * h * m0
            + (-2 * t3 + 3 * t2) * u1
            + (t3 - t2) * h * m1
        )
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
