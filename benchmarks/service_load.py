"""What the service benchmarks share: start ``python -m api serve`` on a free loopback port,
wait for it, read its CPU from ``/proc``, stop it and what it started, and run ``hey`` (a Go
load generator, Debian package ``hey``) and read its per-request CSV, or ``wrk`` (C, Debian
package ``wrk``) for arrivals close to a Poisson stream.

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
from collections.abc import Mapping, Sequence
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
    arrivals: str = "burst",
    *,
    drawn: Mapping[str, tuple[float, float]] | None = None,
    mix: Sequence[tuple[Any, Mapping[str, tuple[float, float]] | None]] | None = None,
) -> dict[str, Any]:
    """One load phase: :func:`hey_stats` plus the answered rate [1/s] and, with ``pid``, the
    server's CPU per answer [ms] (``cpu_ms``).

    ``arrivals`` says when the requests start (:data:`ARRIVALS`):

    - ``"burst"``: ``hey -c connections -q rate/connections``. hey starts its connections
      together and each one's rate limiter ticks from that start, so the requests come in
      bursts: all ``connections`` of them within a few ms, once every ``connections / rate``
      seconds (measured against the hello-world app at ``-c 20 -q 10``: 95 % of the gaps
      between request starts under 1 ms, the bursts 100 ms apart; hey's p99 against a
      minimal asyncio server answering at once: 9.6 ms, on a machine at load 1.7). A
      burst's last request waits for the ``connections - 1`` before it, so the p99 is about
      the time to serve ``connections`` requests one after the other.
    - ``"poisson"``: ``wrk`` (C, Debian package ``wrk``; one thread) with
      ``POISSON_CONNECTIONS_PER`` × ``connections`` keep-alive connections and the Lua script
      :data:`WRK_SCRIPT`: before each request a connection waits an exponentially distributed
      time of mean (its connections) / ``rate``, so the starts are close to a Poisson stream
      of ``rate``. A little less: a connection also waits for its answer, so ``rps`` is
      about ``rate`` × wait / (wait + latency); the many connections keep that near 1 (96 %
      at a 20 ms mean latency). Measured against a minimal asyncio server recording each
      request's arrival, 200 req/s offered: 204 req/s arrived, the gaps' coefficient of
      variation 0.94 (a Poisson stream's is 1; hey's bursts 4.3), 18 % of the gaps under
      0.5 ms (10 % for a Poisson stream; wrk's timers count whole ms; hey's bursts 92 %).
      wrk's latency is from the request's write to its answer, the wait excluded.

    ``drawn`` (poisson only) makes ``body`` a template: each string value ``"__NAME__"`` in it
    whose ``__NAME__`` is a key of ``drawn`` becomes a number drawn uniformly in that key's
    range, anew for every request (wrk's ``request()``, :data:`WRK_SCRIPT`).

    ``mix`` (poisson only, instead of ``body``): several (body, drawn) pairs; each request is
    one of them, chosen uniformly at random by wrk.
    """
    if arrivals not in ARRIVALS:
        raise ValueError(f"arrivals must be one of {ARRIVALS}, not {arrivals!r}")
    if drawn and (arrivals != "poisson" or body is None):
        raise ValueError("drawn: values drawn per request need a body and wrk (poisson)")
    if mix is not None and (arrivals != "poisson" or body is not None or drawn or not mix):
        raise ValueError("mix: several bodies need wrk (poisson), without body and drawn")
    pairs = list(mix) if mix is not None else [] if body is None else [(body, drawn)]
    tmp = None
    if pairs:
        tmp = tempfile.NamedTemporaryFile("w", suffix=".json", delete=False)
        tmp.write(WRK_NEXT_BODY.join(_template(b, d) for b, d in pairs))
        tmp.close()
    body_file = None if tmp is None else tmp.name
    c0 = cpu_s(pid) if pid is not None else 0.0
    t0 = time.perf_counter()
    try:
        if arrivals == "burst":
            cmd = hey_command(url, body_file=body_file, duration_s=duration_s,
                              connections=connections, rate_hz=rate_hz)  # fmt: skip
            out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
            stats = hey_stats(out)
        else:
            stats = _wrk_poisson(url, body_file, rate_hz, duration_s,
                                 POISSON_CONNECTIONS_PER * connections,
                                 [d for _, d in pairs])  # fmt: skip
    finally:
        if tmp is not None:
            os.unlink(tmp.name)
    elapsed = time.perf_counter() - t0
    c1 = cpu_s(pid) if pid is not None else 0.0
    n = stats["requests"]
    stats["rps"] = n / elapsed
    stats["cpu_ms"] = (c1 - c0) * 1e3 / n if n and pid is not None else float("nan")
    return stats


def _template(body: Any, drawn: Mapping[str, tuple[float, float]] | None) -> str:
    """``body``'s JSON text with each ``"NAME"`` of ``drawn`` unquoted (wrk fills it in)."""
    text = json.dumps(body)
    for name in drawn or {}:
        if f'"{name}"' not in text:
            raise ValueError(f"drawn: {name!r} is not a value of the body")
        text = text.replace(f'"{name}"', name)
    return text


#: Between the bodies of a mix in wrk's body file (:data:`WRK_SCRIPT`).
WRK_NEXT_BODY = "\n--SOCPLAN-NEXT-BODY--\n"

#: The arrival patterns of :func:`hey_phase`.
ARRIVALS = ("burst", "poisson")
#: wrk's connections per hey connection with ``arrivals="poisson"``: each waits 5× longer
#: between its requests, so its own answer's latency takes 5× less of the offered rate.
POISSON_CONNECTIONS_PER = 5

#: wrk's script for ``arrivals="poisson"``: the bodies from ``SOCPLAN_WRK_BODY`` (POSTed as
#: JSON; several are separated by :data:`WRK_NEXT_BODY`, and each request is one of them chosen
#: uniformly; with ``SOCPLAN_WRK_DRAWN`` = ``"NAME lo hi;NAME lo hi|..."``, one spec per body,
#: each ``NAME`` in it replaced by a number drawn uniformly in [lo, hi] for each request),
#: an exponential wait of mean
#: ``SOCPLAN_WRK_MEAN_MS`` before every request (seeded by ``SOCPLAN_WRK_SEED``), the answers
#: counted by status; one JSON line at the end.
WRK_SCRIPT = """
local mean_ms = tonumber(os.getenv("SOCPLAN_WRK_MEAN_MS"))
local body_file = os.getenv("SOCPLAN_WRK_BODY")
local SEP = "\\n--SOCPLAN-NEXT-BODY--\\n"
local SEP_PATTERN = "\\n%-%-SOCPLAN%-NEXT%-BODY%-%-\\n"
local templates, specs = {}, {}
if body_file and body_file ~= "" then
  local f = assert(io.open(body_file, "rb"))
  local text = f:read("*a") .. SEP
  f:close()
  for part in text:gmatch("(.-)" .. SEP_PATTERN) do table.insert(templates, part) end
  wrk.body = templates[1]
  wrk.method = "POST"
  wrk.headers["Content-Type"] = "application/json"
end
for spec in ((os.getenv("SOCPLAN_WRK_DRAWN") or "") .. "|"):gmatch("([^|]*)|") do
  local drawn = {}
  for name, lo, hi in spec:gmatch("([^ ;]+) ([^ ;]+) ([^ ;]+)") do
    table.insert(drawn, {name, tonumber(lo), tonumber(hi)})
  end
  table.insert(specs, drawn)
end
local any_drawn = false
for _, d in ipairs(specs) do any_drawn = any_drawn or #d > 0 end
if #templates > 1 or any_drawn then  -- one body per request, its NAMEs drawn
  function request()
    local k = #templates > 1 and math.random(#templates) or 1
    local body = templates[k]
    for _, d in ipairs(specs[k] or {}) do
      local x = string.format("%.6f", d[2] + (d[3] - d[2]) * math.random())
      body = body:gsub(d[1], x)
    end
    return wrk.format(nil, nil, nil, body)
  end
end
local threads = {}
function setup(thread) table.insert(threads, thread) end
statuses = {}
function init(args) math.randomseed(tonumber(os.getenv("SOCPLAN_WRK_SEED") or "1")) end
function delay() return -math.log(1.0 - math.random()) * mean_ms end
function response(status, headers, body) statuses[status] = (statuses[status] or 0) + 1 end
function done(summary, latency, requests)
  local codes = {}
  for _, t in ipairs(threads) do
    for k, v in pairs(t:get("statuses")) do
      table.insert(codes, string.format('"%d": %d', k, v))
    end
  end
  io.write(string.format('SOCPLAN {"requests": %d, "p50_us": %d, "p99_us": %d, ' ..
    '"max_us": %d, "codes": {%s}}\\n', summary.requests, latency:percentile(50),
    latency:percentile(99), latency.max, table.concat(codes, ", ")))
end
"""


def _wrk_poisson(
    url: str,
    body_file: str | None,
    rate_hz: float,
    duration_s: float,
    connections: int,
    drawn: Sequence[Mapping[str, tuple[float, float]] | None] = (),
) -> dict[str, Any]:
    """:func:`hey_stats`'s figures from one wrk run with exponential waits (``"poisson"``)."""
    with tempfile.NamedTemporaryFile("w", suffix=".lua") as script:
        script.write(WRK_SCRIPT)
        script.flush()
        env = {**os.environ, "SOCPLAN_WRK_MEAN_MS": f"{connections / rate_hz * 1e3:g}",
               "SOCPLAN_WRK_BODY": body_file or "", "SOCPLAN_WRK_SEED": "17"}  # fmt: skip
        if any(drawn):  # one spec per body
            env["SOCPLAN_WRK_DRAWN"] = "|".join(
                ";".join(f"{k} {lo!r} {hi!r}" for k, (lo, hi) in (d or {}).items()) for d in drawn
            )
        cmd = ["wrk", "-t1", f"-c{connections}", f"-d{duration_s:g}s", "--timeout", "20s",
               "-s", script.name, url]  # fmt: skip
        run = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if run.returncode != 0:
        raise RuntimeError(f"wrk failed ({run.returncode}): {run.stderr.strip() or run.stdout}")
    out = run.stdout
    line = next(ln for ln in out.splitlines() if ln.startswith("SOCPLAN "))
    r = json.loads(line.removeprefix("SOCPLAN "))
    return {
        "connections": connections,
        "requests": r["requests"],
        "p50_ms": r["p50_us"] / 1e3,
        "p99_ms": r["p99_us"] / 1e3,
        "max_ms": r["max_us"] / 1e3,
        "codes": r["codes"],
    }


def load_average() -> float:
    """The 1-minute load average (printed beside every figure: other processes on the machine
    inflate the latencies and even the CPU per request)."""
    return os.getloadavg()[0]
