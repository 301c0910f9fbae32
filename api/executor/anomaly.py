"""The executor's watch on the battery and the flight (issue 13, item 4): a battery unlike its
model is latched as a NO-GO until the operator acknowledges it, and an incident in flight (a
cut-off, a collapse, the link lost at low voltage) fails the execution with its reason.

* :meth:`AnomalyMixin._check_anomaly` (before each re-plan, and after each flight with the
  capacity that flight showed) turns the estimator's resistance factor and capacity into
  findings (:func:`planner.safety.battery_anomaly`) and latches the cause
  (:func:`planner.safety.latch_anomaly`: "battery behaves unlike its model: R 4.0× nominal"
  after a sag, "capacity 0.52× nominal" after a fade) in the vehicle's safety memory
  (``POST /v1/vehicles/{id}/battery-ack`` acknowledges it).
* :meth:`AnomalyMixin._watch_incident` feeds :class:`planner.safety.IncidentDetector`;
  :class:`IncidentError` ends the execution with the incident's words, not a timeout.
"""

from __future__ import annotations

from typing import Any

from api.executor.safety_memory import SafetyStateMixin
from api.link import LinkError
from planner.safety import IncidentDetector, battery_anomaly, blocked_reason, latch_anomaly
from planner.safety.anomaly import REARM_FRAC

__all__ = ["REARM_FRAC", "AnomalyMixin", "IncidentError"]


class IncidentError(LinkError):
    """The vehicle's flight ended in an incident (cut-off, collapse, link lost when low)."""


class AnomalyMixin(SafetyStateMixin):
    """Mixed into :class:`api.executor.safety.SafetyMixin`."""

    pack: Any
    _emit: Any
    _estimator: Any

    def _check_anomaly(self, task_id: Any, extra: list[Any] | None = None) -> str | None:
        """Latch a battery anomaly seen by the estimator (or in ``extra``, e.g. the capacity a
        flight showed); the block reason while it is not acknowledged.

        Which finding is latched and named is :func:`planner.safety.latch_anomaly`'s: the
        cause (a raised R before a low capacity), the others of the same check beside it."""
        state = self._safety_state()
        est = getattr(self._estimator, "estimate", None)
        if est is not None and self.pack is not None:
            found = list(extra or []) + battery_anomaly(
                float(getattr(est, "resistance_factor", 1.0)),
                float(getattr(est, "resistance_sigma", 0.0)),
                float(getattr(est, "capacity_ah", self.pack.capacity_ah)),
                float(getattr(est, "capacity_sigma_ah", 0.0)),
                float(self.pack.capacity_ah),
            )
            doc = latch_anomaly(state.get("anomaly"), found)
            if doc is not None:
                state["anomaly"] = doc
                self.safety_memory.save(state)
                self._emit(
                    "battery_anomaly",
                    f"{doc['message']}: NO-GO until the operator acknowledges it "
                    "(POST /v1/vehicles/{id}/battery-ack)",
                    task_id=task_id,
                    decision="NO-GO",
                    anomaly_kind=doc["kind"],
                    factor=doc["factor"],
                    factor_sigma=doc["sigma"],
                    also=doc["also"],
                )
        return blocked_reason(state)

    def _watch_incident(self, now: float, snap: Any, phase: str) -> None:
        det: IncidentDetector | None = getattr(self, "_incident", None)
        if det is None:
            return
        inc = det.sample(
            now,
            armed=bool(snap.armed),
            voltage_v=snap.battery_voltage_v,
            altitude_m=snap.rel_alt_m,
            descending_commanded=phase == "destination" or snap.landed_state == 4,
        )
        if inc is not None:
            self._raise_incident(inc)

    def _watch_silence(self, now: float) -> None:
        det: IncidentDetector | None = getattr(self, "_incident", None)
        if det is not None:
            inc = det.silence(now)
            if inc is not None:
                self._raise_incident(inc)

    def _raise_incident(self, inc: Any) -> None:
        f = getattr(self, "_flight", None)
        task_id = None if f is None else f.task_id
        self._emit("incident", inc.message, task_id=task_id, decision="FAILED", incident=inc.kind)
        raise IncidentError(f"incident during task {task_id!r}: {inc.message}")
