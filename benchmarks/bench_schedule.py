"""Scheduler timings (issue 4): HLF of 6 tasks, optimal of 10 and 12, HLF of 1000.

Each figure is printed with a baseline measured in the same run:

- HLF, 6 tasks (target ≤ 1 ms): against chaining the same tasks with the table's own scalar
  queries (``SocTable.best_speed``, aware + classic per task), i.e. the plan without the
  scheduler's prepared per-task curves;
- optimal, 10 and 12 tasks (target ≤ 1 s): against the HLF plan of the same tasks, and the exact
  DP against brute force over all orders on 8 tasks;
- HLF, 1000 tasks: with and without sorties (first-fit), against 1000 scalar table queries.

Timings are the median of repeated runs after one warm-up (the warm-up prepares each task's
curves once; an executor re-planning the same tasks from a new SOC sees the warm figure).
Run: ``python benchmarks/bench_schedule.py``.
"""

from __future__ import annotations

import random
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from planner.schedule import Task, as_cost_model, brute_force_order, optimal_order, plan
from planner.schedule.paper import SET_A
from planner.table import DroneModel, TableAxes, build_table


def timed(fn: Callable[[], object], repeat: int) -> float:
    fn()  # warm-up
    runs = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        runs.append(time.perf_counter() - t0)
    return statistics.median(runs)


def tasks(n: int, seed: int, grid: bool = True) -> list[Task]:
    rng = random.Random(seed)
    if grid:
        return [
            Task(i, rng.choice([0.1, 0.2, 0.3, 0.4]), float(rng.choice(range(100, 1001, 50))))
            for i in range(n)
        ]
    return [Task(i, rng.uniform(0.1, 0.4), rng.uniform(100, 1000)) for i in range(n)]


def main() -> None:
    t0 = time.perf_counter()
    table = build_table(DroneModel.default(), TableAxes.paper())
    print(f"default table built in {time.perf_counter() - t0:.2f} s ({table.axes.size} cells)")
    six = list(SET_A)

    def scalar_chain() -> None:
        soc = 1.0
        for t in sorted(six, key=lambda t: (-t.payload_kg, -t.distance_m)):
            table.best_speed(t.payload_kg, t.distance_m, 1.0, classic=True)
            soc = table.best_speed(t.payload_kg, t.distance_m, soc).soc_end

    t_hlf6 = timed(lambda: plan(six, table, policy="hlf"), 50)
    t_base6 = timed(scalar_chain, 50)
    print(
        f"HLF plan, 6 tasks (set A):        {t_hlf6 * 1e3:8.3f} ms  (target ≤ 1 ms)   "
        f"baseline scalar table chain {t_base6 * 1e3:.3f} ms, ratio {t_base6 / t_hlf6:.1f}×"
    )

    for n in (10, 12):
        ts = tasks(n, n)
        t_opt = timed(lambda ts=ts: plan(ts, table, policy="optimal", sorties=False), 3)
        t_h = timed(lambda ts=ts: plan(ts, table, policy="hlf", sorties=False), 10)
        print(
            f"optimal plan, {n} tasks:           {t_opt * 1e3:8.1f} ms  (target ≤ 1 s)    "
            f"HLF of the same {t_h * 1e3:.2f} ms, ratio {t_opt / t_h:.0f}×"
        )
    cost = as_cost_model(table)
    eight = tasks(7, 8)
    t_dp8 = timed(lambda: optimal_order(cost, eight, 1.0), 5)
    t_bf8 = timed(lambda: brute_force_order(cost, eight, 1.0), 1)
    print(
        f"exact DP, 7 tasks:                {t_dp8 * 1e3:8.1f} ms  "
        f"brute force over 5040 orders {t_bf8 * 1e3:.0f} ms, ratio {t_bf8 / t_dp8:.0f}×"
    )

    many = tasks(1000, 1000)
    t_1000 = timed(lambda: plan(many, table, policy="hlf", sorties=False), 3)
    t_1000s = timed(lambda: plan(many, table, policy="hlf"), 1)
    many_p = plan(many, table, policy="hlf")
    t_q = timed(lambda: [table.best_speed(t.payload_kg, t.distance_m, 1.0) for t in many], 1)
    print(
        f"HLF plan, 1000 tasks:             {t_1000 * 1e3:8.1f} ms  "
        f"with {len(many_p.sorties)} sorties (first-fit) {t_1000s * 1e3:.0f} ms; "
        f"1000 scalar table queries {t_q * 1e3:.0f} ms, ratio {t_q / t_1000:.1f}×"
    )
    rand = tasks(1000, 7, grid=False)
    t_rand = timed(lambda: plan(rand, table, policy="hlf", sorties=False), 1)
    print(
        f"HLF plan, 1000 tasks, off-grid:   {t_rand * 1e3:8.1f} ms  (1000 distinct tasks: "
        "every task's curves prepared anew)"
    )


if __name__ == "__main__":
    main()
