"""The work pool's wire (:mod:`api.workers`): a socket pair per worker, a framed pickle each way.

A job goes to its worker as ``(job, payload)`` and comes back as the outcome of
:func:`api.worker_process.run_job` (``("ok", value)`` or a request error as data), or as
``("raised", exception, traceback_text)`` for any other exception. Each message is an 8-byte
big-endian length and that many bytes of pickle (the highest protocol).

The service's side is asynchronous (:func:`send` and :func:`receive` on the event loop, with a
non-blocking socket): no executor thread and no queue feeder thread stand between a request and
its worker, so a job costs one pickle, one socket write and one wake-up each way. Measured in
process (``benchmarks/bench_pool.py``, an identity job, a one-process ``ProcessPoolExecutor``
against this wire, quiet machine): 0.92 against 0.46 ms of the service's CPU per job, 0.34
against 0.30 ms of the worker's (docs/scaling.md, "The work pool (session 8)").

The worker's side is blocking (:func:`serve`): a worker runs one job at a time.
"""

from __future__ import annotations

import asyncio
import os
import pickle
import socket
import struct
import traceback
from typing import Any

#: The length of a message's pickle [bytes], before it.
HEADER = struct.Struct("!Q")


class WorkerGone(ConnectionError):
    """The worker's end of the socket closed: the worker died (or was killed)."""


def frame(obj: Any) -> bytes:
    """``obj`` as one message: its length, then its pickle."""
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    return HEADER.pack(len(data)) + data


async def send(sock: socket.socket, obj: Any) -> None:
    """Send ``obj`` on the service's (non-blocking) end of a worker's socket."""
    await asyncio.get_running_loop().sock_sendall(sock, frame(obj))


async def receive(sock: socket.socket) -> Any:
    """The next message on the service's end of a worker's socket; :class:`WorkerGone` at
    its end."""
    loop = asyncio.get_running_loop()
    (n,) = HEADER.unpack(await _exactly(loop, sock, HEADER.size))
    return pickle.loads(await _exactly(loop, sock, n))


async def _exactly(loop: asyncio.AbstractEventLoop, sock: socket.socket, n: int) -> bytearray:
    buf = bytearray(n)
    view = memoryview(buf)
    got = 0
    while got < n:
        k = await loop.sock_recv_into(sock, view[got:])
        if k == 0:
            raise WorkerGone("the worker closed its end of the connection")
        got += k
    return buf


def _receive_blocking(sock: socket.socket) -> Any:
    header = _exactly_blocking(sock, HEADER.size)
    if header is None:
        raise EOFError
    (n,) = HEADER.unpack(header)
    data = _exactly_blocking(sock, n)
    if data is None:
        raise EOFError
    return pickle.loads(data)


def _exactly_blocking(sock: socket.socket, n: int) -> bytearray | None:
    buf = bytearray(n)
    view = memoryview(buf)
    got = 0
    while got < n:
        k = sock.recv_into(view[got:])
        if k == 0:
            return None
        got += k
    return buf


def _raised(exc: BaseException) -> tuple[str, Any, str]:
    """An exception as a message: itself when it pickles, else a ``RuntimeError`` naming it."""
    text = "".join(traceback.format_exception(exc))
    try:
        pickle.dumps(exc, protocol=pickle.HIGHEST_PROTOCOL)
        return "raised", exc, text
    except Exception:
        return "raised", RuntimeError(f"{type(exc).__name__}: {exc}"), text


def serve(sock: socket.socket, table: Any, settings: Any, service_pid: int | None) -> None:
    """A worker process's life: :func:`api.worker_process.init_worker`, its pid as the first
    message (it is ready), then one job after the other until the service closes the socket."""
    from api.worker_process import init_worker, run_job

    sock.setblocking(True)
    init_worker(table, settings, service_pid)
    sock.sendall(frame(os.getpid()))
    while True:
        try:
            job, payload = _receive_blocking(sock)
        except EOFError:
            return
        except Exception as exc:  # a payload that does not unpickle here
            sock.sendall(frame(_raised(exc)))
            continue
        try:
            outcome: Any = run_job(job, payload)
            message = frame(outcome)
        except Exception as exc:  # not a request error (run_job returns those): a 500
            message = frame(_raised(exc))
        sock.sendall(message)
