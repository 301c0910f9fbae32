"""One task-file format for ``socplan plan`` and ``POST /v1/plans`` (issue 16, item 4).

The reference is the other interface: the same file must give the same decisions, speeds and
SOCs from the command line (which builds the default table itself) and from the service (on the
session's default table, built from the same preset), and both must refuse the same bad files.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "docs" / "examples"


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "api", *args],
        cwd=ROOT, env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip


def _decisions(doc: dict[str, Any]) -> list[tuple[Any, ...]]:
    return [
        (
            str(t["id"]),
            t["decision"],
            None if t["speed_mps"] is None else round(t["speed_mps"], 6),
            None if t["soc_end"] is None else round(t["soc_end"], 6),
            t["classic"]["decision"],
        )
        for t in doc["tasks"]
    ]


@pytest.mark.parametrize("name", ["table_ix.json", "set_a.json", "destinations.json"])
def test_example_gives_the_same_plan_from_cli_and_rest(client: TestClient, name: str) -> None:
    path = EXAMPLES / name
    proc = _cli("plan", str(path), "--json")
    assert proc.returncode == 0, proc.stderr
    cli_doc = json.loads(proc.stdout)
    r = client.post("/v1/plans", json=json.loads(path.read_text()))
    assert r.status_code == 201, r.text
    rest_doc = r.json()
    assert _decisions(cli_doc) == _decisions(rest_doc)
    assert cli_doc["initial_soc"] == rest_doc["initial_soc"]
    assert cli_doc["order"] == rest_doc["order"]


def test_table_ix_file_soc_is_honoured(client: TestClient) -> None:
    # The file says initial_soc 0.47: task 1 is NO-GO (README walkthrough), not GO from 1.0.
    proc = _cli("plan", str(EXAMPLES / "table_ix.json"), "--json")
    doc = json.loads(proc.stdout)
    assert doc["initial_soc"] == 0.47
    by_id = {str(t["id"]): t["decision"] for t in doc["tasks"]}
    assert by_id["1"] == "NO-GO" and by_id["5"] == "GO"
    # A flag overrides the file: from a full battery every task is GO.
    full = json.loads(_cli("plan", str(EXAMPLES / "table_ix.json"), "--soc", "1", "--json").stdout)
    assert full["initial_soc"] == 1.0 and {t["decision"] for t in full["tasks"]} == {"GO"}


@pytest.mark.parametrize(
    ("document", "field"),
    [
        ({"tasks": [{"id": "1", "payload_kg": 0.3, "distance_m": 100}], "intial_soc": 0.4},
         "intial_soc"),
        ([{"id": "1", "payload_kg": 0.3, "distance_m": 100, "weight": 1}], "tasks[0].weight"),
        ({"tasks": [{"id": "1", "payload_kg": 0.3, "destination": {"lat": 45, "lon": 7.6}}]},
         "base"),
        ([{"id": "1", "payload_kg": 0.3, "distance_m": 5000}], "tasks[0].distance_m"),
    ],
)  # fmt: skip
def test_bad_files_are_refused_by_both(
    client: TestClient, tmp_path: Path, document: Any, field: str
) -> None:
    path = tmp_path / "tasks.json"
    path.write_text(json.dumps(document))
    proc = _cli("plan", str(path))
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and field in lines[0], proc.stderr
    r = client.post("/v1/plans", json=document)
    assert r.status_code == 422, r.text
    assert r.json()["detail"][0]["field"] == field


def test_table_ranges_are_each_tables_own() -> None:
    """The ranges are remembered per table (api.taskfile._table_ranges): two tables of other
    grids, asked in turn, each keep their own."""
    from types import SimpleNamespace

    from api.errors import FieldError
    from api.taskfile import check_in_table

    small = SimpleNamespace(axes=SimpleNamespace(payload_kg=(0.0, 0.2), distance_m=(10.0, 100.0)))
    large = SimpleNamespace(axes=SimpleNamespace(payload_kg=(0.0, 1.0), distance_m=(10.0, 900.0)))
    for _ in range(2):
        check_in_table(large, ("body",), 0.5, 500.0)
        with pytest.raises(FieldError, match=r"outside the table \(0–0.2 kg\)"):
            check_in_table(small, ("body",), 0.5, 50.0)
        with pytest.raises(FieldError, match=r"outside the table \(10–100 m\)"):
            check_in_table(small, ("body",), 0.1, 500.0)
        check_in_table(small, ("body",), 0.1, 50.0)


def test_remembered_planner_tasks_are_the_tasks_and_each_tables_own() -> None:
    """The planner tasks remembered across requests (api.taskfile._KNOWN) are the tasks made
    anew, field for field and with the sign of zero; a task remembered for one table is still
    checked against another; an out-of-table task is refused at its own index every time."""
    from types import SimpleNamespace

    from api.errors import FieldError
    from api.schemas import PlanRequest
    from api.taskfile import _new_planner_task, planner_tasks
    from planner.schedule import Task

    small = SimpleNamespace(axes=SimpleNamespace(payload_kg=(0.0, 0.2), distance_m=(10.0, 100.0)))
    large = SimpleNamespace(axes=SimpleNamespace(payload_kg=(0.0, 1.0), distance_m=(10.0, 900.0)))
    tasks = [
        {"id": "a", "payload_kg": 0.1, "distance_m": 50.0},
        {"id": "b", "payload_kg": -0.0, "distance_m": 60.0, "bearing_deg": -0.0},
        {"id": "c", "payload_kg": 0.0, "distance_m": 60.0, "bearing_deg": 0.0, "dwell_s": 5},
        {"id": "d", "payload_kg": 0.2, "distance_m": 70.0, "cruise_alt_m": 40.0},
    ]
    body = PlanRequest.model_validate({"tasks": tasks})
    for _ in range(3):  # the first pass makes them, the next ones find them
        got = planner_tasks(body, small)
        fresh = [_new_planner_task(body, small, i, t, Task) for i, t in enumerate(body.tasks)]
        assert got == fresh
        assert [repr(t) for t in got] == [repr(t) for t in fresh]  # -0.0 stays -0.0
    zero = PlanRequest.model_validate({"tasks": [dict(tasks[2], id="b", dwell_s=0.0)]})
    (positive,) = planner_tasks(zero, small)
    assert repr(positive.payload_kg) == "0.0" and repr(got[1].payload_kg) == "-0.0"
    far = PlanRequest.model_validate(
        {"tasks": [tasks[0], {**tasks[0], "id": "x", "distance_m": 500}]}
    )
    planner_tasks(far, large)  # remembered for the large table
    for _ in range(2):
        with pytest.raises(FieldError) as info:
            planner_tasks(far, small)
        assert info.value.loc == ("body", "tasks", 1, "distance_m")
