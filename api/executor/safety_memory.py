"""A vehicle's safety state that outlives an execution: its learned consumption multiplier,
the C-rate its flights covered and a latched battery anomaly (issue 13)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from planner.safety import ConsumptionCorrection, correction_from_state

__all__ = ["SafetyMemory", "SafetyStateMixin", "StoreSafetyMemory"]


class SafetyMemory:
    """Per-vehicle safety state that outlives an execution (in memory; see
    :class:`StoreSafetyMemory` for the persisted one). The document::

        {"correction": {...}, "anomaly": {"kind", "factor", "message", "acknowledged",
         "acknowledged_factor"} | None}
    """

    def __init__(self, doc: Mapping[str, Any] | None = None) -> None:
        self.doc: dict[str, Any] = dict(doc or {})

    def load(self) -> dict[str, Any]:
        return dict(self.doc)

    def save(self, doc: Mapping[str, Any]) -> None:
        self.doc = dict(doc)


class StoreSafetyMemory(SafetyMemory):
    """The vehicle's safety state in the store (``api.store.Store.vehicle_safety``)."""

    def __init__(self, store: Any, vehicle_id: str) -> None:
        super().__init__(None)
        self.store = store
        self.vehicle_id = vehicle_id

    def load(self) -> dict[str, Any]:
        return dict(self.store.get_vehicle_safety(self.vehicle_id) or {})

    def save(self, doc: Mapping[str, Any]) -> None:
        self.store.put_vehicle_safety(self.vehicle_id, dict(doc))


class SafetyStateMixin:
    """Reads the vehicle's safety state (the executor's safety mixins share it)."""

    safety_memory: SafetyMemory

    def _safety_state(self) -> dict[str, Any]:
        return self.safety_memory.load()

    def _correction(self) -> ConsumptionCorrection:
        return correction_from_state(self._safety_state())
