"""The work pool (api/workers.py): heavy requests in worker processes, a bounded queue, and a
deadline that kills the overdue worker (issue 14, item 4).

The jobs of the pool-level tests are builtins (``time.sleep``, ``abs``): picklable by
reference in any worker, and their cost is known exactly (a sleep holds its worker for the
time given and no longer).
"""

from __future__ import annotations

import asyncio
import math
import os
import time
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from api.app import create_app
from api.errors import ServiceBusy
from api.workers import WorkPool


def _gone(pid: int, timeout_s: float = 20.0) -> bool:
    """True once ``pid`` no longer runs (reaped, or a zombie that burns no CPU)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except (FileNotFoundError, ProcessLookupError):
            return True
        if state in ("Z", "X"):
            return True
        time.sleep(0.05)
    return False


async def _until(condition: Any, timeout_s: float = 20.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, "the pool never got there"
        await asyncio.sleep(0.01)


def _pool(size: int = 1, queue_max: int = 4, deadline_s: float = 30.0) -> WorkPool:
    return WorkPool(size, queue_max, deadline_s, lambda: (None, None))


def test_a_job_past_its_deadline_is_503_its_worker_killed_and_the_next_one_runs() -> None:
    async def scenario() -> tuple[ServiceBusy, float, int, int, Any, dict[str, int]]:
        pool = _pool(deadline_s=0.5)
        try:
            assert await pool.run(abs, -3) == 3  # starts the worker (not counted in the deadline)
            (first_pid,) = pool.worker_pids()
            t0 = time.monotonic()
            with pytest.raises(ServiceBusy) as info:
                await pool.run(time.sleep, 60.0)  # a minute of work, stopped at 0.5 s
            waited = time.monotonic() - t0
            assert pool.worker_pids() == []  # the slot holds no worker until the next job
            again = await pool.run(abs, -4)
            (second_pid,) = pool.worker_pids()
            return info.value, waited, first_pid, second_pid, again, dict(pool.stats)
        finally:
            pool.close()

    busy, waited, first_pid, second_pid, again, stats = asyncio.run(scenario())
    assert "work_deadline_s" in str(busy) and busy.retry_after_s >= 1
    assert waited < 30.0  # answered at the deadline, not after the minute (slack: loaded CI)
    assert _gone(first_pid), f"worker {first_pid} still runs after its deadline"
    assert again == 4 and second_pid != first_pid  # a fresh worker took the next job
    assert stats["deadline_killed"] == 1 and stats["done"] == 2


def test_a_full_queue_is_503_naming_the_setting_before_any_work() -> None:
    async def scenario() -> tuple[list[Any], dict[str, int]]:
        pool = _pool(size=1, queue_max=1)
        try:
            await pool.run(abs, 0)  # worker up
            running = asyncio.ensure_future(pool.run(time.sleep, 2.0))
            await _until(lambda: not pool._free)  # the worker is taken
            waiting = asyncio.ensure_future(pool.run(abs, -7))  # waits for the worker
            await _until(lambda: len(pool._waiters) == 1)
            assert not running.done()  # (a 2 s sleep; the checks above take milliseconds)
            third = asyncio.ensure_future(pool.run(abs, -8))  # the queue is full: refused
            results = await asyncio.gather(running, waiting, third, return_exceptions=True)
            return results, dict(pool.stats)
        finally:
            pool.close()

    (slept, waited, refused), stats = asyncio.run(scenario())
    assert slept is None and waited == 7
    assert isinstance(refused, ServiceBusy), refused
    assert "work_queue_max" in str(refused)
    assert stats["queue_full"] == 1 and stats["done"] == 3


def test_concurrent_jobs_each_get_their_own_answer() -> None:
    # 2 workers, 40 jobs at once: every answer must be its own job's (one socket per worker,
    # one job at a time on it)
    async def scenario() -> tuple[list[Any], dict[str, int]]:
        pool = _pool(size=2, queue_max=40)
        try:
            answers = await asyncio.gather(*(pool.run(abs, -i) for i in range(40)))
            return list(answers), dict(pool.stats)
        finally:
            pool.close()

    answers, stats = asyncio.run(scenario())
    assert answers == list(range(40))
    assert stats["done"] == 40 and stats["queue_full"] == 0


def test_a_request_that_goes_away_keeps_its_worker_until_its_answer_is_read() -> None:
    # The request of a 1 s job is cancelled (its client went away) while the worker runs it:
    # the worker finishes that job, and the next job must read its own answer, not the
    # abandoned one, and must not start before the abandoned one ended.
    async def scenario() -> tuple[Any, float, dict[str, int]]:
        pool = _pool(size=1)
        try:
            await pool.run(abs, 0)  # worker up
            t0 = time.monotonic()
            abandoned = asyncio.ensure_future(pool.run(time.sleep, 1.0))
            await _until(lambda: not pool._free)  # the worker took it
            abandoned.cancel()
            with pytest.raises(asyncio.CancelledError):
                await abandoned
            answer = await pool.run(abs, -5)
            return answer, time.monotonic() - t0, dict(pool.stats)
        finally:
            pool.close()

    answer, took, stats = asyncio.run(scenario())
    assert answer == 5  # its own answer (the abandoned job's is None)
    assert took >= 1.0  # it waited for the abandoned second of work
    assert stats["done"] == 3


def test_an_error_that_is_not_the_requests_is_raised_in_the_service() -> None:
    # int("x") raises ValueError in the worker: not a request error (run_job returns those as
    # data), so the service raises it as in-process code would (the server's 500)
    async def scenario() -> tuple[BaseException, Any]:
        pool = _pool(size=1)
        try:
            with pytest.raises(ValueError) as info:
                await pool.run(int, "x")
            return info.value, await pool.run(abs, -2)  # the worker goes on
        finally:
            pool.close()

    raised, after = asyncio.run(scenario())
    assert "invalid literal" in str(raised) and after == 2


def test_a_worker_that_dies_mid_job_is_503_and_replaced() -> None:
    async def scenario() -> tuple[ServiceBusy, int, int, Any, dict[str, int]]:
        pool = _pool(size=1)
        try:
            await pool.run(abs, 0)
            (first,) = pool.worker_pids()
            with pytest.raises(ServiceBusy) as info:
                await pool.run(os._exit, 3)  # the worker ends without an answer
            again = await pool.run(abs, -6)
            (second,) = pool.worker_pids()
            return info.value, first, second, again, dict(pool.stats)
        finally:
            pool.close()

    busy, first, second, again, stats = asyncio.run(scenario())
    assert "died" in str(busy)
    assert again == 6 and second != first and _gone(first)
    assert stats["crashed"] == 1 and stats["done"] == 2


# -- through the service --------------------------------------------------------------------


def _range_body(steps: int) -> dict[str, Any]:
    """A valid range request whose route lasts about ``steps`` s (speeds 15–25 m/s)."""
    n = 200
    spacing_m = steps * 20.0 / (n - 1)
    points = [
        {
            "distance_m": round(i * spacing_m, 1),
            "speed_limit_mps": 15.0 + 10.0 * ((i * 7) % 5) / 4,
            "altitude_m": round(100 + 50 * math.sin(i / 40.0), 1),
        }
        for i in range(n)
    ]
    return {"route": {"name": "r", "points": points}, "soc": 0.9, "dt_s": 1.0}


def test_range_runs_in_a_worker_and_answers_as_in_process(
    api_settings: Any, api_table: Any
) -> None:
    from api.routes.range import RangeRequest, post_range

    body = _range_body(600)
    settings = api_settings.with_updates(work_pool_prestart=True)  # the service's default
    with TestClient(create_app(settings, table=api_table)) as client:
        r = client.post("/v1/range", json=body)
        assert r.status_code == 200, r.text
        pool = client.app.state.work_pool  # type: ignore[attr-defined]
        assert pool.stats["done"] == 1 and os.getpid() not in pool.worker_pids()
        # errors raised in the worker are the same 422s as in-process ones
        bad = dict(body, route={"points": [body["route"]["points"][1], body["route"]["points"][0]]})
        r_bad = client.post("/v1/range", json=bad)
        r_json = client.post("/v1/range", content=b'{"route": ', headers={"content-type": "x"})
        r_field = client.post("/v1/range", json=dict(body, soc=1.5))
    expected = post_range(RangeRequest.model_validate(body)).model_dump(mode="json")
    assert r.json() == expected
    assert r_bad.status_code == 422 and r_bad.json()["detail"][0]["field"].startswith("route")
    assert r_json.status_code == 422
    assert r_json.json()["detail"][0]["type"] == "json_invalid"
    assert r_json.json()["detail"][0]["field"] == "body"
    assert r_field.status_code == 422 and r_field.json()["detail"][0]["field"] == "soc"


def test_a_range_request_past_the_deadline_is_503_and_the_service_goes_on(
    api_settings: Any, api_table: Any
) -> None:
    settings = api_settings.with_updates(work_pool_size=1, work_deadline_s=2.0)
    heavy = _range_body(90_000)  # about 9 s of CPU on a quiet machine
    tiny = _range_body(200)  # milliseconds
    with TestClient(create_app(settings, table=api_table)) as client:
        pool = client.app.state.work_pool  # type: ignore[attr-defined]
        assert client.post("/v1/range", json=tiny).status_code == 200  # worker started
        (pid,) = pool.worker_pids()
        r = client.post("/v1/range", json=heavy)
        assert r.status_code == 503, r.text
        assert int(r.headers["retry-after"]) >= 1
        assert "work_deadline_s" in r.json()["detail"]
        assert _gone(pid), "the overdue worker still runs"
        after = client.post("/v1/range", json=tiny)  # a new worker takes the next request
        assert after.status_code == 200, after.text
        assert pool.worker_pids() != [pid]
        assert client.get("/v1/health").status_code == 200
        assert pool.stats["deadline_killed"] == 1
    assert after.json()["distance_reached_m"] > 0


def test_a_worker_ends_when_its_service_is_killed(tmp_path: Path) -> None:
    # kill -9 leaves no chance to stop the pool: the worker (a child of the forkserver, not of
    # the service) must notice and end, not finish a minute of work nobody will read
    import signal
    import subprocess
    import sys

    script = tmp_path / "service.py"
    script.write_text(
        "import asyncio, time\n"
        "from api.workers import WorkPool\n"
        "async def main():\n"
        "    pool = WorkPool(1, 4, 120.0, lambda: (None, None))\n"
        "    assert await pool.run(abs, -3) == 3\n"
        "    print(pool.worker_pids()[0], flush=True)\n"
        "    await pool.run(time.sleep, 60.0)\n"
        "if __name__ == '__main__':\n"
        "    asyncio.run(main())\n"
    )
    root = Path(__file__).resolve().parents[2]
    env = {**os.environ, "PYTHONPATH": str(root)}
    proc = subprocess.Popen(
        [sys.executable, str(script)], stdout=subprocess.PIPE, text=True, env=env, cwd=tmp_path
    )
    try:
        assert proc.stdout is not None
        worker = int(proc.stdout.readline())
        assert not _gone(worker, 0.5)  # busy with its minute of sleep
        proc.send_signal(signal.SIGKILL)
        proc.wait(10.0)
        # PARENT_CHECK_S is 1 s; 20 s allows for a loaded machine
        assert _gone(worker, 20.0), f"worker {worker} still runs after its service was killed"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10.0)
