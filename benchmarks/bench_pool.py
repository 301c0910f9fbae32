"""The work pool's round trip, in process: the wire of :mod:`api.worker_wire` against a
one-process ``ProcessPoolExecutor`` (what each slot of the pool was up to session 7).

Both run the same identity job on the same payload (``--payload``: the request and decision
inputs of a plan, or its 13 kB answer) in a ``forkserver`` worker, awaited on an asyncio loop
as the service awaits its jobs. Each round sends ``--repeat`` jobs through each in turn
(interleaved, so the machine's load falls on both); the figures are the medians over
``--rounds`` of the service's CPU per job (this process, ``time.process_time``), the worker's
(``/proc/<pid>/stat``, in clock ticks: coarse, hence many jobs per round) and the wall time per
job. The ratio is executor / wire.

Run::

    python benchmarks/bench_pool.py [--rounds 5] [--repeat 500]
"""

from __future__ import annotations

import argparse
import asyncio
import multiprocessing
import os
import socket
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from api import worker_wire
from api.worker_process import init_worker


def _identity(x: Any) -> Any:
    return x


def _payloads() -> dict[str, Any]:
    """A plan's job payload as the service sends it, and a plan's answer as it comes back."""
    from api.routes.plans import TABLE_IX_REQUEST
    from api.schemas import PlanRequest

    body = PlanRequest.model_validate({**TABLE_IX_REQUEST, "initial_soc": 0.6, "policy": "optimal"})
    answer = {
        "policy": "optimal",
        "tasks": [
            {
                "id": str(i),
                "payload_kg": 0.1 * (i % 5),
                "distance_m": 100.0 * i,
                "speed_mps": 8.9 + i / 7,
                "soc_start": 1.0 - i / 13,
                "delta_soc": 0.07 + i / 997,
                "soc_end": 0.93 - i / 13,
                "decision": "GO",
                "reason": f"end SOC {0.9 - i / 13:.3f} − 2·σ 0.016 vs reserve 0.100; peak 2.95C",
                "classic": {"speed_mps": 9.2, "soc_end": 0.88 - i / 13, "decision": "GO"},
            }
            for i in range(24)
        ],
    }
    return {"request": (body, None, 0.6, None), "answer": answer}


def _worker_cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


async def _rounds(payload: Any, rounds: int, repeat: int) -> dict[str, list[tuple[float, ...]]]:
    context = multiprocessing.get_context("forkserver")
    # both workers start as the pool's do (api.worker_process.init_worker: niced, frozen heap)
    executor = ProcessPoolExecutor(
        max_workers=1, mp_context=context, initializer=init_worker, initargs=(None, None, None)
    )
    executor_pid = executor.submit(os.getpid).result()
    ours, theirs = socket.socketpair()
    process = context.Process(
        target=worker_wire.serve, args=(theirs, None, None, None), daemon=True
    )
    process.start()
    theirs.close()
    ours.setblocking(False)
    wire_pid = await worker_wire.receive(ours)

    async def by_executor() -> None:
        await asyncio.wrap_future(executor.submit(_identity, payload))

    async def by_wire() -> None:
        await worker_wire.send(ours, (_identity, payload))
        await worker_wire.receive(ours)

    out: dict[str, list[tuple[float, ...]]] = {"executor": [], "wire": []}
    try:
        for _ in range(20):  # warm both
            await by_executor()
            await by_wire()
        for _ in range(rounds):
            for name, one, pid in (("executor", by_executor, executor_pid),
                                   ("wire", by_wire, wire_pid)):  # fmt: skip
                c0, w0, t0 = time.process_time(), _worker_cpu_s(pid), time.perf_counter()
                for _ in range(repeat):
                    await one()
                out[name].append(
                    (
                        (time.process_time() - c0) / repeat * 1e3,
                        (_worker_cpu_s(pid) - w0) / repeat * 1e3,
                        (time.perf_counter() - t0) / repeat * 1e3,
                    )
                )
    finally:
        executor.shutdown()
        ours.close()
        process.join(10)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--repeat", type=int, default=500)
    args = ap.parse_args(argv)
    load0 = os.getloadavg()[0]
    print("| payload | way | service CPU ms/job | worker CPU ms/job | wall ms/job |")
    print("|---|---|---|---|---|")
    ratios = []
    for name, payload in _payloads().items():
        got = asyncio.run(_rounds(payload, args.rounds, args.repeat))
        med = {way: [statistics.median(r[k] for r in rows) for k in range(3)]
               for way, rows in got.items()}  # fmt: skip
        for way, (svc, wrk, wall) in med.items():
            print(f"| {name} | {way} | {svc:.3f} | {wrk:.3f} | {wall:.3f} |")
        ratios.append(
            f"{name}: service CPU {med['executor'][0] / med['wire'][0]:.2f}x, "
            f"worker CPU {med['executor'][1] / max(med['wire'][1], 1e-9):.2f}x, "
            f"wall {med['executor'][2] / med['wire'][2]:.2f}x"
        )
    print(f"medians of {args.rounds} rounds of {args.repeat} jobs; load average {load0:.2f} "
          f"before, {os.getloadavg()[0]:.2f} after")  # fmt: skip
    print("ratio executor / wire: " + "; ".join(ratios))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
