"""The FastAPI application: ``create_app(settings)`` and its lifespan.

The lifespan, in order: creates the data directory, opens the store, loads the ΔSOC table
(building and caching it with Algorithm 1 when the file is missing, progress in the log),
takes the leases of the registered vehicles that no live instance holds and re-opens their
links, closes out the executions a previous process left ``running`` on them (watching each
vehicle until it is disarmed, uploading nothing: :mod:`api.live.closeout`), and registers the
vehicles passed by the caller (``socplan serve --sim`` passes ``sim-1``). On shutdown it aborts
nothing in the air: it stops following executions, closes the links, gives up its leases and
closes the store. Interactive documentation is at ``/docs``, the schema at ``/openapi.json``.
"""

from __future__ import annotations

import importlib
import logging
import secrets
import time
from collections.abc import AsyncIterator, Callable, Mapping
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any

from fastapi import APIRouter, FastAPI

import planner
from api.errors import install_error_handlers
from api.settings import Settings, get_settings
from api.store import Store, StoreUnavailable, store_from_settings

logger = logging.getLogger("api.app")
logger.addHandler(logging.NullHandler())

API_PREFIX = "/v1"

#: FastAPI's native OpenTelemetry (traces, metrics, logs, operation spans) switched off.
TELEMETRY_OFF: dict[str, Any] = {
    "tracing": False,
    "metrics": False,
    "logs": False,
    "operation_spans": False,
}


def open_store(settings: Settings) -> Store:
    """Create the data directory and open the checked store; the embedded SQLite file is
    locked for this process (a second service on the same data directory is refused).

    Raises
    ------
    api.store.StoreLocked, api.store.StoreUnavailable
        Another service holds it; it is corrupt, unwritable or cannot be opened.
    """
    try:
        settings.data_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise StoreUnavailable(f"cannot create the data directory: {exc.strerror}") from None
    url = settings.resolved_database_url
    return store_from_settings(
        url,
        settings.sqlite_synchronous,
        lock=url.startswith("sqlite:"),
        check_interval_s=settings.store_check_interval_s,
    )


def install_middleware(app: FastAPI, settings: Settings) -> None:
    """The direct dispatch of ``POST /v1/plans`` (innermost, :mod:`api.direct_dispatch`),
    body limit, Host check, per-client rate limit (outermost)."""
    from api.middleware import BodyLimit, HostCheck, RateLimit

    hosts = list(settings.allowed_hosts)
    if settings.host not in ("0.0.0.0", "::", ""):
        hosts.append(settings.host)
    if settings.direct_dispatch:
        from api.direct_dispatch import DirectDispatch, plan_route
        from api.routes.plans import router as plans_router

        route = plan_route(plans_router)
        app.add_middleware(DirectDispatch, route=route, path=f"{API_PREFIX}{route.path}")
    app.add_middleware(BodyLimit, max_bytes=settings.max_body_bytes)
    app.add_middleware(HostCheck, allowed=hosts)
    app.add_middleware(
        RateLimit,
        per_s=settings.rate_limit_per_s,
        burst=settings.rate_limit_burst,
        loopback=settings.rate_limit_loopback,
    )


def preload_kernels() -> None:
    """Compile the planner's numba kernels, or load them from their disk cache, in this process
    (:mod:`planner.schedule.kernels_preload`; once per process, nothing without numba).

    Otherwise the first plan of a task never seen loads them on the event loop: measured at
    d805884 on the loaded 2-CPU machine, that first plan took 3.0 s of wall time from the
    cache and 75 s (39 s of CPU) in a fresh checkout, and every other request waited behind it.
    """
    t0 = time.perf_counter()
    importlib.import_module("planner.schedule.kernels_preload")
    logger.info("planner kernels ready in %.2f s", time.perf_counter() - t0)


def work_pool(app: FastAPI, settings: Settings) -> Any:
    """The app's :class:`api.workers.WorkPool` (None when ``work_pool_size`` is 0). Its workers
    start on first use and get the table the app holds then."""
    if settings.work_pool_size == 0:
        return None
    from api.workers import WorkPool

    return WorkPool(
        settings.work_pool_size,
        settings.work_queue_max,
        settings.work_deadline_s,
        lambda: (app.state.table, settings),
    )


def generate_token() -> str:
    """A fresh random bearer token (32 URL-safe characters)."""
    return secrets.token_urlsafe(24)


def _model_and_axes(settings: Settings) -> tuple[Any, Any]:
    from planner.battery import get_pack
    from planner.drone.airframe import get_airframe
    from planner.table import TableAxes
    from planner.table.envelope import default_model

    axes = None if settings.table_axes is None else TableAxes.from_dict(settings.table_axes)
    return default_model(get_airframe(settings.airframe), get_pack(settings.pack), axes)


def drone_model(settings: Settings) -> Any:
    """The ``planner.table.DroneModel`` the service plans with: the airframe (preset name or
    airframe file, ``SOCPLAN_AIRFRAME``) and pack; the seed's airframes fly the seed's mission,
    any other its own (:func:`planner.table.envelope.default_model`)."""
    return _model_and_axes(settings)[0]


def table_axes(settings: Settings) -> Any:
    """The table grid: ``settings.table_axes``, else Algorithm 1's for the seed's airframes and
    a grid from the airframe's envelope for any other."""
    return _model_and_axes(settings)[1]


def table_path_for(settings: Settings, model: Any, axes: Any) -> Path:
    """Where the table lives: ``settings.table_path`` or the planner's cache path in the data
    directory (the file name carries the configuration hash)."""
    from planner.table import default_table_path

    if settings.table_path is not None:
        return settings.table_path
    return Path(default_table_path(settings.data_dir, model, axes))


def load_table(settings: Settings) -> tuple[Any, Path]:
    """Load the ΔSOC table, or build it (Algorithm 1) and cache it when the file is missing.

    Build progress goes to the log, every 10 %.

    Raises
    ------
    planner.errors.ConfigMismatchError
        ``table_path`` was set explicitly and holds a table of another configuration.
    FileNotFoundError
        The file is missing and ``build_table_if_missing`` is off.
    """
    from planner.table import load_or_build
    from planner.table import load_table as _load

    model = drone_model(settings)
    axes = table_axes(settings)
    path = table_path_for(settings, model, axes)
    t0 = time.perf_counter()
    if path.is_file() and (settings.table_path is not None or not settings.build_table_if_missing):
        # An explicit file is the operator's: never overwrite it, say what does not match.
        table = _load(path, expect=model, expect_axes=axes)
        logger.info("table: loaded %s in %.2f s", path, time.perf_counter() - t0)
        return table, path
    if not path.is_file() and not settings.build_table_if_missing:
        raise FileNotFoundError(f"table file {path} is missing (build_table_if_missing is off)")
    if path.is_file():
        table = load_or_build(model, axes, path)
        logger.info("table: loaded %s in %.2f s", path, time.perf_counter() - t0)
        return table, path
    path.parent.mkdir(parents=True, exist_ok=True)
    logger.info("table: %s missing; building it (Algorithm 1, %d runs) ...", path, axes.size)
    last = [-10]

    def progress(done: int, total: int) -> None:
        pct = int(100 * done / max(total, 1))
        if pct >= last[0] + 10 or done == total:
            last[0] = pct
            logger.info("table: building %3d %% (%d/%d runs)", pct, done, total)

    table = load_or_build(model, axes, path, progress=progress)
    logger.info("table: built and cached at %s in %.1f s", path, time.perf_counter() - t0)
    return table, path


#: One router per resource, included under /v1 in this order. ``api.routes.range`` is written
#: by the range-estimation issue and included when present.
ROUTER_MODULES: tuple[str, ...] = (
    "api.routes.health",
    "api.routes.table",
    "api.routes.plans",
    "api.routes.fleet",
    "api.routes.go_no_go",
    "api.routes.vehicles",
    "api.routes.battery_safety",
    "api.routes.airframes",
    "api.routes.executions",
    "api.routes.missions",
    "api.routes.range",
    "api.routes.dashboard",
)
_OPTIONAL_ROUTERS = frozenset({"api.routes.range"})


def _routers() -> list[APIRouter]:
    routers = []
    for name in ROUTER_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name and name in _OPTIONAL_ROUTERS:
                continue
            raise
        routers.append(module.router)
    return routers


def _vehicle_specs(
    vehicles: Mapping[str, str | tuple[str, Mapping[str, Any]]] | None,
) -> dict[str, tuple[str, Mapping[str, Any]]]:
    out: dict[str, tuple[str, Mapping[str, Any]]] = {}
    for vehicle_id, spec in (vehicles or {}).items():
        out[vehicle_id] = (spec, {}) if isinstance(spec, str) else (spec[0], spec[1])
    return out


def create_app(
    settings: Settings | None = None,
    *,
    table: Any = None,
    table_path: Path | None = None,
    vehicles: Mapping[str, str | tuple[str, Mapping[str, Any]]] | None = None,
    ground_crews: Mapping[str, Callable[[float], None]] | None = None,
    on_shutdown: Callable[[], None] | None = None,
    on_ready: Callable[[], None] | None = None,
    extra_state: Mapping[str, Any] | None = None,
    store: Store | None = None,
) -> FastAPI:
    """Build the service.

    Parameters
    ----------
    settings
        Configuration; default :func:`api.settings.get_settings`.
    table, table_path
        A ``planner.table.SocTable`` (and the file it came from) to use instead of loading
        one in the lifespan (the CLI loads it first; tests and benchmarks pass their own).
    vehicles
        ``vehicle_id → connection`` or ``→ (connection, link options)`` to register at start
        (``socplan serve --sim`` passes ``{"sim-1": (url, {"clock_scale": speedup})}``).
    ground_crews
        ``vehicle_id → load(payload_kg)`` for simulated vehicles (see :class:`api.live.Fleet`).
    on_shutdown
        Called last when the app shuts down (the CLI stops its embedded simulator there).
    on_ready
        Called last in the start-up, before the first request (``socplan serve`` freezes the
        start-up heap out of the garbage collector there: :func:`api.server.freeze_heap`).
    extra_state
        Put on ``app.state`` as is (e.g. ``sims`` for the embedded simulators' ground truth).
    store
        An open store (the CLI opens and checks it before serving); default: opened by the
        lifespan with :func:`open_store`. Either way the app closes it on shutdown.
    """
    settings = settings if settings is not None else get_settings()
    store_given = store
    token = settings.token.get_secret_value() if settings.token else generate_token()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        from api.live import Fleet

        t0 = time.perf_counter()
        store: Store = store_given if store_given is not None else open_store(settings)
        app.state.store = store
        if table is not None:
            app.state.table, app.state.table_path = table, table_path
        else:
            app.state.table, app.state.table_path = load_table(settings)
        fleet = Fleet(
            store,
            app.state.table,
            connect_timeout_s=settings.vehicle_connect_timeout_s,
            ground_crews=ground_crews,
            settings=settings,
            instance_id=settings.instance_id,
            lease_ttl_s=settings.lease_ttl_s,
            lease_renew_s=settings.lease_renew_s,
            exclusive_store=store.exclusive,
            closeout_timeout_s=settings.closeout_timeout_s,
        )
        app.state.fleet = fleet
        fleet.recover(skip=set(vehicles or {}))
        for vehicle_id, (connection, options) in _vehicle_specs(vehicles).items():
            fleet.register(vehicle_id, connection, options)
        if settings.preload_kernels:
            preload_kernels()  # before the forkserver: it then finds them in the disk cache
        app.state.work_pool = work_pool(app, settings)
        if app.state.work_pool is not None and settings.work_pool_prestart:
            app.state.work_pool.prestart()
        app.state.started_s = time.perf_counter() - t0
        logger.info(
            "ready in %.2f s (table hash %s)",
            app.state.started_s,
            getattr(app.state.table, "content_hash", "?"),
        )
        if on_ready is not None:
            on_ready()
        try:
            yield
        finally:
            if app.state.work_pool is not None:
                app.state.work_pool.close()
                app.state.work_pool = None
            fleet.close()
            store.close()
            if on_shutdown is not None:
                on_shutdown()

    app = FastAPI(
        title="socplan",
        version=planner.__version__,
        description=(
            "Battery-aware delivery planning for electric drones: plans, go/no-go decisions, "
            "vehicles and executions. SI units in every field name; SOC is a fraction 0–1. "
            "Commanding endpoints need `Authorization: Bearer <token>`."
        ),
        lifespan=lifespan,
        docs_url=None,  # api.routes.dashboard serves /docs and /redoc from vendored assets
        redoc_url=None,
        # socplan configures no OpenTelemetry: FastAPI's native telemetry would only look for
        # global providers on every request (5 % of GET /v1/health's CPU)
        telemetry=TELEMETRY_OFF,
    )
    app.state.settings = settings
    app.state.token = token
    app.state.table = table
    for key, value in (extra_state or {}).items():
        setattr(app.state, key, value)
    install_error_handlers(app)
    install_middleware(app, settings)
    from api.schemas import COMMON_ERRORS

    # Each router straight under the app (not in one /v1 router included in turn): this
    # FastAPI resolves included routers per request, and every level of nesting is walked
    # again (a third of GET /v1/health's CPU with the extra level).
    for router in _routers():
        app.include_router(router, prefix=API_PREFIX, responses=COMMON_ERRORS)
    from api.routes.dashboard import install_ui

    install_ui(app)
    return app
