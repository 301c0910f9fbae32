"""``socplan serve``: run the REST service, optionally with an embedded simulated drone.

::

    socplan serve [--host 127.0.0.1] [--port 8000] [--data-dir DIR]
                  [--sim] [--sim-speedup 50] [--sim-soc 0.45] [--sim-config FILE]

With ``--sim`` a :mod:`sitl_mock` vehicle runs in the same process (accelerated
``--sim-speedup`` times, its battery at ``--sim-soc``, or its whole truth configuration from
``--sim-config FILE``, a JSON file of :class:`sitl_mock.SimConfig` keys) and is registered as
``sim-1``. Without ``SOCPLAN_TOKEN`` a token is generated and printed once, here.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import socket
import sys
from pathlib import Path
from typing import Any

from api.cli import CliError

SIM_VEHICLE_ID = "sim-1"


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "serve",
        help="run the REST service (OpenAPI at /docs)",
        description=(
            "Run the socplan REST service. Settings come from SOCPLAN_* environment variables "
            "(SOCPLAN_DATA_DIR, SOCPLAN_TOKEN, SOCPLAN_DATABASE_URL, ...) and the file named by "
            "SOCPLAN_SETTINGS_FILE; the flags below override them."
        ),
    )
    p.add_argument("--host", default=None, help="address to bind (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=None, help="TCP port (default 8000; 0 = free)")
    p.add_argument("--data-dir", type=Path, default=None, help="database and table cache")
    p.add_argument("--log-level", default=None, help="debug, info, warning (default info)")
    p.add_argument("--sim", action="store_true", help="embed a simulated drone as sim-1")
    p.add_argument(
        "--sim-speedup",
        type=float,
        default=50.0,
        help="simulated seconds per wall second (default 50)",
    )
    p.add_argument(
        "--sim-soc", type=float, default=None, help="the simulated battery's start SOC (0-1)"
    )
    p.add_argument(
        "--sim-config", type=Path, default=None, help="JSON file of sitl_mock.SimConfig keys"
    )
    p.set_defaults(func=run)


def _settings(args: argparse.Namespace) -> Any:
    from pydantic import ValidationError

    from api.settings import Settings

    overrides: dict[str, Any] = {}
    for name in ("host", "port", "data_dir", "log_level"):
        value = getattr(args, name)
        if value is not None:
            overrides[name] = value
    try:
        return Settings(**overrides)
    except ValidationError as exc:
        err = exc.errors()[0]
        field = ".".join(str(p) for p in err.get("loc", ())) or "settings"
        raise CliError(f"setting {field}: {err.get('msg', 'invalid')}") from None


def _check_sim_args(args: argparse.Namespace) -> None:
    if args.sim_speedup <= 0:
        raise CliError(f"--sim-speedup must be > 0, got {args.sim_speedup}")
    if args.sim_soc is not None and not 0.0 < args.sim_soc <= 1.0:
        raise CliError(f"--sim-soc must be a fraction in (0, 1], got {args.sim_soc}")
    if args.sim_config is not None and not args.sim_config.is_file():
        raise CliError(f"--sim-config {args.sim_config}: no such file")


def _start_sim(args: argparse.Namespace) -> Any:
    from sitl_mock import SimConfig, SimVehicle

    if args.sim_config is not None:
        cfg = SimConfig.from_json_file(str(args.sim_config))
    else:
        cfg = SimConfig()
    changes: dict[str, Any] = {"connect": "tcpin:127.0.0.1:0", "speedup": args.sim_speedup}
    if args.sim_soc is not None:
        changes["start_soc"] = args.sim_soc
    cfg = dataclasses.replace(cfg, **changes)
    vehicle = SimVehicle(cfg)
    vehicle.start()
    return vehicle


def _bind(host: str, port: int) -> socket.socket:
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    # proto IPPROTO_TCP (not 0): asyncio sets TCP_NODELAY only on sockets that say they are
    # TCP; without it Nagle + delayed ACK add ~40 ms to every response.
    sock = socket.socket(family, socket.SOCK_STREAM, socket.IPPROTO_TCP)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, port))
    except OSError as exc:
        sock.close()
        raise CliError(f"cannot bind {host}:{port}: {exc.strerror or exc}") from exc
    sock.listen(2048)
    sock.set_inheritable(True)
    return sock


def _open_store(settings: Any) -> Any:
    """The checked store, before anything is served: another service on the same data
    directory, a corrupt or an unwritable store is one line and exit 2."""
    from api.app import open_store
    from api.store import StoreLocked, StoreUnavailable

    try:
        return open_store(settings)
    except (StoreLocked, StoreUnavailable) as exc:
        raise CliError(str(exc)) from None


def run(args: argparse.Namespace) -> int:
    import uvicorn

    from api.app import create_app, generate_token, load_table

    if args.sim:
        _check_sim_args(args)
    settings = _settings(args)
    logging.basicConfig(
        level=settings.log_level.upper(),
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    generated = settings.token is None
    token = generate_token() if generated else settings.token.get_secret_value()
    settings = settings.with_updates(token=token)
    store = _open_store(settings)
    try:
        sock = _bind(settings.host, settings.port)
    except BaseException:
        store.close()
        raise
    try:
        # Before serving, so that a bad or mismatched table file is one line and exit 2.
        table, table_path = load_table(settings)
    except BaseException:
        sock.close()
        store.close()
        raise
    vehicles: dict[str, Any] = {}
    sims: dict[str, Any] = {}
    vehicle = None
    try:
        if args.sim:
            vehicle = _start_sim(args)
            vehicles[SIM_VEHICLE_ID] = (vehicle.client_url, {"clock_scale": args.sim_speedup})
            sims[SIM_VEHICLE_ID] = vehicle
        from api.server import freeze_heap

        app = create_app(
            settings,
            table=table,
            table_path=table_path,
            vehicles=vehicles,
            ground_crews={k: v.set_payload for k, v in sims.items()},
            on_shutdown=None if vehicle is None else vehicle.stop,
            on_ready=freeze_heap,
            extra_state={"sims": sims},
            store=store,
        )
        host, port = sock.getsockname()[:2]
        url_host = f"[{host}]" if ":" in host else host
        print(f"socplan: serving on http://{url_host}:{port} (docs: /docs)", flush=True)
        if generated:
            print(f"socplan: token {token}", flush=True)
            print("socplan: (generated for this run; set SOCPLAN_TOKEN to choose one)", flush=True)
        else:
            print("socplan: token from SOCPLAN_TOKEN", flush=True)
        if vehicle is not None:
            print(
                f"socplan: simulated vehicle {SIM_VEHICLE_ID} at {vehicle.client_url} "
                f"(speedup {args.sim_speedup:g})",
                flush=True,
            )
        from api.server import uvicorn_options

        config = uvicorn.Config(
            app,
            log_config=None,
            log_level=settings.log_level.lower(),
            lifespan="on",
            **uvicorn_options(settings),
        )
        server = uvicorn.Server(config)
        server.run(sockets=[sock])
        if not server.started:
            print("socplan: error: the service did not start (see the log above)", file=sys.stderr)
            return 1
    finally:
        sock.close()
        if vehicle is not None:
            vehicle.stop()
    return 0
