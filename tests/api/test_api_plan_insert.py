"""The plan insert compiled once (:class:`api.store_plans.DriverInsert`) hands the driver what a
Core ``insert`` of the table does, on SQLite and PostgreSQL (the ``pg_server`` fixture,
tests/pgserver.py): the same statement text and the same parameters, so the rows read back
the same (the creation time to the microsecond, the JSON text byte for byte)."""

from __future__ import annotations

import random
from collections.abc import Iterator
from datetime import timedelta
from pathlib import Path
from typing import Any

import orjson
import pytest
from sqlalchemy import event, insert, select

from api.store import Store
from api.store_engine import EncodedJSON
from api.store_plans import _PLAN_TABLE, DriverInsert
from api.store_rows import utc_now


@pytest.fixture(params=["sqlite", "postgresql"])
def store(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[Store]:
    if request.param == "sqlite":
        url = f"sqlite:///{tmp_path / 'i.db'}"
    else:
        url = str(request.getfixturevalue("pg_server").new_database())
    s = Store(url)
    yield s
    s.close()


def _random_values(rng: random.Random, i: int) -> dict[str, Any]:
    doc = {"plan_id": f"p{i}", "x": [rng.uniform(-1e3, 1e3) for _ in range(rng.randint(0, 9))]}
    req = {"tasks": [{"id": "é" * rng.randint(0, 3), "payload_kg": rng.random()}]}
    return {
        "plan_id": f"p{i}",
        "created_at": utc_now() - timedelta(microseconds=rng.randint(0, 10**9)),
        "request": EncodedJSON(orjson.dumps(req).decode()),
        "document": EncodedJSON(orjson.dumps(doc).decode()),
        "client": rng.choice([None, "token", "127.0.0.1", "::1"]),
        "size_bytes": rng.choice([None, rng.randint(0, 10**6)]),
    }


def _driver_calls(store: Store) -> list[tuple[str, Any]]:
    calls: list[tuple[str, Any]] = []

    def seen(_c: Any, _cur: Any, sql: str, params: Any, _ctx: Any, _many: bool) -> None:
        calls.append((sql, params))

    event.listen(store.engine, "before_cursor_execute", seen)
    return calls


def _plain(params: dict[str, Any]) -> dict[str, Any]:
    """psycopg's ``Json`` wrappers (no equality of their own) as their type, what they wrap
    and their encoder (None: the one SQLAlchemy sets on the connection, the engine's)."""
    return {
        k: (type(v), v.obj, v.dumps) if hasattr(v, "dumps") and hasattr(v, "obj") else v
        for k, v in params.items()
    }


def test_driver_insert_hands_the_driver_what_core_does(store: Store) -> None:
    """20 random rows: the Core insert and the compiled one give the driver the same text and
    parameters; read back through SQLAlchemy, both rows are equal in every column."""
    rng = random.Random(6)
    calls = _driver_calls(store)
    compiled = DriverInsert(_PLAN_TABLE, store.engine.dialect)
    for i in range(20):
        core = _random_values(rng, i)
        mine = {**core, "plan_id": f"q{i}"}
        with store.engine.begin() as conn:
            calls.clear()
            conn.execute(insert(_PLAN_TABLE), core)
            conn.exec_driver_sql(compiled.sql, compiled.parameters(mine))
        (core_sql, core_params), (sql, params) = calls
        assert sql == core_sql
        if isinstance(params, dict):
            assert _plain({**params, "plan_id": "p"}) == _plain({**core_params, "plan_id": "p"})
        else:
            k = list(params).index(f"q{i}")
            assert params[:k] + params[k + 1 :] == core_params[:k] + core_params[k + 1 :]
        with store.engine.connect() as conn:
            rows = conn.execute(
                select(_PLAN_TABLE).where(_PLAN_TABLE.c.plan_id.in_([f"p{i}", f"q{i}"]))
            ).all()
        a, b = (dict(r._mapping) for r in sorted(rows, key=lambda r: r.plan_id))
        assert {**b, "plan_id": a["plan_id"]} == a
        assert b["created_at"] == mine["created_at"].replace(tzinfo=b["created_at"].tzinfo)


def test_add_plan_stores_the_answer_bytes_and_the_time(store: Store) -> None:
    """``add_plan`` (the route's path) stores the given JSON texts as they are and the creation
    time it returns, and the retention counts see the row."""
    doc = {"plan_id": "p1", "v": 0.1 + 0.2, "s": "naïve"}
    text = orjson.dumps(doc).decode()
    record = store.add_plan(
        "p1", {"tasks": []}, doc, client="c", size_bytes=len(text),
        request_json='{"tasks":[]}', document_json=text,
    )  # fmt: skip
    with store.engine.connect() as conn:
        raw = conn.exec_driver_sql("SELECT document, request FROM plans").one()
    assert (raw[0], raw[1]) == (text, '{"tasks":[]}') or (
        orjson.dumps(raw[0]).decode(),
        orjson.dumps(raw[1]).decode(),
    ) == (text, '{"tasks":[]}')
    got = store.get_plan("p1")
    assert got is not None and got.document == doc
    assert got.created_at == record.created_at.replace(tzinfo=got.created_at.tzinfo)
    assert store.list_plans()[1] == 1


def test_parameters_follow_the_dialects_placeholders() -> None:
    """Positional placeholders (SQLite's ``?``) take a tuple in the statement's column order;
    named ones (psycopg's ``%(name)s``, with its bind casts) a dict of every column."""
    from sqlalchemy import Column, Integer, MetaData, Table
    from sqlalchemy.dialects import sqlite
    from sqlalchemy.dialects.postgresql import psycopg

    t = Table("t", MetaData(), Column("b", Integer), Column("a", Integer, primary_key=True))
    lite = DriverInsert(t, sqlite.dialect())
    assert lite.sql == "INSERT INTO t (b, a) VALUES (?, ?)"
    assert lite.parameters({"a": 1, "b": 2}) == (2, 1)
    pg = DriverInsert(t, psycopg.dialect())
    assert pg.parameters({"a": 1, "b": 2}) == {"a": 1, "b": 2}
    assert "%(a)s" in pg.sql and "%(b)s" in pg.sql
