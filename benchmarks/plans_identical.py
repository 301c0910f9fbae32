"""Plan documents of this checkout against those of a git ref, compared with ``==``.

For ``--cases`` seeded random requests (1–12 tasks of Table IX's payloads and distances in
the table's range, every policy, start SOCs 0.15–1.0, reserve 0.1 or 0.15, the executor's rule
with σ 0 or 0.019, a consumption multiplier 1 or 1.12 with its σ, a pack at R ×1 or ×4 for
the voltage rule; a third of the cases are re-plans of the case before from a new SOC, some
are earlier requests sent again, as they are or with one task's distance changed; and
``--cases``/3 more of tasks never seen, at any payload and distance in the range) each
checkout plans every request in one process (the request path's per-process memos in use,
as in the service) and prints the documents as JSON; the two lists must be equal, every
float to the last bit (JSON writes the shortest repr that reads back the same double).
``--no-numba`` runs both on the numpy path. The table is built once into a temporary data
directory shared by both.

Run::

    python benchmarks/plans_identical.py --baseline-ref aad1c53 [--cases 60] [--no-numba]
"""

from __future__ import annotations

import argparse
import json
import os
import random
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]


def requests(cases: int) -> list[dict[str, Any]]:
    rng = random.Random(2026)
    out: list[dict[str, Any]] = []
    for case in range(cases):
        if case % 3 == 2:  # a re-plan of the case before from a new SOC
            out.append({**out[-1], "initial_soc": round(rng.uniform(0.15, 1.0), 4)})
            continue
        if case % 7 == 6:  # an earlier request sent again (the rows kept across requests)
            out.append(dict(rng.choice(out)))
            continue
        if case % 7 == 5:  # an earlier request again with one task moved (the same ids)
            again = rng.choice(out)
            tasks = [dict(t) for t in again["body"]["tasks"]]
            j = rng.randrange(len(tasks))
            tasks[j]["distance_m"] = min(tasks[j]["distance_m"] + 25.0, 1000.0) - (
                50.0 if tasks[j]["distance_m"] >= 1000.0 else 0.0
            )
            out.append({**again, "body": {**again["body"], "tasks": tasks}})
            continue
        n = rng.choice([11, 12]) if case % 10 == 0 else rng.randint(1, 10)
        tasks = [
            {
                "id": str(i + 1),
                "payload_kg": rng.choice([0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4]),
                "distance_m": float(rng.randrange(100, 1001, 25)),
            }
            for i in range(n)
        ]
        mult = rng.choice([1.0, 1.0, 1.12])
        out.append(
            {
                "body": {
                    "tasks": tasks,
                    "initial_soc": round(rng.uniform(0.15, 1.0), 4),
                    "reserve_soc": rng.choice([0.1, 0.15]),
                    "policy": rng.choice(["hlf", "given", "optimal", "worst"]),
                },
                "initial_soc": None,
                "sigma": rng.choice([0.0, 0.019]),
                "correction": [mult, 0.05 if mult != 1.0 else 0.1, int(mult != 1.0)],
                "resistance_factor": rng.choice([1.0, 1.0, 4.0]),
            }
        )
        out[-1]["initial_soc"] = out[-1]["body"]["initial_soc"]
    return out + exact_replans() + exact_first_fit() + fresh_requests(cases // 3) + replan_series()


def exact_replans() -> list[dict[str, Any]]:
    """Requests of the exact policies (11 and 12 tasks: first-fit sorties) that meet the
    remembered subset DPs (``planner.schedule.subset_memo``): a request, the same tasks renamed
    from a new SOC, the same tasks in another order, and the first request again."""
    rng = random.Random(17)
    out: list[dict[str, Any]] = []
    for case in range(4):
        n = 12 - case % 2
        spec = [
            (
                rng.choice([0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4]),
                float(rng.randrange(100, 1001, 25)),
            )
            for _ in range(n)
        ]
        policy = "optimal" if case < 3 else "worst"
        soc = round(rng.uniform(0.4, 0.8), 4)
        mult = 1.12 if case == 2 else 1.0
        first = _exact_request(spec, soc, "a", policy, mult)
        out += [
            first,
            _exact_request(spec, round(rng.uniform(0.4, 0.8), 4), "b", policy, mult),
            _exact_request(spec[::-1], soc, "c", policy, mult),
            first,
        ]
    return out


def exact_first_fit() -> list[dict[str, Any]]:
    """First-fit sorties of the exact policies (11 and 12 tasks) whose trials the subset DP
    decides (``planner.schedule.trial_dp``): start SOCs from 0.25 to a full battery, reserves
    0.1 to 0.2, re-plans of the same tasks from new SOCs (session 9)."""
    rng = random.Random(29)
    out: list[dict[str, Any]] = []
    for case in range(4):
        spec = [
            (
                rng.choice([0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4]),
                float(rng.randrange(100, 1001, 25)),
            )
            for _ in range(12 - case % 2)
        ]
        policy = "worst" if case == 3 else "optimal"
        for k, soc in enumerate([1.0, 0.25, round(rng.uniform(0.3, 0.9), 4)]):
            req = _exact_request(spec, soc, f"f{k}", policy, 1.12 if case == 1 else 1.0)
            req["body"]["reserve_soc"] = [0.1, 0.15, 0.2][(case + k) % 3]
            req["sigma"] = [0.0, 0.019][k % 2]
            out.append(req)
    return out


def fresh_requests(cases: int) -> list[dict[str, Any]]:
    """Tasks never seen: distances anywhere in the table's range (not on a 25 m grid), so every
    task of every request is prepared anew (``TableCostModel._prepare``, its windows)."""
    rng = random.Random(2027)
    out: list[dict[str, Any]] = []
    for _ in range(cases):
        n = rng.randint(1, 10)
        tasks = [
            {
                "id": str(i + 1),
                "payload_kg": round(rng.uniform(0.1, 0.4), 6),
                "distance_m": round(rng.uniform(100.0, 1000.0), 6),
            }
            for i in range(n)
        ]
        soc = round(rng.uniform(0.15, 1.0), 4)
        mult = rng.choice([1.0, 1.12])
        out.append(
            {
                "body": {
                    "tasks": tasks,
                    "initial_soc": soc,
                    "reserve_soc": rng.choice([0.1, 0.15]),
                    "policy": rng.choice(["hlf", "given", "optimal", "worst"]),
                },
                "initial_soc": soc,
                "sigma": rng.choice([0.0, 0.019]),
                "correction": [mult, 0.05 if mult != 1.0 else 0.1, int(mult != 1.0)],
                "resistance_factor": rng.choice([1.0, 4.0]),
            }
        )
    return out


def replan_series() -> list[dict[str, Any]]:
    """A vehicle re-planning the same tasks from start SOCs drawn anew in a narrow band
    (``replan-047``): Table IX's six tasks (``hlf``) and six random ones (``given``), 16
    re-plans each, so that walks from a SOC between two earlier ones meet
    (``planner.schedule.sorties._bracketed``)."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from bench_api import TABLE_IX_TASKS

    rng = random.Random(47)
    own = [
        {"id": str(i + 1), "payload_kg": rng.choice([0.1, 0.2, 0.3, 0.4]),
         "distance_m": float(rng.randrange(300, 1001, 25))}
        for i in range(6)
    ]  # fmt: skip
    out: list[dict[str, Any]] = []
    for tasks, policy, lo, hi in ((TABLE_IX_TASKS, "hlf", 0.44, 0.5), (own, "given", 0.5, 0.7)):
        for _ in range(16):
            soc = round(rng.uniform(lo, hi), 6)
            body = {"tasks": [dict(t) for t in tasks], "initial_soc": soc, "policy": policy}
            out.append(
                {"body": body, "initial_soc": soc, "sigma": 0.0, "resistance_factor": 1.0,
                 "correction": [1.0, 0.1, 0]}
            )  # fmt: skip
    return out


def _exact_request(
    spec: list[tuple[float, float]], soc: float, tag: str, policy: str, mult: float
) -> dict[str, Any]:
    tasks = [{"id": f"{tag}{i}", "payload_kg": w, "distance_m": d} for i, (w, d) in enumerate(spec)]
    body = {"tasks": tasks, "initial_soc": soc, "reserve_soc": 0.1, "policy": policy}
    return {
        "body": body, "initial_soc": soc, "sigma": 0.019, "resistance_factor": 1.0,
        "correction": [mult, 0.05 if mult != 1.0 else 0.1, int(mult != 1.0)],
    }  # fmt: skip


def child(data_dir: str, cases: int) -> None:
    from api.app import load_table
    from api.schemas import PlanRequest
    from api.settings import Settings
    from api.taskfile import plan_document
    from planner.safety import ConsumptionCorrection, SafetyInputs

    table, _ = load_table(Settings(data_dir=Path(data_dir)))
    docs = []
    for req in requests(cases):
        body = PlanRequest.model_validate({**req["body"], "initial_soc": req["initial_soc"]})
        safety = SafetyInputs(
            sigma_soc=req["sigma"],
            correction=ConsumptionCorrection(*req["correction"]),
            resistance_factor=req["resistance_factor"],
        )
        docs.append(plan_document(body, table, safety, body.initial_soc))
    print(json.dumps(docs))


def run(repo: Path, data_dir: str, cases: int) -> list[Any]:
    env = {**os.environ, "PYTHONPATH": str(repo)}
    out = subprocess.run(
        [sys.executable, str(Path(__file__).resolve()), "--child", data_dir, str(cases)],
        cwd=repo, env=env, check=True, capture_output=True, text=True, timeout=1800,
    )  # fmt: skip
    docs: list[Any] = json.loads(out.stdout)
    return docs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline-ref", help="the git ref to compare with (required)")
    ap.add_argument("--cases", type=int, default=60)
    ap.add_argument("--no-numba", action="store_true")
    ap.add_argument("--child", nargs=2, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child is not None:
        child(args.child[0], int(args.child[1]))
        return
    if args.baseline_ref is None:
        ap.error("--baseline-ref is required")
    if args.no_numba:
        os.environ["SOCPLAN_NO_NUMBA"] = "1"
    with tempfile.TemporaryDirectory(prefix="plans_identical_") as tmp:
        base = Path(tmp) / "baseline"
        subprocess.run(
            ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(base), args.baseline_ref],
            check=True, capture_output=True,
        )  # fmt: skip
        try:
            before = run(base, tmp, args.cases)
            after = run(ROOT, tmp, args.cases)
        finally:
            subprocess.run(
                ["git", "-C", str(ROOT), "worktree", "remove", "--force", str(base)],
                capture_output=True,
            )
    same = sum(a == b for a, b in zip(before, after, strict=True))
    nogo = sum(not d["all_go"] for d in after)
    print(
        f"{same} of {len(after)} plan documents identical to {args.baseline_ref} "
        f"({'numpy path' if args.no_numba else 'numba kernels where installed'}; "
        f"{nogo} with a NO-GO row)"
    )
    for i, (a, b) in enumerate(zip(before, after, strict=True)):
        if a != b:
            print(f"  case {i} differs")
    sys.exit(0 if same == len(after) else 1)


if __name__ == "__main__":
    main()
