"""Simulation of delivery tasks on the battery engine: the table's cells (:func:`build_table`)
and direct checks (:func:`simulate_tasks`)."""

from __future__ import annotations

from typing import Literal

import numpy as np

from planner.battery import classic_delta_soc, simulate_power
from planner.battery.simulate import DEFAULT_GRID_POINTS
from planner.battery.simulate.compiled import delta_soc_compiled
from planner.drone.profile import sample_segments, segment_table
from planner.errors import ParameterError
from planner.table._common import Progress
from planner.table.build_rows import TaskRuns, simulate_rows
from planner.table.delta_soc import DeltaSocTable
from planner.table.model import DroneModel, TableAxes
from planner.table.shared import shared_prefix_runs
from planner.types import ArrayLike, BoolArray, FloatArray


def _simulate_grid(
    model: DroneModel,
    payload_kg: FloatArray,
    distance_m: FloatArray,
    speed_mps: FloatArray,
    soc: FloatArray,
    progress: Progress | None = None,
    *,
    use_compiled: bool = True,
) -> TaskRuns:
    """Simulate M profiles × S start SOCs; returns arrays of shape (M·S,), SOC fastest.

    With numba installed (extra ``fast``) the runs go through the compiled end-state loop
    (:mod:`planner.battery.simulate.compiled`, one run at a time), else (or with
    ``use_compiled=False``) through numpy's:

    The S start SOCs of a profile share its power row (:func:`planner.battery.simulate.grid.
    run_ends`); a profile's runs stop at its own length; the profiles of one payload and speed
    share their common start (:mod:`planner.table.shared`)."""
    durations, powers, _, feasible = segment_table(
        model.airframe, payload_kg, distance_m, speed_mps, model.mission, beyond_limit=True
    )
    power, lengths = sample_segments(durations, powers, model.dt_s)
    m, n_soc = power.shape[0], soc.shape[0]
    classic = classic_delta_soc(model.pack, power, model.dt_s)
    if progress is not None:
        progress(0, m * n_soc)
    compiled = (
        delta_soc_compiled(
            model.pack,
            power,
            lengths,
            soc,
            model.dt_s,
            rate_capacity=model.rate_capacity,
            grid_points=DEFAULT_GRID_POINTS,
        )
        if use_compiled
        else None
    )
    if compiled is not None:
        delta, hit = compiled
    else:
        _, group = np.unique(np.stack([payload_kg, speed_mps], axis=1), axis=0, return_inverse=True)
        delta, hit = shared_prefix_runs(
            model.pack,
            power,
            lengths,
            group.ravel(),
            soc,
            model.dt_s,
            rate_capacity=model.rate_capacity,
        )
    if progress is not None:
        progress(m * n_soc, m * n_soc)
    return TaskRuns(
        delta_soc=delta.T.ravel(),
        classic_delta_soc=np.repeat(classic, n_soc),
        feasible=np.repeat(feasible, n_soc),
        hit_cutoff=hit.T.ravel(),
    )


def simulate_tasks(
    model: DroneModel,
    payload_kg: ArrayLike,
    distance_m: ArrayLike,
    speed_mps: ArrayLike,
    soc: ArrayLike,
) -> tuple[FloatArray, FloatArray, BoolArray, BoolArray]:
    """Direct simulation of tasks, without the table (the table's cells are built this way).

    Parameters
    ----------
    model : DroneModel
    payload_kg, distance_m, speed_mps, soc : float or array
        Broadcast together to N tasks. [kg], [m], [m/s], [-]

    Returns
    -------
    delta_soc : ndarray (N,)
        Battery-aware ΔSOC on SOC_eff from a rested start; NaN where infeasible. [-]
    classic_delta_soc : ndarray (N,)
        ∫P dt / (η·E_nominal); NaN where infeasible. [-]
    feasible : ndarray of bool (N,)
        Every leg has ω ≤ ω_max.
    hit_cutoff : ndarray of bool (N,)
        The battery reached cut-off (or could not deliver the power) before the task ended;
        ΔSOC is then the drop until that moment.

    Raises
    ------
    ParameterError
        Invalid input (SOC outside (0, 1], negative payload, ...).
    """
    arrays = np.broadcast_arrays(
        *(np.asarray(x, dtype=np.float64) for x in (payload_kg, distance_m, speed_mps, soc))
    )
    w, d, v, s = (a.ravel() for a in arrays)
    if np.any(~np.isfinite(s)) or np.any((s <= 0) | (s > 1)):
        raise ParameterError(f"soc must be in (0, 1], got {soc!r}")
    n = w.shape[0]
    durations, powers, _, feasible = segment_table(
        model.airframe, w, d, v, model.mission, beyond_limit=True
    )
    power, lengths = sample_segments(durations, powers, model.dt_s)
    classic = classic_delta_soc(model.pack, power, model.dt_s)
    res = simulate_power(
        model.pack,
        power,
        model.dt_s,
        s,
        rate_capacity=model.rate_capacity,
        frequency_loss=model.frequency_loss,
        lengths=lengths,
        traces=False,
    )
    nan = np.full(n, np.nan)
    return (
        np.where(feasible, res.delta_soc, nan),
        np.where(feasible, classic, nan),
        feasible,
        np.asarray(res.hit_cutoff, dtype=bool),
    )


def build_table(
    model: DroneModel,
    axes: TableAxes | None = None,
    progress: Progress | None = None,
    *,
    engine: Literal["auto", "numpy", "general"] = "auto",
) -> DeltaSocTable:
    """Build the ΔSOC table (Algorithm 1): every profile × every start SOC.

    All (payload, distance, speed) profiles × start SOCs run at once through the battery
    engine's end-state loop (:func:`planner.battery.simulate.grid.run_ends`: the start SOCs of
    a profile share its power row; each run is frozen after its own end, so padding costs no
    ΔSOC), compiled by numba when the extra ``fast`` is installed (``engine="numpy"``: numpy's
    loop, with the shared prefixes of :mod:`planner.table.shared`). ``engine="general"``, and
    any pack whose cell has a load-frequency table, use one
    :func:`planner.battery.simulate_power` row per cell instead (the reference). All three
    give the same numbers to the last bit (tested).

    Parameters
    ----------
    model : DroneModel
    axes : TableAxes, optional
        Default :meth:`TableAxes.paper` (4400 cells).
    progress : callable, optional
        Called as ``progress(done_runs, total_runs)`` after each batch.
    engine : "auto", "numpy" or "general"
        See above.

    Returns
    -------
    DeltaSocTable
    """
    axes = TableAxes.paper() if axes is None else axes
    if not isinstance(model, DroneModel):
        raise ParameterError(f"model must be a DroneModel, got {type(model).__name__}")
    if not isinstance(axes, TableAxes):
        raise ParameterError(f"axes must be a TableAxes, got {type(axes).__name__}")
    nw, nd, nv, ns = axes.shape
    w, d, v = np.meshgrid(axes.payload_kg, axes.distance_m, axes.speed_mps, indexing="ij")
    if engine not in ("auto", "numpy", "general"):
        raise ParameterError(f"engine must be 'auto', 'numpy' or 'general', got {engine!r}")
    inputs = (model, w.ravel(), d.ravel(), v.ravel(), np.asarray(axes.soc))
    if engine == "general" or (model.frequency_loss and model.pack.cell.frequency_loss):
        runs = simulate_rows(*inputs, progress=progress)
    else:
        runs = _simulate_grid(*inputs, progress=progress, use_compiled=engine == "auto")
    shape = (nw, nd, nv, ns)
    support = runs.delta_soc.reshape(shape)
    support_classic = runs.classic_delta_soc.reshape(shape)
    feasible = runs.feasible.reshape(shape)
    return DeltaSocTable(
        model=model,
        axes=axes,
        delta_soc=np.where(feasible, support, np.nan),
        classic_delta_soc=np.where(feasible, support_classic, np.nan),
        feasible=feasible,
        hit_cutoff=runs.hit_cutoff.reshape(shape),
        support_delta_soc=support,
        support_classic_delta_soc=support_classic,
    )
