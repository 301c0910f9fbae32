"""The ``socplan`` command line.

Each topic lives in its own module under :mod:`api.cli` and exposes
``register(subparsers) -> None``, which adds its sub-commands with ``set_defaults(func=...)``.
A command function takes the parsed ``argparse.Namespace`` and returns an exit code.

Bad input never shows a traceback: :class:`CliError`, :class:`ValueError` (which every
:class:`planner.errors.PlannerError` caused by input is), ``FileNotFoundError`` and friends
become one line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import sys
from collections.abc import Sequence

#: Topic modules, in the order their commands appear in ``socplan --help``.
TOPICS: tuple[str, ...] = (
    "api.cli.table",
    "api.cli.calibrate",
    "api.cli.plan",
    "api.cli.battery",
    "api.cli.simulate",
    "api.cli.car",
    "api.cli.sim",
    "api.cli.serve",
    "api.cli.vehicles",
    "api.cli.execute",
)

EXIT_USAGE = 2
#: Exit code when stdout's reader closed the pipe (128 + SIGPIPE, as a shell reports it).
EXIT_BROKEN_PIPE = 141


class CliError(Exception):
    """A user error with a one-line explanation; exits with code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        # argparse already exits 2; keep its one-line message but not the long usage dump.
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="socplan",
        description="Battery-aware delivery planning for electric drones.",
    )
    from planner import __version__

    parser.add_argument("--version", action="version", version=f"socplan {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in TOPICS:
        importlib.import_module(name).register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    func = getattr(args, "func", None)
    if func is None:
        parser.print_help()
        return EXIT_USAGE
    try:
        return int(func(args) or 0)
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        # The reader went away (``socplan ... | head``): stop quietly, as other tools do, and
        # keep the interpreter's final flush of stdout from printing a traceback too.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_BROKEN_PIPE
    except (
        CliError,
        ValueError,
        FileNotFoundError,
        IsADirectoryError,
        PermissionError,
        json.JSONDecodeError,
        KeyError,
    ) as exc:
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        print(f"socplan: error: {msg}", file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
