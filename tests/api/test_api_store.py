"""api.store: records survive closing the store and a SIGKILL of the writing process.

Every test that is not about SQLite itself runs twice: on the embedded SQLite file and on a real
PostgreSQL server started by the ``pg_server`` fixture (tests/pgserver.py), a fresh database
each; the schema comes from the Alembic revisions on both and must equal the store's tables.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from api.store import Store

ROOT = Path(__file__).resolve().parents[2]


def _url(tmp_path: Path) -> str:
    return f"sqlite:///{tmp_path / 'socplan.db'}"


@pytest.fixture(params=["sqlite", "postgresql"])
def url(request: pytest.FixtureRequest, tmp_path: Path) -> str:
    """A fresh database of each kind."""
    if request.param == "sqlite":
        return _url(tmp_path)
    server = request.getfixturevalue("pg_server")
    return str(server.new_database())


def test_migrations_make_the_stores_tables(url: str) -> None:
    from alembic.autogenerate import compare_metadata
    from alembic.migration import MigrationContext

    from api.migrations import current_revision, head_revision
    from api.store import metadata

    store = Store(url)
    with store.engine.connect() as conn:
        assert current_revision(conn) == head_revision()
        assert compare_metadata(MigrationContext.configure(conn), metadata) == []
    store.close()
    Store(url).close()  # opening an up-to-date database again changes nothing


def test_a_database_from_before_the_migrations_is_stamped(tmp_path: Path) -> None:
    from sqlalchemy import create_engine

    from api.migrations import BASELINE, current_revision
    from api.store import metadata

    engine = create_engine(_url(tmp_path))
    metadata.create_all(engine)  # what the store did before it had migrations
    engine.dispose()
    store = Store(_url(tmp_path))
    store.add_plan("p", {}, {})
    with store.engine.connect() as conn:
        assert current_revision(conn) is not None and BASELINE <= current_revision(conn)
    store.close()


def test_plan_vehicle_execution_and_events_survive_reopening(url: str) -> None:
    store = Store(url)
    store.add_plan("p1", {"tasks": [{"id": "t1"}]}, {"order": ["t1"], "final_soc": 0.5})
    store.upsert_vehicle("v1", "tcp:127.0.0.1:1")
    store.upsert_vehicle("v1", "tcp:127.0.0.1:2")  # update, not a second row
    store.add_execution("e1", "p1", "v1")
    for i in range(3):
        store.add_event("e1", {"kind": "task_start", "task_id": f"t{i}", "n": i})
    store.set_execution_state("e1", "done")
    store.close()

    again = Store(url)
    plan = again.get_plan("p1")
    assert plan is not None and plan.document == {"order": ["t1"], "final_soc": 0.5}
    assert plan.request == {"tasks": [{"id": "t1"}]}
    assert [v.connection for v in again.list_vehicles()] == ["tcp:127.0.0.1:2"]
    execution = again.get_execution("e1")
    assert execution is not None and execution.state == "done"
    events = again.events("e1")
    assert [e.seq for e in events] == [0, 1, 2]
    assert [e.data["n"] for e in events] == [0, 1, 2]
    assert [e.task_id for e in events] == ["t0", "t1", "t2"]
    assert again.events("e1", after_seq=1)[0].seq == 2
    assert again.get_plan("nope") is None and again.get_execution("nope") is None
    again.close()


def test_sqlite_runs_in_wal_mode(tmp_path: Path) -> None:
    store = Store(_url(tmp_path))
    with store.engine.connect() as conn:
        mode = conn.exec_driver_sql("PRAGMA journal_mode").scalar_one()
    store.close()
    assert mode == "wal"


def test_list_plans_newest_first_with_count(url: str) -> None:
    store = Store(url)
    for i in range(5):
        store.add_plan(f"p{i}", {}, {"i": i})
    plans, total = store.list_plans(limit=2)
    store.close()
    assert total == 5
    assert [p.plan_id for p in plans] == ["p4", "p3"]


def test_bad_state_is_refused(url: str) -> None:
    store = Store(url)
    store.add_plan("p", {}, {})
    with pytest.raises(ValueError, match="execution state"):
        store.add_execution("e", "p", "v", state="flying")
    store.close()


_WRITER = textwrap.dedent(
    """
    import sys
    from api.store import Store
    store = Store(sys.argv[1])
    store.add_plan("p", {}, {"order": []})
    store.add_execution("e", "p", "v")
    i = 0
    while True:
        store.add_event("e", {"kind": "tick", "i": i})
        print(i, flush=True)  # acknowledged only after the commit returned
        i += 1
    """
)


def test_every_acknowledged_event_survives_sigkill(url: str) -> None:
    # A child writes events as fast as it can and prints each one after its commit; we SIGKILL
    # it mid-stream. Every event it acknowledged must be in the database afterwards.
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(
        [sys.executable, "-c", _WRITER, url], stdout=subprocess.PIPE, text=True, env=env
    )
    assert proc.stdout is not None
    acknowledged = -1
    try:
        for line in proc.stdout:
            acknowledged = int(line)
            if acknowledged >= 200:
                break
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    assert proc.returncode == -signal.SIGKILL
    store = Store(url)
    seqs = [e.seq for e in store.events("e")]
    execution = store.get_execution("e")
    store.close()
    assert acknowledged >= 200
    assert execution is not None and execution.state == "running"
    assert len(seqs) >= acknowledged + 1
    assert seqs == list(range(len(seqs)))  # dense, nothing half-written


def test_an_execution_left_running_is_closed_out_at_the_next_start(
    tmp_path: Path, url: str, default_table: object
) -> None:
    from fastapi.testclient import TestClient

    from api.app import create_app
    from api.settings import Settings

    # A previous process died while executing: its rows say "running".
    store = Store(url)
    store.add_plan("p", {"tasks": []}, {"order": []})
    store.add_execution("e", "p", "v")
    store.add_event("e", {"kind": "takeoff", "task_id": "1", "time": "2026-01-01T00:00:00Z"})
    store.close()
    settings = Settings(data_dir=tmp_path, token="t-0123456789abcdef", database_url=url)
    with TestClient(create_app(settings, table=default_table)) as client:
        doc = client.get("/v1/executions/e").json()
    assert doc["state"] == "failed"
    assert [e["kind"] for e in doc["events"]] == ["takeoff", "interrupted"]
    assert "check the vehicle" in doc["events"][-1]["reason"]


def test_the_health_probe_counts_vehicles_leaves_no_transaction_and_reconnects(url: str) -> None:
    """``vehicle_count`` (GET /v1/health's probe) keeps one connection: it must count right,
    hold no transaction between calls (on PostgreSQL an idle transaction would block a schema
    change), and open a fresh connection after its own was lost."""
    store = Store(url)
    try:
        assert store.vehicle_count() == 0
        store.upsert_vehicle("a", "udp:127.0.0.1:14550")
        store.upsert_vehicle("b", "udp:127.0.0.1:14551")
        assert store.vehicle_count() == 2
        if not store.is_sqlite:
            with store.engine.begin() as conn:  # fails in 2 s if the probe held a lock
                conn.exec_driver_sql("SET LOCAL lock_timeout = '2s'")
                conn.exec_driver_sql("ALTER TABLE vehicles ADD COLUMN probe_check INTEGER")
                conn.exec_driver_sql("ALTER TABLE vehicles DROP COLUMN probe_check")
        import sqlite3

        import psycopg

        store._probe.dbapi_connection.close()  # the database connection is gone
        with pytest.raises((sqlite3.Error, psycopg.Error)):
            store.vehicle_count()
        assert store.vehicle_count() == 2
    finally:
        store.close()
