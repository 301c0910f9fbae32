"""The per-task preparation of :class:`planner.schedule.table_cost.TableCostModel` compiled
with numba (optional extra ``fast``): what a task never seen costs.

A task seen for the first time needs its dense speed scan at every SOC node
(:meth:`TableCurves._prepare`), the refinement windows its first queries fall in
(:meth:`TableCurves._refined`), the queries exactly on a SOC node
(:meth:`TableBest._best_direct`) and the table's classic best speed. In numpy each is some
20–60 small array operations of 1–5 µs each. These kernels are the same floating-point
operations in the same order, element by element (``bracket``, :func:`hermite_value`'s
polynomial, the blends, ``argmin``'s first-lowest with NaN first), compiled without
``fastmath`` (IEEE arithmetic, no reassociation, no fused multiply-adds), so their answers are
the numpy path's to the last bit (``tests/planner/test_table_kernels.py`` compares them with
``==``). Without numba (or with ``SOCPLAN_NO_NUMBA=1``) the numpy path runs. The compiled code
is cached on disk (``cache=True``).
"""

from __future__ import annotations

from types import ModuleType

import numpy as np

from planner.schedule.numba_once import compiled_once, read_only

__all__ = ["kernels", "task_kernels"]


def _build() -> ModuleType:
    from planner.schedule import _table_kernels as kern

    _warm(kern)
    return kern


def _warm(k: ModuleType) -> None:
    """One call of each kernel on the argument types used, so that compilation happens here."""
    gv = np.array([1.0, 2.0, 3.0])
    u = np.ones((2, 3))
    cut = np.zeros((2, 3), dtype=np.bool_)
    sv = np.array([1.0, 1.5, 3.0])
    si = np.array([0, 0, 1], dtype=np.int64)
    k.scan(u, u, cut, gv, sv, si, np.array([0.0, 0.5, 1.0]), np.empty((2, 3)),
           np.empty((2, 3), dtype=np.bool_), np.empty(2, dtype=np.int64))  # fmt: skip
    k.refine(u[0], u[1], u[0], u[1], cut[0], cut[1], gv, 1.0, 2.0, np.empty(3), np.empty((2, 3)))
    k.blend_min(u[0], u[1], 0.5)
    k.scan_envelope(u[0], u[1], cut[0], cut[1], np.empty(4), np.empty(4, dtype=np.int64))
    k.line_envelope(np.array([1.0, 2.0, 0.5]), np.array([2.0, 0.0, 1.0]), np.empty(4),
                    np.empty(3, dtype=np.int64))  # fmt: skip
    k.direct(u[0], u[1], u[0], u[1], cut[0], cut[1], 0.0, 1.5, 1.0, 1.0, 3.0, 3, gv,
             np.empty(3), np.empty(3))  # fmt: skip


_load = compiled_once("planner.schedule.table_kernels", _build)


def kernels() -> ModuleType | None:
    """The compiled kernels (``scan``, ``refine``, ``blend_min``, ``direct``,
    ``scan_envelope``, ``line_envelope``), or None."""
    return _load()


def _build_task() -> ModuleType:
    from planner.schedule import _task_kernels as q

    gv = np.array([1.0, 2.0, 3.0])
    u = np.ones((2, 3))
    cut = np.zeros((2, 3), dtype=np.bool_)
    scan_v = read_only(np.array([1.0, 1.5, 3.0]))  # as the prepared curves keep them
    q.interior(u, cut, scan_v, u, u, cut, gv, 0, 0.5, 1.0, 3.0, 3)
    nodes = read_only(np.ones((2, 2, 3, 2)))  # (W, D, V, K), read-only as the table's nodes
    q.prepare(nodes, nodes, np.ones((2, 2, 2, 3)), cut, 0, 0, 0.5, 0.5, gv, scan_v, 3)
    return q


_load_task = compiled_once("planner.schedule.table_kernels (task)", _build_task)


def task_kernels() -> ModuleType | None:
    """The compiled kernels of a task never seen (:mod:`planner.schedule._task_kernels`), or
    None.

    ``prepare``: :meth:`TableCurves._prepare`'s whole arithmetic in one call (the blends of the
    cell's corners in the einsum's order, the classic columns, :func:`scan`, the classic best
    speed, the lowest scan value), where the numpy glue around ``scan`` cost about 100 µs of
    small array operations per task.

    ``interior``: a scalar query strictly inside a SOC interval without its scan envelope. A
    task's first queries in a SOC interval (a plan of tasks never seen: its chains and walks
    ask each interval a few times) take it instead of making the interval's scan envelope
    (about 20 µs with its lists) and the refinement window's cache entry: one pass over the
    blended scan, the window's points and the interpolant, about 8 µs. Its answer is the
    envelope path's: the winner is the lowest of the same blended values the envelope's winner
    is read with (the two differ only where two lines' blends are equal to the last bit, as the
    refinement window's lines and points do, ``TableBest._refine_speed``), and the window, the
    blend and the interpolant are the same operations in the same order.

    ``tests/planner/test_table_kernels.py`` compares both with the numpy and envelope paths
    with ``==``.
    """
    return _load_task()
