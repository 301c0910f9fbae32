"""``POST /v1/plans`` dispatched ahead of FastAPI's router: :class:`DirectDispatch`.

The hot route of the service (issue 17) passed through FastAPI's exception middleware, its
exit-stack middleware, the router (which resolves the included routers per request: every
router's candidates are matched in turn), the route's body-limit wrapper and its
``request_response`` (a second ``Request``, two exit stacks, a second exception wrapper) before
its own handler ran. :class:`DirectDispatch` is a pure ASGI layer, the innermost of the
service's middleware (so the rate limit, the Host check and the body limit have all run), that
takes a request the short way only when the route's own short way
(:class:`api.json_body_route.JsonBodyRoute`) would take it:

- ``POST`` to exactly ``/v1/plans`` (any query string; no ``root_path``);
- the route's token check passes (``plans_need_token``);
- the content type is ``application/json``;
- the body, read whole, validates (``PlanRequest.model_validate_json``).

Then it calls the route's endpoint with the model and a ``Request``, under the very exception
handlers FastAPI's exception middleware holds (``wrap_app_handling_exceptions``, as the route
does), and sends the endpoint's ``Response`` as the route would. An exception no handler takes
goes up to the server-error middleware, as from the route.

Any other request goes on to FastAPI unchanged, the messages already received replayed in order,
so every answer that is not the endpoint's own (401, 405, 307 for a trailing slash, every 422 of
the body's validation, a client that went away) is FastAPI's by construction.
``tests/api/test_api_direct_dispatch.py`` sends a corpus of valid and invalid requests through
both ways and compares status, headers and body byte for byte. ``direct_dispatch = false``
(``SOCPLAN_DIRECT_DISPATCH``) turns the layer off.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

from pydantic import ValidationError
from starlette.middleware.exceptions import ExceptionMiddleware
from starlette.requests import Request

from api.deps import token_check
from api.json_body_route import body_model, is_json_content_type
from api.middleware import ASGIApp, Message, Receive, Scope, Send

logger = logging.getLogger(__name__)
logger.addHandler(logging.NullHandler())

try:  # Starlette's own wrapper (a private module): without it the layer passes requests on
    from starlette._exception_handler import wrap_app_handling_exceptions
except ImportError:  # pragma: no cover - another Starlette than the one tested
    wrap_app_handling_exceptions = None


def _content_type(scope: Scope) -> str | None:
    """The first ``Content-Type`` header, as ``Request.headers.get`` reads it."""
    for key, value in scope["headers"]:
        if key == b"content-type":
            return bytes(value).decode("latin-1")
    return None


def replaying(messages: list[Message], receive: Receive) -> Receive:
    """A ``receive`` that returns ``messages`` in order, then what ``receive`` returns."""
    pending = list(messages)

    async def replay() -> Message:
        if pending:
            return pending.pop(0)
        return await receive()

    return replay


class DirectDispatch:
    """Answer ``method path`` with ``route``'s endpoint directly (see the module).

    Parameters
    ----------
    app
        The rest of the stack: FastAPI's :class:`~starlette.middleware.exceptions.
        ExceptionMiddleware` (the layer is added innermost); anything else and the layer
        only passes requests on (logged once).
    route
        The :class:`api.json_body_route.JsonBodyRoute` as declared on its router (its
        endpoint, body model and token dependencies are used).
    path
        The full path the route is served at (``/v1/plans``).
    """

    def __init__(self, app: ASGIApp, route: Any, path: str, method: str = "POST") -> None:
        self.app = app
        self.path = path
        self.method = method
        self.route = route
        self.endpoint: Callable[..., Any] = route.endpoint
        self.model = body_model(route.endpoint)
        self.check = token_check(route.dependencies)
        self.handlers: Any = None
        if wrap_app_handling_exceptions is None:
            logger.warning(
                "direct dispatch of %s off: this Starlette has no exception wrapper", path
            )
        elif isinstance(app, ExceptionMiddleware):
            # The very dicts the exception middleware puts in every request's scope.
            self.handlers = (app._exception_handlers, app._status_handlers)
        else:
            logger.warning("direct dispatch of %s off: %r is not FastAPI's stack", path, app)
        #: Requests answered the short way (tests check the layer is on).
        self.taken = 0

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if (
            scope["type"] != "http"
            or scope["path"] != self.path
            or scope["method"] != self.method
            or self.handlers is None
            or scope.get("root_path")
        ):
            return await self.app(scope, receive, send)
        request = Request(scope, receive, send)
        if self.check is not None:
            try:
                self.check(request)
            except Exception:
                return await self.app(scope, receive, send)  # FastAPI's 401
        if not is_json_content_type(_content_type(scope)):
            return await self.app(scope, receive, send)
        messages: list[Message] = []
        chunks: list[bytes] = []
        while True:
            message = await receive()
            messages.append(message)
            if message["type"] != "http.request":  # went away: as FastAPI sees it
                return await self.app(scope, replaying(messages, receive), send)
            chunks.append(message.get("body", b""))
            if not message.get("more_body", False):
                break
        try:
            body = self.model.model_validate_json(b"".join(chunks))
        except ValidationError:  # FastAPI's way names the field and the reason
            return await self.app(scope, replaying(messages, receive), send)
        self.taken += 1
        scope["starlette.exception_handlers"] = self.handlers
        scope["route"] = self.route
        endpoint = self.endpoint

        async def answer(scope: Scope, receive: Receive, send: Send) -> None:
            response = await endpoint(body, request)
            await response(scope, receive, send)

        assert wrap_app_handling_exceptions is not None  # else handlers is None
        await wrap_app_handling_exceptions(answer, request)(scope, receive, send)


def plan_route(router: Any, path: str = "/plans", method: str = "POST") -> Any:
    """The route declared for ``method path`` on ``router``."""
    for route in router.routes:
        if getattr(route, "path", None) == path and method in getattr(route, "methods", ()):
            return route
    raise LookupError(f"no {method} {path} on the router")
