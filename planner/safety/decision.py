"""The go/no-go rule on an uncertain estimate (issue 13, item 2) and its other inputs.

GO only if, for the task at position ``i`` of a plan (0 = the next task)::

    soc_end − k·σ_i ≥ reserve,   σ_i² = σ_est² + (ε·ΣΔ_i)² + (i + 1)·σ_abs²

* ``σ_est`` — the estimator's σ of the start SOC (0 for an operator-given SOC);
* ``ε = σ_m/m`` — the relative model error of the vehicle's consumption multiplier
  (:mod:`planner.safety.learning`: :data:`~planner.safety.learning.DEFAULT_MODEL_ERROR_FRAC`
  before the first flight, shrinking as the flights confirm the model), applied to the
  corrected ΔSOC accumulated along the plan (one multiplier for all tasks: fully correlated);
* ``σ_abs`` — the battery model's own error per task (:data:`MODEL_ERROR_ABS_SOC`);
* the task's :class:`~planner.battery.envelope.Validity` must be in range (out of range:
  NO-GO with its reason — the conservative choice; no derating is applied);
* a block (an unacknowledged battery anomaly, a latched autopilot state) is a NO-GO for
  every task, with its reason;
* the voltage under load (:mod:`planner.safety.voltage`): the route simulated on the ECM from
  ``soc_start − k·σ_i`` with the motor power × the multiplier and the resistances × the
  factor the estimator has seen must stay above the cut-off plus
  :data:`~planner.safety.voltage.VOLTAGE_MARGIN_V` (a sag or a heavy airframe reaches the
  cut-off with SOC left, which the SOC rule cannot see).

``k``, ``σ`` and the margin are in every decision (:class:`planner.schedule.Decision`).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from planner.errors import ParameterError
from planner.safety.cost import CorrectedCostModel
from planner.safety.learning import ConsumptionCorrection
from planner.safety.validity import task_validities
from planner.safety.voltage import VOLTAGE_MARGIN_V, described, route_pieces, route_voltage

__all__ = ["DEFAULT_K_SIGMA", "MODEL_ERROR_ABS_SOC", "SafetyInputs", "SafetyPolicy"]

#: Default k [σ] (assumption: one-sided 97.7 % for a normal error).
DEFAULT_K_SIGMA = 2.0
#: Battery model error per task [1 SOC]: the fitted default pack is within 0.21 % SOC of the
#: DFN on 152 held-out flights, the curves-only fit within 1.6 % (docs/validation.md); 1 %
#: (assumption between the two).
MODEL_ERROR_ABS_SOC = 0.01
_UNSET: Any = object()


@dataclass(frozen=True, slots=True)
class SafetyPolicy:
    """The constants of the rule.

    Attributes
    ----------
    k_sigma : float
        ``k`` [σ].
    model_error_abs_soc : float
        ``σ_abs`` [1].
    enforce_validity : bool
        NO-GO out of the model's envelope (True) or only report it (False).
    voltage_margin_v : float
        Margin above the cut-off the minimum voltage under load must keep [V].
    enforce_voltage : bool
        NO-GO when the voltage under load is predicted below it (True) or only report it.
    voltage_screen : bool
        Try the closed-form lower bound of the voltage under load first
        (:mod:`planner.safety.voltage_bound`: the same decisions, the ECM run only where the
        bound does not clear the margin; False: always the ECM).
    """

    k_sigma: float = DEFAULT_K_SIGMA
    model_error_abs_soc: float = MODEL_ERROR_ABS_SOC
    enforce_validity: bool = True
    voltage_margin_v: float = VOLTAGE_MARGIN_V
    enforce_voltage: bool = True
    voltage_screen: bool = True

    def __post_init__(self) -> None:
        for name in ("k_sigma", "model_error_abs_soc", "voltage_margin_v"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ParameterError(f"{name} must be a finite number, got {v!r}")
            if v < 0.0:
                raise ParameterError(f"{name} must be ≥ 0, got {v!r}")


@dataclass(frozen=True, slots=True)
class SafetyInputs:
    """Everything the decision takes besides the ΔSOC table.

    Attributes
    ----------
    policy : SafetyPolicy
    sigma_soc : float
        σ of the start SOC (the estimator's) [1].
    correction : ConsumptionCorrection
        The vehicle's consumption multiplier.
    blocked_reason : str or None
        When set, every task is NO-GO with this reason (e.g. an unacknowledged anomaly).
    model : object or None
        The :class:`planner.table.DroneModel` the table was built for (for the validity and
        the voltage); filled in from the table by :meth:`bind` when None.
    resistance_factor : float
        The pack's resistance the estimator has seen, × nominal (for the voltage) [1].
    """

    policy: SafetyPolicy = field(default_factory=SafetyPolicy)
    sigma_soc: float = 0.0
    correction: ConsumptionCorrection = field(default_factory=ConsumptionCorrection)
    blocked_reason: str | None = None
    model: Any = None
    resistance_factor: float = 1.0

    def __post_init__(self) -> None:
        rf = self.resistance_factor
        if isinstance(rf, bool) or not isinstance(rf, int | float) or not math.isfinite(rf):
            raise ParameterError(f"resistance_factor must be a finite number, got {rf!r}")
        s = self.sigma_soc
        if isinstance(s, bool) or not isinstance(s, int | float) or not math.isfinite(s) or s < 0:
            raise ParameterError(f"sigma_soc must be a finite number ≥ 0, got {s!r}")
        if not isinstance(self.correction, ConsumptionCorrection):
            raise ParameterError("correction must be a ConsumptionCorrection")

    def bind(self, cost: Any) -> tuple[Any, SafetyInputs]:
        """The cost model with the multiplier applied, and these inputs with the model of
        ``cost``'s table filled in. A multiplier of exactly 1 (no vehicle, or one whose flights
        matched the model) leaves the cost model as it is: the same ΔSOC, and the planner's
        fast paths on the table stay in use."""
        model = self.model
        if model is None:
            table = getattr(cost, "table", None)
            model = getattr(table, "model", None)
        bound = dataclasses.replace(self, model=model)
        if self.correction.multiplier == 1.0:
            return cost, bound
        return CorrectedCostModel(cost, self.correction.multiplier), bound

    def sigma_at(self, position: int, cumulative_delta_soc: float) -> float:
        """``σ_i`` of the module docstring [1]."""
        eps = self.correction.relative_sigma
        return math.sqrt(
            self.sigma_soc**2
            + (eps * cumulative_delta_soc) ** 2
            + (position + 1) * self.policy.model_error_abs_soc**2
        )

    def validities(self, details: Sequence[Any], tasks: Sequence[Any]) -> list[Any]:
        """The validity of each predicted row (None where a row has no prediction or no
        model is bound): one vectorised bound for the whole plan
        (:func:`planner.safety.validity.task_validities`)."""
        out: list[Any] = [None] * len(details)
        if self.model is None:
            return out
        idx = [
            i for i, d in enumerate(details) if d.soc_end is not None and d.speed_mps is not None
        ]
        found = task_validities(
            self.model,
            [float(tasks[i].payload_kg) for i in idx],
            [float(tasks[i].distance_m) for i in idx],
            [float(details[i].speed_mps) for i in idx],
            [float(details[i].soc_end) for i in idx],
            self.correction.multiplier,
        )
        for i, v in zip(idx, found, strict=True):
            out[i] = v
        return out

    def adjust_all(
        self, details: Sequence[Any], tasks: Sequence[Any], cumulative_delta_soc: Sequence[float]
    ) -> list[Any]:
        """:meth:`adjust` every row of a plan (row ``i`` at position ``i``); the validity and
        the profile pieces of the voltage forecast computed for all rows at once."""
        validity = self.validities(details, tasks)
        pieces = self.pieces(details, tasks)
        return [
            self.adjust(d, t, i, c, validity=v, pieces=p)
            for i, (d, t, c, v, p) in enumerate(
                zip(details, tasks, cumulative_delta_soc, validity, pieces, strict=True)
            )
        ]

    def pieces(self, details: Sequence[Any], tasks: Sequence[Any]) -> list[Any]:
        """The profile pieces of every predicted row, each as a function that returns them
        (None where a row has no prediction): the first one called computes all rows at once
        (:func:`route_pieces`: one segment table for the plan), so a plan whose forecasts are
        all remembered computes none. A row with no batched pieces is profiled alone by its
        forecast."""
        out: list[Any] = [None] * len(details)
        if self.model is None:
            return out
        idx = [
            i for i, d in enumerate(details) if d.soc_end is not None and d.speed_mps is not None
        ]
        batch: list[list[Any]] = []
        model = self.model

        def row(pos: int) -> Any:
            if not batch:
                try:
                    ws = [float(tasks[i].payload_kg) for i in idx]
                    ds = [float(tasks[i].distance_m) for i in idx]
                    vs = [float(details[i].speed_mps) for i in idx]
                except (AttributeError, TypeError, ValueError):
                    batch.append([None] * len(idx))
                else:
                    batch.append(route_pieces(model, ws, ds, vs))
            return batch[0][pos]

        for pos, i in enumerate(idx):
            out[i] = functools.partial(row, pos)
        return out

    def adjust(
        self,
        detail: Any,
        task: Any,
        position: int,
        cumulative_delta_soc: float,
        *,
        validity: Any = _UNSET,
        pieces: Any = None,
    ) -> Any:
        """Apply the rule to one :class:`planner.schedule.Decision` of a plan row
        (``validity``: precomputed by :meth:`validities`; default: computed here; ``pieces``:
        the row's profile pieces for the voltage forecast, or a function returning them, from
        :meth:`pieces`)."""
        pol = self.policy
        k = pol.k_sigma
        corr = self.correction
        if detail.soc_end is None or detail.speed_mps is None:
            reason = detail.reason
            if self.blocked_reason:
                reason = f"{self.blocked_reason}; {reason}"
            return detail.ruled(
                detail.go, reason, detail.margin_soc, k, detail.sigma_soc, detail.validity,
                corr.multiplier, corr.sigma,
            )  # fmt: skip
        if validity is _UNSET:
            validity = self.validities([detail], [task])[0]
        sigma = self.sigma_at(position, cumulative_delta_soc)
        margin = float(detail.soc_end) - k * sigma - detail.reserve_soc
        numbers = (
            f"end SOC {detail.soc_end:.3f} − {k:g}·σ {sigma:.3f} = "
            f"{detail.soc_end - k * sigma:.3f} vs reserve {detail.reserve_soc:.3f} "
            f"(margin {margin:+.3f}); {corr.describe()}"
        )
        go = bool(detail.go)
        out_of_range = validity is not None and not validity.in_range and pol.enforce_validity
        if self.blocked_reason:
            go, reason = False, f"{self.blocked_reason} ({numbers})"
        elif out_of_range:  # the prediction itself is not to be trusted: say so first
            extra = "" if detail.go else f"{detail.reason}; "
            go, reason = False, f"model out of range: {validity.reason}; {extra}{numbers}"
        elif not detail.go:
            reason = f"{detail.reason}; {numbers}"
        elif margin < 0.0:
            go, reason = False, f"uncertain: {numbers}"
        else:
            reason = numbers
            if validity is not None:
                reason += f"; {validity.reason}"
        volt = None
        if go and self.model is not None:
            volt = route_voltage(
                self.model, task, float(detail.speed_mps), float(detail.soc_start) - k * sigma,
                corr.multiplier, self.resistance_factor, pol.voltage_margin_v,
                screen=pol.voltage_screen, pieces=pieces,
            )  # fmt: skip
            if volt is not None and not volt.ok and pol.enforce_voltage:
                go, reason = False, f"voltage: {described(volt)}; {numbers}"
            elif volt is not None:
                reason += f"; {described(volt)}"
        return detail.ruled(
            go, reason, margin, k, sigma, validity, corr.multiplier, corr.sigma, volt
        )
