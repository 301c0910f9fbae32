"""The prepared form of one task in :class:`planner.schedule.table_cost.TableCostModel`.

:class:`Curves` holds a task's interpolant blended over payload and distance, one row per SOC
node, with its dense speed scan; the best speed from a SOC inside a SOC interval is the lowest
of lines in the interval's blend weight t: the scan's winner (which of the 801 scan speeds) is
read off a lower envelope (:func:`lower_envelope`, built once per SOC interval), and the
refinement around that winner blends two prepared rows (:class:`Refine`, built once per
interval and winner).
"""

from __future__ import annotations

import bisect
import math
from array import array
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from planner.schedule import envelope_walk
from planner.schedule.table_kernels import kernels
from planner.types import BoolArray, FloatArray, IntArray

__all__ = [
    "Curves",
    "Refine",
    "RefineLines",
    "allowed",
    "bracket",
    "line_envelope",
    "lower_envelope",
]


def bracket(axis: FloatArray, x: FloatArray) -> tuple[IntArray, FloatArray]:
    i = np.clip(np.searchsorted(axis, x, side="right") - 1, 0, axis.shape[0] - 2)
    return i, (x - axis[i]) / (axis[i + 1] - axis[i])


@dataclass(frozen=True, slots=True)
class Refine:
    """The refinement window around one scan speed inside one SOC interval, as lines in t.

    Inside SOC interval k (blend weight t of node k + 1, 0 < t < 1) every refinement point's
    ΔSOC is ``(1 − t)·f0 + t·f1`` (the Hermite interpolant is linear in its node values and
    slopes, which are blended linearly in t), so a query blends two prepared rows instead of
    re-evaluating the spline at the 201 points. Points whose interpolation cell reaches
    cut-off hold ``inf`` (out of the competition), unless every point does.
    """

    v: FloatArray  # (P,) the refinement speeds [m/s]
    f0: FloatArray  # (P,) ΔSOC at t = 0
    f1: FloatArray  # (P,) and at t = 1
    active: bool  # False when the window is empty (hi ≤ lo): the scan speed stands


@dataclass(frozen=True, slots=True)
class RefineLines:
    """A :class:`Refine` window for scalar queries: the lower envelope of its lines on
    0 < t < 1 (:func:`line_envelope`), so that the refinement's winner at t is a bisection
    instead of a blend of 201 points. Per envelope segment: its start, and the winning
    point's speed and two node values (``array('d')``: 8 bytes a number)."""

    env_t: array[float]  # breakpoints, from 0
    v: array[float]  # the speed of the point lowest from each breakpoint on [m/s]
    f0: array[float]  # its ΔSOC at t = 0
    f1: array[float]  # and at t = 1

    @classmethod
    def of(cls, ref: Refine) -> RefineLines:
        env_t, env_j = line_envelope(ref.f0, ref.f1)
        j = np.asarray(env_j, dtype=np.int64)
        return cls(
            array("d", env_t), array("d", ref.v[j]), array("d", ref.f0[j]), array("d", ref.f1[j])
        )

    @property
    def env_t_np(self) -> FloatArray:
        return np.frombuffer(self.env_t, dtype=np.float64)

    @property
    def v_np(self) -> FloatArray:
        return np.frombuffer(self.v, dtype=np.float64)

    @property
    def f0_np(self) -> FloatArray:
        return np.frombuffer(self.f0, dtype=np.float64)

    @property
    def f1_np(self) -> FloatArray:
        return np.frombuffer(self.f1, dtype=np.float64)

    def best(self, t: float) -> tuple[float, float]:
        """(speed, ΔSOC) of the lowest point at blend weight ``t`` (the same arithmetic as
        ``(1 − t)·f0 + t·f1``)."""
        k = bisect.bisect_right(self.env_t, t) - 1
        return self.v[k], (1.0 - t) * self.f0[k] + t * self.f1[k]


@dataclass(frozen=True, slots=True)
class Curves:
    """One task's interpolant, prepared per SOC node (K nodes, V speed nodes)."""

    u: FloatArray  # (K, V) u = v·ΔSOC at the speed nodes, blended over payload and distance
    m: FloatArray  # (K, V) du/dv
    cut: BoolArray  # (K, V) a used payload/distance corner hit cut-off
    scan_v: FloatArray  # (S,) scan speeds
    scan_f: FloatArray  # (K, S) ΔSOC on the scan
    scan_bad: BoolArray  # (K, S) scan speed whose interpolation cell hit cut-off at that node
    scan_i: IntArray  # (S,) speed interval of each scan speed
    v_min: float
    v_max: float
    classic_speed_mps: float
    classic_delta_soc: float
    node_best: IntArray  # (K,) scan argmin at each SOC node alone (a query exactly at a node)
    # per SOC interval k, built on first use: (breakpoints in t of the scan's lower envelope,
    # the scan index winning from each breakpoint)
    envelopes: dict[int, tuple[FloatArray, IntArray]]
    delta_floor: float  # a lower bound of the best ΔSOC over the SOC axis (quick rejects)
    # per (SOC interval k, scan winner j), built on first use: the refinement window's lower
    # envelope in t (see TableCostModel._refined)
    refines: dict[tuple[int, int], Refine]
    # the scan envelopes again as one flat Python list each for scalar look-ups (n breakpoints,
    # n winners, their ΔSOC at both nodes, their speeds: TableBest._scan_lists)
    envelope_lists: dict[int, list[float]]
    # SOC node → (speed, ΔSOC, cut-off) of a query exactly at that node (it uses that node only)
    at_node: dict[int, tuple[float, float, bool]]
    # per (SOC interval k, scan winner j): the refinement window's lines for scalar queries,
    # made on its table_best._LINES_AFTER-th scalar query (a window asked a few times is
    # answered by the blend of its points; one asked again and again, as by re-plans, by a
    # bisection), or by the vectorised queries
    refine_lines: dict[tuple[int, int], RefineLines | None] = field(default_factory=dict)
    # per window: the scalar queries that reached it so far (counted up to the lines)
    window_asks: dict[tuple[int, int], int] = field(default_factory=dict)
    # per SOC interval: the scalar queries answered without its scan envelope so far
    # (table_best._ENVELOPE_AFTER)
    interval_asks: dict[int, int] = field(default_factory=dict)
    # u, m and cut as flat Python lists (row-major (K, V)), made on the first scalar query
    node_lists: list[Any] = field(default_factory=list)
    # start SOC → (speed, ΔSOC, cut-off) of the scalar queries answered so far (a pure
    # function of the SOC for this task; bounded by TableCostModel.best_speed)
    scalar: dict[float, tuple[float, float, bool]] = field(default_factory=dict)


def allowed(bad: BoolArray) -> BoolArray:
    """Scan speeds in competition: those not hitting cut-off, or all if every one does."""
    return ~bad if not bad.all() else np.ones_like(bad)


def lower_envelope(a: FloatArray, b: FloatArray, ok: BoolArray) -> tuple[FloatArray, IntArray]:
    """Lower envelope over t ∈ [0, 1] of the lines a_j + b_j·t (j with ``ok``).

    Returns breakpoints ``t0 = 0 < t1 < …`` and the index of the line that is lowest just after
    each breakpoint (a query exactly at t = 0 is answered from the node itself).
    """
    idx = np.flatnonzero(ok)
    a, b = a[idx], b[idx]
    fast = envelope_walk.walk(a, b)  # the same walk compiled, where numba is installed
    if fast is not None:
        return fast[0], idx[fast[1]]
    return _numpy_walk(a, b, idx)


def _numpy_walk(a: FloatArray, b: FloatArray, idx: IntArray) -> tuple[FloatArray, IntArray]:
    """:func:`lower_envelope`'s walk in numpy (lines ``a``, ``b`` at positions ``idx``)."""
    ts: list[float] = [0.0]
    js: list[int] = []
    first = np.flatnonzero(a == a.min())  # lowest at t = 0; of equals, the one falling fastest
    cur = int(first[np.argmin(b[first])])
    t_cur = 0.0
    while True:
        js.append(int(idx[cur]))
        steeper = b < b[cur]  # only lines falling faster can overtake
        if not steeper.any():
            break
        with np.errstate(divide="ignore", invalid="ignore"):
            cross = (a - a[cur]) / (b[cur] - b)
        cross = np.where(steeper & (cross > t_cur), cross, np.inf)
        t_next = float(cross.min())
        if not t_next < 1.0:
            break
        # among lines crossing there, the one that stays lowest afterwards: smallest slope
        cands = np.flatnonzero(cross == t_next)
        cur = int(cands[np.argmin(b[cands])])
        ts.append(t_next)
        t_cur = t_next
    return np.asarray(ts, dtype=np.float64), np.asarray(js, dtype=np.int64)


def line_envelope(f0: FloatArray, f1: FloatArray) -> tuple[list[float], list[int]]:
    """Lower envelope on 0 < t < 1 of the lines ``(1 − t)·f0[i] + t·f1[i]`` (finite ones).

    Returns breakpoints ``[0, t1, …]`` (increasing, below 1) and the index lowest just after
    each: for ``t`` between two breakpoints the envelope's index is the argmin over ``i`` of
    the lines at ``t`` (of exactly equal lines, the lowest index, as ``numpy.argmin``). Only
    where two lines cross within rounding of a breakpoint can an argmin evaluated in floating
    point pick the other of the two (their values then agree to about 1e-16).

    The lines sorted by slope, steepest first (of equal slopes only the lowest, lowest index
    first, can win); when their successive crossings increase, every one is on the envelope
    (a refinement window's lines nearly always are: the best point moves steadily along the
    window as t grows) and the crossings are the breakpoints, else the convex-hull sweep.
    """
    kern = kernels()
    if kern is not None:  # the same sort, crossings and sweep compiled (table_kernels)
        x0 = np.ascontiguousarray(f0, dtype=np.float64)
        x1 = np.ascontiguousarray(f1, dtype=np.float64)
        ts, js = np.empty(x0.shape[0] + 1), np.empty(x0.shape[0], dtype=np.int64)
        m = int(kern.line_envelope(x0, x1, ts, js))
        return ts[: max(m, 1)].tolist(), js[:m].tolist()
    return _numpy_line_envelope(f0, f1)


def _numpy_line_envelope(f0: FloatArray, f1: FloatArray) -> tuple[list[float], list[int]]:
    """:func:`line_envelope` in numpy."""
    a = np.asarray(f0, dtype=np.float64)
    with np.errstate(invalid="ignore"):  # inf − inf: a point out of the competition
        b = np.asarray(f1, dtype=np.float64) - a
    idx = np.flatnonzero(np.isfinite(a) & np.isfinite(b))
    if idx.size == 0:
        return [0.0], []
    order = idx[np.lexsort((idx, a[idx], -b[idx]))]
    keep = np.ones(order.size, dtype=bool)
    keep[1:] = b[order[1:]] != b[order[:-1]]  # equal slope: the first (lowest) one only
    hull = order[keep]
    with np.errstate(divide="ignore", invalid="ignore"):
        cross = (a[hull[1:]] - a[hull[:-1]]) / (b[hull[:-1]] - b[hull[1:]])
    if cross.size and not bool(np.all(cross[1:] > cross[:-1])):
        hull, cross = _hull_sweep(a.tolist(), b.tolist(), hull.tolist())
    starts = np.concatenate([[-np.inf], cross])
    k0 = int(np.searchsorted(starts, 0.0, side="right")) - 1  # last start ≤ 0
    k1 = int(np.searchsorted(starts, 1.0, side="left"))  # first start ≥ 1
    ts = [0.0, *starts[k0 + 1 : k1].tolist()]
    return ts, [int(j) for j in hull[k0:k1]]


def _hull_sweep(a: list[float], b: list[float], order: list[int]) -> tuple[IntArray, FloatArray]:
    """The lower hull of lines ``a + b·t`` given by slope, steepest first (equal slopes
    removed): (hull lines, the crossing of each with its predecessor)."""
    hull: list[int] = []
    starts: list[float] = []  # t from which hull[k] is the lowest
    for i in order:
        start = -math.inf
        while hull:
            j = hull[-1]
            start = (a[i] - a[j]) / (b[j] - b[i])  # i is below j for t > start (b[j] > b[i])
            if start <= starts[-1]:
                hull.pop()  # i is below j from before j's own start: j never wins
                starts.pop()
                start = -math.inf
                continue
            break
        hull.append(i)
        starts.append(start)
    return np.asarray(hull, dtype=np.int64), np.asarray(starts[1:], dtype=np.float64)
