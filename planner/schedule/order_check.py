"""References for the exact orders: brute force over all n! orders, and the monotonicity check.

Split from :mod:`planner.schedule.order` (which re-exports both functions).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np

from planner.errors import ParameterError
from planner.schedule.cost import CostModel
from planner.schedule.subset_dp import step as _step
from planner.schedule.tasks import Task
from planner.types import BoolArray, FloatArray

__all__ = ["brute_force_order", "check_monotonicity"]


def brute_force_order(
    cost: CostModel, tasks: Sequence[Task], soc0: float, mode: str = "max"
) -> tuple[tuple[int, ...], tuple[int, float]]:
    """Best (``"max"``) or worst (``"min"``) order by trying all n! orders (a reference).

    All orders are chained at once, position by position, with vectorised
    :meth:`CostModel.best_end_soc` queries; keys are compared as ``(k, s_k)``. Ties go to the
    first order in lexicographic order.
    """
    n = len(tasks)
    if n == 0:
        raise ParameterError("tasks: the task list is empty")
    if n > 9:
        raise ParameterError(f"tasks: brute force is limited to 9 tasks, got {n}")
    perms = np.array(list(itertools.permutations(range(n))), dtype=np.int64)
    soc = np.full(perms.shape[0], float(soc0))
    done = np.zeros(perms.shape[0], dtype=np.int64)
    alive = np.ones(perms.shape[0], dtype=bool)
    for pos in range(n):
        for j in range(n):
            sel = alive & (perms[:, pos] == j)
            if not sel.any():
                continue
            end = _step(cost, tasks[j], soc[sel])
            ok = np.isfinite(end)
            rows = np.flatnonzero(sel)
            soc[rows[ok]] = end[ok]
            done[rows[ok]] += 1
            alive[rows[~ok]] = False
    # Lexicographic (k, s_k): k dominates; s_k ∈ [0, 1] breaks ties.
    score = done.astype(np.float64) * 4.0 + soc
    i = int(np.argmax(score)) if mode == "max" else int(np.argmin(score))
    return tuple(int(x) for x in perms[i]), (int(done[i]), float(soc[i]))


def check_monotonicity(
    cost: CostModel, tasks: Sequence[Task], soc: Sequence[float] | None = None, tol: float = 1e-12
) -> list[tuple[Task, float]]:
    """Where the monotonicity condition fails: ``(task, soc)`` pairs (empty list: it holds).

    On the start SOCs ``soc`` (default: 401 points across the model's range), checks for each
    task that the end SOC does not fall as the start SOC rises (by more than ``tol``), and that
    once the task completes it keeps completing at higher start SOCs.
    """
    low, high = cost.soc_range
    grid: FloatArray = (
        np.linspace(low, high, 401) if soc is None else np.sort(np.asarray(soc, dtype=np.float64))
    )
    out: list[tuple[Task, float]] = []
    for task in tasks:
        end, hits = cost.best_end_soc(task.payload_kg, task.distance_m, grid)
        ok: BoolArray = ~hits & np.isfinite(end)
        for i in range(1, grid.size):
            if ok[i - 1] and not ok[i]:
                out.append((task, float(grid[i])))
            elif ok[i - 1] and ok[i] and end[i] < end[i - 1] - tol:
                out.append((task, float(grid[i])))
    return out
