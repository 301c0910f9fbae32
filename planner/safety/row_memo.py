"""Per-delivery figures of a model remembered by their exact inputs.

The safety rule asks, for every row of every chain, figures that depend only on the model
(its airframe, mission and pack) and the delivery's payload, distance and speed, not on the
start SOC: the profile's pieces for the voltage forecast
(:func:`planner.safety.voltage_pieces.route_pieces`) and the highest segment power for the
validity bound (:func:`planner.safety.validity.peak_cell_c_rate_bounds`). A re-plan of the
same tasks from a new SOC asks them again, so :class:`RowMemo` keeps them by
``(payload, distance, speed)`` per model and computes only the rows not seen, in one
vectorised call. Each row of :func:`planner.drone.profile.segment_table` is computed on its
own inputs alone, so a row's figures do not depend on which rows it was computed with
(``tests/planner/safety/test_row_memo.py`` compares plans with and without the memo with
tolerance 0). Pure computation.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from typing import Any

__all__ = ["RowMemo"]

_MISS: Any = object()


class RowMemo:
    """Rows by ``key`` per model (``models`` models kept, ``size`` rows per model; a model's
    rows are dropped together when full). The model is kept with its rows, so a reused
    ``id`` cannot match; ``enabled = False`` computes every row (the tests' reference)."""

    def __init__(self, size: int = 4096, models: int = 4) -> None:
        self.size, self.models = size, models
        self.enabled = True
        self._by_model: dict[int, tuple[object, dict[Any, Any]]] = {}
        self._lock = threading.Lock()

    def rows(
        self,
        model: object,
        keys: Sequence[Any],
        compute: Callable[[list[int]], Sequence[Any] | None],
    ) -> list[Any] | None:
        """The row of each key: remembered ones as they are, the others from one call of
        ``compute(indices)`` (its answers in the order of ``indices``). None, and nothing
        remembered, when ``compute`` returns None (it could not compute them)."""
        if not self.enabled:
            every = compute(list(range(len(keys))))
            return None if every is None else list(every)
        with self._lock:
            memo = self._memo(model)
            found = [memo.get(k, _MISS) for k in keys]
        todo = [i for i, f in enumerate(found) if f is _MISS]
        if todo:
            fresh = compute(todo)
            if fresh is None:
                return None
            with self._lock:
                if len(memo) + len(todo) > self.size:
                    memo.clear()
                for i, v in zip(todo, fresh, strict=True):
                    found[i] = memo[keys[i]] = v
        return found

    def put(self, model: object, keys: Sequence[Any], values: Sequence[Any]) -> None:
        """Remember ``values`` (computed elsewhere from the same inputs) by ``keys``."""
        if not self.enabled:
            return
        with self._lock:
            memo = self._memo(model)
            if len(memo) + len(keys) > self.size:
                memo.clear()
            for k, v in zip(keys, values, strict=True):
                memo[k] = v

    def _memo(self, model: object) -> dict[Any, Any]:
        # the caller holds the lock
        hit = self._by_model.get(id(model))
        if hit is None or hit[0] is not model:
            if len(self._by_model) >= self.models:
                self._by_model.pop(next(iter(self._by_model)))
            hit = self._by_model[id(model)] = (model, {})
        return hit[1]
