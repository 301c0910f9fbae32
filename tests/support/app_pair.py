"""Two service apps in one process on one database, for the several-instances tests that need
no server process (``TestClient``; fast). ``database_url`` picks SQLite or a fresh database on
the session's real PostgreSQL server (``pg_server``, skipped without PostgreSQL)."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from api.app import create_app
from api.settings import Settings
from api.store import Store

BACKENDS = ("sqlite", "postgresql")


def database_url(request: pytest.FixtureRequest, backend: str, tmp_path: Path) -> str:
    """A SQLite file under ``tmp_path``, or a new database on ``pg_server``."""
    if backend == "sqlite":
        return f"sqlite:///{tmp_path / 'socplan.db'}"
    return str(request.getfixturevalue("pg_server").new_database())


@contextmanager
def app_pair(
    url: str,
    data_root: Path,
    table: Any,
    token: str,
    *,
    sqlite_without_lock: bool = False,
    **settings: Any,
) -> Iterator[tuple[TestClient, TestClient]]:
    """Instances ``A`` and ``B`` (their ``instance_id``; data directories ``data_root/A`` and
    ``data_root/B``) on ``url`` with ``settings`` added. ``sqlite_without_lock``: SQLite stores
    opened without the data-directory lock, as two processes would need (the service itself
    refuses that; the lease protocol is what is tested)."""
    unlocked = sqlite_without_lock and url.startswith("sqlite")
    with ExitStack() as stack:
        a, b = (
            stack.enter_context(
                TestClient(
                    create_app(
                        Settings(data_dir=data_root / name, token=token, database_url=url,
                                 instance_id=name, **settings),
                        table=table,
                        store=Store(url) if unlocked else None,
                    )
                )
            )
            for name in ("A", "B")
        )  # fmt: skip
        yield a, b
