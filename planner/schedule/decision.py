"""Go/no-go of one task from one start SOC: the paper's rule and its :class:`Decision`.

GO when the predicted end SOC is at or above the reserve and the battery does not reach
cut-off during the task; otherwise NO-GO with the reason and the margin
``soc_end − reserve_soc``. The uncertain-estimate rule of :mod:`planner.safety` takes a
:class:`Decision` of this rule and tightens it (``soc_end − k·σ ≥ reserve``, the validity
envelope, a latched block); the fields it adds are part of :class:`Decision`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from planner.errors import ParameterError
from planner.schedule.cost import CostModel
from planner.schedule.tasks import Task

__all__ = [
    "DEFAULT_RESERVE_SOC",
    "GO",
    "NO_GO",
    "Decision",
    "check_soc",
    "decide",
    "go_no_go_cost",
    "no_prediction",
]

#: Default reserve: GO only if at least 10 % effective SOC is predicted after the task (issue 4).
DEFAULT_RESERVE_SOC = 0.10
GO = "GO"
NO_GO = "NO-GO"


def check_soc(name: str, value: float, *, upper_open: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ParameterError(f"{name} must be a number in [0, 1], got {value!r}")
    v = float(value)
    if not math.isfinite(v) or v < 0.0 or v > 1.0 or (upper_open and v >= 1.0):
        interval = "[0, 1)" if upper_open else "[0, 1]"
        raise ParameterError(f"{name} must be a fraction in {interval}, got {value!r}")
    return v


@dataclass(frozen=True, slots=True)
class Decision:
    """Go/no-go for one task from one start SOC (battery-aware model).

    Attributes
    ----------
    go : bool
        True if the task may start.
    reason : str
        Why, with the numbers.
    margin_soc : float or None
        ``soc_end − reserve_soc`` (negative for NO-GO); None without a prediction. [1]
    soc_start, soc_end, delta_soc : float or None
        Start SOC, predicted end SOC and drop at ``speed_mps``. [1]
    speed_mps : float or None
        Battery-aware best speed. [m/s]
    hits_cutoff : bool
        True if the battery reaches cut-off during the task.
    reserve_soc : float
        The reserve the decision used. [1]
    k_sigma, sigma_soc : float
        With a safety rule (:class:`planner.safety.SafetyInputs`): the decision needs
        ``soc_end − k_sigma·sigma_soc ≥ reserve_soc`` and ``margin_soc`` is that difference;
        0 without one (the paper's rule). [σ], [1]
    validity : Validity or None
        The task against its model's envelope (:mod:`planner.battery.envelope`); None when
        not checked.
    multiplier, multiplier_sigma : float
        The vehicle's consumption multiplier applied to ``delta_soc`` and its σ. [1]
    voltage : VoltageForecast or None
        The minimum voltage under load along the task (:mod:`planner.safety.voltage`);
        None when not checked.
    """

    go: bool
    reason: str
    margin_soc: float | None
    soc_start: float | None
    soc_end: float | None
    delta_soc: float | None
    speed_mps: float | None
    hits_cutoff: bool
    reserve_soc: float
    k_sigma: float = 0.0
    sigma_soc: float = 0.0
    validity: Any = None
    multiplier: float = 1.0
    multiplier_sigma: float = 0.0
    voltage: Any = None

    @property
    def decision(self) -> str:
        """``"GO"`` or ``"NO-GO"``."""
        return GO if self.go else NO_GO

    def ruled(
        self,
        go: bool,
        reason: str,
        margin_soc: float | None,
        k_sigma: float,
        sigma_soc: float,
        validity: Any,
        multiplier: float,
        multiplier_sigma: float,
        voltage: Any = None,
    ) -> Decision:
        """This prediction decided by another rule (:meth:`planner.safety.SafetyInputs.adjust`):
        ``dataclasses.replace`` of those fields, without its per-call introspection."""
        return Decision(
            go,
            reason,
            margin_soc,
            self.soc_start,
            self.soc_end,
            self.delta_soc,
            self.speed_mps,
            self.hits_cutoff,
            self.reserve_soc,
            k_sigma,
            sigma_soc,
            validity,
            multiplier,
            multiplier_sigma,
            voltage,
        )


def decide(
    soc_start: float,
    soc_end: float,
    delta_soc: float,
    speed_mps: float,
    hits_cutoff: bool,
    reserve_soc: float,
    *,
    go_reason: bool = True,
) -> Decision:
    """The go/no-go rule on one prediction (see the module docstring). ``go_reason=False``
    leaves a GO's reason empty: for a row that a safety rule decides next, which gives a GO
    row its own reason (:meth:`planner.safety.SafetyInputs.adjust`)."""
    margin = soc_end - reserve_soc
    if hits_cutoff:
        go, reason = (
            False,
            (
                f"battery reaches cut-off during the task (start SOC {soc_start:.3f}, drop "
                f"{delta_soc:.3f} until cut-off)"
            ),
        )
    elif margin < 0.0:
        go, reason = (
            False,
            (f"end SOC {soc_end:.3f} below reserve {reserve_soc:.3f} (margin {margin:+.3f})"),
        )
    elif not go_reason:
        go, reason = True, ""
    else:
        go, reason = (
            True,
            (f"end SOC {soc_end:.3f} ≥ reserve {reserve_soc:.3f} (margin {margin:+.3f})"),
        )
    return Decision(
        go, reason, margin, soc_start, soc_end, delta_soc, speed_mps, hits_cutoff, reserve_soc
    )


def no_prediction(soc_start: float | None, reason: str, reserve_soc: float) -> Decision:
    return Decision(False, reason, None, soc_start, None, None, None, False, reserve_soc)


def go_no_go_cost(
    cost: CostModel,
    payload_kg: float,
    distance_m: float,
    soc: float,
    reserve_soc: float = DEFAULT_RESERVE_SOC,
) -> Decision:
    """Go/no-go of one task from ``soc`` on a :class:`CostModel`.

    See :func:`planner.schedule.go_no_go`.
    """
    soc = check_soc("soc", soc)
    reserve_soc = check_soc("reserve_soc", reserve_soc, upper_open=True)
    task = Task("task", payload_kg, distance_m)
    cost.check_task(task)
    low, high = cost.soc_range
    if soc < low - 1e-12:
        return no_prediction(
            soc,
            f"start SOC {soc:.3f} is below the lowest SOC the model predicts from ({low:.3f})",
            reserve_soc,
        )
    choice = cost.best_speed(payload_kg, distance_m, min(soc, high))
    return decide(
        soc,
        float(choice.soc_end),
        float(choice.delta_soc),
        float(choice.speed_mps),
        bool(choice.hits_cutoff),
        reserve_soc,
    )
