"""A bounded pool of worker processes for CPU-heavy requests, with a deadline per request.

Range estimation, the exact orderings (``optimal``/``worst``), plans above a few tasks, fleet
plans and the table builds they may start run here rather than on the event loop or its
thread pool: in a worker process they cannot hold the service's GIL, so ``/v1/health`` and the
light requests stay fast while they run (docs/security.md, "A flood of requests").

- **Size**: ``work_pool_size`` processes (default min(2, CPUs)); 0 computes in-process in the
  thread pool (no isolation, no deadline).
- **Queue**: at most ``work_queue_max`` requests wait for a free worker; one more is answered
  503 with ``Retry-After`` naming the setting, before any work is done.
- **Deadline**: a computation may run ``work_deadline_s`` in its worker (and a request may wait
  as long again for one). Past it the answer is 503 with ``Retry-After`` naming the setting, and
  the worker is **killed** (SIGKILL, by its pid) and replaced at the next request: nothing keeps
  burning CPU for an answer nobody will read.
- **Start-up**: each worker is one process (one per slot, so that one overdue computation can
  be killed alone), forked from a ``forkserver`` that has imported the planner once (the
  service's own process has threads: it is never forked), and joined to the service by a socket
  pair (:mod:`api.worker_wire`: one framed pickle each way per job, read and written on the
  event loop). The forkserver starts with the service (``work_pool_prestart``), workers on
  first use; the ΔSOC table and the settings are handed to each worker once, when it starts,
  never with a request. As with any ``multiprocessing`` start method but fork, a script that
  creates the app must guard its entry point (``if __name__ == "__main__":``); ``socplan
  serve`` and ``python -m api`` do.
- **A request that goes away** (its client disconnected) leaves its job to finish or reach its
  deadline in the worker; the worker is taken by no other job until then.

A job is a module-level function ``job(payload)`` (picklable by reference) that runs in the
worker and returns a JSON-ready value; it reaches the table through :func:`worker_table`.
Request errors cross the process boundary as data and are raised again in the service, so a
job's :class:`~api.errors.FieldError`, a pydantic ``ValidationError`` or a planner input error
give the same 422 as in-process code would.
"""

from __future__ import annotations

import asyncio
import collections
import logging
import multiprocessing
import os
import signal
import socket
import threading
import time
from collections.abc import Callable
from typing import Any

from starlette.concurrency import run_in_threadpool

from api import worker_wire
from api.errors import ServiceBusy
from api.worker_process import LOCAL_JOB, Job, raise_or_return, run_job, worker_table

logger = logging.getLogger(__name__)
logger.addHandler(logging.NullHandler())

#: Modules the forkserver imports once, so that a new worker starts in milliseconds.
PRELOAD = (
    "api.workers",
    "api.pooled_route",
    "api.plan_compute",
    "api.routes.range",
    "api.routes.fleet",
    "api.taskfile",
    "planner.car",
    "planner.schedule",
    "planner.schedule.kernels_preload",  # numba's exact-order kernels, once for all workers
    "planner.fleet",
)

#: Longest a new worker may take to start [s] (assumption: a fork of the forkserver and one
#: unpickled table take well under a second; 60 s allows for a machine under heavy load).
START_TIMEOUT_S = 60.0

# -- the service side ----------------------------------------------------------------------------


def _context() -> Any:
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(list(PRELOAD))
    return context


def _forkserver_up() -> None:
    from multiprocessing import forkserver

    _context()
    try:
        forkserver.ensure_running()
    except Exception:  # the first worker start tries again and reports it
        logger.exception("work pool: the forkserver did not start")


class _Slot:
    """One worker process, its pid and the service's end of its socket."""

    def __init__(self, index: int) -> None:
        self.index = index
        self.process: Any = None  # a multiprocessing Process (forkserver)
        self.sock: socket.socket | None = None
        self.pid: int | None = None

    def kill(self) -> None:
        """SIGKILL the worker and close its socket; the next use starts a new one."""
        process, sock, pid = self.process, self.sock, self.pid
        self.process = self.sock = self.pid = None
        if pid is not None:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        if sock is not None:
            sock.close()
        if process is not None:  # its exit status, off the event loop
            threading.Thread(
                target=_reap, args=(process,), name="work-pool-reap", daemon=True
            ).start()


def _reap(process: Any) -> None:
    """Wait for a killed worker's exit status (bounded), then free its handle."""
    process.join(timeout=START_TIMEOUT_S)
    if process.exitcode is not None:
        process.close()


class WorkPool:
    """``size`` worker processes behind a bounded queue (see the module docstring).

    Parameters
    ----------
    size
        Worker processes (≥ 1).
    queue_max
        Requests that may wait for a worker; more are answered 503.
    deadline_s
        Longest computation in a worker [s] (and longest wait for one); past it: 503, and
        the worker is killed.
    init_args
        Called when a worker starts: ``(table, settings)`` handed to its initializer.
    """

    def __init__(
        self,
        size: int,
        queue_max: int,
        deadline_s: float,
        init_args: Callable[[], tuple[Any, Any]],
    ) -> None:
        if size < 1:
            raise ValueError(f"size must be >= 1, got {size}")
        self.size, self.queue_max, self.deadline_s = size, queue_max, deadline_s
        self._init_args = init_args
        self._slots = [_Slot(i) for i in range(size)]
        self._free: list[_Slot] = list(reversed(self._slots))
        self._waiters: collections.deque[asyncio.Future[_Slot]] = collections.deque()
        self._lock = threading.Lock()
        self._closed = False
        #: Counters shown by ``/v1/health`` (``work_pool``).
        self.stats = {"done": 0, "deadline_killed": 0, "queue_full": 0, "crashed": 0}

    def prestart(self) -> None:
        """Start the forkserver now, in a background thread: it imports the planner once
        (1–3 s of CPU), after which each worker starts in about 0.1 s."""
        threading.Thread(target=_forkserver_up, name="work-pool-prestart", daemon=True).start()

    # -- slots ---------------------------------------------------------------------------------

    async def _acquire(self, wait_s: float) -> _Slot:
        loop = asyncio.get_running_loop()
        with self._lock:
            if self._free:
                return self._free.pop()
            if len(self._waiters) >= self.queue_max:
                self.stats["queue_full"] += 1
                raise ServiceBusy(
                    f"all {self.size} workers are busy and {self.queue_max} requests wait "
                    "already (work_pool_size, work_queue_max); retry later",
                    retry_after_s=max(1, round(self.deadline_s / 4)),
                )
            waiter: asyncio.Future[_Slot] = loop.create_future()
            self._waiters.append(waiter)
        try:
            return await asyncio.wait_for(waiter, wait_s)
        except TimeoutError:
            with self._lock:
                if waiter in self._waiters:
                    self._waiters.remove(waiter)
            if waiter.done() and not waiter.cancelled():
                self._release(waiter.result())  # handed over just as the wait ended
            raise ServiceBusy(
                f"no worker was free within {self.deadline_s:g} s (work_deadline_s); retry later",
                retry_after_s=max(1, round(self.deadline_s / 4)),
            ) from None

    def _release(self, slot: _Slot) -> None:
        with self._lock:
            while self._waiters:
                waiter = self._waiters.popleft()
                if not waiter.done():  # (a timed-out waiter is cancelled, hence done)
                    waiter.set_result(slot)
                    return
            self._free.append(slot)

    async def _start(self, slot: _Slot) -> socket.socket:
        if slot.sock is None or slot.pid is None:
            table, settings = self._init_args()
            ours, theirs = socket.socketpair()
            process = _context().Process(
                target=worker_wire.serve,
                args=(theirs, table, settings, os.getpid()),
                name=f"socplan-worker-{slot.index}",
                daemon=True,
            )
            try:
                # A round trip to the forkserver (which may still be importing): in a thread,
                # never on the event loop.
                await run_in_threadpool(process.start)
            except BaseException:
                ours.close()
                raise
            finally:
                theirs.close()  # the worker has its own copy
            slot.process, slot.sock = process, ours
            ours.setblocking(False)
            try:
                slot.pid = await asyncio.wait_for(worker_wire.receive(ours), START_TIMEOUT_S)
            except (TimeoutError, worker_wire.WorkerGone):
                slot.pid = process.pid
                slot.kill()
                raise worker_wire.WorkerGone("the worker did not start") from None
            logger.info("work pool: worker %d started (pid %d)", slot.index, slot.pid)
        assert slot.sock is not None
        return slot.sock

    # -- the one entry point -----------------------------------------------------------------

    async def run(self, job: Job, payload: Any) -> Any:
        """``job(payload)`` in a worker; its value, or the request's error raised here.

        Raises
        ------
        api.errors.ServiceBusy
            The queue is full, no worker came free in time, the deadline passed (the worker
            was killed) or the worker died.
        api.errors.FieldError, fastapi.exceptions.RequestValidationError
            The job refused the request (422).
        """
        if self._closed:
            raise ServiceBusy("the service is shutting down")
        slot = await self._acquire(self.deadline_s)
        # The exchange with the worker holds the slot until its answer is read (or the deadline
        # kills the worker), even when the request goes away: a later job must never read an
        # earlier job's answer from the socket.
        exchange = asyncio.ensure_future(self._run_in(slot, job, payload))
        exchange.add_done_callback(lambda _: self._release(slot))
        exchange.add_done_callback(_retrieve)  # the request that went away reads no error
        return raise_or_return(await asyncio.shield(exchange))

    async def _run_in(self, slot: _Slot, job: Job, payload: Any) -> tuple[str, Any]:
        name = getattr(job, "__name__", repr(job))
        try:
            sock = await self._start(slot)
            t0 = time.monotonic()
            outcome: tuple[Any, ...] = await asyncio.wait_for(
                _exchange(sock, (job, payload)), self.deadline_s
            )
        except TimeoutError:
            pid = slot.pid
            slot.kill()
            self.stats["deadline_killed"] += 1
            logger.warning(
                "work pool: %s ran past %.3g s; worker %d (pid %s) killed",
                name,
                self.deadline_s,
                slot.index,
                pid,
            )
            raise ServiceBusy(
                f"the computation ran longer than {self.deadline_s:g} s (work_deadline_s) "
                "and was stopped; retry later or send a smaller request",
                retry_after_s=max(1, round(self.deadline_s / 4)),
            ) from None
        except (worker_wire.WorkerGone, OSError) as exc:
            slot.kill()
            self.stats["crashed"] += 1
            logger.error("work pool: worker %d died during %s: %s", slot.index, name, exc)
            raise ServiceBusy("the worker computing this request died; retry") from None
        if outcome[0] == "raised":  # not a request error: the service's 500, as in process
            logger.error("work pool: %s raised in worker %d:\n%s", name, slot.index, outcome[2])
            raise outcome[1]
        self.stats["done"] += 1
        logger.debug("work pool: %s in %.3f s", name, time.monotonic() - t0)
        return (outcome[0], outcome[1])

    def worker_pids(self) -> list[int]:
        """Pids of the worker processes started and not killed."""
        return [s.pid for s in self._slots if s.pid is not None]

    def close(self) -> None:
        """Kill every worker (a running computation is abandoned; nothing is stored by one)."""
        self._closed = True
        with self._lock:
            slots = list(self._slots)
            waiters = list(self._waiters)
            self._waiters.clear()
        for waiter in waiters:
            waiter.cancel()
        for slot in slots:
            slot.kill()


async def _exchange(sock: socket.socket, message: Any) -> tuple[Any, ...]:
    """One job: its message to the worker, the worker's answer back."""
    await worker_wire.send(sock, message)
    answer: tuple[Any, ...] = await worker_wire.receive(sock)
    return answer


def _retrieve(future: asyncio.Future[Any]) -> None:
    if not future.cancelled():
        future.exception()


async def compute(state: Any, job: Job, payload: Any) -> Any:
    """Run a heavy job: in the app's :class:`WorkPool` (``state.work_pool``), or in-process
    in the thread pool when there is none (``work_pool_size`` 0, or a bare test app)."""
    pool: WorkPool | None = getattr(state, "work_pool", None)
    if pool is not None:
        return await pool.run(job, payload)
    tables = getattr(state, "local_job_tables", None)
    if tables is None:  # other airframes' tables, loaded once per app
        tables = {}
        state.local_job_tables = tables
    local = {
        "table": getattr(state, "table", None),
        "settings": getattr(state, "settings", None),
        "tables": tables,
    }

    def in_thread() -> Any:
        token = LOCAL_JOB.set(local)
        try:
            return raise_or_return(run_job(job, payload))
        finally:
            LOCAL_JOB.reset(token)

    return await run_in_threadpool(in_thread)


__all__ = ("PRELOAD", "START_TIMEOUT_S", "Job", "WorkPool", "compute", "worker_table")
