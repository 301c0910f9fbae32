"""The shipped SYNTHETIC benchmark routes (``planner/car/data/``).

Four routes with the seed paper's lengths (Table I: 204, 226 and 210 km Düsseldorf→Brussels,
615 km Munich→Düsseldorf) and, for #1–#3, the driving times of Table VII. They are made up by
``benchmarks/make_synthetic_routes.py`` from a fixed seed (the recipe is in that script's
docstring and in ``docs/car.md``); the paper's Google Maps routes are not available. Results on
them are comparable with the paper's only in kind (signs, trends, orders of magnitude), not
number for number.
"""

from __future__ import annotations

import json
from importlib import resources
from typing import Any

from planner.car.route import Route, parse_route_csv
from planner.errors import ParameterError

__all__ = ["BENCHMARK_ROUTES", "benchmark_metadata", "load_benchmark_route"]

#: Names of the shipped routes, by benchmark number.
BENCHMARK_ROUTES: dict[int, str] = {
    1: "benchmark_1",
    2: "benchmark_2",
    3: "benchmark_3",
    4: "benchmark_4",
}


def benchmark_metadata() -> dict[str, Any]:
    """The generator's record of the shipped routes (``data/benchmarks.json``)."""
    text = resources.files("planner.car").joinpath("data/benchmarks.json").read_text("utf-8")
    data: dict[str, Any] = json.loads(text)
    return data


def load_benchmark_route(which: int | str, **options: Any) -> Route:
    """Load a shipped synthetic benchmark route.

    Parameters
    ----------
    which : int or str
        Benchmark number 1–4, or its name (``"benchmark_1"`` …).
    **options
        Passed to :func:`planner.car.route.parse_route_csv` (e.g. ``accel_mps2``).

    Raises
    ------
    ParameterError
        If there is no such benchmark.

    Examples
    --------
    >>> r = load_benchmark_route(1)
    >>> round(r.distance_m / 1000), round(r.duration_s)
    (204, 9387)
    """
    if isinstance(which, str) and which in BENCHMARK_ROUTES.values():
        name = which
    elif isinstance(which, int) and not isinstance(which, bool) and which in BENCHMARK_ROUTES:
        name = BENCHMARK_ROUTES[which]
    else:
        raise ParameterError(
            f"benchmark route: unknown {which!r}; choose 1–4 or one of "
            f"{sorted(BENCHMARK_ROUTES.values())}"
        )
    text = resources.files("planner.car").joinpath(f"data/{name}.csv").read_text("utf-8")
    options.setdefault("name", name)
    options.setdefault("source", f"planner/car/data/{name}.csv (SYNTHETIC)")
    return parse_route_csv(text, **options)
