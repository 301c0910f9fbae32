"""The planner's compiled kernels are loaded at start-up (setting ``preload_kernels``), not by
the first plan of a new task on the event loop (api.app.preload_kernels).

Each case runs in a fresh interpreter: this test process has long loaded whatever kernels
earlier tests used. What is checked is the state after the app's start-up and before any
request: the preload module has run (and with numba installed, numba is imported), or, with the
setting off, neither.
"""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

SCRIPT = """
import json, sys
from pathlib import Path
from fastapi.testclient import TestClient
from api.app import create_app
from api.settings import Settings

settings = Settings(data_dir=Path(sys.argv[1]), table_path=Path(sys.argv[2]),
                    preload_kernels=sys.argv[3] == "1", work_pool_size=0)
with TestClient(create_app(settings)) as client:
    seen = [m for m in ("numba", "planner.schedule.kernels_preload") if m in sys.modules]
    task = {"id": "a", "payload_kg": 0.21, "distance_m": 433.0}
    status = client.post("/v1/plans", json={"tasks": [task], "initial_soc": 0.8}).status_code
print(json.dumps({"seen": seen, "status": status}))
"""


def _start_up(tmp_path: Path, table: Path, preload: bool) -> dict[str, object]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop("SOCPLAN_NO_NUMBA", None)
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT, str(tmp_path), str(table), "1" if preload else "0"],
        capture_output=True,
        text=True,
        env=env,
        cwd=ROOT,
        timeout=600,  # a first compile of the kernels in a fresh checkout: about 20 s of CPU
    )
    assert out.returncode == 0, out.stderr[-2000:]
    result: dict[str, object] = json.loads(out.stdout.strip().splitlines()[-1])
    return result


@pytest.mark.parametrize("preload", [True, False])
def test_kernels_are_loaded_at_start_up_when_asked(
    tmp_path: Path, default_table_file: Path, preload: bool
) -> None:
    got = _start_up(tmp_path, default_table_file, preload)
    assert got["status"] == 201  # and the service plans either way
    expected = []
    if preload:
        if importlib.util.find_spec("numba") is not None:
            expected.append("numba")
        expected.append("planner.schedule.kernels_preload")
    assert got["seen"] == expected
