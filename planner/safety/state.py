"""A vehicle's persisted safety state → the inputs of the decision, one way for every caller.

The executor (before each re-plan) and the REST go/no-go (``POST /v1/plans`` and
``POST /v1/go-no-go`` with a ``vehicle_id``) both turn the same stored document into
:class:`~planner.safety.SafetyInputs` with :func:`inputs_from_state`, so the same vehicle state
gives the same GO/NO-GO with the same numbers on every path. The document (written by the
executor, ``api.executor.safety``)::

    {"correction": {"multiplier", "sigma", "flights"},
     "anomaly": {"kind", "factor", "sigma", "message", "acknowledged",
                 "acknowledged_factor"} | None,
     "resistance": {"factor", "sigma"}}   # the estimator's last resistance factor

The resistance factor (× the model's, never below 1) drives the voltage-under-load check
(:mod:`planner.safety.voltage`); a latched resistance anomaly's factor counts as well.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from planner.safety.decision import SafetyInputs, SafetyPolicy
from planner.safety.learning import ConsumptionCorrection

__all__ = [
    "UNKNOWN_SIGMA_SOC",
    "blocked_reason",
    "correction_from_state",
    "estimate_sigma",
    "inputs_from_state",
    "resistance_from_state",
]

#: σ of the start SOC used when the estimator gives none (NaN, negative) [1] (assumption: a
#: tenth of the pack, far wider than any EKF estimate, so such a start SOC is rarely a GO).
UNKNOWN_SIGMA_SOC = 0.1


def correction_from_state(state: Mapping[str, Any] | None) -> ConsumptionCorrection:
    """The vehicle's consumption multiplier (the prior before its first learned flight)."""
    doc = (state or {}).get("correction")
    return ConsumptionCorrection() if not doc else ConsumptionCorrection.from_dict(doc)


def blocked_reason(state: Mapping[str, Any] | None) -> str | None:
    """The NO-GO reason of a latched battery anomaly the operator has not acknowledged
    (``POST /v1/vehicles/{id}/battery-ack``), else None."""
    latched = (state or {}).get("anomaly")
    if latched and not latched.get("acknowledged"):
        return f"{latched.get('message')} (not acknowledged by the operator)"
    return None


def resistance_from_state(state: Mapping[str, Any] | None) -> float:
    """The pack's resistance × nominal the vehicle has shown (≥ 1): the larger of the
    estimator's last factor (``"resistance"``) and a latched resistance anomaly's."""
    doc = state or {}
    found = [1.0]
    r = doc.get("resistance") or {}
    a = doc.get("anomaly") or {}
    for v in (r.get("factor"), a.get("factor") if a.get("kind") == "resistance" else None):
        if v is None:
            continue
        try:
            x = float(v)
        except (TypeError, ValueError):
            continue
        if math.isfinite(x):
            found.append(x)
    return max(found)


def estimate_sigma(soc_std: float | None) -> float:
    """σ of an estimated start SOC [1]: the estimator's, or :data:`UNKNOWN_SIGMA_SOC` when it
    gives none usable."""
    if soc_std is None:
        return UNKNOWN_SIGMA_SOC
    s = float(soc_std)
    return s if math.isfinite(s) and s >= 0.0 else UNKNOWN_SIGMA_SOC


def inputs_from_state(
    state: Mapping[str, Any] | None,
    sigma_soc: float,
    *,
    policy: SafetyPolicy | None = None,
) -> SafetyInputs:
    """:class:`SafetyInputs` of a vehicle from its stored safety document.

    Parameters
    ----------
    state : mapping or None
        The vehicle's safety document (None: a vehicle that has not flown, or no vehicle:
        the prior multiplier, nothing latched).
    sigma_soc : float
        σ of the start SOC [1]: the estimator's (:func:`estimate_sigma`), 0 for an
        operator-given SOC.
    policy : SafetyPolicy, optional
        k and the per-task model error (default :class:`SafetyPolicy`).
    """
    return SafetyInputs(
        policy=SafetyPolicy() if policy is None else policy,
        sigma_soc=float(sigma_soc),
        correction=correction_from_state(state),
        blocked_reason=blocked_reason(state),
        resistance_factor=resistance_from_state(state),
    )
