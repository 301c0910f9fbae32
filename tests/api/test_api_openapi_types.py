"""Typed answers (issue 16 item 2): ``/openapi.json`` describes every answer, and the models
describe what the service really sends (checked against real documents, so a field added to
the planner's plan document or to the telemetry snapshot without its model fails here)."""

from __future__ import annotations

import dataclasses
from typing import Any

from fastapi.testclient import TestClient
from pydantic import BaseModel

from api.link.telemetry import TelemetrySnapshot
from api.schemas import ClassicOut, PlannedTaskOut, PlanOut, SortieOut, TelemetryOut


def _undeclared(doc: dict[str, Any], model: type[BaseModel]) -> set[str]:
    """Keys the service sends that the response model does not declare (add them to
    api/schemas_plans.py or api/schemas_live.py with their unit and meaning, so /openapi.json
    describes them)."""
    return set(doc) - set(model.model_fields)


def test_every_answer_has_a_schema(client: TestClient) -> None:
    spec = client.get("/openapi.json").json()
    missing = []
    for path, ops in spec["paths"].items():
        for method, op in ops.items():
            codes = op["responses"]
            if path.startswith("/v1/"):
                for code in ("413", "422"):
                    if code not in codes:
                        missing.append(f"{method} {path}: no {code}")
            for code, answer in codes.items():
                content = answer.get("content", {})
                if code in ("204",) or "text/event-stream" in content:
                    continue
                schema = content.get("application/json", {}).get("schema")
                if not schema or schema == {}:
                    missing.append(f"{method} {path}: {code} has no schema")
    assert missing == []
    schemas = spec["components"]["schemas"]
    # the plan document, the decisions, the vehicle state and the events are described
    assert "decision" in schemas["PlannedTaskOut"]["properties"]
    assert "reason" in schemas["PlannedTaskOut"]["properties"]
    assert "battery_voltage_v" in schemas["TelemetryOut"]["properties"]
    assert "data" in schemas["EventOut"]["properties"]
    assert "field" in schemas["ValidationItem"]["properties"]
    token_routes = [
        (m, p)
        for p, ops in spec["paths"].items()
        for m, op in ops.items()
        if "401" in op["responses"]
    ]
    assert ("delete", "/v1/vehicles/{vehicle_id}") in token_routes
    assert ("post", "/v1/plans/{plan_id}/execute") in token_routes


def test_plan_document_is_fully_described(client: TestClient, table_ix: dict[str, Any]) -> None:
    table_ix["initial_soc"] = 0.47
    doc = client.post("/v1/plans", json=table_ix).json()
    assert _undeclared(doc, PlanOut) == set()
    for task in doc["tasks"]:
        assert _undeclared(task, PlannedTaskOut) == set()
        assert _undeclared(task["classic"], ClassicOut) == set()
    assert doc["sorties"], "Table IX from 0.47 needs a second battery"
    for sortie in doc["sorties"]:
        assert _undeclared(sortie, SortieOut) == set()
    PlanOut.model_validate(doc)
    assert client.get(f"/v1/plans/{doc['plan_id']}").json() == doc


def test_telemetry_model_matches_the_link_snapshot() -> None:
    fields = {f.name for f in dataclasses.fields(TelemetrySnapshot)}
    assert fields == set(TelemetryOut.model_fields)
