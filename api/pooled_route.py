"""Routes whose request body is parsed and validated in the work pool (:mod:`api.workers`),
not on the event loop: :class:`PooledBodyRoute`."""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable, Coroutine
from typing import Any, get_type_hints

from fastapi import Request, Response
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from fastapi.routing import APIRoute
from pydantic import BaseModel

from api.workers import compute


def validated_call(endpoint: Callable[[Any], Any], body: bytes) -> Any:
    """Parse and validate ``body`` as ``endpoint``'s one parameter (a pydantic model), call
    it, and return its answer as JSON-ready data. Runs in the worker."""
    hints = get_type_hints(endpoint)
    (param,) = inspect.signature(endpoint).parameters
    model = hints[param]
    if not body.strip():
        missing = {"type": "missing", "loc": ("body",), "msg": "Field required"}
        raise RequestValidationError([missing])
    answer = endpoint(model.model_validate_json(body))
    return answer.model_dump(mode="json") if isinstance(answer, BaseModel) else answer


class PooledBodyRoute(APIRoute):
    """A route whose raw body goes to the work pool: JSON parsing, validation and the
    computation all run in the worker (:func:`validated_call`), never on the event loop.

    The endpoint is declared as usual (one pydantic body parameter, a response model), so the
    OpenAPI document is FastAPI's; it must take no other parameter or dependency.
    """

    def __init__(self, path: str, endpoint: Callable[..., Any], **kwargs: Any) -> None:
        super().__init__(path, endpoint, **kwargs)
        if len(inspect.signature(endpoint).parameters) != 1 or self.dependencies:
            raise TypeError(f"{endpoint.__name__}: a pooled route takes one body parameter only")

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        job = functools.partial(validated_call, self.endpoint)
        status = self.status_code or 200

        async def handler(request: Request) -> Response:
            body = await request.body()
            return JSONResponse(await compute(request.app.state, job, body), status_code=status)

        return handler
