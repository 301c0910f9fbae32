"""One service instance following many simulated vehicles: CPU and telemetry staleness.

For each fleet size N (default 20, 50, 100): N ``sitl_mock`` vehicles (ArduPilot personality,
which streams HEARTBEAT and what the service asks for on connect,
:data:`api.link.connection.DEFAULT_STREAMS_US`: SYS_STATUS, BATTERY_STATUS, MISSION_CURRENT,
EXTENDED_SYS_STATE at 1 Hz, GLOBAL_POSITION_INT at 2 Hz: ≈ 7 messages/s each) run in helper
processes (25 per process, their CPU not counted), one ``socplan serve`` registers all of them
over TCP, and for ``--seconds`` this script polls ``GET /v1/vehicles/{id}`` for every vehicle
once a second.

Figures: the service's CPU (user + system, % of one core, from ``/proc``), its thread count,
and the *age* of each vehicle's newest GLOBAL_POSITION_INT and HEARTBEAT when polled. With a
service that keeps up, an age is uniform over the message interval (p50 ≈ half of it, max ≈
the interval plus the receive delay); a service that falls behind shows ages growing past the
interval and vehicles reported stale or lost.

Run::

    python benchmarks/bench_vehicles.py [--sizes 20,50,100] [--seconds 20]
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx

ROOT = Path(__file__).resolve().parents[1]
TOKEN = "bench-vehicles-token-0123456789"
PER_PROCESS = 25

SIMS = """
import json, sys
from sitl_mock import SimConfig, SimVehicle
sims = []
for _ in range(int(sys.argv[1])):
    v = SimVehicle(SimConfig(connect="tcpin:127.0.0.1:0"))
    v.start()
    sims.append(v)
print(json.dumps([v.client_url for v in sims]), flush=True)
sys.stdin.read()
for v in sims:
    v.stop()
"""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def threads(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("Threads:"):
            return int(line.split()[1])
    return -1


def pct(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * len(xs)))] if xs else float("nan")


def run_size(n: int, seconds: float) -> dict[str, Any]:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "SOCPLAN_TOKEN": TOKEN}
    sims: list[subprocess.Popen[str]] = []
    urls: list[str] = []
    with tempfile.TemporaryDirectory() as tmp:
        port = free_port()
        service = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "api",
                "serve",
                "--port",
                str(port),
                "--data-dir",
                tmp,
                "--log-level",
                "warning",
            ],
            cwd=ROOT,
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        base = f"http://127.0.0.1:{port}"
        try:
            left = n
            while left > 0:
                k = min(PER_PROCESS, left)
                proc = subprocess.Popen(
                    [sys.executable, "-c", SIMS, str(k)],
                    cwd=ROOT,
                    env=env,
                    stdin=subprocess.PIPE,
                    stdout=subprocess.PIPE,
                    text=True,
                )
                sims.append(proc)
                assert proc.stdout is not None
                urls += json.loads(proc.stdout.readline())
                left -= k
            client = httpx.Client(base_url=base, timeout=30)
            t0 = time.time()
            while True:
                try:
                    if client.get("/v1/health").status_code == 200:
                        break
                except httpx.TransportError:
                    pass
                if time.time() - t0 > 300:
                    raise RuntimeError("service did not start")
                time.sleep(0.2)
            auth = {"Authorization": f"Bearer {TOKEN}"}
            for i, url in enumerate(urls):
                r = client.post(
                    "/v1/vehicles", json={"vehicle_id": f"sim-{i}", "connection": url}, headers=auth
                )
                r.raise_for_status()
            time.sleep(5.0)  # settle
            c0, w0 = cpu_s(service.pid), time.time()
            pos_age: list[float] = []
            hb_age: list[float] = []
            states: dict[str, int] = {}
            poll_ms: list[float] = []
            while time.time() - w0 < seconds:
                tick = time.time()
                for i in range(n):
                    q0 = time.perf_counter()
                    doc = client.get(f"/v1/vehicles/sim-{i}").json()
                    poll_ms.append((time.perf_counter() - q0) * 1e3)
                    tel = doc.get("link") or {}
                    ages = tel.get("message_ages_s") or {}
                    if "GLOBAL_POSITION_INT" in ages:
                        pos_age.append(float(ages["GLOBAL_POSITION_INT"]))
                    if tel.get("heartbeat_age_s") is not None:
                        hb_age.append(float(tel["heartbeat_age_s"]))
                    st = str(tel.get("link_state", "?"))
                    states[st] = states.get(st, 0) + 1
                time.sleep(max(0.0, 1.0 - (time.time() - tick)))
            cpu = (cpu_s(service.pid) - c0) / (time.time() - w0) * 100
            nthreads = threads(service.pid)
        finally:
            service.terminate()
            try:
                service.wait(timeout=20)
            except subprocess.TimeoutExpired:
                service.kill()
            for proc in sims:
                if proc.stdin:
                    proc.stdin.close()
                try:
                    proc.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    proc.kill()
    return {
        "vehicles": n,
        "cpu_pct": cpu,
        "threads": nthreads,
        "pos_age_p50_s": statistics.median(pos_age) if pos_age else float("nan"),
        "pos_age_p99_s": pct(pos_age, 0.99),
        "pos_age_max_s": max(pos_age, default=float("nan")),
        "hb_age_p99_s": pct(hb_age, 0.99),
        "hb_age_max_s": max(hb_age, default=float("nan")),
        "poll_p50_ms": statistics.median(poll_ms) if poll_ms else float("nan"),
        "states": states,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="20,50,100")
    ap.add_argument("--seconds", type=float, default=20.0)
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))  # run from a source checkout
    from api.link.connection import DEFAULT_STREAMS_US

    pos_interval_s = DEFAULT_STREAMS_US[33] * 1e-6  # GLOBAL_POSITION_INT
    print("| vehicles | service CPU % of a core | threads | position age p50 / p99 / max s "
          f"(interval {pos_interval_s:g}) | heartbeat age p99 / max s (interval 1.0) | "
          "GET p50 ms | states |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    load0 = os.getloadavg()[0]
    for n in (int(x) for x in args.sizes.split(",")):
        r = run_size(n, args.seconds)
        print(
            f"| {n} | {r['cpu_pct']:.0f} | {r['threads']} | {r['pos_age_p50_s']:.2f} / "
            f"{r['pos_age_p99_s']:.2f} / {r['pos_age_max_s']:.2f} | {r['hb_age_p99_s']:.2f} / "
            f"{r['hb_age_max_s']:.2f} | {r['poll_p50_ms']:.1f} | {json.dumps(r['states'])} |",
            flush=True,
        )
    print(f"machine: {os.cpu_count()} CPUs, 1-min load {load0:.1f} at start, "
          f"{os.getloadavg()[0]:.1f} at the end")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
