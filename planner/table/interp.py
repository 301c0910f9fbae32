"""Interpolation helpers of the ΔSOC table: the speed choice record, Hermite slopes, brackets."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from planner.types import BoolArray, FloatArray


@dataclass(frozen=True, slots=True)
class SpeedChoice:
    """A cruise speed for one task and what it costs.

    Attributes
    ----------
    speed_mps : float
        Cruise speed (both legs). [m/s]
    delta_soc : float
        ΔSOC of the task at that speed (on SOC_eff, rested start). [-]
    soc_end : float
        ``soc − delta_soc``. [-]
    hits_cutoff : bool
        The task reaches the battery's cut-off (battery-aware: a table cell of the
        interpolation stencil hit cut-off; classic: ``delta_soc ≥ soc``). The task cannot be
        completed from this SOC; ``delta_soc`` is then a lower bound.
    max_speed_mps : float
        Highest feasible speed for this payload within the table (ω ≤ ω_max). [m/s]
    """

    speed_mps: float
    delta_soc: float
    soc_end: float
    hits_cutoff: bool
    max_speed_mps: float = math.nan

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe dictionary."""
        return {
            "speed_mps": self.speed_mps,
            "delta_soc": self.delta_soc,
            "soc_end": self.soc_end,
            "hits_cutoff": self.hits_cutoff,
            "max_speed_mps": self.max_speed_mps,
        }


def hermite_slopes(x: FloatArray, u: FloatArray, valid: BoolArray, axis: int) -> FloatArray:
    """Finite-difference slopes du/dx along ``axis`` for a local cubic Hermite interpolant.

    Central differences where both neighbours are ``valid``; otherwise a 3-point (then 2-point)
    one-sided difference over valid nodes, so that a cell truncated by cut-off does not bend
    the interpolant of its valid neighbours. Nodes without a valid neighbour get slope 0.
    """
    u = np.moveaxis(u, axis, -1)
    ok = np.moveaxis(valid, axis, -1)
    n = x.shape[0]
    m = np.zeros_like(u)
    done = np.zeros(u.shape, dtype=bool)

    def take(mask: BoolArray, values: FloatArray, i: int) -> None:
        sel = mask & ~done[..., i]
        m[..., i] = np.where(sel, values, m[..., i])
        done[..., i] |= sel

    for i in range(n):
        if 0 < i < n - 1:
            take(
                ok[..., i - 1] & ok[..., i + 1],
                (u[..., i + 1] - u[..., i - 1]) / (x[i + 1] - x[i - 1]),
                i,
            )
        if i + 2 < n:
            h0, h1 = x[i + 1] - x[i], x[i + 2] - x[i + 1]
            fwd = (
                -(2 * h0 + h1) / (h0 * (h0 + h1)) * u[..., i]
                + (h0 + h1) / (h0 * h1) * u[..., i + 1]
                - h0 / (h1 * (h0 + h1)) * u[..., i + 2]
            )
            take(ok[..., i + 1] & ok[..., i + 2], fwd, i)
        if i - 2 >= 0:
            h0, h1 = x[i - 1] - x[i - 2], x[i] - x[i - 1]
            bwd = (
                h1 / (h0 * (h0 + h1)) * u[..., i - 2]
                - (h0 + h1) / (h0 * h1) * u[..., i - 1]
                + (2 * h1 + h0) / (h1 * (h0 + h1)) * u[..., i]
            )
            take(ok[..., i - 1] & ok[..., i - 2], bwd, i)
        if i + 1 < n:
            take(ok[..., i + 1], (u[..., i + 1] - u[..., i]) / (x[i + 1] - x[i]), i)
        if i - 1 >= 0:
            take(ok[..., i - 1], (u[..., i] - u[..., i - 1]) / (x[i] - x[i - 1]), i)
    return np.moveaxis(m, -1, axis)


def hermite_value(u0: Any, m0: Any, u1: Any, m1: Any, h: Any, t: Any) -> Any:
    """The cubic Hermite interpolant between two nodes: values ``u0``, ``u1``, slopes ``m0``,
    ``m1`` [value per unit of the axis], node spacing ``h`` and position ``t`` in [0, 1].

    Written once, in one order of operations, for floats and numpy arrays alike: the table's
    queries, the planner's scalar and batched paths and their tests rely on the same bits."""
    t2, t3 = t * t, t * t * t
    return (
        (2 * t3 - 3 * t2 + 1) * u0
        + (t3 - 2 * t2 + t) * h * m0
        + (-2 * t3 + 3 * t2) * u1
        + (t3 - t2) * h * m1
    )


def bracket(axis: FloatArray, x: float) -> tuple[int, float]:
    """Interval index i (axis[i] ≤ x ≤ axis[i+1]) and the fraction within it."""
    i = int(np.searchsorted(axis, x, side="right")) - 1
    i = min(max(i, 0), axis.shape[0] - 2)
    return i, (x - axis[i]) / (axis[i + 1] - axis[i])
