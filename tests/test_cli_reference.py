"""docs/cli.md is the CLI's own help, regenerated (docs stay true)."""

from __future__ import annotations

from pathlib import Path

from api.cli.reference import render

DOC = Path(__file__).resolve().parents[1] / "docs" / "cli.md"


def test_cli_reference_matches_the_parsers() -> None:
    assert DOC.read_text(encoding="utf-8") == render(), (
        "docs/cli.md is out of date: run `python -m api.cli.reference > docs/cli.md`"
    )
