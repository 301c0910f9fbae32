"""Service benchmark: start-up time with a cached table, POST /v1/plans under a bounded load.

The service runs as ``python -m api serve`` in a subprocess on a free loopback port; this
process is the client. Load is open-loop: requests are *scheduled* at a fixed rate (default
200 req/s for 20 s) whatever the answers do, and each latency is measured from its scheduled
time to the end of its response, so a stalled server shows up as latency rather than as a
lower send rate. The baseline, measured in the same run at the same rate, is ``GET
/v1/health`` (routing, JSON, loopback TCP, no planning, no database write); the ratio of the
two p99s is what planning plus the committed write add.

Target (issue 7): p99 of POST /v1/plans ≤ 20 ms at 200 req/s.

Run::

    python benchmarks/bench_api.py [--rate 200] [--duration 20] [--tasks 6]
"""

from __future__ import annotations

import argparse
import http.client
import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import httpx

ROOT = Path(__file__).resolve().parents[1]

TABLE_IX = {
    "tasks": [
        {"id": "1", "payload_kg": 0.3, "distance_m": 100},
        {"id": "2", "payload_kg": 0.1, "distance_m": 200},
        {"id": "3", "payload_kg": 0.4, "distance_m": 300},
        {"id": "4", "payload_kg": 0.3, "distance_m": 400},
        {"id": "5", "payload_kg": 0.4, "distance_m": 600},
        {"id": "6", "payload_kg": 0.2, "distance_m": 900},
    ],
    "initial_soc": 1.0,
    "policy": "hlf",
    "reserve_soc": 0.1,
}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def start_server(data_dir: Path, port: int, env: dict[str, str]) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "api",
            "serve",
            "--port",
            str(port),
            "--data-dir",
            str(data_dir),
            "--log-level",
            "warning",
        ],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def wait_healthy(base: str, proc: subprocess.Popen[str], timeout_s: float) -> float:
    """Seconds from now until GET /v1/health answers 200."""
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < timeout_s:
        if proc.poll() is not None:
            out = proc.stdout.read() if proc.stdout else ""
            raise RuntimeError(f"server exited with {proc.returncode}:\n{out}")
        try:
            if httpx.get(f"{base}/v1/health", timeout=1.0).status_code == 200:
                return time.perf_counter() - t0
        except httpx.TransportError:
            pass
        time.sleep(0.01)
    raise RuntimeError(f"server not healthy within {timeout_s} s")


def cpu_s(pid: int) -> float:
    """User + system CPU seconds of a process so far (Linux /proc; NaN elsewhere)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return float("nan")
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def stop(proc: subprocess.Popen[str]) -> None:
    proc.terminate()
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def open_loop(
    port: int,
    method: str,
    path: str,
    body: Any,
    rate_hz: float,
    duration_s: float,
    workers: int = 32,
) -> dict[str, Any]:
    """Send ``rate_hz × duration_s`` requests on a fixed schedule; latencies in ms.

    Request ``i`` is due at ``start + i / rate_hz`` and goes to worker ``i % workers`` (one
    keep-alive ``http.client`` connection each, so the client's own cost stays small); a late
    worker sends at once and the lateness counts in the latency.
    """
    n = int(rate_hz * duration_s)
    payload = None if body is None else json.dumps(body).encode()
    headers = {"Content-Type": "application/json"} if payload is not None else {}
    latencies: list[float] = []
    errors: dict[str, int] = {}
    lock = threading.Lock()
    start = time.perf_counter() + 0.2

    def worker(k: int) -> None:
        conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
        mine: list[float] = []
        for i in range(k, n, workers):
            due = start + i / rate_hz
            delay = due - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            key = None
            try:
                conn.request(method, path, body=payload, headers=headers)
                resp = conn.getresponse()
                resp.read()
                if resp.status >= 300:
                    key = str(resp.status)
            except (OSError, http.client.HTTPException) as exc:
                key = type(exc).__name__
                conn.close()
                conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
            mine.append((time.perf_counter() - due) * 1e3)
            if key is not None:
                with lock:
                    errors[key] = errors.get(key, 0) + 1
        conn.close()
        with lock:
            latencies.extend(mine)

    threads = [threading.Thread(target=worker, args=(k,)) for k in range(workers)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    elapsed = time.perf_counter() - start
    latencies.sort()
    return {
        "requests": n,
        "throughput_rps": n / elapsed,
        "p50_ms": statistics.median(latencies),
        "p99_ms": latencies[min(n - 1, int(0.99 * n))],
        "max_ms": latencies[-1],
        "errors": errors,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rate", type=float, default=200.0, help="requests per second")
    ap.add_argument("--duration", type=float, default=20.0, help="seconds per phase")
    ap.add_argument("--data-dir", type=Path, default=None, help="default: a temporary dir")
    ap.add_argument(
        "--fuzz",
        type=int,
        default=0,
        help="also run the schemathesis test with this many cases per operation (CI runs 15)",
    )
    args = ap.parse_args(argv)
    if args.fuzz > 0:
        t0 = time.perf_counter()
        proc = subprocess.run(
            [sys.executable, "-m", "pytest", "-q", "tests/api/test_api_schemathesis.py"],
            cwd=ROOT,
            env={**os.environ, "SOCPLAN_FUZZ_EXAMPLES": str(args.fuzz)},
            capture_output=True,
            text=True,
            check=False,
        )
        summary = proc.stdout.strip().splitlines()[-1] if proc.stdout.strip() else "?"
        print(
            f"schemathesis, {args.fuzz} cases per operation: {summary} "
            f"({time.perf_counter() - t0:.0f} s, exit {proc.returncode})"
        )

    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    with tempfile.TemporaryDirectory() as tmp:
        data_dir = args.data_dir or Path(tmp)
        port = free_port()
        base = f"http://127.0.0.1:{port}"

        # 1. First start: may build and cache the table (not the figure we report).
        proc = start_server(data_dir, port, env)
        first_s = wait_healthy(base, proc, timeout_s=1800)
        stop(proc)
        # 2. Start-up with the cached table: process start → first healthy answer.
        startups = []
        for _ in range(3):
            proc = start_server(data_dir, port, env)
            startups.append(wait_healthy(base, proc, timeout_s=120))
            if _ < 2:
                stop(proc)
        print(f"start-up, first run (may build the table): {first_s:8.2f} s")
        print(f"start-up with cached table (median of 3):  {statistics.median(startups):8.2f} s")
        try:
            httpx.post(f"{base}/v1/plans", json=TABLE_IX, timeout=10).raise_for_status()  # warm
            load_before = os.getloadavg()[0]
            c0 = cpu_s(proc.pid)
            health = open_loop(port, "GET", "/v1/health", None, args.rate, args.duration)
            c1 = cpu_s(proc.pid)
            plans = open_loop(port, "POST", "/v1/plans", TABLE_IX, args.rate, args.duration)
            c2 = cpu_s(proc.pid)
            health["server_cpu_ms"] = (c1 - c0) * 1e3 / health["requests"]
            plans["server_cpu_ms"] = (c2 - c1) * 1e3 / plans["requests"]
            load_after = os.getloadavg()[0]
        finally:
            stop(proc)

    for name, r in (("GET /v1/health (baseline)", health), ("POST /v1/plans (Table IX)", plans)):
        print(
            f"{name:28s} {r['requests']:6d} req  {r['throughput_rps']:7.1f} req/s  "
            f"p50 {r['p50_ms']:6.2f} ms  p99 {r['p99_ms']:6.2f} ms  max {r['max_ms']:7.2f} ms  "
            f"server CPU {r['server_cpu_ms']:.2f} ms/req  errors {json.dumps(r['errors'])}"
        )
    print(
        f"machine: {os.cpu_count()} CPUs, 1-min load average {load_before:.2f} before, "
        f"{load_after:.2f} after (other processes inflate the tail latencies)"
    )
    ratio = plans["p99_ms"] / health["p99_ms"]
    print(f"p99 ratio POST /v1/plans / GET /v1/health: {ratio:.2f}")
    verdict = "meets" if plans["p99_ms"] <= 20.0 else "misses"
    print(f"target p99 <= 20 ms at {args.rate:g} req/s: {verdict} ({plans['p99_ms']:.2f} ms)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
