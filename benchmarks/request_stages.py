"""Where a ``POST /v1/plans`` request's server CPU goes, measured inside the real service.

The service runs as ``socplan serve`` runs it (the same app, store, table, uvicorn options and
frozen start-up heap), with a thread-CPU timer (``time.thread_time``) around the ASGI app call
and around each stage of the plan route: the body's validation, the vehicle context, the plan
document (the planner, and the request's tasks converted and checked against the table), the
answer's encoding and the store's committed write (with the driver's own execute and commit).
``hey`` offers the load as in ``benchmarks/bench_api.py`` (``-c 20``, 200 req/s by default),
and the process CPU per request is read from ``/proc`` beside it.

Why inside the service: the stages cost more there than in a tight loop of one stage (each
request finds the caches cold, after idle gaps and the other processes of a shared machine),
so figures from separate micro-benchmarks do not add up to the request. The route makes no
``await`` that suspends between its first and last stage, so the timers count no other
request's work. That holds for a plan computed on the event loop (``hlf``/``given``, up to
6 tasks, and an exact plan whose subset DPs the service holds: ``optimal-12`` after its first
two requests, api/plan_compute.py); a pooled plan awaits its worker, and its rows would count
other requests' work, so bodies such as ``optimal-replan`` are not for this tool. Each timer
adds about a microsecond.

Run::

    python benchmarks/request_stages.py [--bodies all-go,table-ix-047] [--rounds 3]
        [--duration 8] [--rate 200]

It prints, per body, the median over the rounds (and the min–max) of each stage [ms of CPU per
request]; indented stages are parts of the one above them.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]

#: (label, depth) in print order; "other" rows are computed (the parent minus its parts).
ROWS = [
    ("process CPU (all threads, /proc)", 0),
    ("outside the app: uvicorn, event loop, sockets, other threads", 1),
    ("inside the ASGI app", 1),
    ("validate the body (PlanRequest.model_validate_json)", 2),
    ("vehicle context (decision_context)", 2),
    ("plan document (api.taskfile.plan_document)", 2),
    ("tasks from the request, table-range checks (planner_tasks)", 3),
    ("the planner (plan + to_dict)", 3),
    ("encode the document (orjson.dumps)", 2),
    ("answer and store (_store_plan)", 2),
    ("encode (the answer's id and annotations, the request: model_dump, orjson)", 3),
    ("store.add_plan_json (quota, committed insert)", 3),
    ("driver execute", 4),
    ("driver commit", 4),
    ("add_plan_json other (SQLAlchemy, retention, guard)", 4),
    ("answer/store other (id, answer's splice, Response, quota's client)", 3),
    ("the answer's send (uvicorn's send, the socket write)", 2),
    ("middleware, FastAPI routing, the response object (app − route handler − send)", 2),
    ("the route's own code (handler − the stages above; direct dispatch: the layer's own)", 2),
]


def child(port: int, data_dir: Path) -> None:
    """The service with the stage timers (prints the counters on SIGUSR1, then resets)."""
    sys.path.insert(0, str(ROOT))
    import orjson
    import uvicorn
    from pydantic import BaseModel

    import api.json_body_route as json_body_route
    import api.plan_compute as plan_compute
    import api.plan_quota as quota
    import api.routes.plans as plans
    import api.taskfile as taskfile
    import api.vehicle_model as vehicle_model
    from api.app import create_app, load_table, open_store
    from api.schemas import PlanRequest
    from api.server import freeze_heap, uvicorn_options
    from api.settings import Settings
    from api.store import Store

    acc: collections.Counter[str] = collections.Counter()
    clock = time.thread_time

    def timed(label: str, f: Callable[..., Any]) -> Callable[..., Any]:
        def run(*a: Any, **k: Any) -> Any:
            t0 = clock()
            try:
                return f(*a, **k)
            finally:
                acc[label] += clock() - t0

        return run

    def patch(obj: Any, name: str, label: str) -> None:
        setattr(obj, name, timed(label, getattr(obj, name)))

    validate = PlanRequest.model_validate_json
    PlanRequest.model_validate_json = timed("validate", validate)  # type: ignore[method-assign]
    patch(vehicle_model, "decision_context", "context")
    patch(plan_compute, "plan_document", "document")
    patch(taskfile, "planner_tasks", "tasks")
    patch(Store, "add_plan_json", "add_plan")
    in_store = [0]  # > 0 while _store_plan runs: its encodings are counted apart
    store_plan = timed("store_all", plans._store_plan)

    def store_counted(*a: Any, **k: Any) -> Any:
        in_store[0] += 1
        try:
            return store_plan(*a, **k)
        finally:
            in_store[0] -= 1

    plans._store_plan = store_counted  # type: ignore[assignment]

    def by_place(f: Callable[..., Any]) -> Callable[..., Any]:
        route, store = timed("encode_route", f), timed("encode_store", f)
        return lambda *a, **k: (store if in_store[0] else route)(*a, **k)

    class Encoder:  # orjson as the route and the quota see it, timed
        OPT_SORT_KEYS = orjson.OPT_SORT_KEYS
        dumps = staticmethod(by_place(orjson.dumps))

    plans.orjson = plan_compute.orjson = quota.orjson = Encoder  # type: ignore[assignment]
    BaseModel.model_dump = by_place(BaseModel.model_dump)  # type: ignore[method-assign]

    make_handler = json_body_route.JsonBodyRoute.get_route_handler

    def handler_timed(self: Any) -> Any:
        handler = make_handler(self)

        async def run(request: Any) -> Any:
            t0 = clock()
            try:
                return await handler(request)
            finally:
                acc["handler"] += clock() - t0

        return run

    json_body_route.JsonBodyRoute.get_route_handler = handler_timed  # type: ignore[method-assign]
    try:  # the direct dispatch of POST /v1/plans (session 7): its call, less its sends
        import api.direct_dispatch as direct_dispatch
    except ImportError:
        direct_dispatch = None  # type: ignore[assignment]
    if direct_dispatch is not None:
        dispatch = direct_dispatch.DirectDispatch.__call__

        async def dispatch_timed(self: Any, scope: Any, receive: Any, send: Any) -> None:
            if scope["type"] != "http" or scope["path"] != self.path:
                return await dispatch(self, scope, receive, send)
            sending = [0.0]

            async def send_inner(message: Any) -> None:
                t1 = clock()
                try:
                    await send(message)
                finally:
                    sending[0] += clock() - t1

            t0 = clock()
            try:
                await dispatch(self, scope, receive, send_inner)
            finally:
                acc["handler"] += clock() - t0 - sending[0]

        direct_dispatch.DirectDispatch.__call__ = dispatch_timed  # type: ignore[method-assign]
    settings = Settings(data_dir=data_dir, log_level="warning")
    table, table_path = load_table(settings)
    store = open_store(settings)
    dialect = store.engine.dialect
    dialect.do_execute = timed("execute", dialect.do_execute)  # type: ignore[method-assign]
    dialect.do_commit = timed("commit", dialect.do_commit)  # type: ignore[method-assign]
    app = create_app(
        settings, table=table, table_path=table_path, store=store, on_ready=freeze_heap
    )
    counts = {"n": 0}

    async def timed_app(scope: Any, receive: Any, send: Any) -> None:
        if scope["type"] != "http" or scope["path"] != "/v1/plans":
            return await app(scope, receive, send)

        async def send_timed(message: Any) -> None:
            t1 = clock()
            try:
                await send(message)
            finally:
                acc["send"] += clock() - t1

        t0 = clock()
        try:
            await app(scope, receive, send_timed)
        finally:
            acc["app"] += clock() - t0
            counts["n"] += 1

    def report(*_: Any) -> None:
        print(json.dumps({**acc, "n": counts["n"]}), flush=True)
        acc.clear()
        counts["n"] = 0

    signal.signal(signal.SIGUSR1, report)
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM, socket.IPPROTO_TCP)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.bind(("127.0.0.1", port))
    sock.listen(2048)
    config = uvicorn.Config(
        timed_app, log_config=None, log_level="warning", lifespan="on", **uvicorn_options(settings)
    )
    uvicorn.Server(config).run(sockets=[sock])


def rows_of(stages: dict[str, float], process_ms: float) -> dict[str, float]:
    """Counters [s over n requests] → the ROWS [ms per request]."""
    n = max(1, int(stages.get("n", 0)))

    def ms(key: str) -> float:
        return stages.get(key, 0.0) * 1e3 / n

    add = ms("add_plan")
    store_all = ms("store_all")
    document = ms("document")
    app = ms("app")
    return {
        ROWS[0][0]: process_ms,
        ROWS[1][0]: process_ms - app,
        ROWS[2][0]: app,
        ROWS[3][0]: ms("validate"),
        ROWS[4][0]: ms("context"),
        ROWS[5][0]: document,
        ROWS[6][0]: ms("tasks"),
        ROWS[7][0]: document - ms("tasks"),
        ROWS[8][0]: ms("encode_route"),
        ROWS[9][0]: store_all,
        ROWS[10][0]: ms("encode_store"),
        ROWS[11][0]: add,
        ROWS[12][0]: ms("execute"),
        ROWS[13][0]: ms("commit"),
        ROWS[14][0]: add - ms("execute") - ms("commit"),
        ROWS[15][0]: store_all - ms("encode_store") - add,
        ROWS[16][0]: ms("send"),
        ROWS[17][0]: app - ms("handler") - ms("send"),
        ROWS[18][0]: ms("handler")
        - ms("validate")
        - ms("context")
        - document
        - ms("encode_route")
        - store_all,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bodies", default="all-go,table-ix-047")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--duration", type=float, default=8.0, help="seconds per round")
    ap.add_argument("--rate", type=float, default=200.0, help="requests per second offered")
    ap.add_argument("--connections", type=int, default=20)
    ap.add_argument("--child", nargs=2, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child is not None:
        child(int(args.child[0]), Path(args.child[1]))
        return 0
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import httpx
    from bench_api import BODIES
    from service_load import free_port, hey_phase, load_average, settle, stop, wait_up

    load0 = load_average()
    results: dict[str, list[dict[str, float]]] = {}
    with tempfile.TemporaryDirectory(prefix="request_stages_") as tmp:
        port = free_port()
        env = {**os.environ, "PYTHONPATH": str(ROOT)}
        cmd = [sys.executable, str(Path(__file__).resolve()), "--child", str(port), tmp]
        proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, text=True)
        try:
            base = f"http://127.0.0.1:{port}"
            wait_up(f"{base}/v1/health", proc, 600)
            names = args.bodies.split(",")
            for name in names:  # warm the prepared task curves
                httpx.post(f"{base}/v1/plans", json=BODIES[name], timeout=60)
            settle(proc.pid)
            assert proc.stdout is not None
            for _ in range(args.rounds):
                for name in names:
                    proc.send_signal(signal.SIGUSR1)
                    proc.stdout.readline()  # counters reset
                    r = hey_phase(f"{base}/v1/plans", BODIES[name], args.rate, args.duration,
                                  args.connections, proc.pid)  # fmt: skip
                    proc.send_signal(signal.SIGUSR1)
                    stages = json.loads(proc.stdout.readline())
                    if r["codes"] != {"201": r["requests"]} or stages["n"] != r["requests"]:
                        raise SystemExit(f"{name}: answers {r['codes']}, timed {stages['n']}")
                    results.setdefault(name, []).append(rows_of(stages, r["cpu_ms"]))
        finally:
            stop(proc)
    print(
        f"POST /v1/plans: CPU per request by stage [ms], hey -c {args.connections} at "
        f"{args.rate:g} req/s, {args.rounds} round(s) of {args.duration:g} s; median (min–max); "
        f"1-min load average {load0:.2f} before, {load_average():.2f} after"
    )
    print("| stage | " + " | ".join(results) + " |")
    print("|---|" + "---|" * len(results))
    for label, depth in ROWS:
        cells = []
        for runs in results.values():
            v = sorted(run[label] for run in runs)
            cells.append(f"{statistics.median(v):.3f} ({v[0]:.3f}–{v[-1]:.3f})")
        print(f"| {'· ' * depth}{label} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
