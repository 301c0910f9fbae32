"""``python -m sitl_mock``: run one simulated vehicle (same options as ``socplan sim``)."""

from __future__ import annotations

import argparse
import sys

from sitl_mock.cli import add_arguments, run


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m sitl_mock",
        description="A simulated MAVLink multicopter (ArduPilot or PX4) with a physics battery.",
    )
    add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return run(args)
    except (ValueError, OSError) as exc:  # bad option or config: one line, exit 2
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        print(f"sitl_mock: error: {msg}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
