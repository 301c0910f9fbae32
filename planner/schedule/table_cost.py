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

The prepared curves are in :mod:`planner.schedule.table_curves` (:class:`TableCurves`), the
best-speed queries on them in :mod:`planner.schedule.table_best` (:class:`TableBest`);
:class:`TableCostModel` extends both with the protocol and keeps their internals under the
same names (:mod:`planner.schedule.task_ends` reads them).
"""

from __future__ import annotations

import math
from collections import OrderedDict

import numpy as np

from planner.errors import InfeasibleError, OutOfTableError, ParameterError
from planner.schedule.cost import TaskCost
from planner.schedule.recovery import TaskSplit, relaxation_time_s, unavailable_fraction
from planner.schedule.recovery_one import unavailable_row_one
from planner.schedule.table_best import TableBest
from planner.schedule.table_curves import _SCAN_POINTS
from planner.schedule.tasks import Task
from planner.table import SocTable
from planner.types import BoolArray, FloatArray

__all__ = ["TableCostModel"]

#: Task splits kept per table (≈ 0.2 kB each): a fleet search of 5 vehicles × 30 tasks asks
#: about 4000 distinct (task, speed) pairs, each a delivery-profile computation of ~1 ms.
_SPLIT_CACHE = 16384
#: Scalar answers remembered per prepared task, by start SOC (≈ 0.1 kB each; cleared when
#: full): a request asks the same task from the same SOC in several chains and walks (the
#: fresh battery's from SOC 1.0 on), and a re-plan of the same tasks asks them again.
_SCALAR_MEMO = 256
#: ``at_speed`` answers remembered by their exact inputs (a table query of ~0.2 ms; a chain
#: asks it for a row where every speed reaches cut-off, and a re-plan asks the fresh
#: battery's rows again).
_AT_SPEED_MEMO = 4096


class TableCostModel(TableBest):
    """A :class:`planner.schedule.CostModel` backed by a :class:`planner.table.SocTable`.

    Parameters
    ----------
    table : SocTable
        The built ΔSOC table.
    """

    def __init__(self, table: SocTable) -> None:
        super().__init__(table)
        # the splits' fields as plain tuples of floats, which the garbage collector stops
        # tracking (thousands of TaskSplit objects were walked by every full collection)
        self._splits: OrderedDict[tuple[float, float, float], tuple[float, ...]] = OrderedDict()
        self._relax_s: float | None = None
        self._at_speed: dict[tuple[float, float, float, float], TaskCost] = {}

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
        key = (float(payload_kg), float(distance_m))
        curves = self._cache.get(key)  # self._curves(payload_kg, distance_m), inline
        if curves is None:
            curves = self._curves(*key)
        else:
            self._cache.move_to_end(key)
        if classic:
            d = curves.classic_delta_soc
            return TaskCost(curves.classic_speed_mps, d, soc - d, d >= soc)
        gs = self._gs_list
        if not (gs[0] <= soc <= gs[-1]):  # NaN fails too
            self._check_soc(soc)
        s = float(soc)
        hit = curves.scalar.get(s)
        if hit is None:
            hit = self._one(curves, s)
            if len(curves.scalar) >= _SCALAR_MEMO:
                curves.scalar.clear()
            curves.scalar[s] = hit
        speed, delta, hits = hit
        return TaskCost(speed, delta, soc - delta, hits)

    def at_speed(
        self, payload_kg: float, distance_m: float, speed_mps: float, soc: float
    ) -> TaskCost:
        """Battery-aware ΔSOC of a task flown at ``speed_mps`` (the table's ``at_speed``; the
        payload's maximum speed, which it would solve the power model for again, is the one
        remembered per payload)."""
        key = (float(payload_kg), float(distance_m), float(speed_mps), float(soc))
        hit = self._at_speed.get(key)
        if hit is None:
            vmax = self._max_speed(payload_kg)
            c = self.table.at_speed(payload_kg, distance_m, speed_mps, soc, max_speed_mps=vmax)
            hit = TaskCost(
                float(c.speed_mps), float(c.delta_soc), float(c.soc_end), bool(c.hits_cutoff)
            )
            if len(self._at_speed) >= _AT_SPEED_MEMO:
                self._at_speed.clear()
            self._at_speed[key] = hit
        return hit

    def unavailable_split(
        self, payload_kg: float, distance_m: float, speed_mps: float
    ) -> TaskSplit:
        """How much of the task's table ΔSOC is unavailable charge at its end, and how fast it
        recovers (:func:`planner.schedule.recovery.unavailable_fraction`, computed in Python
        floats by :func:`planner.schedule.recovery_one.unavailable_row_one`; used by the chain to
        carry that charge instead of writing it off)."""
        key = (float(payload_kg), float(distance_m), float(speed_mps))
        hit = self._splits.get(key)
        if hit is None:
            if self._relax_s is None:
                self._relax_s = relaxation_time_s(self.table.model)  # the pack's, once
            row = unavailable_row_one(self.table.model, *key, relax_s=self._relax_s)
            if row is None:  # infeasible: raises the profile's own InfeasibleError
                split = unavailable_fraction(self.table.model, *key, relax_s=self._relax_s)
                row = (split.unavailable_share, split.duration_s, split.k_per_s, split.relax_s)
            hit = self._splits[key] = tuple(row)
            if len(self._splits) > _SPLIT_CACHE:
                self._splits.popitem(last=False)
        return TaskSplit(*hit)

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
