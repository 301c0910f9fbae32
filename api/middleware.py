"""ASGI middleware that bounds what a client can make the service do before any route runs.

- :class:`HostCheck`: the ``Host`` header must name the service (loopback names by default,
  plus ``allowed_hosts``): a web page that rebinds its own DNS name to 127.0.0.1 cannot read
  the API from a browser (DNS rebinding).
- :class:`BodyLimit`: a body longer than ``max_body_bytes`` is answered 413 before it is read
  (``Content-Length``) or as soon as it grows past the limit (chunked); nothing is parsed.
- :class:`RateLimit`: a token bucket per client address (``rate_limit_per_s``, burst
  ``rate_limit_burst``); over it: 429 with ``Retry-After``. Loopback clients are exempt
  unless ``rate_limit_loopback``.

Each answers with the service's JSON error shape (``{"detail": ...}``).
"""

from __future__ import annotations

import ipaddress
import json
import math
import threading
import time
from collections.abc import Awaitable, Callable, Iterable, MutableMapping
from typing import Any

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]

#: Host names that always reach the service (it binds loopback by default).
LOOPBACK_HOSTS = frozenset({"127.0.0.1", "localhost", "::1"})


async def send_json(
    send: Send, status: int, detail: Any, headers: Iterable[tuple[str, str]] = ()
) -> None:
    body = json.dumps({"detail": detail}).encode()
    raw = [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]
    raw += [(k.encode(), v.encode()) for k, v in headers]
    raw.append((b"connection", b"close"))
    await send({"type": "http.response.start", "status": status, "headers": raw})
    await send({"type": "http.response.body", "body": body})


def _header(scope: Scope, name: bytes) -> str | None:
    for key, value in scope.get("headers") or ():
        if key == name:
            return bytes(value).decode("latin-1")
    return None


def host_name(value: str) -> str:
    """``Host`` header → host name without port (``[::1]:8000`` → ``::1``), lower case."""
    value = value.strip().lower()
    if value.startswith("["):
        return value[1 : value.find("]")] if "]" in value else value
    if value.count(":") == 1:
        value = value.split(":", 1)[0]
    return value.rstrip(".")


class HostCheck:
    """Refuse requests whose ``Host`` is not one of ``allowed`` (``"*"`` allows any)."""

    def __init__(self, app: ASGIApp, allowed: Iterable[str]) -> None:
        self.app = app
        names = {host_name(h) for h in allowed if h}
        self.any = "*" in names
        self.allowed = frozenset(names | LOOPBACK_HOSTS)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or self.any:
            return await self.app(scope, receive, send)
        host = host_name(_header(scope, b"host") or "")
        if host not in self.allowed:
            return await send_json(
                send,
                400,
                [
                    {
                        "loc": ["header", "host"],
                        "field": "host",
                        "type": "host_not_allowed",
                        "msg": f"Host {host!r} is not served here",
                        "reason": f"Host {host!r} is not served here (setting allowed_hosts)",
                    }
                ],
            )
        return await self.app(scope, receive, send)


class BodyLimit:
    """413 for a request body over ``max_bytes``, before the app reads any of it."""

    def __init__(self, app: ASGIApp, max_bytes: int) -> None:
        self.app = app
        self.max_bytes = max_bytes

    def _too_large(self, size: str) -> str:
        return f"request body is {size} bytes; the limit is {self.max_bytes} (max_body_bytes)"

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        length = _header(scope, b"content-length")
        if length is not None:
            if not length.strip().isdigit():
                return await send_json(send, 400, "Content-Length is not a number")
            if int(length) > self.max_bytes:
                return await send_json(send, 413, self._too_large(length))
            return await self.app(scope, receive, send)
        # No length (chunked, or no body): read up to the limit, then hand it over.
        chunks: list[bytes] = []
        size = 0
        while True:
            message = await receive()
            if message["type"] != "http.request":
                return  # the client went away
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > self.max_bytes:
                return await send_json(send, 413, self._too_large(f"more than {self.max_bytes}"))
            chunks.append(chunk)
            if not message.get("more_body", False):
                break
        body = b"".join(chunks)
        sent = False

        async def replay() -> Message:
            nonlocal sent
            if not sent:
                sent = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        return await self.app(scope, replay, send)


class RateLimit:
    """A token bucket per client address: ``per_s`` requests per second, ``burst`` at once."""

    def __init__(self, app: ASGIApp, per_s: float, burst: int, *, loopback: bool = False) -> None:
        self.app = app
        self.per_s = per_s
        self.burst = max(burst, 1)
        self.loopback = loopback
        self._buckets: dict[str, tuple[float, float]] = {}  # client -> (tokens, time)
        self._loopback: dict[str, bool] = {}  # client address -> is loopback (parsed once)
        self._lock = threading.Lock()

    def _exempt(self, client: str) -> bool:
        if self.loopback:
            return False
        exempt = self._loopback.get(client)
        if exempt is None:
            try:
                exempt = ipaddress.ip_address(client).is_loopback
            except ValueError:
                exempt = client in ("testclient", "")
            if len(self._loopback) >= 10_000:  # bounded memory: forget them all at once
                self._loopback.clear()
            self._loopback[client] = exempt
        return exempt

    def _take(self, client: str) -> float:
        """0 when the request may go, else the seconds until a token is back."""
        now = time.monotonic()
        with self._lock:
            tokens, last = self._buckets.get(client, (float(self.burst), now))
            tokens = min(float(self.burst), tokens + (now - last) * self.per_s)
            if tokens >= 1.0:
                self._buckets[client] = (tokens - 1.0, now)
                wait = 0.0
            else:
                self._buckets[client] = (tokens, now)
                wait = (1.0 - tokens) / self.per_s
            if len(self._buckets) > 10_000:  # forget the idle ones, bounded memory
                cutoff = now - self.burst / self.per_s
                self._buckets = {k: v for k, v in self._buckets.items() if v[1] >= cutoff}
        return wait

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or self.per_s <= 0:
            return await self.app(scope, receive, send)
        client = (scope.get("client") or ("", 0))[0] or ""
        if self._exempt(client):
            return await self.app(scope, receive, send)
        wait = self._take(client)
        if wait > 0:
            return await send_json(
                send,
                429,
                f"more than {self.per_s:g} requests per second from {client} (rate_limit_per_s)",
                [("retry-after", str(max(1, math.ceil(wait))))],
            )
        return await self.app(scope, receive, send)
