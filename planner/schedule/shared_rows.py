"""The roots of chains kept across requests (:data:`planner.schedule.chaining.SHARED_ROWS`;
the module docstring of :mod:`planner.schedule.chaining` says what a kept row is keyed by and
why it is the row a fresh computation gives). Pure computation.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import threading
from collections import OrderedDict
from typing import Any

from planner.schedule.cost import CostModel
from planner.schedule.table_cost import TableCostModel

__all__ = ["SharedRows"]


def _safety_key(safety: Any) -> tuple[Any, ...]:
    """The contents of a bound :class:`planner.safety.SafetyInputs`: every field, its model by
    identity (``()`` for no rule); raises TypeError for a rule that cannot be keyed."""
    if safety is None:
        return ()
    if type(safety) is not _safety_type():
        raise TypeError("not keyed")
    key = tuple(
        id(safety.model) if name == "model" else getattr(safety, name) for name in _safety_fields()
    )
    hash(key)
    return key


@functools.cache
def _safety_type() -> Any:
    from planner.safety import SafetyInputs

    return SafetyInputs


@functools.cache
def _safety_fields() -> tuple[str, ...]:
    from planner.safety import SafetyInputs

    return tuple(f.name for f in dataclasses.fields(SafetyInputs))


class SharedRows:
    """The roots of chains kept across requests (module docstring), in two parts of
    ``roots`` roots each, least recently used dropped first: roots asked by one request only
    (a re-plan's start SOC drawn anew) and roots asked again by a later request (the full
    battery's rows from SOC 1.0 that every plan with sorties asks, a repeated request), so that
    a stream of one-off start SOCs cannot push out the roots every request reuses. A root with
    more than ``nodes`` rows is started anew. ``enabled = False`` keeps nothing (the tests'
    reference)."""

    def __init__(self, roots: int = 8, nodes: int = 512) -> None:
        self.roots, self.nodes = roots, nodes
        self.enabled = True
        # key -> [cost model, safety model, level, rows in it]; once asked / asked again
        self._by_key: OrderedDict[tuple[Any, ...], list[Any]] = OrderedDict()
        self._kept: OrderedDict[tuple[Any, ...], list[Any]] = OrderedDict()
        self.lock = threading.RLock()
        # each rule's contents as a number, so that a root's key hashes no nested fields (a
        # number is never given twice: a forgotten rule's contents get a new one)
        self._tokens: dict[tuple[Any, ...], int] = {}
        self._count = itertools.count()
        self._last: tuple[Any, int] | None = None  # the last rule asked and its number

    def _token(self, safety: Any) -> int:
        """The number of the rule's contents (:func:`_safety_key`; TypeError: not keyed)."""
        last = self._last
        if last is not None and last[0] is safety:
            return last[1]
        skey = _safety_key(safety)
        token = self._tokens.get(skey)
        if token is None:
            if len(self._tokens) >= 256:
                self._tokens.clear()
            token = self._tokens[skey] = next(self._count)
        self._last = (safety, token)
        return token

    def root(
        self, cost: CostModel, reserve_soc: float, ground_time_s: float, soc0: float, safety: Any
    ) -> list[Any] | None:
        """The shared root entry ``[cost, safety model, level, rows]`` of this key, or None
        when these chains are not shared (another cost model than the service's table model,
        a rule that cannot be keyed). The caller holds :attr:`lock`; each request asks a key
        once (:class:`ChainMemo`)."""
        if not self.enabled or type(cost) is not TableCostModel:
            return None
        try:
            skey = self._token(safety)
        except TypeError:
            return None
        key = (id(cost), float(reserve_soc), float(ground_time_s), float(soc0), skey)
        model = None if safety is None else safety.model
        entry = self._kept.get(key)
        if entry is None:
            entry = self._by_key.pop(key, None)
            if entry is None:  # asked for the first time
                entry = self._by_key[key] = [cost, model, {}, 0]
                while len(self._by_key) > self.roots:
                    self._by_key.popitem(last=False)
                return entry
            self._kept[key] = entry  # asked again by a later request
            while len(self._kept) > self.roots:
                self._kept.popitem(last=False)
        if entry[0] is not cost or entry[1] is not model or entry[3] > self.nodes:
            entry = self._kept[key] = [cost, model, {}, 0]
        self._kept.move_to_end(key)
        return entry

    def clear(self) -> None:
        with self.lock:
            self._by_key.clear()
            self._kept.clear()
