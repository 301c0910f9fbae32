"""``/v1/health`` latency while heavy requests run, and the issue-14 flood figures.

The service (``python -m api serve``) runs in a subprocess on a free loopback port; the load
generator is ``hey`` (Go; Debian package ``hey``), so no Python client shares the service's
interpreter. Phases, each measured from hey's per-request CSV:

1. **idle**: ``GET /v1/health`` from one connection at ``--health-rate`` requests per second;
2. **loaded**: the same while ``hey -c 8`` keeps eight heavy ``POST /v1/range`` requests in
   flight (a route of about ``--heavy-steps`` simulation steps: seconds of CPU each);

then the floods of issue 14, in the same form as docs/security.md: the time to a 413 for a
20 MB body (only its headers are sent), and 1000 half-open requests (connections that never
finish their headers): how long until ``/v1/health`` answers 200 again and how many of them
the server closed after its header timeout.

``--before PATH`` runs the same phases on another checkout first (for example an export of
the commit before the process pool), so "before" and "after" come from one run on one machine;
the script prints both and the ratio. Target (issue 14): health p99 ≤ 20 ms under the eight
heavy requests. Figures depend on the machine's load (printed).

Run::

    python benchmarks/bench_health_under_load.py [--duration 10] [--before PATH] [--floods]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx

sys.path.insert(0, str(Path(__file__).resolve().parent))
from service_load import (
    free_port,
    hey_command,
    hey_stats,
    load_average,
    start_socplan,
    stop,
    wait_up,
)

ROOT = Path(__file__).resolve().parents[1]

#: Mean speed of the generated route [m/s]: its speed limits cycle over 15–25 m/s.
_MEAN_SPEED_MPS = 20.0


def heavy_range_body(steps: int, n_points: int = 200) -> dict[str, Any]:
    """A valid ``POST /v1/range`` body whose route lasts about ``steps`` seconds at dt 1 s."""
    spacing_m = steps * _MEAN_SPEED_MPS / (n_points - 1)
    points = [
        {
            "distance_m": round(i * spacing_m, 1),
            "speed_limit_mps": 15.0 + 10.0 * ((i * 7) % 5) / 4,
            "altitude_m": round(100 + 50 * math.sin(i / 40.0), 1),
        }
        for i in range(n_points)
    ]
    return {
        "route": {"name": "heavy", "points": points},
        "soc": 0.9,
        "budgets": [0.1, 0.2, 0.3],
        "dt_s": 1.0,
    }


def health_phase(base: str, rate_hz: float, duration_s: float) -> dict[str, Any]:
    cmd = hey_command(f"{base}/v1/health", duration_s=duration_s, rate_hz=rate_hz, timeout_s=30)
    return hey_stats(subprocess.run(cmd, capture_output=True, text=True, check=True).stdout)


def loaded_phase(
    base: str, body_file: str, rate_hz: float, duration_s: float, warmup_s: float
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Health while ``hey -c 8`` keeps eight heavy range requests in flight."""
    cmd = hey_command(
        f"{base}/v1/range",
        body_file=body_file,
        duration_s=duration_s + warmup_s + 5,
        connections=8,
        timeout_s=300,
    )
    heavy = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        time.sleep(warmup_s)  # the eight requests are in flight (parsed, queued or running)
        health = health_phase(base, rate_hz, duration_s)
    finally:
        heavy.send_signal(signal.SIGINT)  # hey stops and prints what it has
        try:
            out, _ = heavy.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            heavy.kill()
            out, _ = heavy.communicate()
    return health, hey_stats(out)


def body_413_s(host: str, port: int) -> tuple[float, str]:
    """Seconds from sending the headers of a 20 MB body to the status line."""
    head = (
        f"POST /v1/plans HTTP/1.1\r\nHost: {host}\r\nContent-Type: application/json\r\n"
        "Content-Length: 20000000\r\n\r\n"
    ).encode()
    with socket.create_connection((host, port), timeout=30) as s:
        t0 = time.perf_counter()
        s.sendall(head)
        line = s.recv(64).split(b"\r\n", 1)[0].decode()
        return time.perf_counter() - t0, line


def half_open(base: str, host: str, port: int, n: int, wait_s: float) -> dict[str, Any]:
    """Open ``n`` connections with unfinished request heads; time until health is 200."""
    socks = []
    for _ in range(n):
        s = socket.create_connection((host, port), timeout=5)
        s.sendall(f"GET /v1/health HTTP/1.1\r\nHost: {host}\r\n".encode())
        socks.append(s)
    t0 = time.perf_counter()
    back_s = None
    while time.perf_counter() - t0 < wait_s:
        try:
            if httpx.get(f"{base}/v1/health", timeout=2).status_code == 200:
                back_s = time.perf_counter() - t0
                break
        except httpx.TransportError:
            pass
        time.sleep(0.1)
    time.sleep(max(0.0, wait_s - (time.perf_counter() - t0)))
    closed = 0
    for s in socks:
        s.setblocking(False)
        try:
            closed += s.recv(1) == b""
        except BlockingIOError:
            pass
        except OSError:
            closed += 1
        s.close()
    return {"sockets": n, "health_200_after_s": back_s, "closed_by_server": closed}


def run_repo(repo: Path, args: argparse.Namespace, body_file: str) -> dict[str, Any]:
    out: dict[str, Any] = {"repo": str(repo)}
    with tempfile.TemporaryDirectory() as tmp:
        port = free_port()
        base = f"http://127.0.0.1:{port}"
        proc = start_socplan(repo, Path(tmp), port)
        try:
            wait_up(f"{base}/v1/health", proc, 600)
            health_phase(base, args.health_rate, 1.0)  # warm-up
            out["idle"] = health_phase(base, args.health_rate, args.duration)
            out["loaded"], out["heavy"] = loaded_phase(
                base, body_file, args.health_rate, args.duration, args.warmup
            )
            if args.floods:
                wait_up(f"{base}/v1/health", proc, 600)
                out["body_413_s"], out["body_413_line"] = body_413_s("127.0.0.1", port)
                out["half_open"] = half_open(
                    base, "127.0.0.1", port, args.half_open, args.half_open_wait
                )
        finally:
            stop(proc)
    return out


def _fmt(r: dict[str, Any], key: str) -> str:
    v = r.get(key)
    return "—" if v is None else f"{v:.1f}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0, help="seconds per health phase")
    ap.add_argument("--health-rate", type=float, default=20.0, help="health requests per s")
    ap.add_argument("--warmup", type=float, default=3.0, help="s of heavy load before measuring")
    ap.add_argument("--heavy-steps", type=int, default=30_000, help="steps per range request")
    ap.add_argument("--before", type=Path, default=None, help="checkout measured first")
    ap.add_argument("--repo", type=Path, default=ROOT, help="checkout measured (after)")
    ap.add_argument("--floods", action="store_true", help="also the 413 and half-open floods")
    ap.add_argument("--half-open", type=int, default=1000, help="half-open connections")
    ap.add_argument("--half-open-wait", type=float, default=15.0, help="s to watch them")
    ap.add_argument(
        "--deadline",
        type=float,
        default=120.0,
        help="SOCPLAN_WORK_DEADLINE_S of the service (s): long enough that the heavy requests "
        "finish on a loaded machine (the deadline itself is tested in tests/api)",
    )
    ap.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = ap.parse_args(argv)
    os.environ["SOCPLAN_WORK_DEADLINE_S"] = f"{args.deadline:g}"  # read by the service only
    if shutil.which("hey") is None:
        print("bench_health_under_load: needs `hey` (apt-get install -y hey)", file=sys.stderr)
        return 2
    load0 = load_average()
    with tempfile.NamedTemporaryFile("w", suffix=".json", delete=False) as f:
        json.dump(heavy_range_body(args.heavy_steps), f)
        body_file = f.name
    try:
        runs = {}
        if args.before is not None:
            runs["before"] = run_repo(args.before.resolve(), args, body_file)
        runs["after"] = run_repo(args.repo.resolve(), args, body_file)
    finally:
        os.unlink(body_file)
    load1 = load_average()
    print(
        f"health: hey -c 1 at {args.health_rate:g} req/s for {args.duration:g} s; heavy: hey -c 8 "
        f"POST /v1/range, route of ~{args.heavy_steps} steps; work_deadline_s {args.deadline:g}"
    )
    print(
        "| run | health idle p50 / p99 ms (n) | health loaded p50 / p99 / max ms (n) | "
        "heavy range answers by status |"
    )
    print("|---|---|---|---|")
    for name, r in runs.items():
        i, ld, h = r["idle"], r["loaded"], r["heavy"]
        print(
            f"| {name} | {_fmt(i, 'p50_ms')} / {_fmt(i, 'p99_ms')} ({i['requests']}) | "
            f"{_fmt(ld, 'p50_ms')} / {_fmt(ld, 'p99_ms')} / {_fmt(ld, 'max_ms')} "
            f"({ld['requests']}) | {json.dumps(h.get('codes'))} |"
        )
    for name, r in runs.items():
        i, ld = r["idle"], r["loaded"]
        ratio = ld["p99_ms"] / i["p99_ms"] if i.get("p99_ms") else float("nan")
        ok = ld.get("p99_ms", math.inf) <= 20.0
        print(
            f"{name}: loaded/idle p99 ratio {ratio:.2f}; target (loaded p99 <= 20 ms) "
            f"{'met' if ok else 'missed'}"
        )
        if "half_open" in r:
            ho = r["half_open"]
            print(
                f"{name}: 20 MB body -> {r['body_413_line']!r} in {r['body_413_s'] * 1e3:.0f} ms; "
                f"{ho['sockets']} half-open: health 200 after {ho['health_200_after_s']} s, "
                f"{ho['closed_by_server']} closed by the server"
            )
    if "before" in runs:
        b, a = runs["before"]["loaded"]["p99_ms"], runs["after"]["loaded"]["p99_ms"]
        print(f"loaded health p99 before/after: {b:.1f} / {a:.1f} ms, ratio {b / a:.1f}x")
    print(
        f"machine: {os.cpu_count()} CPUs, 1-min load average {load0:.2f} before, "
        f"{load1:.2f} after (other processes inflate the tail)"
    )
    if args.json is not None:
        args.json.write_text(json.dumps(runs, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
