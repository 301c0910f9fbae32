"""Retention and quotas of stored plans (issue 14): oldest removed first, never a plan an
execution refers to, and a clear 507/429 naming the limit when there is no room.

The store tests run on the embedded SQLite file and on a real PostgreSQL server (the
``pg_server`` fixture, tests/pgserver.py). The count and the client bytes are kept in memory
(issue 17): the tests below check them against the database after every insert, and that a
store at its limit issues no ``COUNT``/``SUM`` per insert.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import orjson
import pytest
from fastapi.testclient import TestClient
from sqlalchemy import event

import api.store_retention as retention
from api.app import create_app
from api.store import Store
from api.store_retention import PlanLimits, PlanQuotaExceeded


@pytest.fixture(params=["sqlite", "postgresql"])
def url(request: pytest.FixtureRequest, tmp_path: Path) -> str:
    """A fresh database of each kind."""
    if request.param == "sqlite":
        return f"sqlite:///{tmp_path / 'r.db'}"
    return str(request.getfixturevalue("pg_server").new_database())


@pytest.fixture
def store(url: str) -> Any:
    s = Store(url)
    yield s
    s.close()


def _db_count(store: Store) -> int:
    return store.list_plans(limit=1)[1]


def _db_client_bytes(store: Store, client: str) -> int:
    with store.engine.connect() as conn:
        return int(
            conn.exec_driver_sql(
                "SELECT COALESCE(SUM(size_bytes), 0) FROM plans WHERE client = '" + client + "'"
            ).scalar_one()
        )


def _ids(store: Store) -> list[str]:
    records, _ = store.list_plans(limit=100)
    return sorted(r.plan_id for r in records)


def _add(store: Store, plan_id: str, limits: PlanLimits, client: str = "a", size: int = 10) -> None:
    store.add_plan(plan_id, {}, {"id": plan_id}, client=client, size_bytes=size, limits=limits)
    time.sleep(0.002)  # distinct creation times: "oldest" is well defined


def test_beyond_max_kept_the_oldest_unexecuted_plans_go_first(store: Store) -> None:
    limits = PlanLimits(max_kept=3)
    for i in range(3):
        _add(store, f"p{i}", limits)
    store.add_execution("e0", "p0", "uav")  # p0 is on record: it must stay
    _add(store, "p3", limits)
    assert _ids(store) == ["p0", "p2", "p3"]  # p1, the oldest free one, went
    _add(store, "p4", limits)
    assert _ids(store) == ["p0", "p3", "p4"]


def test_no_room_without_removing_executed_plans_is_507_and_changes_nothing(
    store: Store,
) -> None:
    limits = PlanLimits(max_kept=2)
    _add(store, "p0", limits)
    _add(store, "p1", limits)
    store.add_execution("e0", "p0", "uav")
    store.add_execution("e1", "p1", "uav")
    with pytest.raises(PlanQuotaExceeded) as info:
        _add(store, "p2", limits)
    assert info.value.status == 507 and info.value.setting == "plans_max_kept"
    assert "plans_max_kept" in str(info.value)
    assert _ids(store) == ["p0", "p1"]


def test_plans_older_than_max_age_go_but_executed_ones_stay(store: Store) -> None:
    none = PlanLimits()
    for i in range(3):
        _add(store, f"old{i}", none)
    store.add_execution("e", "old1", "uav")
    time.sleep(0.05)
    _add(store, "new", PlanLimits(max_age_s=0.04))
    assert _ids(store) == ["new", "old1"]


def test_a_client_over_its_bytes_loses_its_own_oldest_plans_only(store: Store) -> None:
    limits = PlanLimits(client_max_bytes=250)
    _add(store, "a0", limits, client="a", size=100)
    _add(store, "b0", limits, client="b", size=100)
    _add(store, "a1", limits, client="a", size=100)
    _add(store, "a2", limits, client="a", size=100)  # a would hold 300 > 250: a0 goes
    assert _ids(store) == ["a1", "a2", "b0"]
    store.add_execution("e", "a1", "uav")
    _add(store, "a3", limits, client="a", size=100)  # a1 is executed: a2 goes instead
    assert _ids(store) == ["a1", "a3", "b0"]
    with pytest.raises(PlanQuotaExceeded) as info:  # a1 + this one cannot fit in 250
        _add(store, "big", limits, client="a", size=200)
    assert info.value.status == 429 and "plans_max_bytes_per_client" in str(info.value)
    assert _ids(store) == ["a1", "a3", "b0"]


def test_the_service_keeps_the_newest_plans_and_names_the_quota(
    api_settings: Any, api_table: Any, table_ix: dict[str, Any]
) -> None:
    settings = api_settings.with_updates(plans_max_kept=2)
    with TestClient(create_app(settings, table=api_table)) as client:
        ids = [client.post("/v1/plans", json=table_ix).json()["plan_id"] for _ in range(3)]
        assert client.get(f"/v1/plans/{ids[0]}").status_code == 404
        assert client.get(f"/v1/plans/{ids[2]}").status_code == 200
        assert client.get("/v1/plans").json()["count"] == 2
    # the same data directory, a quota smaller than one Table IX plan (about 7 kB)
    small = api_settings.with_updates(plans_max_bytes_per_client=1024)
    with TestClient(create_app(small, table=api_table)) as client:
        r = client.post("/v1/plans", json=table_ix)
        assert r.status_code == 429, r.text
        assert "plans_max_bytes_per_client" in r.json()["detail"]
        # nothing half-written: the client's two older plans were not removed for it either
        assert client.get("/v1/plans").json()["count"] == 2
        assert client.get(f"/v1/plans/{ids[2]}").status_code == 200


def test_at_max_kept_every_insert_removes_the_oldest_free_plan_and_the_count_stays_right(
    store: Store, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(retention, "OLDEST_BATCH", 3)  # refill the oldest-plans queue often
    limits = PlanLimits(max_kept=5)
    kept: list[str] = []
    executed: set[str] = set()
    for i in range(20):
        if i == 7:
            executed.add(kept[0])  # queued for removal already: must stay now
            store.add_execution("e", kept[0], "uav")
        if i == 11:
            assert store.delete_plan(kept.pop()) == 0  # one fewer: the next insert removes none
        _add(store, f"p{i:02d}", limits)
        kept.append(f"p{i:02d}")
        while len(kept) > 5:
            kept.remove(next(p for p in kept if p not in executed))
        assert _ids(store) == sorted(kept), i
        assert _db_count(store) == len(kept), i
    assert executed <= set(_ids(store))
    assert _db_count(store) == 5


def test_a_client_s_bytes_are_counted_in_memory_and_freed_by_a_delete(store: Store) -> None:
    limits = PlanLimits(client_max_bytes=300)
    for name in ("a0", "a1", "a2"):
        _add(store, name, limits, client="a", size=100)
    assert store.delete_plan("a1") == 0
    _add(store, "a3", limits, client="a", size=100)  # fits in the freed 100 bytes
    assert _ids(store) == ["a0", "a2", "a3"]
    _add(store, "a4", limits, client="a", size=100)  # 400 > 300: the oldest, a0, goes
    assert _ids(store) == ["a2", "a3", "a4"]
    assert _db_client_bytes(store, "a") == 300


def test_a_store_at_its_limits_counts_nothing_per_insert(url: str) -> None:
    store = Store(url)
    statements: list[str] = []
    event.listen(store.engine, "before_cursor_execute", lambda *a: statements.append(a[2]))
    limits = PlanLimits(max_kept=50, max_age_s=86400.0, client_max_bytes=10**9)
    try:
        for i in range(60):  # full after 50
            _add(store, f"w{i}", limits, client="c", size=100)
        statements.clear()
        for i in range(100):
            store.add_plan(f"s{i}", {}, {}, client="c", size_bytes=100, limits=limits)
        lowered = [s.lower() for s in statements]
        assert _db_count(store) == 50
    finally:
        store.close()
    assert not [s for s in lowered if "count(" in s or "sum(" in s]
    # per insert: the insert and one removal by id; the oldest plans are read per batch
    assert sum(s.startswith("insert") for s in lowered) == 100
    assert sum(s.startswith("delete") for s in lowered) == 100
    assert sum(s.startswith("select") for s in lowered) <= 2


def test_another_instance_s_inserts_are_counted_again_after_reload_every(
    url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(retention, "RELOAD_EVERY", 5)
    a, b = Store(url), Store(url)
    limits = PlanLimits(max_kept=10)
    try:
        for i in range(10):
            _add(a, f"a{i}", limits)
        for i in range(4):
            _add(b, f"b{i}", limits)  # b counts 10 + its own, removes the oldest of a's
        assert _db_count(a) == 10
        for i in range(6):  # a re-reads the count after 5 inserts: the store is 10 again
            _add(a, f"c{i}", limits)
        assert _db_count(a) == 10
    finally:
        a.close()
        b.close()


def test_the_stored_json_is_the_answer_s_text(store: Store) -> None:
    document = {"plan_id": "p", "soc": [0.5, 0.25], "decision": "GO", "note": "é"}
    text = orjson.dumps(document).decode()
    store.add_plan("p", {"x": 1}, document, request_json='{"x":1}', document_json=text)
    with store.engine.connect() as conn:
        raw = conn.exec_driver_sql("SELECT document FROM plans").scalar_one()
    assert (raw if isinstance(raw, dict) else orjson.loads(raw)) == document
    record = store.get_plan("p")
    assert record is not None and record.document == document and record.request == {"x": 1}
    if store.is_sqlite:
        assert raw == text  # stored as given, not encoded again
