"""Render the CLI reference (``docs/cli.md``) from the argument parsers themselves.

``python -m api.cli.reference > docs/cli.md`` regenerates the page; ``tests/test_cli_reference.py``
fails when the page and the parsers drift apart, so the reference stays true.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Iterator

from api.cli import build_parser

WIDTH = 100

HEADER = """# CLI reference

Generated from the parsers by `python -m api.cli.reference > docs/cli.md` (a test checks that
this page matches them). Every command exits 0 on success and 2 with one line on stderr for bad
input (141, quietly, when the reader of its output closes the pipe, as `| head` does); JSON output
(`--json`) uses SI units with the unit in each key, and SOC as a fraction 0–1.
"""


def _subcommands(parser: argparse.ArgumentParser) -> Iterator[tuple[str, argparse.ArgumentParser]]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield name, sub
                for child, subsub in _subcommands(sub):
                    yield f"{name} {child}", subsub


def render() -> str:
    """The Markdown page: the top-level help, then each (sub-)command's help."""
    saved = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = str(WIDTH)  # argparse wraps to the terminal width
    try:
        parser = build_parser()
        parts = [HEADER, "## socplan\n", "```text", parser.format_help().rstrip(), "```\n"]
        for name, sub in _subcommands(parser):
            parts += [f"## socplan {name}\n", "```text", sub.format_help().rstrip(), "```\n"]
    finally:
        if saved is None:
            del os.environ["COLUMNS"]
        else:
            os.environ["COLUMNS"] = saved
    return "\n".join(parts)


if __name__ == "__main__":  # pragma: no cover
    print(render(), end="")
