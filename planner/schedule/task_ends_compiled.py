"""The batched table queries of :mod:`planner.schedule.task_ends` compiled with numba (optional
extra ``fast``).

The same floating-point operations in the same order as the numpy path of
:meth:`TableEnds._inner`, one query at a time, compiled without ``fastmath`` (IEEE arithmetic,
no reassociation, no contraction into fused multiply-adds), so the answers are the numpy path's
to the last bit (``tests/planner/test_subset_dp.py`` compares them with tolerance 0). The
sorted-key searches become a bisection inside each (task, interval) pair's and each window's
own run of breakpoints: the last breakpoint at or below the query, as ``searchsorted(...,
side="right") - 1`` over the ``(number, breakpoint)`` keys. Without numba (or with
``SOCPLAN_NO_NUMBA=1``) the numpy path is used. The compiled code is cached on disk
(``cache=True``).
"""

from __future__ import annotations

import os
from collections.abc import Callable

import numpy as np

__all__ = ["kernels"]


_compiled: tuple[Callable[..., None], Callable[..., None]] | None = None
_tried = False


def kernels() -> tuple[Callable[..., None], Callable[..., None]] | None:
    """The compiled ``(_segments, _evaluate)`` (compiled or loaded on first use), or None when
    numba is not installed or ``SOCPLAN_NO_NUMBA`` is set."""
    global _compiled, _tried
    if not _tried:
        _tried = True
        if os.environ.get("SOCPLAN_NO_NUMBA"):
            return None
        try:
            from planner.schedule import _task_ends_kernels as kern
        except ImportError:  # numba is not installed
            return None
        _compiled = (kern.segments, kern.evaluate)
        _warm(_compiled)
    return _compiled


def _warm(fns: tuple[Callable[..., None], Callable[..., None]]) -> None:
    """One call of each on the argument types used, so that compilation happens here."""
    seg_fn, eval_fn = fns
    i1 = np.zeros(1, dtype=np.int64)
    f1 = np.full(1, 0.5)
    out = np.zeros(1, dtype=np.int64)
    seg_fn(i1, f1, np.array([0, 1], dtype=np.int64), np.zeros(1), out)
    gv = np.array([1.0, 2.0, 3.0])
    u = np.ones((1, 2, 3))
    eval_fn(
        i1, i1, f1, i1, f1, f1, f1 + 1.0, i1, np.zeros(1, dtype=np.bool_),
        np.array([0, 1], dtype=np.int64), np.zeros(1), f1, f1, f1, gv, u, u,
        np.zeros((1, 2, 3), dtype=np.bool_), np.zeros(1), np.zeros(1, dtype=np.bool_),
    )  # fmt: skip
