"""The worker side of the work pool (:mod:`api.workers`): what runs inside a worker process.

Its initializer lowers the worker's priority, keeps the ΔSOC table and settings it is handed
once, and ends the worker with its service; :func:`worker_table` is how a job reaches a table;
:func:`run_job` returns a job's value or its request error as data, which the service raises
again (:func:`raise_or_return`) so that it gives the same 422 as in-process code would.
"""

from __future__ import annotations

import contextvars
import os
import signal
import threading
import time
from collections.abc import Callable
from typing import Any

from fastapi.exceptions import RequestValidationError
from pydantic import ValidationError

from api.errors import FieldError, planner_error_loc

#: A job: a module-level function ``job(payload)`` (picklable by reference) returning a
#: JSON-ready value.
Job = Callable[[Any], Any]

_WORKER: dict[str, Any] = {}
#: In-process jobs (no pool) see their app's table and settings here instead of ``_WORKER``.
LOCAL_JOB: contextvars.ContextVar[dict[str, Any] | None] = contextvars.ContextVar(
    "socplan_local_job", default=None
)


#: Niceness added to every worker (assumption): on a CPU shared with the service's own process,
#: the scheduler then serves the event loop (health, light requests) before the heavy work.
WORKER_NICE = 10


#: How often a worker checks that its service is still alive [s] (assumption).
PARENT_CHECK_S = 1.0


def _exit_when_gone(service_pid: int) -> None:
    """In a worker: end this process once the service that started it is gone.

    A service killed with SIGKILL cannot stop its pool; its workers (children of the
    forkserver, not of the service) would go on computing a request nobody will read."""
    while True:
        time.sleep(PARENT_CHECK_S)
        try:
            os.kill(service_pid, 0)
        except ProcessLookupError:
            os._exit(0)
        except PermissionError:  # alive, another user's: cannot happen for our own parent
            pass


def init_worker(table: Any, settings: Any, service_pid: int | None = None) -> None:
    """Initializer of every worker: lower its priority, keep the table and settings, and end
    with the service (``service_pid``)."""
    if service_pid is not None:
        threading.Thread(
            target=_exit_when_gone, args=(service_pid,), name="service-watch", daemon=True
        ).start()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the group: the service stops us
    try:
        os.nice(WORKER_NICE)
    except OSError:  # not permitted here: run at the service's priority
        pass
    _WORKER.clear()
    _WORKER.update(table=table, settings=settings, tables={})
    from api.server import freeze_heap

    freeze_heap()  # the worker's own process: its start-up heap is never garbage


def worker_table(airframe: str | None = None, pack: str | None = None) -> Any:
    """The service's ΔSOC table, or (named airframe/pack) another one, loaded or built once
    per worker (Algorithm 1, cached in the data directory as the service's own is).

    In the service's process (pool size 0) it is the table the app was created with.
    """
    state = LOCAL_JOB.get() or _WORKER
    table, settings = state["table"], state.get("settings")
    if settings is None or (airframe or settings.airframe, pack or settings.pack) == (
        settings.airframe,
        settings.pack,
    ):
        return table
    from api.app import load_table

    key = (airframe or settings.airframe, pack or settings.pack)
    tables: dict[tuple[str, str], Any] = state.setdefault("tables", {})
    if key not in tables:
        tables[key] = load_table(
            settings.with_updates(airframe=key[0], pack=key[1], table_path=None)
        )[0]
    return tables[key]


def _plain_errors(exc: ValidationError) -> list[dict[str, Any]]:
    """pydantic errors as FastAPI reports a request body's: ``body`` first, ``ctx`` as text."""
    out = []
    for e in exc.errors(include_url=False, include_input=False):
        item: dict[str, Any] = {"type": e["type"], "loc": ("body", *e["loc"]), "msg": e["msg"]}
        if e.get("ctx"):
            item["ctx"] = {k: str(v) for k, v in e["ctx"].items()}
        out.append(item)
    return out


def run_job(job: Job, payload: Any) -> tuple[str, Any]:
    """Run ``job(payload)`` and return ``("ok", value)`` or the request error as data."""
    from planner.errors import InfeasibleScheduleError, PlannerError

    try:
        return "ok", job(payload)
    except FieldError as exc:
        return "field", (exc.loc, exc.reason, exc.type)
    except ValidationError as exc:
        return "invalid", _plain_errors(exc)
    except RequestValidationError as exc:
        return "invalid", list(exc.errors())
    except PlannerError as exc:
        if isinstance(exc, ValueError | InfeasibleScheduleError):
            kind = type(exc).__name__
            return "field", (planner_error_loc(exc), str(exc) or kind, kind)
        raise


def raise_or_return(outcome: tuple[str, Any]) -> Any:
    tag, value = outcome
    if tag == "ok":
        return value
    if tag == "field":
        loc, reason, type_ = value
        raise FieldError(loc, reason, type_=type_)
    raise RequestValidationError(value)
