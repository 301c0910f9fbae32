"""``GET /v1/executions/{id}/stream`` and the execution views from every instance (issue 17).

Two service instances on one store (SQLite in one process shares its data-directory lock; a
fresh database on a real PostgreSQL server): events written through one instance's store are
served, in order and with the same ``seq``, by the other instance's stream and execution view.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from support.app_pair import BACKENDS, app_pair, database_url

TOKEN = "stream-token-0123456789"


@pytest.fixture(params=BACKENDS)
def two_instances(
    request: pytest.FixtureRequest, tmp_path: Path, default_table: Any
) -> Iterator[tuple[TestClient, TestClient]]:
    url = database_url(request, request.param, tmp_path)
    with app_pair(url, tmp_path, default_table, TOKEN) as pair:
        yield pair


def _frames(text: str) -> list[tuple[str, str | None, dict[str, Any]]]:
    out = []
    for block in text.strip().split("\n\n"):
        fields = dict(line.split(": ", 1) for line in block.splitlines())
        out.append((fields["event"], fields.get("id"), json.loads(fields["data"])))
    return out


def test_events_written_by_one_instance_stream_from_the_other(
    two_instances: tuple[TestClient, TestClient],
) -> None:
    a, b = two_instances
    store_a = a.app.state.store  # type: ignore[attr-defined]
    store_a.add_plan("p", {"tasks": []}, {"order": []})
    store_a.add_execution("e", "p", "v")
    store_a.add_event("e", {"kind": "accepted", "reason": "first"})

    def later() -> None:  # instance A goes on recording while B streams
        for i in range(3):
            time.sleep(0.3)
            store_a.add_event("e", {"kind": "progress", "reason": f"step {i}"})
        store_a.set_execution_state("e", "done")

    writer = threading.Thread(target=later)
    writer.start()
    try:
        with b.stream("GET", "/v1/executions/e/stream?interval_s=0.1") as r:
            assert r.status_code == 200
            assert r.headers["content-type"].startswith("text/event-stream")
            text = "".join(r.iter_text())
    finally:
        writer.join(timeout=10)
    frames = _frames(text)
    assert [(f[0], f[1]) for f in frames[:-1]] == [("event", str(i)) for i in range(4)]
    assert [f[2]["reason"] for f in frames[:-1]] == ["first", "step 0", "step 1", "step 2"]
    assert frames[-1][0] == "end" and frames[-1][2] == {"state": "done", "last_seq": 3}
    # the execution view is the same from both instances
    assert a.get("/v1/executions/e").json() == b.get("/v1/executions/e").json()
    # resume after seq 1 (Last-Event-ID, as a reconnecting EventSource sends it)
    r = b.get("/v1/executions/e/stream", headers={"Last-Event-ID": "1"})
    assert [f[1] for f in _frames(r.text)] == ["2", "3", None]


def test_stream_of_an_unknown_execution_is_404_and_a_bad_last_event_id_422(
    two_instances: tuple[TestClient, TestClient],
) -> None:
    _a, b = two_instances
    r = b.get("/v1/executions/nope/stream")
    assert r.status_code == 404
    r = b.get("/v1/executions/nope/stream", headers={"Last-Event-ID": "x"})
    assert r.status_code == 422 and "last-event-id" in r.text
