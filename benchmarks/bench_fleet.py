"""Fleet-plan benchmark: the service's engine against OR-Tools' routing solver and, on small
instances, against the exhaustive optimum.

Instances: random task sets on the default table's grid (payload 0.1–0.4 kg, distance
100–1000 m), vehicles with random start SOCs (0.3–1.0), reserve 0.1, swap time 120 s. Three
answers per instance:

* **engine**: :func:`planner.fleet.plan_fleet` (construction + local search, battery-aware GO
  on every leg);
* **OR-Tools**: ``pywrapcp`` routing, each vehicle given ``--sorties`` battery slots (one route
  per slot; slot k + 1 starts ``swap_time_s`` after slot k ends when it is used). Its battery
  model must be linear: each task's demand is its ΔSOC from a full battery at its best speed,
  each slot's capacity its usable SOC (start − reserve, then 1 − reserve); objective: the
  makespan (global span of the time dimension) or, for ``swaps``, a fixed cost per used fresh
  slot. Its assignment and order are then *re-evaluated* with the battery-aware route model
  (swap when the next task is NO-GO), the model the engine optimises, so the figures compare;
* **exact** (n ≤ 7): :func:`planner.fleet.exact_search`.

``--baseline-ref REF`` also runs the engine of commit REF (its ``planner`` package, extracted with
``git archive``) in a child process on the same instances, interleaved with this one's (the
child is asked each case right before this process runs it, so both see the same machine
load), and prints both CPU times, their ratio and whether the plans are identical.

Run::

    python benchmarks/bench_fleet.py [--vehicles 5 --tasks 30 --instances 3 --seconds 10]
        [--baseline-ref 7e212d2~1]
"""

from __future__ import annotations

import argparse
import io
import json
import os
import random
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path
from typing import IO, Any

from planner.fleet import FleetVehicle, evaluate_route, exact_search, objective_key, plan_fleet
from planner.schedule import Task, as_cost_model
from planner.table import DroneModel, TableAxes, build_table

SWAP_S = 120.0
RESERVE = 0.1


def instance(rng: random.Random, cost: Any, mission: Any, m: int, n: int) -> tuple[list, list]:
    tasks = [
        Task(f"t{i}", rng.choice([0.1, 0.2, 0.3, 0.4]), float(rng.randrange(100, 1001, 50)))
        for i in range(n)
    ]
    vehicles = [
        FleetVehicle(f"v{k}", cost, mission, round(rng.uniform(0.3, 1.0), 3), RESERVE, SWAP_S)
        for k in range(m)
    ]
    return vehicles, tasks


# The baseline engine's side: reads one case per line (tasks, vehicles, objective), answers
# with its CPU time and plan. Runs with PYTHONPATH set to the baseline's extracted tree only.
_CHILD = """
import json, sys, time
from planner.fleet import FleetVehicle, plan_fleet
from planner.schedule import Task, as_cost_model
from planner.table import DroneModel, TableAxes, build_table
table = build_table(DroneModel.default(), TableAxes.paper())
cost, mission = as_cost_model(table), table.model.mission
print(json.dumps({"ready": True}), flush=True)
for line in sys.stdin:
    case = json.loads(line)
    tasks = [Task(i, w, d) for i, w, d in case["tasks"]]
    vehicles = [FleetVehicle(i, cost, mission, s, r, g) for i, s, r, g in case["vehicles"]]
    c0 = time.process_time()
    p = plan_fleet(vehicles, tasks, case["objective"])
    cpu = time.process_time() - c0
    out = {"cpu": cpu, "makespan": p.makespan_s, "swaps": p.battery_swaps,
           "orders": [r.order for r in p.routes]}
    print(json.dumps(out), flush=True)
"""


class Baseline:
    """The engine of another commit in a child process (see the module docstring)."""

    def __init__(self, ref: str) -> None:
        root = Path(__file__).resolve().parent.parent
        self._dir = tempfile.TemporaryDirectory(prefix="bench_fleet_base_")
        archive = subprocess.run(
            ["git", "-C", str(root), "archive", ref, "planner"],
            check=True,
            capture_output=True,
        ).stdout
        with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
            tar.extractall(self._dir.name, filter="data")
        env = {**os.environ, "PYTHONPATH": self._dir.name}
        self._proc = subprocess.Popen(
            [sys.executable, "-c", _CHILD],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            cwd=self._dir.name,
            env=env,
        )
        assert self._readline()["ready"]

    def _readline(self) -> dict[str, Any]:
        out: IO[str] | None = self._proc.stdout
        assert out is not None
        line = out.readline()
        if not line:
            raise RuntimeError("the baseline engine's process ended")
        return dict(json.loads(line))

    def plan(
        self, vehicles: list[FleetVehicle], tasks: list[Task], objective: str
    ) -> dict[str, Any]:
        case = {
            "tasks": [(t.id, t.payload_kg, t.distance_m) for t in tasks],
            "vehicles": [(v.id, v.initial_soc, v.reserve_soc, v.swap_time_s) for v in vehicles],
            "objective": objective,
        }
        assert self._proc.stdin is not None
        self._proc.stdin.write(json.dumps(case) + "\n")
        self._proc.stdin.flush()
        return self._readline()

    def close(self) -> None:
        if self._proc.stdin is not None:
            self._proc.stdin.close()
        try:
            self._proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()
        self._dir.cleanup()


def ortools_plan(
    vehicles: list[FleetVehicle], tasks: list[Task], objective: str, sorties: int, seconds: float
) -> tuple[list[list[Task]], int] | None:
    """Per-vehicle task orders from OR-Tools and the fresh batteries it planned (None if it
    found no solution)."""
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2

    n, m = len(tasks), len(vehicles)
    scale = 1_000_000  # SOC and seconds as integers (micro-units, milliseconds)
    cost = vehicles[0].cost
    full = [cost.best_speed(t.payload_kg, t.distance_m, 1.0) for t in tasks]
    demand = [0] + [round(c.delta_soc * scale) for c in full]
    from planner.fleet import task_flight_time_s

    service_ms = [0] + [
        round(1000 * task_flight_time_s(vehicles[0].mission, t.distance_m, c.speed_mps))
        for t, c in zip(tasks, full, strict=True)
    ]
    slots = [(k, s) for k in range(m) for s in range(sorties)]
    caps = [
        max(0, round(((vehicles[k].initial_soc if s == 0 else 1.0) - RESERVE) * scale))
        for k, s in slots
    ]
    manager = pywrapcp.RoutingIndexManager(n + 1, len(slots), 0)
    routing = pywrapcp.RoutingModel(manager)

    def time_cb(i: int, _j: int) -> int:
        return service_ms[manager.IndexToNode(i)]

    def demand_cb(i: int) -> int:
        return demand[manager.IndexToNode(i)]

    t_cb = routing.RegisterTransitCallback(time_cb)
    d_cb = routing.RegisterUnaryTransitCallback(demand_cb)
    routing.AddDimensionWithVehicleCapacity(d_cb, 0, caps, True, "soc")
    horizon = sum(service_ms) + int(SWAP_S * 1000) * len(slots) + 1
    routing.AddDimension(t_cb, 0, horizon, False, "time")
    tdim = routing.GetDimensionOrDie("time")
    solver = routing.solver()
    for idx, (_k, s) in enumerate(slots):
        if s == 0:
            solver.Add(tdim.CumulVar(routing.Start(idx)) == 0)
        else:
            prev = idx - 1
            active = routing.ActiveVehicleVar(idx)
            solver.Add(
                tdim.CumulVar(routing.Start(idx))
                >= tdim.CumulVar(routing.End(prev)) + int(SWAP_S * 1000) * active
            )
            # use slots in order: a fresh battery only after the one before was used
            solver.Add(active <= routing.ActiveVehicleVar(prev))
            if objective == "swaps":
                routing.SetFixedCostOfVehicle(10 * horizon, idx)
        routing.SetVehicleUsedWhenEmpty(s == 0, idx)
    if objective == "makespan":
        tdim.SetGlobalSpanCostCoefficient(100)
    else:
        tdim.SetGlobalSpanCostCoefficient(1)
    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    params.local_search_metaheuristic = (
        routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    )
    params.time_limit.FromMilliseconds(int(seconds * 1000))
    sol = routing.SolveWithParameters(params)
    if sol is None:
        return None
    orders: list[list[Task]] = [[] for _ in range(m)]
    planned = 0
    for idx, (k, s) in enumerate(slots):
        i = sol.Value(routing.NextVar(routing.Start(idx)))
        planned += int(s > 0 and not routing.IsEnd(i))
        while not routing.IsEnd(i):
            orders[k].append(tasks[manager.IndexToNode(i) - 1])
            i = sol.Value(routing.NextVar(i))
    return orders, planned


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vehicles", type=int, default=5)
    ap.add_argument("--tasks", type=int, default=30)
    ap.add_argument("--instances", type=int, default=3)
    ap.add_argument("--sorties", type=int, default=3, help="battery slots per vehicle (OR-Tools)")
    ap.add_argument("--seconds", type=float, default=10.0, help="OR-Tools time limit")
    ap.add_argument("--small", type=int, default=6, help="tasks of the exact comparison")
    ap.add_argument("--seed", type=int, default=17)
    ap.add_argument("--baseline-ref", help="also run this commit's engine (git ref)")
    ap.add_argument("--no-ortools", action="store_true", help="skip the OR-Tools column")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    table = build_table(DroneModel.default(), TableAxes.paper())
    cost, mission = as_cost_model(table), table.model.mission
    print(f"table built in {time.perf_counter() - t0:.1f} s")
    base = Baseline(args.baseline_ref) if args.baseline_ref else None
    try:
        rng = _fleet_table(args, cost, mission, base)
    finally:
        if base is not None:
            base.close()
    _exact_table(args, cost, mission, rng)
    return 0


def _fleet_table(
    args: argparse.Namespace, cost: Any, mission: Any, base: Baseline | None
) -> random.Random:
    rng = random.Random(args.seed)
    print(f"\n{args.vehicles} vehicles x {args.tasks} tasks, {args.instances} instances")
    head = "| instance | objective | engine makespan s | swaps | CPU s |"
    if base is not None:
        head += f" {args.baseline_ref} CPU s | ratio | same plan |"
    head += (" OR-Tools makespan s (re-evaluated) | swaps (re-evaluated) | "
             "swaps OR-Tools planned | engine/OR-Tools |")  # fmt: skip
    print(head)
    print("|---" * (head.count("|") - 1) + "|")
    ratios: dict[str, list[float]] = {"makespan": [], "swaps": []}
    cpus: list[tuple[float, float]] = []
    for inst in range(args.instances):
        vehicles, tasks = instance(rng, cost, mission, args.vehicles, args.tasks)
        for objective in ("makespan", "swaps"):
            old = base.plan(vehicles, tasks, objective) if base is not None else None
            c0 = time.process_time()
            eng = plan_fleet(vehicles, tasks, objective)
            cpu = time.process_time() - c0
            row = (
                f"| {inst} | {objective} | {eng.makespan_s:.1f} | {eng.battery_swaps} | {cpu:.2f} |"
            )
            if old is not None:
                same = old["orders"] == [r.order for r in eng.routes]
                cpus.append((old["cpu"], cpu))
                row += f" {old['cpu']:.2f} | {old['cpu'] / cpu:.1f} | {'yes' if same else 'NO'} |"
                if not same:
                    row += f" (baseline {old['makespan']:.1f} s / {old['swaps']} swaps)"
            got = (
                None
                if args.no_ortools
                else ortools_plan(vehicles, tasks, objective, args.sorties, args.seconds)
            )
            if got is None:
                print(row + (" skipped |" if args.no_ortools else " no solution |") + " | | |")
                continue
            orders, planned = got
            routes = [evaluate_route(v, o) for v, o in zip(vehicles, orders, strict=True)]
            key_o = objective_key(routes, objective)
            key_e = objective_key(list(eng.routes), objective)
            ratio = key_e[0] / key_o[0] if 0 < key_o[0] < float("inf") else float("nan")
            if objective == "makespan":
                ratios[objective].append(ratio)
            swaps_o = sum(r.swaps for r in routes)
            print(
                row
                + f" {max(r.time_s for r in routes):.0f} | {swaps_o} | {planned} | {ratio:.3f} |"
            )
    if ratios["makespan"]:
        print(f"makespan engine / OR-Tools: median {statistics.median(ratios['makespan']):.3f}")
    if cpus:
        old_t, new_t = sum(c[0] for c in cpus), sum(c[1] for c in cpus)
        print(f"engine CPU in all: {args.baseline_ref} {old_t:.2f} s, this {new_t:.2f} s, "
              f"ratio {old_t / new_t:.1f}")  # fmt: skip
    return rng  # the exact comparison's instances follow (as they always did)


def _exact_table(args: argparse.Namespace, cost: Any, mission: Any, rng: random.Random) -> None:
    print(f"\nexact comparison: 2 vehicles x {args.small} tasks, {args.instances} instances")
    print("| instance | objective | engine | exact | gap |")
    print("|---|---|---|---|---|")
    for inst in range(args.instances):
        vehicles, tasks = instance(rng, cost, mission, 2, args.small)
        for objective in ("makespan", "swaps"):
            eng = plan_fleet(vehicles, tasks, objective)
            ex = exact_search(vehicles, tasks, objective)
            ke = objective_key(list(eng.routes), objective)[0]
            kx = objective_key(ex, objective)[0]
            gap = (ke - kx) / kx if kx else (0.0 if ke == kx else float("inf"))
            print(f"| {inst} | {objective} | {ke:.1f} | {kx:.1f} | {gap:+.2%} |")


if __name__ == "__main__":
    raise SystemExit(main())
