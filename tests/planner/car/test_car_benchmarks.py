"""The shipped SYNTHETIC benchmark routes: lengths of Table I, labels, and reproducibility."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import pytest

from planner.car import load_benchmark_route
from planner.car.benchmarks import benchmark_metadata
from planner.errors import ParameterError

ROOT = Path(__file__).resolve().parents[3]
DATA = ROOT / "planner" / "car" / "data"


def _generator() -> ModuleType:
    spec = importlib.util.spec_from_file_location(
        "make_synthetic_routes", ROOT / "benchmarks" / "make_synthetic_routes.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault(spec.name, module)  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize(("number", "km"), [(1, 204), (2, 226), (3, 210), (4, 615)])
def test_lengths_are_those_of_table_i(number: int, km: int) -> None:
    route = load_benchmark_route(number)
    assert route.distance_m == pytest.approx(km * 1000.0, rel=1e-9)
    assert "SYNTHETIC" in route.source
    assert len(route.segments) > 10


def test_files_and_metadata_are_labelled_synthetic() -> None:
    meta = benchmark_metadata()
    assert meta["synthetic"] is True and "SYNTHETIC" in meta["note"]
    for row in meta["routes"]:
        assert row["synthetic"] is True
        first = (DATA / row["file"]).read_text(encoding="utf-8").splitlines()[0]
        assert first.startswith("# SYNTHETIC")


def test_shipped_files_equal_a_fresh_generation() -> None:
    gen = _generator()
    for spec in gen.SPECS:
        text, meta = gen.generate(spec)
        assert text == (DATA / str(meta["file"])).read_text(encoding="utf-8"), spec


def test_unknown_benchmark_raises() -> None:
    with pytest.raises(ParameterError, match="choose 1–4"):
        load_benchmark_route(5)
