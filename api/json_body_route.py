"""A route that validates its JSON body straight from the request bytes: :class:`JsonBodyRoute`.

FastAPI reads a JSON body with ``json.loads``, validates the Python objects with pydantic and
solves the route's dependencies one by one on every request. For ``POST /v1/plans`` (the hot
route, issue 17) that machinery cost more than the body's validation itself. This route takes
a shorter way when it can: the token check of :class:`api.deps.GuardedRoute` first, then
``Model.model_validate_json(body)`` (pydantic's own JSON parser, no intermediate objects) and
the endpoint called with the model and the request.

Only a body that validates takes the short way. Anything else — a body pydantic refuses, a
content type other than ``application/json``, no body — goes through FastAPI's own handler
unchanged (the body already read is kept by the request), so every 4xx answer, its status,
fields and reasons, is exactly FastAPI's. The body is never validated more leniently than
FastAPI would: :func:`tests.api.test_api_json_body` checks both parsers give the same model on
the bodies they both accept, and the same refusals.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Coroutine
from typing import Any, get_type_hints

from fastapi import Request, Response
from pydantic import BaseModel, ValidationError

from api.deps import GuardedRoute, token_check

#: The request scope's key for the bytes the endpoint's model was validated from (set on the
#: short way only): ``Model.model_validate_json`` of them gives the same model again, so a
#: worker process can be handed the bytes instead of a pickle of the model (api.routes.plans).
BODY_JSON_KEY = "socplan.body_json"


def is_json_content_type(value: str | None) -> bool:
    """True for ``application/json`` (any parameters, any case): the one content type taken
    the short way. FastAPI also reads ``application/*+json`` and, for a route that is not
    strict, no content type at all; those take FastAPI's way."""
    if not value:
        return False
    return value.partition(";")[0].strip().lower() == "application/json"


def body_model(endpoint: Callable[..., Any]) -> type[BaseModel]:
    """The pydantic model of ``endpoint``'s first parameter (its JSON body)."""
    hints = get_type_hints(endpoint)
    first = next(iter(inspect.signature(endpoint).parameters))
    model = hints[first]
    if not (isinstance(model, type) and issubclass(model, BaseModel)):
        raise TypeError(f"{endpoint.__name__}: the first parameter must be a pydantic model")
    return model


class JsonBodyRoute(GuardedRoute):
    """An :class:`~api.deps.GuardedRoute` whose endpoint is ``async def f(body: Model,
    request: Request) -> Response``: a valid ``application/json`` body is validated from its
    bytes and the endpoint called directly; everything else is FastAPI's (see the module).

    The endpoint must return a :class:`~fastapi.Response` (FastAPI would pass one through
    as it is), and may declare no other parameter or dependency than the token guards.
    """

    def __init__(self, path: str, endpoint: Callable[..., Any], **kwargs: Any) -> None:
        super().__init__(path, endpoint, **kwargs)
        params = list(inspect.signature(endpoint).parameters)
        if len(params) != 2 or get_type_hints(endpoint).get(params[1]) is not Request:
            raise TypeError(f"{endpoint.__name__}: takes (body: Model, request: Request) only")
        if not inspect.iscoroutinefunction(endpoint):
            raise TypeError(f"{endpoint.__name__}: must be async def")

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        fastapi_way = super().get_route_handler()  # the token check, then FastAPI's handler
        check = token_check(self.dependencies)
        model = body_model(self.endpoint)
        endpoint = self.endpoint

        async def handler(request: Request) -> Response:
            if check is not None:
                check(request)  # before the body is read, as GuardedRoute does
            if is_json_content_type(request.headers.get("content-type")):
                raw = await request.body()  # kept by the request for FastAPI's way
                try:
                    body = model.model_validate_json(raw)
                except ValidationError:
                    pass  # FastAPI's way names the field and the reason, as always
                else:
                    request.scope[BODY_JSON_KEY] = raw  # the bytes ``body`` is exactly of
                    response: Response = await endpoint(body, request)
                    return response
            return await fastapi_way(request)

        return handler
