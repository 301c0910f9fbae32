"""The docstring examples of planner.battery run and give what they print."""

from __future__ import annotations

import doctest
import importlib

import pytest

MODULES = [
    "planner.battery.ecm",
    "planner.battery.classic",
    "planner.battery.frequency",
    "planner.battery.simulate.batch",
    "planner.battery.estimator.ekf",
]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name: str) -> None:
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0
