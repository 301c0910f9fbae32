"""The store's engine set-up (:class:`api.store.Store`): its JSON encoder and SQLite's pragmas.

:class:`EncodedJSON` marks a JSON column value that the caller has encoded already; the
engine's serializer stores it as is.
"""

from __future__ import annotations

import json
from typing import Any


class EncodedJSON:
    """A JSON column value encoded already (``text``): stored as is, not encoded again.

    The plan's answer is encoded once by orjson for the client; storing those bytes keeps
    ``GET /v1/plans/{id}`` byte for byte the POST's answer and saves a second encoding with
    ``json.dumps`` (a 10 kB plan document: 0.4 ms)."""

    __slots__ = ("text",)

    def __init__(self, text: str) -> None:
        self.text = text


def _json_serializer(value: Any) -> str:
    """The engine's JSON encoder: :class:`EncodedJSON` as is, anything else by ``json``."""
    if type(value) is EncodedJSON:
        return value.text
    return json.dumps(value)


def _sqlite_pragmas(synchronous: str) -> Any:
    def on_connect(dbapi_connection: Any, _record: Any) -> None:
        cursor = dbapi_connection.cursor()
        cursor.execute("PRAGMA journal_mode=WAL")
        cursor.execute(f"PRAGMA synchronous={synchronous}")
        cursor.execute("PRAGMA foreign_keys=ON")
        cursor.execute("PRAGMA busy_timeout=30000")
        # Checkpoints (the only fsyncs in WAL + NORMAL) run in the store's background thread,
        # never inside a request's commit.
        cursor.execute("PRAGMA wal_autocheckpoint=0")
        cursor.close()

    return on_connect
