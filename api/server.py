"""The HTTP server's own bounds (uvicorn): a header-read timeout and the connection limits;
and the start-up heap frozen out of the garbage collector (:func:`freeze_heap`).

uvicorn closes idle keep-alive connections (``timeout_keep_alive``) but waits for ever for
the first request on a new connection: a thousand sockets that never finish their headers
hold a thousand slots. :class:`HeaderTimeoutProtocol` closes a connection that has not sent a
complete request head within ``header_timeout_s`` of connecting.
"""

from __future__ import annotations

import gc
import logging
import time
from typing import Any

logger = logging.getLogger(__name__)
logger.addHandler(logging.NullHandler())


def freeze_heap() -> None:
    """Collect once, then move every object alive after the start-up into the collector's
    permanent generation (``gc.freeze``), for the life of the process.

    A started service holds some 240 000 objects the collector tracks (FastAPI, pydantic,
    SQLAlchemy, numpy, numba, the table's query lists); none of them becomes garbage while it
    serves, yet every full (generation-2) collection walks them all: 190 ms of CPU measured
    (docs/scaling.md, "The request path (session 5)"), a stall of every request in flight.
    Frozen, a full collection walks only what was made since. Called by ``socplan serve``
    when the app is ready and by each work-pool process after its start; never in a process
    that makes apps again and again (the tests): a frozen object is never freed.
    """
    t0 = time.perf_counter()
    gc.collect()
    gc.freeze()
    logger.info(
        "gc: %d objects frozen in %.0f ms", gc.get_freeze_count(), (time.perf_counter() - t0) * 1e3
    )


def _base_protocol() -> type[Any]:
    try:  # uvicorn's "auto": httptools when installed (faster), else h11
        from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol

        return HttpToolsProtocol
    except ImportError:
        from uvicorn.protocols.http.h11_impl import H11Protocol

        return H11Protocol


def header_timeout_protocol(header_timeout_s: float) -> type[Any]:
    """uvicorn's HTTP protocol, closing connections silent for ``header_timeout_s``."""
    base = _base_protocol()

    class HeaderTimeoutProtocol(base):  # type: ignore[misc,valid-type]
        def connection_made(self, transport: Any) -> None:
            super().connection_made(transport)
            self._header_timer = self.loop.call_later(header_timeout_s, self._header_timeout)

        def _header_timeout(self) -> None:
            if self.cycle is None and not self.transport.is_closing():
                self.transport.close()  # no complete request head yet

        def connection_lost(self, exc: Exception | None) -> None:
            self._header_timer.cancel()
            super().connection_lost(exc)

    return HeaderTimeoutProtocol


def uvicorn_options(settings: Any) -> dict[str, Any]:
    """``uvicorn.Config`` keywords for the settings' timeouts and limits."""
    return {
        "http": header_timeout_protocol(settings.http_header_timeout_s),
        "timeout_keep_alive": settings.http_keep_alive_s,
        "limit_concurrency": settings.max_connections,
        "server_header": False,
        "date_header": True,
    }
