"""Planner CPU per plan, in process, on the exact path of ``POST /v1/plans`` (issue 17 item 1).

What one request costs the planner: :func:`api.taskfile.plan_document` on the validated
request with the executor's decision rule (:func:`api.vehicle_model.no_vehicle_safety`: the
k·σ rule and the validity envelope per task), the service's default table, for the three
bodies of ``benchmarks/bench_api.py``:

- ``all-go``: Table IX from SOC 1.0 (every task GO, one sortie);
- ``table-ix-047``: Table IX from SOC 0.47 (NO-GO tasks, sortie advice);
- ``optimal-12``: 12 tasks, policy ``optimal``, from SOC 0.6 (exact order search and sorties;
  the service runs it in its work pool);
- ``hlf-10-047``: ten tasks (Table IX's six, then its first four again) from SOC 0.47, policy
  ``hlf``: the largest plan whose sorties are an exact partition (up to 10 tasks; 11 and 12 are
  first-fit), so the costliest ``hlf`` plan of at most 12 tasks;
- ``fresh-047``: Table IX from about 0.47 with every request's distances and start SOC drawn
  anew (seeded), so no per-task preparation is reused from an earlier request: the cost of a
  request whose tasks the planner has not seen (planned on a second copy of the table, so that
  they do not evict the repeated bodies' prepared tasks);
- ``replan-047``: Table IX's own tasks with every request's start SOC drawn anew in
  [0.45, 0.49] (seeded): a re-plan of known tasks from a SOC not asked before, so only what
  does not depend on the current SOC (the fresh battery's rows and walks from SOC 1.0, each
  task's preparation) can be reused (on a third copy of the table);
- ``optimal-replan``: ``optimal-12``'s tasks with every request's start SOC drawn anew in
  [0.55, 0.65] (seeded): the exact policy's re-plan, which can reuse only the full battery's
  subset DP and its groups (``planner.schedule.subset_memo``), not the one from the current
  SOC (on a fourth copy of the table).

Figures are process CPU time (``time.process_time``) per plan, the median of ``--rounds``
rounds of ``--repeat`` plans each, after one warm-up plan (:data:`WARMUP`: 20 for
``optimal-replan``). ``--baseline-ref REF`` runs the same
measurement on git ref REF (a temporary worktree) in a second process, the two interleaved
round by round (the machine's load hits both alike), and prints the ratio before/after.
The table is built once into a temporary data directory shared by both.

Each process freezes its heap once its tables are loaded, before the first plan
(``gc.collect(); gc.freeze()``), as ``socplan serve`` freezes its start-up heap
(``api.server.freeze_heap``): a full collection then walks only what the plans made, as in
the service. Up to session 8 it did not, and a full collection over some 210 000 start-up
objects (150–190 ms) fell in one round of three of ``fresh-047`` and in the first
``replan-047`` plans.

The exact policies' subset DP uses numba's kernels when the ``fast`` extra is installed
(:mod:`planner.schedule.task_ends_compiled`; the line under the table says which);
``--no-numba`` measures both processes on the numpy path (``SOCPLAN_NO_NUMBA=1``). The
kernels' compilation or cache load happens in the warm-up plan, outside the figures.

Run::

    python benchmarks/bench_plan_cpu.py [--baseline-ref REF] [--rounds 5] [--repeat 50] [--quick]
                                        [--no-numba]
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import random
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_api import BODIES, TABLE_IX_TASKS  # noqa: E402

PHASES = (
    "all-go",
    "table-ix-047",
    "hlf-10-047",
    "optimal-12",
    "fresh-047",
    "replan-047",
    "optimal-replan",
)
#: The bodies of bench_api, and one of ten tasks (module docstring).
PLAN_BODIES: dict[str, dict[str, Any]] = {
    **BODIES,
    "hlf-10-047": {
        "tasks": [{**TABLE_IX_TASKS[i % 6], "id": str(i + 1)} for i in range(10)],
        "initial_soc": 0.47,
        "policy": "hlf",
    },
}
#: Plans per round are divided by this for the exact policy (each plan is ~100× an hlf one).
SLOW = {"optimal-12": 10, "optimal-replan": 10}
#: Warm-up plans per phase (1 unless listed): the exact re-plan's first plans from new SOCs
#: prepare the table's refinement windows of the SOC intervals they reach (the first five cost
#: about 3x the later ones, measured); its figure is the steady state of a vehicle re-planning.
WARMUP = {"optimal-replan": 20}


def _fresh_body(rng: random.Random) -> dict[str, Any]:
    tasks = [
        {**t, "distance_m": float(t["distance_m"]) + rng.uniform(0.0, 40.0)} for t in TABLE_IX_TASKS
    ]
    return {"tasks": tasks, "initial_soc": rng.uniform(0.45, 0.49), "policy": "hlf"}


def child(data_dir: str) -> None:
    """Serve ``<phase> <n>`` lines on stdin: plan n times, answer the CPU ms per plan."""
    from api.app import load_table
    from api.schemas import PlanRequest
    from api.settings import Settings
    from api.taskfile import plan_document
    from api.vehicle_model import no_vehicle_safety

    table, _ = load_table(Settings(data_dir=Path(data_dir)))
    # the fresh tasks on a second copy of the table (its own per-task caches): they would
    # otherwise evict the repeated bodies' prepared tasks between rounds
    fresh_table, _ = load_table(Settings(data_dir=Path(data_dir)))
    replan_table, _ = load_table(Settings(data_dir=Path(data_dir)))
    exact_table, _ = load_table(Settings(data_dir=Path(data_dir)))
    gc.collect()
    gc.freeze()  # as the service freezes its start-up heap (api.server.freeze_heap)
    rng = random.Random(17)
    rng_replan = random.Random(47)
    rng_exact = random.Random(60)

    def one(phase: str) -> None:
        on = table
        if phase == "fresh-047":
            raw, on = _fresh_body(rng), fresh_table
        elif phase == "replan-047":
            raw = {**BODIES["table-ix-047"], "initial_soc": rng_replan.uniform(0.45, 0.49)}
            on = replan_table
        elif phase == "optimal-replan":
            raw = {**BODIES["optimal-12"], "initial_soc": rng_exact.uniform(0.55, 0.65)}
            on = exact_table
        else:
            raw = PLAN_BODIES[phase]
        body = PlanRequest.model_validate(raw)
        plan_document(body, on, no_vehicle_safety(), body.initial_soc)

    for phase in PHASES:
        for _ in range(WARMUP.get(phase, 1)):
            one(phase)  # warm-up (imports, the table adapter, each task's curves)
    print("ready", flush=True)
    for line in sys.stdin:
        phase, n = line.split()
        t0 = time.process_time()
        for _ in range(int(n)):
            one(phase)
        print(json.dumps((time.process_time() - t0) / int(n) * 1e3), flush=True)


class Runner:
    def __init__(self, label: str, repo: Path, data_dir: str) -> None:
        self.label = label
        env = {**os.environ, "PYTHONPATH": str(repo)}
        self.proc = subprocess.Popen(
            [sys.executable, str(Path(__file__).resolve()), "--child", data_dir],
            cwd=repo,
            env=env,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        assert self.proc.stdout is not None
        if self.proc.stdout.readline().strip() != "ready":
            raise SystemExit(f"{label}: the benchmark process did not start")

    def run(self, phase: str, n: int) -> float:
        assert self.proc.stdin is not None and self.proc.stdout is not None
        self.proc.stdin.write(f"{phase} {n}\n")
        self.proc.stdin.flush()
        return float(json.loads(self.proc.stdout.readline()))

    def close(self) -> None:
        if self.proc.stdin is not None:
            self.proc.stdin.close()
        self.proc.wait(timeout=60)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline-ref", help="also measure this git ref (before/after)")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--repeat", type=int, default=50, help="plans per round (hlf bodies)")
    ap.add_argument("--quick", action="store_true", help="3 rounds of 10 plans")
    ap.add_argument("--no-numba", action="store_true", help="the numpy path of the subset DP")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child is not None:
        child(args.child)
        return
    if args.quick:
        args.rounds, args.repeat = 3, 10
    if args.no_numba:
        os.environ["SOCPLAN_NO_NUMBA"] = "1"
    with tempfile.TemporaryDirectory(prefix="bench_plan_cpu_") as tmp:
        runners: list[Runner] = []
        base = Path(tmp) / "baseline"
        try:
            if args.baseline_ref is not None:
                subprocess.run(
                    ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(base),
                     args.baseline_ref], check=True, capture_output=True,
                )  # fmt: skip
                runners.append(Runner(f"before ({args.baseline_ref})", base, tmp))
            runners.append(Runner("after (this checkout)", ROOT, tmp))
            results: dict[tuple[str, str], list[float]] = {}
            for _ in range(args.rounds):
                for phase in PHASES:
                    n = max(1, args.repeat // SLOW.get(phase, 1))
                    for r in runners:
                        results.setdefault((r.label, phase), []).append(r.run(phase, n))
        finally:
            for r in runners:
                r.close()
            if args.baseline_ref is not None:
                subprocess.run(
                    ["git", "-C", str(ROOT), "worktree", "remove", "--force", str(base)],
                    capture_output=True,
                )
    print(
        f"planner CPU per plan (plan_document with the executor's rule), median of "
        f"{args.rounds} rounds; load average {os.getloadavg()[0]:.1f}"
    )
    labels = [r.label for r in runners]
    ratio = "   ratio" if len(labels) > 1 else ""
    print(f"{'phase':14s}" + "".join(f"{lab:>28s}" for lab in labels) + ratio)
    for phase in PHASES:
        meds = [statistics.median(results[(lab, phase)]) for lab in labels]
        row = f"{phase:14s}" + "".join(f"{m:25.3f} ms" for m in meds)
        if len(meds) > 1:
            row += f"   {meds[0] / meds[1]:5.2f}×"
        print(row)
    print(f"subset DP of this checkout: {_engine()}")


def _engine() -> str:
    sys.path.insert(0, str(ROOT))
    try:
        from planner.schedule.task_ends_compiled import ends_kernels
    except ImportError:
        return "task-by-task (no planner.schedule.task_ends_compiled)"
    return "numba kernels" if ends_kernels() is not None else "numpy path"


if __name__ == "__main__":
    main()
