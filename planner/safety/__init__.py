"""A GO that stays safe when the battery or the drone is not what the model says (issue 13).

One place takes everything a decision depends on besides the ΔSOC table and returns GO/NO-GO
with its reasons; the planner, the REST go/no-go and the executor use it alike:

* :mod:`planner.safety.learning` — a per-vehicle consumption multiplier with its uncertainty,
  updated after each flight from measured against predicted ΔSOC (a scalar Kalman step);
* :mod:`planner.safety.validity` — each planned task's peak per-cell C-rate against the cell
  model's envelope (:mod:`planner.battery.envelope`);
* :mod:`planner.safety.decision` — :class:`SafetyInputs`: the rule *GO only if
  ``soc_end − k·σ ≥ reserve``*, σ from the estimator and the model error, the envelope, and a
  block (an unacknowledged battery anomaly);
* :mod:`planner.safety.state` — a vehicle's stored safety document → those inputs, the same
  way for the executor and the REST go/no-go;
* :mod:`planner.safety.voltage` — the minimum voltage under load along a route on the ECM
  (the learned power, the resistance seen) against the cut-off plus a margin; the vehicle's
  own voltage under load as an anchor in :mod:`planner.safety.voltage_anchor`, the route's
  constant-power pieces in :mod:`planner.safety.voltage_pieces` (both re-exported by it);
* :mod:`planner.safety.options` — in flight: go on, RTL with the parcel or stay at the
  destination, compared by their predicted end SOC and voltage;
* :mod:`planner.safety.anomaly` — a battery unlike its model (resistance, capacity) from the
  estimator's joint states, and in-flight incidents (cut-off, collapse, link lost when low).

Pure computation: no I/O. See docs/safety.md.
"""

from planner.safety.anomaly import (
    BatteryAnomaly,
    Incident,
    IncidentDetector,
    battery_anomaly,
    capacity_from_flight,
    latch_anomaly,
)
from planner.safety.cost import CorrectedCostModel
from planner.safety.decision import SafetyInputs, SafetyPolicy
from planner.safety.learning import (
    DEFAULT_MODEL_ERROR_FRAC,
    ConsumptionCorrection,
    CorrectionUpdate,
    update_correction,
)
from planner.safety.state import (
    blocked_reason,
    correction_from_state,
    estimate_sigma,
    inputs_from_state,
    resistance_from_state,
)
from planner.safety.validity import peak_cell_c_rate_bound, task_validity

__all__ = [
    "DEFAULT_MODEL_ERROR_FRAC",
    "BatteryAnomaly",
    "ConsumptionCorrection",
    "CorrectedCostModel",
    "CorrectionUpdate",
    "Incident",
    "IncidentDetector",
    "SafetyInputs",
    "SafetyPolicy",
    "battery_anomaly",
    "blocked_reason",
    "capacity_from_flight",
    "correction_from_state",
    "estimate_sigma",
    "inputs_from_state",
    "latch_anomaly",
    "peak_cell_c_rate_bound",
    "resistance_from_state",
    "task_validity",
    "update_correction",
]
