"""The executor's safety hooks (issue 13): the decision on the uncertain estimate, learning the
vehicle from each flight, a battery unlike its model, incidents in flight, no current reported.

:class:`SafetyMixin` is what :class:`api.executor.Executor` mixes in; its parts, by
responsibility:

* :mod:`api.executor.safety_memory` — the vehicle's safety state that outlives an execution
  (:class:`SafetyMemory`, persisted by :class:`StoreSafetyMemory`);
* :mod:`api.executor.anomaly` — a battery unlike its model latched as a NO-GO until the
  operator acknowledges it, and incidents in flight (:class:`IncidentError`);
* :mod:`api.executor.learning` — learning the consumption multiplier from each flight, the
  vehicle's own flown range, the charge count, and the current when none is reported.

Here: **before each re-plan** :meth:`SafetyMixin._safety_inputs` builds the
:class:`planner.safety.SafetyInputs`: the estimator's σ, the vehicle's consumption multiplier,
its own flown C-rate range (:meth:`_vehicle_model`) and a block while a battery anomaly is
latched and not acknowledged (``POST /v1/vehicles/{id}/battery-ack``).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from api.executor.anomaly import REARM_FRAC, IncidentError
from api.executor.learning import CHARGE_SIGMA_FRAC, LearningMixin, _Flight
from api.executor.safety_memory import SafetyMemory, StoreSafetyMemory
from planner.safety import (
    ConsumptionCorrection,
    SafetyInputs,
    estimate_sigma,
    inputs_from_state,
)
from planner.safety.learning import FLOWN_C_RATE_KEY, vehicle_range_model

__all__ = [
    "CHARGE_SIGMA_FRAC",
    "REARM_FRAC",
    "IncidentError",
    "SafetyMemory",
    "SafetyMixin",
    "StoreSafetyMemory",
    "_Flight",
]


class SafetyMixin(LearningMixin):
    """Mixed into :class:`api.executor.Executor`."""

    link: Any
    pack: Any
    table: Any
    reserve_soc: float
    safety_memory: SafetyMemory
    _emit: Any
    _estimator: Any

    def _safety_inputs(self, soc_std: float, task_id: Any) -> SafetyInputs:
        # Latch what the estimator sees first; then the same inputs the REST go/no-go builds
        # from the stored state (planner.safety.inputs_from_state), with the vehicle's own
        # range (its learned flights) on the cell envelope.
        self._check_anomaly(task_id)
        self._note_resistance()
        inputs = inputs_from_state(self._safety_state(), estimate_sigma(soc_std))
        model = self._vehicle_model(inputs.correction)
        return inputs if model is None else dataclasses.replace(inputs, model=model)

    def _note_resistance(self) -> None:
        """Keep the estimator's resistance factor in the vehicle's safety state, where the
        voltage-under-load check reads it on every path (``planner.safety.state``); saved
        when it moved by more than 1 %."""
        est = getattr(self._estimator, "estimate", None)
        g = float(getattr(est, "resistance_factor", math.nan)) if est is not None else math.nan
        if not math.isfinite(g):
            return
        state = self._safety_state()
        old = (state.get("resistance") or {}).get("factor")
        if old is not None and abs(float(old) - g) <= 0.01 * max(abs(float(old)), 1.0):
            return
        state["resistance"] = {
            "factor": g,
            "sigma": float(getattr(est, "resistance_sigma", 0.0) or 0.0),
        }
        self.safety_memory.save(state)

    def _vehicle_model(self, correction: ConsumptionCorrection) -> Any:
        """The table's model with the cell envelope this vehicle's own learned flights cover
        (:func:`planner.safety.learning.vehicle_range_model`); None: the table's model as
        it is, which :meth:`planner.safety.SafetyInputs.bind` fills in."""
        model = getattr(getattr(self, "table", None), "model", None)
        if model is None:
            return None
        flown = self._safety_state().get(FLOWN_C_RATE_KEY)
        return vehicle_range_model(model, flown, correction.flights)
