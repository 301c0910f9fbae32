"""Benchmark: build time of the default ΔSOC table (Algorithm 1, 4400 cells) against a
cell-by-cell build measured in the same run.

Usage: ``python benchmarks/bench_table.py [--repeat N] [--sample N]``

* batched: :func:`planner.table.build_table` (all profiles × start SOCs through
  ``planner.battery.simulate_power`` in a few length-grouped batches); best of ``--repeat``.
* cell by cell: the same tasks, one ``simulate_power`` call per (payload, distance, speed,
  SOC) cell with its own unpadded profile — the obvious way to implement Algorithm 1. It is
  timed on a random sample of ``--sample`` cells and **extrapolated** to 4400 cells (the
  printout says so); the sample's ΔSOC is checked against the batched table.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from planner.battery import simulate_power
from planner.drone.profile import delivery_profile
from planner.table import DroneModel, TableAxes, build_table


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5, help="batched builds (best is kept)")
    parser.add_argument("--sample", type=int, default=400, help="cells timed one by one")
    args = parser.parse_args()

    model = DroneModel.default()
    axes = TableAxes.paper()
    build_table(model, axes)  # warm-up (imports, caches)
    times = []
    for _ in range(max(1, args.repeat)):
        t0 = time.perf_counter()
        table = build_table(model, axes)
        times.append(time.perf_counter() - t0)
    batched = min(times)

    rng = np.random.default_rng(0)
    cells = [tuple(int(rng.integers(0, n)) for n in axes.shape) for _ in range(args.sample)]
    t0 = time.perf_counter()
    worst = 0.0
    for iw, i_d, iv, i_s in cells:
        w, d = axes.payload_kg[iw], axes.distance_m[i_d]
        v, s = axes.speed_mps[iv], axes.soc[i_s]
        try:
            prof = delivery_profile(model.airframe, w, d, v, model.mission, model.dt_s)
        except ValueError:  # infeasible cell: the batched build simulates it anyway
            continue
        res = simulate_power(
            model.pack,
            prof.power_w,
            model.dt_s,
            s,
            traces=False,
            rate_capacity=model.rate_capacity,
            frequency_loss=model.frequency_loss,
        )
        worst = max(worst, abs(float(res.delta_soc[0]) - table.delta_soc[iw, i_d, iv, i_s]))
    sample_s = time.perf_counter() - t0
    per_cell = sample_s / len(cells)
    extrapolated = per_cell * axes.size

    # A second, stronger baseline: one call per (payload, distance, speed) profile with its
    # 10 start SOCs batched (Algorithm 1's innermost loop vectorised), sampled likewise.
    n_profiles = axes.shape[0] * axes.shape[1] * axes.shape[2]
    profiles = [
        tuple(int(rng.integers(0, n)) for n in axes.shape[:3])
        for _ in range(max(1, args.sample // 10))
    ]
    t0 = time.perf_counter()
    for iw, i_d, iv in profiles:
        w, d, v = axes.payload_kg[iw], axes.distance_m[i_d], axes.speed_mps[iv]
        try:
            prof = delivery_profile(model.airframe, w, d, v, model.mission, model.dt_s)
        except ValueError:
            continue
        rows = np.repeat(prof.power_w[np.newaxis, :], len(axes.soc), axis=0)
        simulate_power(
            model.pack,
            rows,
            model.dt_s,
            np.asarray(axes.soc),
            traces=False,
            rate_capacity=model.rate_capacity,
            frequency_loss=model.frequency_loss,
        )
    per_profile = (time.perf_counter() - t0) / len(profiles)
    by_profile = per_profile * n_profiles

    print(f"cpus: {os.cpu_count()}, cells: {axes.size}")
    print(
        f"batched build_table: best {batched * 1e3:.1f} ms of {len(times)} "
        f"(median {np.median(times) * 1e3:.1f} ms); target ≤ 300 ms"
    )
    print(
        f"cell by cell: {len(cells)} sampled cells in {sample_s * 1e3:.1f} ms "
        f"({per_cell * 1e3:.2f} ms/cell), extrapolated to {axes.size} cells: "
        f"{extrapolated:.2f} s (infeasible sample cells skip the simulation, which favours "
        f"the baseline)"
    )
    print(f"ratio cell-by-cell / batched: {extrapolated / batched:.1f}x; target ≥ 20x")
    print(
        f"per profile (SOCs batched): {len(profiles)} sampled profiles, "
        f"{per_profile * 1e3:.2f} ms/profile, extrapolated to {n_profiles} profiles: "
        f"{by_profile:.2f} s; ratio {by_profile / batched:.1f}x (informational)"
    )
    print(f"largest |ΔSOC| difference on the sample: {worst:.2e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
