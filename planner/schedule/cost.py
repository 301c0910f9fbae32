"""What the scheduler needs from a ΔSOC model, and a closed-form model to test it with.

The scheduler asks one question per task: *starting a task of payload w and distance d at
effective SOC s, which speed costs the least charge, how much, and does the battery reach
cut-off?* (seed paper, Section VI-C3: v_opt = argmin_v T(v | w, d, SOC)). :class:`CostModel`
is that question as a protocol, in a scalar form (:meth:`CostModel.best_speed`, for plans) and a
vectorised form (:meth:`CostModel.best_end_soc`, for the subset dynamic programme of the
``optimal`` policy and for sorties). The ΔSOC table (:class:`planner.table.SocTable`) is adapted to
it by :class:`planner.schedule.table_cost.TableCostModel`.

:class:`AnalyticCostModel` is a closed-form stand-in, *not* a physical model: its ΔSOC is the
energy of a simple hover-plus-drag drone divided by the pack energy, inflated at low SOC by a
factor ``1 + α (1 − s)²``. It lets the algorithms be tested against hand computations and brute
force independently of the battery engine.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from planner.errors import OutOfTableError, ParameterError
from planner.schedule.tasks import Task
from planner.types import BoolArray, FloatArray

__all__ = ["AnalyticCostModel", "CostModel", "SpeedChoiceLike", "TaskCost"]


@runtime_checkable
class SpeedChoiceLike(Protocol):
    """The answer to one best-speed query (fits :class:`planner.table.SpeedChoice`)."""

    @property
    def speed_mps(self) -> float: ...

    @property
    def delta_soc(self) -> float: ...

    @property
    def soc_end(self) -> float: ...

    @property
    def hits_cutoff(self) -> bool: ...


@dataclass(frozen=True, slots=True)
class TaskCost:
    """A best-speed answer of a :class:`CostModel` (same fields as ``SpeedChoice``).

    Attributes
    ----------
    speed_mps : float
        Horizontal speed with the smallest ΔSOC. [m/s]
    delta_soc : float
        Effective-SOC drop of the task at that speed. [1]
    soc_end : float
        ``soc − delta_soc``. [1]
    hits_cutoff : bool
        True if the battery reaches its cut-off voltage during the task.
    """

    speed_mps: float
    delta_soc: float
    soc_end: float
    hits_cutoff: bool


@runtime_checkable
class CostModel(Protocol):
    """The ΔSOC model the scheduler plans with.

    Contract: for every task the model accepts (:meth:`check_task` does not raise) and every
    start SOC in :attr:`soc_range`, ``best_end_soc(w, d, [s])`` equals
    ``(best_speed(w, d, s).soc_end, best_speed(w, d, s).hits_cutoff)``.

    The ``optimal`` and ``worst`` policies are exact under the *monotonicity condition*: for every
    task, ``best_speed(w, d, s).soc_end`` is non-decreasing in ``s`` and ``hits_cutoff`` does not
    switch on when ``s`` rises (see :func:`planner.schedule.order.check_monotonicity`).
    """

    @property
    def content_hash(self) -> str:
        """Identifies the model (the table's content hash). [-]"""
        ...

    @property
    def soc_range(self) -> tuple[float, float]:
        """Lowest and highest start SOC the model predicts from. [1]"""
        ...

    def check_task(self, task: Task) -> None:
        """Raise :class:`ParameterError` / :class:`OutOfTableError` naming the task and field
        when the model cannot predict it (payload not liftable, distance outside the table)."""
        ...

    def best_speed(
        self, payload_kg: float, distance_m: float, soc: float, *, classic: bool = False
    ) -> SpeedChoiceLike:
        """Best speed of one task started at ``soc`` (classic: the linear model's)."""
        ...

    def best_end_soc(
        self, payload_kg: float, distance_m: float, soc: FloatArray
    ) -> tuple[FloatArray, BoolArray]:
        """Vectorised battery-aware ``(soc_end, hits_cutoff)`` at the best speed per start SOC.

        Start SOCs outside :attr:`soc_range` give ``soc_end = NaN`` and ``hits_cutoff = True``.
        """
        ...


G_MPS2 = 9.81


@dataclass(frozen=True, slots=True)
class AnalyticCostModel:
    """Closed-form ΔSOC model for tests, benchmarks and examples (not a physical model).

    Power of the drone carrying ``w`` at speed ``v`` (assumption, chosen for shape only)::

        P(w, v) = p_hover_w · ((m + w) / m)^1.5 + k_drag · v³          [W]

    Energy of one delivery (out with ``w``, back empty, climb and descent of ``t_vertical_s``
    each at hover power, cf. seed eq. 11)::

        E = (P(w, v) + P(0, v)) · d / v + 2 t_v (P(w, 0) + P(0, 0))      [J]

    Classic ΔSOC is ``E / (η · E_pack)``. The battery-aware ΔSOC grows as the start SOC ``s``
    falls, the more so the higher the load (losses rise with current and with the resistance at
    low SOC): ``Δ(s) = Δ_classic · (1 + alpha · (1 − s)² · P̄ / p_hover_w)`` with
    ``P̄ = (P(w, v) + P(0, v)) / 2``. The battery reaches cut-off when ``s − Δ(s) < soc_floor``,
    and the drop is then truncated at ``s − soc_floor`` (the table does the same: the simulation
    stops at cut-off). The end SOC ``s − Δ(s)`` has slope ``1 + 2 α Δ_classic (1 − s) P̄/p_h > 0``,
    so the monotonicity condition holds.

    A speed is feasible when ``v ≤ v_max(w) = v_max_empty_mps − v_drop_mps_per_kg · w``;
    a payload above ``max_payload_kg`` cannot be lifted.
    """

    p_hover_w: float = 60.0
    mass_kg: float = 1.0
    k_drag: float = 0.04
    t_vertical_s: float = 40.0 / 3.0
    pack_energy_j: float = 55.5 * 3600.0
    efficiency: float = 0.9
    alpha: float = 0.6
    soc_floor: float = 0.0
    speeds_mps: tuple[float, ...] = tuple(float(v) for v in range(1, 12))
    max_payload_kg: float = 0.5
    max_distance_m: float = 2000.0
    v_max_empty_mps: float = 11.0
    v_drop_mps_per_kg: float = 8.0
    soc_min: float = 0.05
    _speeds: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("p_hover_w", "mass_kg", "pack_energy_j", "efficiency", "max_distance_m"):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0:
                raise ParameterError(f"{name} must be a finite number > 0, got {value!r}")
        if self.alpha < 0 or self.k_drag < 0:
            raise ParameterError("alpha and k_drag must be ≥ 0")
        if not 0.0 <= self.soc_min < 1.0:
            raise ParameterError(f"soc_min must be in [0, 1), got {self.soc_min}")
        if not self.speeds_mps or min(self.speeds_mps) <= 0:
            raise ParameterError("speeds_mps must hold speeds > 0")
        object.__setattr__(self, "_speeds", np.asarray(self.speeds_mps, dtype=np.float64))

    @property
    def content_hash(self) -> str:
        return f"analytic:{hash((self.p_hover_w, self.k_drag, self.alpha, self.soc_floor)):x}"

    @property
    def soc_range(self) -> tuple[float, float]:
        return (self.soc_min, 1.0)

    def check_task(self, task: Task) -> None:
        if task.payload_kg > self.max_payload_kg:
            raise ParameterError(
                f"task {task.id!r}: payload_kg {task.payload_kg} kg cannot be lifted "
                f"(maximum {self.max_payload_kg} kg)"
            )
        if task.distance_m > self.max_distance_m:
            raise OutOfTableError(
                f"task {task.id!r}: distance_m {task.distance_m} m is outside the model's range "
                f"(0, {self.max_distance_m}] m"
            )

    def _power_w(self, payload_kg: float, speed_mps: FloatArray) -> FloatArray:
        lift = self.p_hover_w * ((self.mass_kg + payload_kg) / self.mass_kg) ** 1.5
        return np.asarray(lift + self.k_drag * speed_mps**3, dtype=np.float64)

    def classic_delta(self, payload_kg: float, distance_m: float) -> FloatArray:
        """Classic ΔSOC per speed of :attr:`speeds_mps`; NaN where the speed is infeasible. [1]"""
        v = self._speeds
        zero = np.zeros(1)
        energy_j = (self._power_w(payload_kg, v) + self._power_w(0.0, v)) * distance_m / v
        energy_j = energy_j + 2 * self.t_vertical_s * float(
            (self._power_w(payload_kg, zero) + self._power_w(0.0, zero))[0]
        )
        delta = energy_j / (self.efficiency * self.pack_energy_j)
        v_max = self.v_max_empty_mps - self.v_drop_mps_per_kg * payload_kg
        return np.where(v <= v_max + 1e-12, delta, np.nan)

    def _aware(
        self, payload_kg: float, distance_m: float, soc: FloatArray
    ) -> tuple[FloatArray, FloatArray, BoolArray, BoolArray]:
        """(delta[M], speed[M], hits[M], in_range[M]) at the best speed for each start SOC."""
        dc = self.classic_delta(payload_kg, distance_m)  # (V,)
        load = (self._power_w(payload_kg, self._speeds) + self._power_w(0.0, self._speeds)) / (
            2.0 * self.p_hover_w
        )
        s = np.asarray(soc, dtype=np.float64)
        raw = (dc * load)[:, None] * (self.alpha * (1.0 - s[None, :]) ** 2)
        raw = dc[:, None] + raw  # (V, M)
        hits = s[None, :] - raw < self.soc_floor
        delta = np.where(hits, s[None, :] - self.soc_floor, raw)
        # Best speed: smallest drop among speeds that do not reach cut-off; if every speed does,
        # the smallest drop among all (the task fails either way).
        ok: BoolArray = np.isfinite(delta) & ~hits
        any_ok: BoolArray = np.asarray(ok.any(axis=0), dtype=np.bool_)
        score = np.where(ok | (~any_ok[None, :] & np.isfinite(delta)), delta, np.inf)
        idx = np.argmin(score, axis=0)
        cols = np.arange(s.size)
        best = delta[idx, cols]
        in_range = (s >= self.soc_min - 1e-12) & (s <= 1.0 + 1e-12)
        return best, self._speeds[idx], ~any_ok, in_range

    def best_speed(
        self, payload_kg: float, distance_m: float, soc: float, *, classic: bool = False
    ) -> TaskCost:
        if classic:
            dc = self.classic_delta(payload_kg, distance_m)
            i = int(np.nanargmin(dc))
            d = float(dc[i])
            return TaskCost(float(self._speeds[i]), d, soc - d, soc - d < 0.0)
        if not self.soc_min - 1e-12 <= soc <= 1.0 + 1e-12:
            raise OutOfTableError(f"soc {soc} is outside the model's range [{self.soc_min}, 1]")
        delta, speed, hits, _ = self._aware(payload_kg, distance_m, np.array([soc]))
        return TaskCost(float(speed[0]), float(delta[0]), soc - float(delta[0]), bool(hits[0]))

    def best_end_soc(
        self, payload_kg: float, distance_m: float, soc: FloatArray
    ) -> tuple[FloatArray, BoolArray]:
        s = np.asarray(soc, dtype=np.float64)
        delta, _, hits, in_range = self._aware(payload_kg, distance_m, s)
        end = np.where(in_range, s - delta, np.nan)
        return end, hits | ~in_range
