"""The unavailable charge carried from task to task, and its recovery (Kim & Qiao).

A ΔSOC table holds, per task, the drop of the *effective* SOC from a rested start:
``ΔSOC = Δq + u``, the charge drawn ``Δq`` plus the charge the Kim & Qiao rate-capacity term has
made unavailable by the end of the task, ``u = C_unavail/Q``. Chaining ``SOC_eff ← SOC_eff − ΔSOC``
with a rested start for the next task writes ``u`` off for good. In the cell model it is not
lost: at rest (and, more slowly, under the next task's load) it flows back,
``C_unavail(t) = C_unavail(0)·e^(−k'·t)`` (Kim & Qiao 2011, eq. 17).

:func:`unavailable_fraction` splits a task's table ΔSOC into its two parts without a battery
simulation: ``u/Δq = ((1 − c)/c)·(1 − e^(−k'·dt))/(k'·dt)·Σ I_j·e^(−k'·(T − t_j))/Σ I_j`` with the
battery current taken proportional to the motor power (the terminal voltage varies by a few per
cent within one delivery, so the split is good to a few per cent of ``u``; tests check it
against the simulated end state). :class:`Carry` then chains ``(SOC_eff, u)``: a task started
with ``u₀`` carried ends ``u₀·(1 − e^(−k'·T))`` higher than the table says, and a ground time
``g`` between tasks gives back ``u·(1 − e^(−k'·g))``.

What stays out (a documented approximation): the RC over-potentials are still taken as relaxed
at each task's start (one continuous simulation carries them; ``planner.schedule.continuous``
compares both), and a rate-capacity term other than Kim & Qiao's has no recovery model here, so
its charge is still written off (conservative).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner.battery import KimQiaoRateCapacity
from planner.drone.profile import delivery_profile, sample_segments, step_counts
from planner.drone.task_segments import task_segments
from planner.errors import ParameterError
from planner.table import DroneModel

__all__ = [
    "Carry",
    "TaskSplit",
    "relaxation_time_s",
    "unavailable_fraction",
    "unavailable_fractions",
    "unavailable_rows",
]


@dataclass(frozen=True, slots=True)
class TaskSplit:
    """How one task's table ΔSOC divides, and how fast the carried charge recovers.

    Attributes
    ----------
    unavailable_share : float
        ``u/ΔSOC``: the share of the rested-start ΔSOC that is unavailable charge at the end. [-]
    duration_s : float
        The task's flight time (the carried charge recovers over it too). [s]
    k_per_s : float
        Kim & Qiao rate constant k' (0: no recovery model, the charge is written off). [1/s]
    relax_s : float
        The pack's slowest RC time constant (:func:`relaxation_time_s`). [s]
    """

    unavailable_share: float
    duration_s: float
    k_per_s: float
    relax_s: float = 0.0


def relaxation_time_s(model: DroneModel) -> float:
    """The largest long-RC time constant ``R_tL·C_tL`` of the pack over SOC 0.05–1. [s]

    The slowest relaxation is taken so that the in-flight recovery credited after a short
    ground time (:meth:`Carry.fly`) is the smallest one consistent with the cell model.
    """
    soc = np.linspace(0.05, 1.0, 96)
    _, _, r_tl, c_tl = model.pack.rc(soc)
    return float(np.max(np.asarray(r_tl) * np.asarray(c_tl)))


def unavailable_fraction(
    model: DroneModel,
    payload_kg: float,
    distance_m: float,
    speed_mps: float,
    *,
    relax_s: float | None = None,
) -> TaskSplit:
    """Split of a task flown at ``speed_mps`` on ``model`` (see the module docstring).

    ``relax_s``: :func:`relaxation_time_s` of ``model`` when the caller already has it (it
    depends on the pack only); computed when None. The same computation as
    :func:`unavailable_fractions` for one speed.

    Raises
    ------
    InfeasibleError
        The payload cannot be lifted at that speed.
    """
    relax = relaxation_time_s(model) if relax_s is None else float(relax_s)
    got = unavailable_fractions(
        model, payload_kg, distance_m, np.array([float(speed_mps)]), relax_s=relax
    )[0]
    if got is None:
        # raises the profile's own InfeasibleError (which segment, which limit)
        delivery_profile(
            model.airframe, payload_kg, distance_m, speed_mps, model.mission, dt_s=model.dt_s
        )
        raise ParameterError(f"no delivery profile at speed_mps={speed_mps!r}")  # not reached
    return got


#: (rate-capacity model, dt) → its (decay, gain) over one step, each entry with its model
_STEP_COEFFICIENTS: dict[tuple[int, float], tuple[KimQiaoRateCapacity, float, float]] = {}


def _step_coefficients(kq: KimQiaoRateCapacity, dt_s: float) -> tuple[float, float]:
    """``kq.step_coefficients(dt_s)`` as floats, remembered (a pure function of both)."""
    key = (id(kq), float(dt_s))
    hit = _STEP_COEFFICIENTS.get(key)
    if hit is None or hit[0] is not kq:
        d_, g_ = kq.step_coefficients(dt_s)
        hit = (kq, float(d_), float(g_))
        if len(_STEP_COEFFICIENTS) >= 64:
            _STEP_COEFFICIENTS.clear()
        _STEP_COEFFICIENTS[key] = hit
    return hit[1], hit[2]


def _geometric_prefix(x: np.ndarray, n: np.ndarray, log_r: float) -> np.ndarray:
    """``F(x) = Σ_j r^(n−1−j)·|[j, j+1] ∩ [0, x]|`` for 0 ≤ x ≤ n (x in steps), r = e^log_r.

    Whole steps below ``m = ⌊x⌋`` sum to ``r^(n−m)·(1 − r^m)/(1 − r)`` (expm1: r is close to
    1), the partial step m adds ``(x − m)·r^(n−1−m)``.
    """
    m = np.floor(x)
    frac = x - m
    if log_r == 0.0:
        return x
    whole = np.exp(log_r * (n - m)) * np.expm1(log_r * m) / math.expm1(log_r)
    prefix: np.ndarray = whole + frac * np.exp(log_r * (n - 1.0 - m))
    return prefix


def _decay_weighted_sums(
    durations_s: np.ndarray, powers_w: np.ndarray, n_steps: np.ndarray, dt_s: float, decay: float
) -> tuple[np.ndarray, np.ndarray]:
    """``(Σ_j P_j·decay^(n−1−j), Σ_j P_j)`` of the profile sampled on the ``dt_s`` grid as
    :func:`planner.drone.profile.sample_segments` samples it (cell averages ``P_j``, the flight
    cut at ``n`` steps), computed from the piecewise-constant segments directly: segment s over
    steps ``[a_s, c_s]`` adds ``p_s·(F(c_s) − F(a_s))`` and ``p_s·(c_s − a_s)``
    (:func:`_geometric_prefix`). Rows (N, S). Valid for powers ≥ 0 (the sampled profile is
    clamped at 0 cell by cell; the caller samples rows with a negative segment)."""
    n = n_steps.astype(np.float64)[:, None]
    # the ufuncs np.cumsum, np.diff and .sum call, called directly (their values; a plan asks
    # this for a few rows at a time, where each wrapper costs as much as the arithmetic)
    bounds = np.empty((durations_s.shape[0], durations_s.shape[1] + 1))
    bounds[:, 0] = 0.0
    np.add.accumulate(durations_s, axis=1, out=bounds[:, 1:])
    x = np.minimum(bounds / dt_s, n)
    f = _geometric_prefix(x, n, math.log(decay))
    weighted = np.add.reduce(powers_w * np.subtract(f[:, 1:], f[:, :-1]), axis=1)
    total = np.add.reduce(powers_w * np.subtract(x[:, 1:], x[:, :-1]), axis=1)
    return weighted, total


def unavailable_fractions(
    model: DroneModel,
    payload_kg: float,
    distance_m: float,
    speeds_mps: np.ndarray,
    *,
    relax_s: float,
) -> list[TaskSplit | None]:
    """:func:`unavailable_fraction` of one task at many speeds in one vectorised computation
    (the planner asks the speeds of a refinement window together).

    The decay-weighted sum of the sampled delivery profile is taken from its piecewise-constant
    segments in closed form (:func:`_decay_weighted_sums`), not by sampling every step; the
    sampled sum agrees to rounding (``tests/planner/test_schedule_recovery.py``: 1e-12
    relative). A row with a negative segment power (a calibrated descent can recuperate) is
    sampled and clamped step by step as the profile is. None for a speed at which the profile
    is infeasible (the scalar function raises there).
    """
    return [
        None if r is None else TaskSplit(*r)
        for r in unavailable_rows(model, payload_kg, distance_m, speeds_mps, relax_s=relax_s)
    ]


#: A :class:`TaskSplit`'s fields, as :func:`unavailable_rows` gives them
_Row = tuple[float, float, float, float]


def unavailable_rows(
    model: DroneModel,
    payload_kg: float,
    distance_m: float,
    speeds_mps: np.ndarray,
    *,
    relax_s: float,
) -> list[tuple[float, float, float, float] | None]:
    """:func:`unavailable_fractions` as the fields of each :class:`TaskSplit` (a caller that
    keeps a block of speeds makes the split of the one it is asked only)."""
    speeds = np.asarray(speeds_mps, dtype=np.float64).ravel()
    durations, powers, feasible = task_segments(  # segment_table's rows, for less
        model.airframe, payload_kg, distance_m, speeds, model.mission
    )
    out: list[_Row | None] = [None] * speeds.shape[0]
    ok = np.flatnonzero(feasible)
    if ok.size == 0:
        return out
    if ok.size < speeds.shape[0]:
        durations, powers = durations[ok], powers[ok]
    n_steps = step_counts(durations, model.dt_s)
    rc = model.pack.cell.rate_capacity
    kq = rc if model.rate_capacity and isinstance(rc, KimQiaoRateCapacity) else None
    if kq is None:
        for row, i in enumerate(ok.tolist()):
            out[i] = (0.0, float(int(n_steps[row]) * model.dt_s), 0.0, 0.0)
        return out
    decay, gain = _step_coefficients(kq, model.dt_s)
    weighted, total = _decay_weighted_sums(durations, powers, n_steps, model.dt_s, decay)
    negative = np.zeros(0, dtype=np.int64)
    if powers.min() < 0:  # a calibrated descent can recuperate (all rows here are feasible)
        negative = np.flatnonzero(np.any((powers < 0) & (durations > 0), axis=1))
    if negative.size:
        sampled, _ = sample_segments(durations[negative], powers[negative], model.dt_s)
        for k, row in enumerate(negative.tolist()):
            n = int(n_steps[row])
            power = np.maximum(sampled[k, :n], 0.0)
            weighted[row] = float(power @ decay ** np.arange(n - 1, -1, -1, dtype=np.float64))
            total[row] = float(power.sum())
    steps, weighted_l, total_l = n_steps.tolist(), weighted.tolist(), total.tolist()
    for row, i in enumerate(ok.tolist()):
        duration = float(steps[row] * model.dt_s)
        if not total_l[row] > 0:
            out[i] = (0.0, duration, 0.0, 0.0)
            continue
        ratio = gain / model.dt_s * weighted_l[row] / total_l[row]
        out[i] = (ratio / (1.0 + ratio), duration, kq.k_per_s, relax_s)
    return out


@dataclass(frozen=True, slots=True)
class Carry:
    """Effective SOC and the unavailable charge behind it, chained along a plan.

    Attributes
    ----------
    soc_eff : float
        Effective SOC (what the table is asked at). [1]
    unavailable : float
        Unavailable charge carried, as a fraction of the capacity (``C_unavail/Q``). [1]
    k_per_s : float
        Its recovery rate constant (the last task's cell). [1/s]
    relaxed : float
        How far the RC over-potentials have relaxed since the last landing, ``1 − e^(−g/τ)``
        (1: rested, the state the table assumes). [-]
    relax_s : float
        The RC time constant τ used for it. [s]
    """

    soc_eff: float
    unavailable: float = 0.0
    k_per_s: float = 0.0
    relaxed: float = 1.0
    relax_s: float = 0.0

    def rest(self, ground_s: float) -> Carry:
        """After ``ground_s`` on the ground with the motors off. [s]"""
        if not (math.isfinite(ground_s) and ground_s >= 0.0):
            raise ParameterError(f"ground_time_s must be a finite number ≥ 0, got {ground_s!r}")
        back = self.unavailable * -math.expm1(-self.k_per_s * ground_s)
        relaxed = 1.0 if self.relax_s <= 0 else -math.expm1(-ground_s / self.relax_s)
        return Carry(
            self.soc_eff + back, self.unavailable - back, self.k_per_s, relaxed, self.relax_s
        )

    def fly(self, delta_soc: float, split: TaskSplit) -> tuple[Carry, float]:
        """After a task whose rested-start table ΔSOC is ``delta_soc``; also the charge credited
        back during the flight. [1]

        The carried charge recovers during the flight as at rest, but a task started before the
        RC over-potentials relaxed draws more than the table (rested start) says, by about as
        much. Only the fraction ``relaxed`` of the in-flight recovery is credited: all of it
        after a long ground time, none back to back (the charge that came back is then spent on
        the over-potentials; measured against one continuous simulation, docs/reproduction.md).
        """
        k = split.k_per_s if split.k_per_s > 0 else self.k_per_s
        back = self.unavailable * -math.expm1(-k * split.duration_s)
        own = split.unavailable_share * delta_soc if split.k_per_s > 0 else 0.0
        credit = back * self.relaxed
        tau = split.relax_s if split.relax_s > 0 else self.relax_s
        end = Carry(self.soc_eff - delta_soc + credit, self.unavailable - back + own, k, 0.0, tau)
        return end, credit
