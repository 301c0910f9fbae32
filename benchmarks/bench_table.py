"""Benchmark: build time of the default ΔSOC table (Algorithm 1, 4400 cells) against a
cell-by-cell build measured in the same run.

Usage: ``python benchmarks/bench_table.py [--repeat N] [--sample N] [--grid paper|4x]
[--delivery]``

``--grid 4x`` builds a grid four times Algorithm 1's (8 payloads × 20 distances × 11 speeds ×
10 SOCs = 17 600 cells over the same ranges; target ≤ 1 s); ``--delivery`` also times the
envelope grid of the ``m300`` delivery preset (17 600 cells, 0–2.7 kg, 0–25 km; figure only).

* batched: :func:`planner.table.build_table` (all profiles × start SOCs in the battery
  engine's end-state loop, numba-compiled when the extra ``fast`` is installed); best of
  ``--repeat``. The numba compile (or load from its cache) is timed apart.
* ``engine="numpy"``: numpy's end-state loop with shared prefixes (the fallback without
  numba), and ``engine="general"``, the build before session 4 (one battery-engine row per
  cell through the general step loop), timed in the same run, alternating with the batched
  build; both must give the same content hash.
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
from planner.battery.simulate import compiled
from planner.drone.profile import delivery_profile
from planner.table import DroneModel, TableAxes, build_table


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5, help="batched builds (best is kept)")
    parser.add_argument("--sample", type=int, default=400, help="cells timed one by one")
    parser.add_argument("--grid", choices=("paper", "4x"), default="paper")
    parser.add_argument("--delivery", action="store_true", help="also the m300 envelope grid")
    args = parser.parse_args()

    model = DroneModel.default()
    axes = TableAxes.paper()
    target_ms = 300.0
    if args.grid == "4x":
        axes = TableAxes(
            payload_kg=tuple(round(0.05 * i, 10) for i in range(1, 9)),
            distance_m=tuple(50.0 * i for i in range(1, 21)),
            speed_mps=axes.speed_mps,
            soc=axes.soc,
        )
        target_ms = 1000.0
    jit_s = compiled.compile_seconds()  # numba: compile, or load from its on-disk cache
    build_table(model, axes)  # warm-up (imports, caches)
    times, cpu = [], []
    others: dict[str, tuple[list[float], list[float]]] = {"numpy": ([], []), "general": ([], [])}
    for _ in range(max(1, args.repeat)):
        # alternate the builds so that a change in the machine's load hits all of them
        t0, c0 = time.perf_counter(), time.process_time()
        table = build_table(model, axes)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
        for engine, (wall, proc) in others.items():
            t0, c0 = time.perf_counter(), time.process_time()
            other = build_table(model, axes, engine=engine)  # type: ignore[arg-type]
            wall.append(time.perf_counter() - t0)
            proc.append(time.process_time() - c0)
            if other.content_hash != table.content_hash:
                print(f"engine {engine!r} gives another table", file=sys.stderr)
                return 1
    batched = min(times)
    batched_cpu = min(cpu)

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
    t0, c0 = time.perf_counter(), time.process_time()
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
    by_profile_cpu = (time.process_time() - c0) / len(profiles) * n_profiles

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"cpus: {os.cpu_count()}, load average (1 min): {load:.1f}, cells: {axes.size}")
    print(
        f"batched build_table: best {batched * 1e3:.1f} ms of {len(times)} "
        f"(median {np.median(times) * 1e3:.1f} ms); target ≤ {target_ms:.0f} ms"
    )
    print(
        f"batched build_table CPU time (this process): best {batched_cpu * 1e3:.1f} ms "
        f"(median {np.median(cpu) * 1e3:.1f} ms) — on a shared machine the wall time above "
        "includes waiting for a core"
    )
    loop = "numba-compiled" if compiled.available() else "numpy (numba not installed)"
    print(
        f"end-state loop: {loop}; numba compile or cache load, first call in this process: "
        f"{jit_s:.2f} s (not in the build times)"
    )
    labels = {
        "numpy": "numpy end-state loop with shared prefixes (engine='numpy')",
        "general": "before: one row per cell, the general step loop (engine='general')",
    }
    for engine, (wall, proc) in others.items():
        print(
            f"{labels[engine]}; same content hash: best {min(wall) * 1e3:.1f} ms wall "
            f"(median {np.median(wall) * 1e3:.1f} ms), CPU best {min(proc) * 1e3:.1f} ms; "
            f"ratio to the build above: wall {min(wall) / batched:.2f}x, CPU "
            f"{min(proc) / batched_cpu:.2f}x"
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
        f"{by_profile:.2f} s; ratio {by_profile / batched:.1f}x (informational); CPU "
        f"{by_profile_cpu:.2f} s against {batched_cpu:.2f} s, ratio "
        f"{by_profile_cpu / batched_cpu:.1f}x"
    )
    print(f"largest |ΔSOC| difference on the sample: {worst:.2e}")
    if args.delivery:
        _delivery(args.repeat)
    return 0


def _delivery(repeat: int) -> None:
    """Build figure of the m300 delivery preset's envelope grid (planner.table.envelope)."""
    from dataclasses import replace

    from planner.battery import get_pack
    from planner.drone import get_airframe
    from planner.table import envelope_axes, mission_for
    from planner.table.envelope import auto_dt_s

    af = get_airframe("m300")
    pack = get_pack(
        str(Path(__file__).resolve().parents[1] / "planner/drone/data/m300_tb60x2_pack.json")
    )
    model = DroneModel(airframe=af, pack=pack, mission=mission_for(af))
    axes = envelope_axes(model)
    model = replace(model, dt_s=auto_dt_s(model, axes))
    times, cpu = [], []
    for _ in range(max(1, repeat)):
        t0, c0 = time.perf_counter(), time.process_time()
        build_table(model, axes)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    print(
        f"m300 envelope grid {axes.shape} = {axes.size} cells (0–{axes.payload_kg[-1]:g} kg, "
        f"0–{axes.distance_m[-1]:g} m, {axes.speed_mps[0]:g}–{axes.speed_mps[-1]:g} m/s, "
        f"dt {model.dt_s:g} s): best {min(times) * 1e3:.0f} ms, median "
        f"{np.median(times) * 1e3:.0f} ms; CPU best {min(cpu) * 1e3:.0f} ms"
    )


if __name__ == "__main__":
    raise SystemExit(main())
