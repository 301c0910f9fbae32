"""What the service benchmarks share: start ``python -m api serve`` on a free loopback port,
wait for it, read its CPU from ``/proc``, stop it and what it started, and run ``hey`` (a Go
load generator, Debian package ``hey``) and read its per-request CSV.

Used by ``bench_api.py`` (plans under load beside a hello-world app) and
``bench_health_under_load.py`` (health while heavy requests run).
"""

from __future__ import annotations

import csv
import io
import json
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import httpx


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def start_socplan(
    repo: Path, data_dir: Path, port: int, env: Mapping[str, str] | None = None
) -> subprocess.Popen[str]:
    """``python -m api serve`` of the checkout ``repo`` (log level warning), with ``env``
    added to this process's environment (``SOCPLAN_*`` settings)."""
    full_env = {**os.environ, **(env or {}), "PYTHONPATH": str(repo)}
    cmd = [sys.executable, "-m", "api", "serve", "--port", str(port), "--data-dir", str(data_dir)]
    cmd += ["--log-level", "warning"]
    return subprocess.Popen(
        cmd, cwd=repo, env=full_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )


def wait_up(url: str, proc: subprocess.Popen[str], timeout_s: float) -> float:
    """Seconds from now until ``GET url`` answers 200."""
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < timeout_s:
        if proc.poll() is not None:
            out = proc.stdout.read() if proc.stdout else ""
            raise RuntimeError(f"server exited with {proc.returncode}:\n{out}")
        try:
            if httpx.get(url, timeout=1.0).status_code == 200:
                return time.perf_counter() - t0
        except httpx.TransportError:
            pass
        time.sleep(0.02)
    raise RuntimeError(f"{url} not up within {timeout_s} s")


def process_tree(pid: int) -> list[int]:
    """``pid`` and its live descendants (the service's work-pool processes)."""
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        for task in Path(f"/proc/{p}/task").glob("*"):
            try:
                todo += [int(c) for c in (task / "children").read_text().split()]
            except OSError:
                pass
    return out


def cpu_s(pid: int) -> float:
    """User + system CPU seconds so far of a process and its live descendants (Linux /proc):
    plans above 6 tasks and the exact orders run in the service's work pool (api.workers), so
    the main process alone would miss their CPU. (A worker killed during a phase takes its
    CPU with it; none is with the benchmarks' bodies and the default deadline.)"""
    total = 0
    for p in process_tree(pid):
        try:
            fields = Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        total += int(fields[11]) + int(fields[12])
    return total / os.sysconf("SC_CLK_TCK")


def stop(proc: subprocess.Popen[str]) -> None:
    """Stop a server and whatever it started: its work-pool processes (a forkserver and its
    workers) were seen outliving a service killed after the 10 s grace, as orphans."""
    tree = process_tree(proc.pid)[1:]
    proc.terminate()
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    for pid in tree:
        try:
            os.kill(pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass


def settle(pid: int, timeout_s: float = 120.0) -> None:
    """Wait until the process tree is idle (under 5 % of a CPU over 1 s): the service's work
    pool starts its processes (each imports the planner and loads the table) in the
    background, and that CPU must not be counted against the first phase's requests."""
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < timeout_s:
        c0 = cpu_s(pid)
        time.sleep(1.0)
        if cpu_s(pid) - c0 < 0.05:
            return


def hey_stats(csv_text: str) -> dict[str, Any]:
    """Answers, p50/p99/max latency [ms] and answers by status from ``hey -o csv``."""
    rows = list(csv.DictReader(io.StringIO(csv_text)))
    lat = sorted(float(r["response-time"]) * 1e3 for r in rows)
    codes: dict[str, int] = {}
    for r in rows:
        codes[r["status-code"]] = codes.get(r["status-code"], 0) + 1
    n = len(lat)
    if n == 0:
        nan = float("nan")
        return {"requests": 0, "p50_ms": nan, "p99_ms": nan, "max_ms": nan, "codes": codes}
    return {
        "requests": n,
        "p50_ms": statistics.median(lat),
        "p99_ms": lat[min(n - 1, int(0.99 * n))],
        "max_ms": lat[-1],
        "codes": codes,
    }


def hey_command(
    url: str,
    *,
    body_file: str | None = None,
    duration_s: float | None = None,
    requests: int | None = None,
    connections: int = 1,
    rate_hz: float | None = None,
    timeout_s: float = 20.0,
) -> list[str]:
    """A ``hey`` command line writing CSV: ``-z`` (``duration_s``) or ``-n`` (``requests``),
    ``-c connections``, ``-q`` so that all connections together offer ``rate_hz``."""
    cmd = ["hey", "-c", str(connections), "-t", f"{timeout_s:g}", "-o", "csv"]
    cmd += ["-z", f"{duration_s:g}s"] if duration_s is not None else ["-n", str(requests)]
    if rate_hz is not None:
        cmd += ["-q", f"{rate_hz / connections:g}"]
    if body_file is not None:
        cmd += ["-m", "POST", "-T", "application/json", "-D", body_file]
    return [*cmd, url]


def hey_phase(
    url: str,
    body: Any | None,
    rate_hz: float,
    duration_s: float,
    connections: int,
    pid: int | None = None,
) -> dict[str, Any]:
    """One load phase: :func:`hey_stats` plus the answered rate [1/s] and, with ``pid``, the
    server's CPU per answer [ms] (``cpu_ms``)."""
    tmp = None
    if body is not None:
        tmp = tempfile.NamedTemporaryFile("w", suffix=".json", delete=False)
        json.dump(body, tmp)
        tmp.close()
    cmd = hey_command(
        url,
        body_file=None if tmp is None else tmp.name,
        duration_s=duration_s,
        connections=connections,
        rate_hz=rate_hz,
    )
    c0 = cpu_s(pid) if pid is not None else 0.0
    t0 = time.perf_counter()
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
    finally:
        if tmp is not None:
            os.unlink(tmp.name)
    elapsed = time.perf_counter() - t0
    c1 = cpu_s(pid) if pid is not None else 0.0
    stats = hey_stats(out)
    n = stats["requests"]
    stats["rps"] = n / elapsed
    stats["cpu_ms"] = (c1 - c0) * 1e3 / n if n and pid is not None else float("nan")
    return stats


def load_average() -> float:
    """The 1-minute load average (printed beside every figure: other processes on the machine
    inflate the latencies and even the CPU per request)."""
    return os.getloadavg()[0]
