"""Fixtures of the service tests: an app on the default ΔSOC table with a fixed token."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from api.app import create_app
from api.settings import Settings

TOKEN = "test-token-not-secret"
AUTH = {"Authorization": f"Bearer {TOKEN}"}

#: The seed paper's Table IX task set (payload W in g → kg, distance D in m).
TABLE_IX_TASKS: list[dict[str, Any]] = [
    {"id": "1", "payload_kg": 0.3, "distance_m": 100},
    {"id": "2", "payload_kg": 0.1, "distance_m": 200},
    {"id": "3", "payload_kg": 0.4, "distance_m": 300},
    {"id": "4", "payload_kg": 0.3, "distance_m": 400},
    {"id": "5", "payload_kg": 0.4, "distance_m": 600},
    {"id": "6", "payload_kg": 0.2, "distance_m": 900},
]


@pytest.fixture(scope="session")
def api_table(default_table: Any) -> Any:
    """The project's default table (``default_table`` of tests/conftest.py)."""
    return default_table


@pytest.fixture
def api_settings(tmp_path: Path) -> Settings:
    return Settings(data_dir=tmp_path, token=TOKEN, database_url=None)


@pytest.fixture
def client(api_settings: Settings, api_table: Any) -> Iterator[TestClient]:
    app = create_app(api_settings, table=api_table)
    with TestClient(app) as c:
        yield c


@pytest.fixture
def auth() -> dict[str, str]:
    """The Authorization header carrying the test token."""
    return dict(AUTH)


@pytest.fixture
def table_ix() -> dict[str, Any]:
    """A plan request for the seed paper's Table IX tasks from a full battery."""
    return {
        "tasks": [dict(t) for t in TABLE_IX_TASKS],
        "initial_soc": 1.0,
        "policy": "hlf",
        "reserve_soc": 0.1,
    }
