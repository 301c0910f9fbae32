"""The general build of the table's cells: one battery-engine row per (profile, start SOC).

The reference for :func:`planner.table.build_table`'s end-state path (the same numbers to the
last bit, tested over the whole 4× grid), and the path taken when the pack's cell has a
load-frequency table (the end-state loop does not carry the load-frequency history)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.battery import classic_delta_soc, simulate_power
from planner.drone.profile import sample_segments, segment_table
from planner.table._common import ROW_OVERHEAD, Progress
from planner.table.model import DroneModel
from planner.types import BoolArray, FloatArray


@dataclass(frozen=True, slots=True)
class TaskRuns:
    delta_soc: FloatArray  # (N,), support values (also beyond ω_max)
    classic_delta_soc: FloatArray  # (N,)
    feasible: BoolArray  # (N,)
    hit_cutoff: BoolArray  # (N,)


def _plan_chunks(lengths: np.ndarray, rows_per_profile: int) -> list[np.ndarray]:
    """Group profiles (sorted by length) so that Σ T_chunk·(overhead + rows) is minimal.

    Profiles of equal length always share a chunk (it adds no padding), so the exact
    O(k²) dynamic programme runs over the k distinct lengths, not over every profile."""
    order = np.argsort(lengths, kind="stable")
    sorted_len = lengths[order].astype(np.float64)
    values, counts = np.unique(sorted_len, return_counts=True)
    ends = np.cumsum(counts)  # profiles up to and including distinct length j
    starts_n = np.concatenate([[0], ends[:-1]])
    k = values.shape[0]
    best = np.zeros(k + 1)
    prev = np.zeros(k + 1, dtype=np.int64)
    for j in range(1, k + 1):
        first = np.arange(j)
        rows = ends[j - 1] - starts_n[first]
        cost = best[first] + values[j - 1] * (ROW_OVERHEAD + rows_per_profile * rows)
        m = int(np.argmin(cost))
        best[j] = cost[m]
        prev[j] = m
    chunks = []
    j = k
    while j > 0:
        i = int(prev[j])
        chunks.append(order[starts_n[i] : ends[j - 1]])
        j = i
    return chunks[::-1]


def simulate_rows(
    model: DroneModel,
    payload_kg: FloatArray,
    distance_m: FloatArray,
    speed_mps: FloatArray,
    soc: FloatArray,
    progress: Progress | None = None,
) -> TaskRuns:
    """Simulate M profiles × S start SOCs; returns arrays of shape (M·S,), SOC fastest."""
    durations, powers, _, feasible = segment_table(
        model.airframe, payload_kg, distance_m, speed_mps, model.mission, beyond_limit=True
    )
    power, lengths = sample_segments(durations, powers, model.dt_s)
    m, n_soc = power.shape[0], soc.shape[0]
    classic = classic_delta_soc(model.pack, power, model.dt_s)
    delta = np.empty((m, n_soc))
    hit = np.empty((m, n_soc), dtype=bool)
    total, done = m * n_soc, 0
    if progress is not None:
        progress(0, total)
    for chunk in _plan_chunks(lengths, n_soc):
        t_chunk = int(lengths[chunk].max())
        rows = np.repeat(power[chunk, :t_chunk], n_soc, axis=0)
        own = np.repeat(lengths[chunk], n_soc)
        res = simulate_power(
            model.pack,
            rows,
            model.dt_s,
            np.tile(soc, chunk.shape[0]),
            rate_capacity=model.rate_capacity,
            frequency_loss=model.frequency_loss,
            lengths=own,
            traces=False,
            engine="general",
        )
        delta[chunk] = res.delta_soc.reshape(-1, n_soc)
        hit[chunk] = res.hit_cutoff.reshape(-1, n_soc)
        done += rows.shape[0]
        if progress is not None:
            progress(done, total)
    return TaskRuns(
        delta_soc=delta.ravel(),
        classic_delta_soc=np.repeat(classic, n_soc),
        feasible=np.repeat(feasible, n_soc),
        hit_cutoff=hit.ravel(),
    )
