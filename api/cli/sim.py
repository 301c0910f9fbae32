"""``socplan sim``: run the simulated vehicle of :mod:`sitl_mock` (like ``python -m sitl_mock``)."""

from __future__ import annotations

import argparse
from typing import Any


def register(subparsers: Any) -> None:
    from sitl_mock.cli import add_arguments

    parser = subparsers.add_parser(
        "sim",
        help="run a simulated MAVLink multicopter (ArduPilot or PX4) with a physics battery",
        description="Run a simulated MAVLink vehicle that real clients (pymavlink, MAVSDK, "
        "QGroundControl) can connect to. Ctrl-C stops it.",
    )
    add_arguments(parser)
    parser.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from sitl_mock.cli import run

    return run(args)
