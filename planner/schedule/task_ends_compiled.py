"""The batched table queries of :mod:`planner.schedule.task_ends` compiled with numba (optional
extra ``fast``).

The same floating-point operations in the same order as the numpy path of
:meth:`TableEnds.ends` (``bracket``, scan segment, refinement, interpolant), one query at a
time, compiled without ``fastmath`` (IEEE arithmetic, no reassociation, no contraction into
fused multiply-adds), so the answers are the numpy path's to the last bit
(``tests/planner/test_subset_dp.py`` compares them with tolerance 0).
The sorted-key searches become a bisection inside each (task, interval) pair's and each
window's own run of breakpoints: the last breakpoint at or below the query, as
``searchsorted(..., side="right") - 1`` over the ``(number, breakpoint)`` keys. Without numba
(or with ``SOCPLAN_NO_NUMBA=1``) the numpy path is used. The compiled code is cached on disk
(``cache=True``).
"""

from __future__ import annotations

from collections.abc import Callable
from types import ModuleType

import numpy as np

from planner.schedule.numba_once import compiled_once, read_only

__all__ = ["dp_kernels", "ends_kernels", "layers_kernel"]


def _build() -> ModuleType:
    from planner.schedule import _schedule_kernels as kern

    _warm(kern)
    return kern


_load = compiled_once("planner.schedule", _build)


def ends_kernels() -> tuple[Callable[..., None], Callable[..., None]] | None:
    """The compiled whole-query kernels ``(locate, end_socs)``, or None."""
    kern = _load()
    return None if kern is None else (kern.locate, kern.end_socs)


def dp_kernels() -> tuple[Callable[..., int], Callable[..., None]] | None:
    """The compiled subset-DP layer kernels ``(layer_queries, reduce_layer)``, or None."""
    kern = _load()
    return None if kern is None else (kern.layer_queries, kern.reduce_layer)


def layers_kernel() -> Callable[..., tuple[int, int]] | None:
    """The compiled kernel that runs a subset DP's layers in one call (``dp_layers``), or
    None."""
    kern = _load()
    return None if kern is None else kern.dp_layers


def _warm(kern: ModuleType) -> None:
    """One call of each kernel on the argument types used, so that compilation happens here
    (the per-task rows and the DP's layer order read-only, as the plans hold them:
    ``tests/planner/test_table_kernels.py`` checks that a plan adds no signature)."""
    i1 = np.zeros(1, dtype=np.int64)
    f1 = np.full(1, 0.5)
    out = np.zeros(1, dtype=np.int64)
    gv = np.array([1.0, 2.0, 3.0])
    u = np.ones((1, 2, 3))
    gs = np.array([0.0, 0.5, 1.0])
    st = np.zeros(1, dtype=np.int64)
    kern.locate(i1, f1, i1, gs, np.zeros((1, 2), dtype=np.int64), np.array([0, 1], dtype=np.int64),
                np.zeros(1), i1, out, np.zeros(1), out.copy(), st)  # fmt: skip
    u_ro, cut_ro = read_only(u), read_only(np.zeros((1, 2, 3), dtype=np.bool_))
    kern.end_socs(
        st, f1, i1, i1, f1, i1, f1, f1, f1 + 1.0, i1, np.zeros(1, dtype=np.bool_),
        np.array([0, 1], dtype=np.int64), np.zeros(1), f1, f1, f1, gv, u_ro, u_ro, cut_ro,
        np.zeros(1),
    )  # fmt: skip
    value = np.array([0.5, -np.inf])
    jj, src = np.zeros(2, dtype=np.int64), np.zeros(2, dtype=np.int64)
    for finite_only in (True, False):
        kern.layer_queries(i1, value, 1, finite_only, jj, src)
    for is_max in (True, False):
        kern.reduce_layer(i1, i1, f1, value.copy(), np.zeros(2, dtype=np.int64),
                          np.zeros((1, 2)), is_max)  # fmt: skip
    order = read_only(np.array([0, 1], dtype=np.int64))
    cuts = read_only(np.array([0, 1, 2], dtype=np.int64))
    for is_max in (True, False):
        kern.dp_layers(
            order, cuts, 0, 1, is_max, value.copy(), np.zeros(2, dtype=np.int64),
            np.zeros((1, 2)), i1, gs, np.zeros((1, 2), dtype=np.int64),
            np.array([0, 1], dtype=np.int64), np.zeros(1), np.zeros(1), np.zeros(1),
            np.zeros(1), np.zeros(1, dtype=np.int64), np.zeros(1, dtype=np.bool_),
            np.array([0, 1], dtype=np.int64), np.zeros(1), np.zeros(1), np.zeros(1),
            np.zeros(1), gv, u_ro, u_ro, cut_ro, read_only(np.zeros((1, 2), dtype=np.bool_)),
            jj.copy(), src.copy(), np.zeros(2), jj.copy(), jj.copy(), jj.copy(), np.zeros(2),
        )  # fmt: skip
