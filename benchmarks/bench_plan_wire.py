"""What a pooled plan's crossing costs besides the planning: a pickle of the request's model and
of the plan document (up to session 8) against the request's bytes and the encoded document
(session 9, :func:`api.routes.plans.plan_job` and :func:`~api.routes.plans.answer_json`).

For a plan request (``--body``, a body of ``benchmarks/bench_api.py``), both ways are timed in
this process on the same inputs, stage by stage, split into the service's side (the event
loop: what it sends, what it reads back, the answer's bytes) and the worker's side (what it
reads, what it sends). The planning itself is the same for both and left out. The figures are
the medians over ``--rounds`` of ``--repeat`` calls of CPU per plan (``time.process_time``); the
ratio is before / after. The socket writes and wake-ups are the same for both and left out too
(``benchmarks/bench_pool.py`` measures the wire's round trip).

Run::

    python benchmarks/bench_plan_wire.py [--body optimal-12] [--rounds 5] [--repeat 500]
"""

from __future__ import annotations

import argparse
import pickle
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import orjson

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

P = pickle.HIGHEST_PROTOCOL


def _cpu_us(f: Callable[[], Any], repeat: int) -> float:
    t0 = time.process_time()
    for _ in range(repeat):
        f()
    return (time.process_time() - t0) / repeat * 1e6


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--body", default="optimal-12")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--repeat", type=int, default=500)
    args = ap.parse_args(argv)

    from bench_api import BODIES

    from api.app import load_table
    from api.routes.plans import answer_json
    from api.schemas import PlanRequest
    from api.settings import Settings
    from api.taskfile import plan_document
    from api.vehicle_model import no_vehicle_safety

    table, _ = load_table(Settings())
    raw = orjson.dumps(BODIES[args.body])
    body = PlanRequest.model_validate_json(raw)
    safety = no_vehicle_safety()
    doc = plan_document(body, table, safety, body.initial_soc)
    notes = {"vehicle_id": None, "soc_source": {"source": "request"}, "planned_with": {"n": 1}}
    pid = "0123456789abcdef0123456789abcdef"

    old_job = pickle.dumps((body, safety, body.initial_soc, None), protocol=P)
    old_back = pickle.dumps(("ok", doc), protocol=P)
    new_job = pickle.dumps((raw, safety, body.initial_soc, None), protocol=P)
    encoded = orjson.dumps(doc)
    new_back = pickle.dumps(("ok", encoded), protocol=P)
    # the same answer both ways
    old_answer = orjson.dumps({"plan_id": pid, **{**pickle.loads(old_back)[1], **notes}})
    assert answer_json(pid, pickle.loads(new_back)[1], notes) == old_answer

    stages: dict[str, dict[str, Callable[[], Any]]] = {
        "service": {
            "before": lambda: (
                pickle.dumps((body, safety, body.initial_soc, None), protocol=P),
                orjson.dumps({"plan_id": pid, **{**pickle.loads(old_back)[1], **notes}}),
            ),
            "after": lambda: (
                pickle.dumps((raw, safety, body.initial_soc, None), protocol=P),
                answer_json(pid, pickle.loads(new_back)[1], notes),
            ),
        },
        "worker": {
            "before": lambda: (pickle.loads(old_job), pickle.dumps(("ok", doc), protocol=P)),
            "after": lambda: (
                PlanRequest.model_validate_json(pickle.loads(new_job)[0]),
                pickle.dumps(("ok", orjson.dumps(doc)), protocol=P),
            ),
        },
    }
    figures: dict[tuple[str, str], list[float]] = {}
    for _ in range(args.rounds):
        for side, ways in stages.items():
            for way, f in ways.items():
                f()
                figures.setdefault((side, way), []).append(_cpu_us(f, args.repeat))
    print(
        f"a pooled plan's crossing ({args.body}: {len(old_job)} / {len(new_job)} B sent, "
        f"{len(old_back)} / {len(new_back)} B back, before / after); CPU per plan [us], "
        f"median of {args.rounds} rounds of {args.repeat}"
    )
    print("| side | before (pickles) | after (bytes) | ratio |")
    print("|---|---|---|---|")
    for side in stages:
        b = statistics.median(figures[(side, "before")])
        a = statistics.median(figures[(side, "after")])
        print(f"| {side} | {b:.1f} | {a:.1f} | {b / a:.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
