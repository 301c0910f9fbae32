"""Dependencies of the routes: settings, store, table, fleet, and the bearer-token guard.

Everything the lifespan puts on ``app.state`` is reached through an ``Annotated`` alias here
(``SettingsDep``, ``StoreDep``, ``TableDep``, ``FleetDep``), so tests can swap any of them with
``app.dependency_overrides``. They are ``async`` because they only read ``app.state``: a plain
``def`` dependency would cost a thread-pool round trip per request each. The two hot routes,
``GET /v1/health`` and ``POST /v1/plans``, read ``app.state`` themselves: FastAPI's dependency
solving costs more per request than the route's own work there (issue 17).

The token guard runs **before** the request body is read: a commanding request without the
right token is answered 401 whatever its body holds, and nothing else happens.
"""

from __future__ import annotations

import logging
import secrets
from collections.abc import Callable, Coroutine, Sequence
from typing import Annotated, Any

from fastapi import Depends, Request, Response
from fastapi.routing import APIRoute
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from api.errors import Unauthorized
from api.live import Fleet, now_iso, redact
from api.settings import Settings
from api.store import Store

logger = logging.getLogger(__name__)
logger.addHandler(logging.NullHandler())

_bearer = HTTPBearer(auto_error=False, description="The service token (SOCPLAN_TOKEN).")


async def get_settings_dep(request: Request) -> Settings:
    """The settings the app was created with."""
    settings: Settings = request.app.state.settings
    return settings


async def get_store(request: Request) -> Store:
    """The app's store."""
    store: Store = request.app.state.store
    return store


async def get_table(request: Request) -> Any:
    """The ΔSOC table (a ``planner.table.SocTable``) loaded by the lifespan."""
    return request.app.state.table


async def get_fleet(request: Request) -> Fleet:
    """The registry of vehicle links and running executions."""
    fleet: Fleet = request.app.state.fleet
    return fleet


def has_token(request: Request) -> bool:
    """True when the request carries the app's token (for answers that show more to it)."""
    return _token_problem(request) is None


def _token_problem(request: Request) -> str | None:
    """Why the request does not carry the app's token, or None when it does (no exception
    raised: :func:`has_token` asks this of every stored plan's request)."""
    expected: str = request.app.state.token
    header = request.headers.get("authorization", "")
    scheme, _, supplied = header.partition(" ")
    if scheme.lower() != "bearer" or not supplied:
        return "missing bearer token (Authorization: Bearer <token>)"
    if not secrets.compare_digest(supplied.strip().encode(), expected.encode()):
        return "wrong bearer token"
    return None


def check_token(request: Request) -> None:
    """Raise :class:`~api.errors.Unauthorized` unless the request carries the app's token."""
    problem = _token_problem(request)
    if problem is not None:
        raise Unauthorized(problem)


async def require_token(
    request: Request,
    _credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
) -> None:
    """Dependency for commanding routes; also declares the Bearer scheme in OpenAPI."""
    check_token(request)


async def require_token_if_set(request: Request) -> None:
    """Dependency for routes whose token is optional (``plans_need_token``)."""
    if request.app.state.settings.plans_need_token:
        check_token(request)


def _check_if_set(request: Request) -> None:
    if request.app.state.settings.plans_need_token:
        check_token(request)


def token_check(dependencies: Sequence[Any]) -> Callable[[Request], None] | None:
    """The token check a route's ``dependencies`` ask for (``TokenDep``: always,
    ``OptionalTokenDep``: when ``plans_need_token``), or None."""
    deps = [dep.dependency for dep in dependencies]
    if require_token in deps:
        return check_token
    if require_token_if_set in deps:
        return _check_if_set
    return None


class GuardedRoute(APIRoute):
    """An ``APIRoute`` that checks the token before FastAPI reads and validates the body.

    A route is guarded when ``require_token`` is among its ``dependencies``. Without this,
    FastAPI would parse the body first and answer a malformed one with 422 before the token
    was looked at.
    """

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        handler = super().get_route_handler()
        check = token_check(self.dependencies)
        if check is None:
            return handler

        async def guarded(request: Request) -> Response:
            check(request)
            return await handler(request)

        return guarded


SettingsDep = Annotated[Settings, Depends(get_settings_dep)]
StoreDep = Annotated[Store, Depends(get_store)]
TableDep = Annotated[Any, Depends(get_table)]
FleetDep = Annotated[Fleet, Depends(get_fleet)]
TokenDep = Depends(require_token)
OptionalTokenDep = Depends(require_token_if_set)


__all__ = ("Fleet", "now_iso", "redact")
