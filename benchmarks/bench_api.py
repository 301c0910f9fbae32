"""Service benchmark: POST /v1/plans under load from a non-Python load generator, beside a
hello-world FastAPI app measured in the same run.

Both servers run in subprocesses on free loopback ports, both under uvicorn with the same socket
set-up (``IPPROTO_TCP``, so asyncio sets ``TCP_NODELAY``) and log level; the load generator is
``hey`` (Go; Debian package ``hey``), so the client's own interpreter never adds to the tail.
``hey -c C -q R/C`` keeps C keep-alive connections each rate-limited to R/C requests per second
(R = 200 by default); its per-request CSV gives the latencies, from which this script takes
p50/p99/max. Server CPU per request is read from ``/proc/<pid>/stat`` before and after a phase.
hey's connections start together and tick together, so at ``-c 20 -q 10`` the requests come
in bursts of 20 every 100 ms, and a p99 measured so is about the time to serve 20 requests in
a row. ``--arrivals`` also runs every phase with ``wrk`` (C, Debian package ``wrk``) and
exponential waits before each request: arrivals close to a Poisson stream of the same rate
(``service_load.hey_phase``); the rows of those phases are marked ``(poisson)``.
The hello-world app also answers ``POST /hello-answer?n=N``: the Table IX body in, N bytes of
JSON out with a 201 and a ``Location`` (N: the first body's answer length), so the HTTP floor
of a plan's request and answer is measured beside it.

Bodies: ``all-go`` (Table IX from SOC 1.0: every task GO, one sortie), ``table-ix-047`` (Table
IX from SOC 0.47, docs/examples/table_ix.json: NO-GO tasks and sortie advice), and
``optimal-12`` (12 tasks, policy ``optimal``, from SOC 0.6: exact order search and sorties);
with the poisson arrivals also ``replan-047`` (Table IX from a start SOC drawn anew for each
request in [0.45, 0.49]), ``fresh-047`` (the distances drawn anew too) and ``optimal-replan``
(``optimal-12`` from a SOC drawn in [0.55, 0.65]; all three in :data:`DRAWN`): the
planner remembers answers by their exact inputs, so a body sent again and again finds them; a
re-plan from a new SOC, or a new delivery set, does not.
Targets (issue 17): ≤ 2 ms server CPU per plan of ≤ 12 tasks with sorties; p99 ≤ 20 ms at
200 req/s.

``--baseline-ref REF`` also runs the service of git ref REF (from a temporary worktree) beside
this checkout's, with the same client, machine and hello-world figures: the "before" and "after"
of a change in one run. Both services are up at once and each phase runs on one, then the other;
``--rounds N`` repeats the whole sequence N times and prints medians (and the CPU's min–max), so
that a change of the shared machine's load falls on both alike. ``--repo PATH`` runs the service
from another checkout instead of this one. Server CPU counts the service process and its
work-pool processes (``api.workers``). Before each phase every service is left to become idle
(``service_load.settle``: under 5 % of a CPU over 1 s): a phase that saturated a service leaves
requests queued and workers busy after its load generator stops, and up to session 10 that
load fell on the next phase (an exact re-plan's p99 of 24–113 ms alone, 198–343 ms right after
``fresh-047``).

Run::

    python benchmarks/bench_api.py [--rate 200] [--duration 10] [--rounds 3] [--baseline-ref REF]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import httpx

sys.path.insert(0, str(Path(__file__).resolve().parent))
from service_load import (
    ARRIVALS,
    free_port,
    hey_command,
    hey_phase,
    load_average,
    settle,
    start_socplan,
    stop,
    wait_up,
)

ROOT = Path(__file__).resolve().parents[1]

TABLE_IX_TASKS = [
    {"id": "1", "payload_kg": 0.3, "distance_m": 100},
    {"id": "2", "payload_kg": 0.1, "distance_m": 200},
    {"id": "3", "payload_kg": 0.4, "distance_m": 300},
    {"id": "4", "payload_kg": 0.3, "distance_m": 400},
    {"id": "5", "payload_kg": 0.4, "distance_m": 600},
    {"id": "6", "payload_kg": 0.2, "distance_m": 900},
]

#: 12 tasks spread over the table's grid (fixed, so every run plans the same set).
TWELVE_TASKS = [
    {"id": f"t{i + 1}", "payload_kg": w, "distance_m": d}
    for i, (w, d) in enumerate(
        [
            (0.1, 150),
            (0.2, 250),
            (0.3, 350),
            (0.4, 450),
            (0.1, 550),
            (0.2, 650),
            (0.3, 750),
            (0.4, 850),
            (0.15, 300),
            (0.25, 500),
            (0.35, 200),
            (0.1, 900),
        ]
    )
]

BODIES: dict[str, dict[str, Any]] = {
    "all-go": {"tasks": TABLE_IX_TASKS, "initial_soc": 1.0, "policy": "hlf"},
    "table-ix-047": {"tasks": TABLE_IX_TASKS, "initial_soc": 0.47, "policy": "hlf"},
    "optimal-12": {"tasks": TWELVE_TASKS, "initial_soc": 0.6, "policy": "optimal"},
    "replan-047": {"tasks": TABLE_IX_TASKS, "initial_soc": 0.47, "policy": "hlf"},
    "fresh-047": {"tasks": TABLE_IX_TASKS, "initial_soc": 0.47, "policy": "hlf"},
    "optimal-replan": {"tasks": TWELVE_TASKS, "initial_soc": 0.6, "policy": "optimal"},
    # the floors of the two ways a plan is computed (not in the default --bodies): 2 tasks on
    # the event loop, and the same 2 tasks through the work pool (policy optimal)
    "hlf-2": {"tasks": TABLE_IX_TASKS[:2], "initial_soc": 1.0, "policy": "hlf"},
    "optimal-2": {"tasks": TABLE_IX_TASKS[:2], "initial_soc": 1.0, "policy": "optimal"},
}
#: The bodies measured unless ``--bodies`` says otherwise.
DEFAULT_BODIES = (
    "all-go",
    "table-ix-047",
    "optimal-12",
    "replan-047",
    "fresh-047",
    "optimal-replan",
)
#: Bodies with values drawn anew for every request (only with ``--arrivals poisson``: wrk
#: writes each request's body): the template, and each placeholder's range (uniform).
#: ``replan-047``: a vehicle's next plan of tasks the service has planned before, from its new
#: SOC; no answer from an identical earlier request can be reused, only what does not depend
#: on the SOC. ``fresh-047``: every distance too (Table IX's + [0, 40] m, as
#: ``benchmarks/bench_plan_cpu.py``'s ``fresh-047``): a new delivery set whose tasks the
#: planner has never seen, so nothing prepared per task is reused. ``optimal-replan``:
#: ``optimal-12`` from a start SOC drawn anew in [0.55, 0.65] (as ``bench_plan_cpu.py``'s):
#: the exact search remembers its answers by exact inputs, a new SOC finds none.
DRAWN: dict[str, tuple[dict[str, Any], dict[str, tuple[float, float]]]] = {
    "replan-047": (
        {**BODIES["replan-047"], "initial_soc": "__SOC__"},
        {"__SOC__": (0.45, 0.49)},
    ),
    "fresh-047": (
        {
            **BODIES["fresh-047"],
            "tasks": [{**t, "distance_m": f"__D{i}__"} for i, t in enumerate(TABLE_IX_TASKS)],
            "initial_soc": "__SOC__",
        },
        {
            "__SOC__": (0.45, 0.49),
            **{
                f"__D{i}__": (float(t["distance_m"]), float(t["distance_m"]) + 40.0)
                for i, t in enumerate(TABLE_IX_TASKS)
            },
        },
    ),
    "optimal-replan": (
        {**BODIES["optimal-replan"], "initial_soc": "__SOC__"},
        {"__SOC__": (0.55, 0.65)},
    ),
}

#: The mix phase (poisson only): the issue's three bodies as a service meets them, a plan from a
#: full battery, Table IX's re-plan from a SOC near 0.47 and the exact policy's 12 tasks from a
#: SOC near 0.6, each SOC drawn per request (:data:`DRAWN`); each request is one of the three,
#: chosen uniformly (assumption: equal shares).
MIX = ("all-go", "replan-047", "optimal-replan")

HELLO_APP = """
import socket, sys
import uvicorn
from fastapi import FastAPI, Response

app = FastAPI()
ANSWERS = {}

@app.post("/hello-answer")
async def hello_answer(body: dict, n: int) -> Response:
    # JSON text of exactly n bytes, made once per size; 201 with a Location, as a plan's answer
    if n not in ANSWERS:
        ANSWERS[n] = b'{"pad":"' + b"x" * max(0, n - 10) + b'"}'
    return Response(ANSWERS[n], status_code=201, media_type="application/json",
                    headers={"Location": "/hello-answer/0123456789abcdef0123456789abcdef"})

@app.post("/hello")
async def hello(body: dict) -> dict:
    return {"hello": "world", "n": len(body)}

@app.get("/hello")
async def hello_get() -> dict:
    return {"hello": "world"}

sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM, socket.IPPROTO_TCP)
sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
sock.bind(("127.0.0.1", int(sys.argv[1])))
sock.listen(2048)
config = uvicorn.Config(app, log_config=None, log_level="warning", lifespan="on")
uvicorn.Server(config).run(sockets=[sock])
"""


def start_hello(port: int) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-c", HELLO_APP, str(port)],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def row(name: str, r: dict[str, Any]) -> str:
    return (
        f"| {name} | {r['requests']} | {r['rps']:.0f} | {r['p50_ms']:.1f} | {r['p99_ms']:.1f} | "
        f"{r['max_ms']:.0f} | {r['cpu_ms']:.2f} | {r['cpu_min_ms']:.2f}–{r['cpu_max_ms']:.2f} | "
        f"{json.dumps(r['codes'])} |"
    )


def prepare_service(
    args: argparse.Namespace, port: int, proc: subprocess.Popen[str]
) -> dict[str, int]:
    """Wait for a service, warm its prepared task curves, fill its store (``--max-kept``);
    returns the length of each body's answer [bytes]."""
    base = f"http://127.0.0.1:{port}"
    wait_up(f"{base}/v1/health", proc, 600)
    settle(proc.pid)  # the work pool's forkserver and workers up
    sizes = {}
    for name in args.bodies.split(","):  # warm the prepared task curves, in every worker
        with ThreadPoolExecutor(WARM_CONCURRENT) as pool:
            answers = list(pool.map(_warm, [base] * WARM_CONCURRENT, [name] * WARM_CONCURRENT))
        sizes[name] = answers[0]
    if args.max_kept > 0:  # fill the store to its limit: every timed plan then removes one
        fill_store(f"{base}/v1/plans", args.max_kept)
    return sizes


#: Concurrent warm-up requests per body: more than the work pool's workers (2 by default),
#: so that each worker plans the body once before the timed phases. A worker's first plan of
#: a task set prepares its curves and exact-order memos (optimal-12: about 0.3 s of CPU);
#: warmed one request at a time, only one worker was, and the other's first plan fell in a
#: timed phase.
WARM_CONCURRENT = 4


def _warm(base: str, name: str) -> int:
    """One warm-up plan of body ``name``; the length of its answer [bytes]."""
    r = httpx.post(f"{base}/v1/plans", json=BODIES[name], timeout=120)
    r.raise_for_status()
    return len(r.content)


def _drawn_or_fixed(name: str) -> tuple[Any, Any]:
    """(body or template, drawn values or None) of body ``name``."""
    return DRAWN[name] if name in DRAWN else (BODIES[name], None)


def phases(args: argparse.Namespace, arrivals: str) -> list[tuple[str, str, Any, Any, Any]]:
    """(phase name, path, body, drawn values, mix) of one service, in order: health, each body
    (those of :data:`DRAWN` only with the poisson arrivals, as their template), then with the
    poisson arrivals the ``--mix`` of bodies (each request one of them, chosen at random)."""
    out: list[tuple[str, str, Any, Any, Any]] = [("GET /v1/health", "/v1/health", None, None, None)]
    for name in args.bodies.split(","):
        if name in DRAWN and arrivals != "poisson":
            continue
        body, drawn = _drawn_or_fixed(name)
        out.append((f"POST /v1/plans {name}", "/v1/plans", body, drawn, None))
    if args.mix and arrivals == "poisson":
        mix = [_drawn_or_fixed(name) for name in args.mix.split(",")]
        out.append((f"POST /v1/plans mix of {args.mix}", "/v1/plans", None, None, mix))
    return out


def median_of(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """One phase's figures over its rounds: the median of each, the CPU's min and max, the
    answers and status codes summed."""
    out: dict[str, Any] = {}
    for key in ("rps", "p50_ms", "p99_ms", "max_ms", "cpu_ms"):
        out[key] = statistics.median(r[key] for r in runs)
    out["cpu_min_ms"] = min(r["cpu_ms"] for r in runs)
    out["cpu_max_ms"] = max(r["cpu_ms"] for r in runs)
    out["requests"] = sum(r["requests"] for r in runs)
    codes: dict[str, int] = {}
    for r in runs:
        for code, n in r["codes"].items():
            codes[code] = codes.get(code, 0) + n
    out["codes"] = codes
    out["rounds"] = len(runs)
    return out


def hello_post_of(name: str) -> str:
    """The hello POST phase with the same arrival pattern as phase ``name``."""
    tag = name[name.rindex(" (") :] if name.endswith(")") else ""
    return "hello POST (Table IX body)" + tag


def fill_store(url: str, n: int) -> None:
    """``n`` all-GO plans as fast as the service takes them (4 connections)."""
    with tempfile.NamedTemporaryFile("w", suffix=".json") as f:
        json.dump(BODIES["all-go"], f)
        f.flush()
        cmd = hey_command(url, body_file=f.name, requests=n, connections=4, timeout_s=60)
        subprocess.run(cmd, capture_output=True, check=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rate", type=float, default=200.0, help="requests per second")
    ap.add_argument("--duration", type=float, default=10.0, help="seconds per phase")
    ap.add_argument("--connections", type=int, default=20, help="hey -c")
    ap.add_argument("--repo", type=Path, default=ROOT, help="checkout to run the service from")
    ap.add_argument(
        "--baseline-ref",
        default=None,
        help="also run the service of this git ref (a temporary worktree) first: before/after",
    )
    ap.add_argument("--bodies", default=",".join(DEFAULT_BODIES), help="comma-separated body names")
    ap.add_argument(
        "--rounds",
        type=int,
        default=1,
        help="repeat every phase this many times; within a round each phase runs on every "
        "service in turn (before, after), so a change of the machine's load hits both alike; "
        "the table gives medians and the CPU's spread",
    )
    ap.add_argument(
        "--max-kept",
        type=int,
        default=0,
        help="run the services with SOCPLAN_PLANS_MAX_KEPT=N and fill their store to it before "
        "the timed phases (the steady state of a long-running service: each plan removes the "
        "oldest); 0: the default limit (10 000), not reached",
    )
    ap.add_argument(
        "--arrivals",
        default="burst,poisson",
        help="comma-separated arrival patterns (service_load.hey_phase): burst = hey -c C "
        "-q R/C, whose C connections start together (bursts of C requests every C/R s); "
        "poisson = wrk with C connections, each waiting an exponential time of mean C/R s "
        "before each request (close to a Poisson stream of R/s)",
    )
    ap.add_argument(
        "--mix",
        default=",".join(MIX),
        help="comma-separated bodies of the mix phase (poisson arrivals only; each request one "
        "of them, chosen uniformly at random); empty: no mix phase",
    )
    ap.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = ap.parse_args(argv)
    if shutil.which("hey") is None:
        print("bench_api: needs `hey` (apt-get install -y hey)", file=sys.stderr)
        return 2
    if "poisson" in args.arrivals.split(",") and shutil.which("wrk") is None:
        print("bench_api: --arrivals poisson needs `wrk` (apt-get install -y wrk)", file=sys.stderr)
        return 2
    names = args.bodies.split(",") + (args.mix.split(",") if args.mix else [])
    if bad_bodies := set(names) - set(BODIES):
        print(
            f"bench_api: unknown bodies {sorted(bad_bodies)}; known {list(BODIES)}", file=sys.stderr
        )
        return 2
    if bad := set(args.arrivals.split(",")) - set(ARRIVALS):
        print(f"bench_api: --arrivals: unknown {sorted(bad)}; known {ARRIVALS}", file=sys.stderr)
        return 2
    env = {"SOCPLAN_PLANS_MAX_KEPT": str(args.max_kept)} if args.max_kept > 0 else {}
    runs: dict[str, list[dict[str, Any]]] = {}
    load0 = load_average()
    with tempfile.TemporaryDirectory() as tmp:
        services: list[tuple[str, Path]] = []
        if args.baseline_ref is not None:
            base = Path(tmp) / "baseline"
            subprocess.run(
                ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(base),
                 args.baseline_ref], check=True, capture_output=True,
            )  # fmt: skip
            services.append((f"before ({args.baseline_ref})", base))
        services.append(("after" if services else "socplan", args.repo.resolve()))
        hport = free_port()
        hello = start_hello(hport)
        procs: list[tuple[str, int, subprocess.Popen[str]]] = []
        try:
            wait_up(f"http://127.0.0.1:{hport}/hello", hello, 60)
            hello_url = f"http://127.0.0.1:{hport}/hello"
            for k, (label, repo) in enumerate(services):  # all up at once: rounds interleave
                data = Path(tmp) / f"data-{k}"
                data.mkdir()
                for table in (Path(tmp) / f"data-{k - 1}").glob("*.npz"):
                    shutil.copy(table, data)  # the same table: built once per run
                sport = free_port()
                procs.append((label, sport, start_socplan(repo, data, sport, env)))
                sizes = prepare_service(args, sport, procs[-1][2])
            for _, _, proc in procs:
                settle(proc.pid)
            # The HTTP floor of a plan: the Table IX body in, an answer of the first body's
            # length out (201, Location), nothing computed (uvicorn, FastAPI, the sockets).
            first = args.bodies.split(",")[0]
            answer_url = f"{hello_url}-answer?n={sizes[first]}"
            hello_phases = [
                ("hello GET", hello_url, None),
                ("hello POST (Table IX body)", hello_url, "all-go"),
                (f"hello POST, {sizes[first]} B answer ({first}'s)", answer_url, "all-go"),
            ]
            for _ in range(args.rounds):
                for arrivals in args.arrivals.split(","):
                    tag = "" if arrivals == "burst" else f" ({arrivals})"
                    for name, url, body in hello_phases:
                        runs.setdefault(name + tag, []).append(
                            hey_phase(url, body and BODIES[body], args.rate, args.duration,
                                      args.connections, hello.pid, arrivals)
                        )  # fmt: skip
                    for name, path, body, drawn, mix in phases(args, arrivals):
                        for label, sport, proc in procs:
                            # every service idle first: a phase that saturated one (its queue
                            # and pool still draining) must not load the next phase
                            for _, _, each in procs:
                                settle(each.pid, timeout_s=60.0)
                            runs.setdefault(f"{label} {name}{tag}", []).append(
                                hey_phase(f"http://127.0.0.1:{sport}{path}", body, args.rate,
                                          args.duration, args.connections, proc.pid, arrivals,
                                          drawn=drawn, mix=mix)
                            )  # fmt: skip
        finally:
            for _, _, proc in procs:
                stop(proc)
            stop(hello)
            if args.baseline_ref is not None:
                subprocess.run(
                    ["git", "-C", str(ROOT), "worktree", "remove", "--force",
                     str(Path(tmp) / "baseline")], capture_output=True,
                )  # fmt: skip
    results = {name: median_of(r) for name, r in runs.items()}
    load1 = load_average()
    print(
        f"hey -c {args.connections}, {args.rate:g} req/s offered, {args.duration:g} s per phase; "
        f"service from {args.repo}"
        + (f", before: git ref {args.baseline_ref}" if args.baseline_ref else "")
        + (f"; store full at plans_max_kept {args.max_kept}" if args.max_kept > 0 else "")
        + f"; {args.rounds} round(s), the phases of the services interleaved in each; figures "
        "are medians over the rounds, CPU with its min–max"
    )
    print(
        "| phase | answered | req/s | p50 ms | p99 ms | max ms | server CPU ms/req "
        "| CPU min–max | codes |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for name, r in results.items():
        print(row(name, r))
    print(
        f"machine: {os.cpu_count()} CPUs, 1-min load average {load0:.2f} before, {load1:.2f} "
        "after (other processes inflate the tail)"
    )
    for name, r in results.items():
        if " POST /v1/plans " in name and name in results:
            planned = r["codes"].get("201", 0)
            ok = r["p99_ms"] <= 20.0 and r["cpu_ms"] <= 2.0 and planned == r["requests"]
            print(
                f"{name}: p99 {r['p99_ms']:.1f} ms, CPU {r['cpu_ms']:.2f} ms/req, ratio p99 to "
                f"hello POST {r['p99_ms'] / results[hello_post_of(name)]['p99_ms']:.2f}, "
                f"{planned} of {r['requests']} answered 201"
                f" -> target (p99 <= 20 ms, CPU <= 2 ms, every request planned) "
                f"{'met' if ok else 'missed'}"
            )
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
