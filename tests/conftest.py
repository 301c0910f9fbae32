"""Shared fixtures for the whole test suite.

``default_table`` is the paper's Algorithm 1 table (4400 cells) for the default model
(``ardrone2`` airframe, ``ecker3s1p`` pack, seed mission, dt 1 s), built once per session
(≈ 0.2 s). It is immutable (its arrays are read-only), so every test may share it.
``default_table_file`` is the same table saved once to a session temporary directory.
``lipo_model`` / ``lipo_table`` are the same on the ``lipo3s5000`` pack (the scaled 850 mAh
Chen cell, the default before issue 9), for the claims of the seed paper that hold on that
pack but not on the fitted default (docs/battery.md, "Which pack is the default").
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pytest

# Real ArduCopter / PX4 SITL fixtures (issue 12): real_ardupilot, real_px4, their *_module
# variants and real_autopilot_factory; see tests/real_autopilot/fixtures.py.
from real_autopilot.fixtures import (  # noqa: F401 - pytest finds fixtures by name
    real_ardupilot,
    real_ardupilot_module,
    real_autopilot_factory,
    real_px4,
    real_px4_module,
)

# Starlette's TestClient sends "Host: testserver"; the service serves only loopback names
# and its allowed_hosts (the DNS-rebinding guard of docs/security.md).
os.environ.setdefault("SOCPLAN_ALLOWED_HOSTS", '["testserver"]')
# The work pool's forkserver starts on the first heavy request in tests, not with every app
# (it imports the planner: 1-3 s of CPU per service process; tests/api/test_api_workers.py
# covers the start-up path).
os.environ.setdefault("SOCPLAN_WORK_POOL_PRESTART", "false")

if TYPE_CHECKING:  # imported lazily so that collecting unrelated tests never needs them
    from pgserver import PgServer

    from planner.table import DeltaSocTable, DroneModel


@pytest.fixture(autouse=True)
def _pymavlink_dialect_unchanged() -> Iterator[None]:
    """Fail a test that leaves pymavlink's process-wide dialect changed.

    ``mavutil.mavlink_connection(..., dialect=X)`` calls ``set_dialect(X)`` for the whole
    process: every later connection then parses with X. A test client that asked for
    ``"common"`` once made the real-ArduCopter observer of a later test blind to
    EKF_STATUS_REPORT (an ardupilotmega message), and its "armable" wait timed out in CI.
    """
    from pymavlink import mavutil

    before = mavutil.current_dialect
    yield
    after = mavutil.current_dialect
    if after != before:
        mavutil.set_dialect(before)
        pytest.fail(f"the test switched pymavlink's global dialect from {before!r} to {after!r}")


@pytest.fixture(scope="session")
def default_model() -> DroneModel:
    """The default drone model (:meth:`planner.table.DroneModel.default`)."""
    from planner.table import DroneModel

    return DroneModel.default()


@pytest.fixture(scope="session")
def default_table(default_model: DroneModel) -> DeltaSocTable:
    """The default ΔSOC table over the paper's grid, built once per session."""
    from planner.table import TableAxes, build_table

    return build_table(default_model, TableAxes.paper())


@pytest.fixture(scope="session")
def lipo_model() -> DroneModel:
    """The default drone model on the ``lipo3s5000`` pack instead of the default pack."""
    from planner.battery import get_pack
    from planner.table import DroneModel

    return DroneModel(airframe=DroneModel.default().airframe, pack=get_pack("lipo3s5000"))


@pytest.fixture(scope="session")
def lipo_table(lipo_model: DroneModel) -> DeltaSocTable:
    """``lipo_model``'s ΔSOC table over the paper's grid, built once per session."""
    from planner.table import TableAxes, build_table

    return build_table(lipo_model, TableAxes.paper())


@pytest.fixture(scope="session")
def default_table_file(
    default_table: DeltaSocTable, tmp_path_factory: pytest.TempPathFactory
) -> Path:
    """``default_table`` saved with :func:`planner.table.save_table` (read-only use)."""
    from planner.table import save_table

    path = tmp_path_factory.mktemp("dsoc-table") / "default.npz"
    save_table(default_table, path)
    return path


@pytest.fixture(scope="session")
def paper_table() -> DeltaSocTable:
    """The ``paper`` preset's table (published constants, docs/reproduction.md), built once."""
    from planner.schedule.presets import get_model_preset
    from planner.table import build_table

    return build_table(*get_model_preset("paper"))


@pytest.fixture(scope="session")
def paper_hover_table() -> DeltaSocTable:
    """The ``paper-hover`` preset's table (docs/reproduction.md), built once."""
    from planner.schedule.presets import get_model_preset
    from planner.table import build_table

    return build_table(*get_model_preset("paper-hover"))


@pytest.fixture(scope="session")
def pg_server() -> Iterator[PgServer]:
    """A real PostgreSQL server for the session (tests/pgserver.py); skipped without the
    Debian ``postgresql`` package (``.ci/run`` installs it)."""
    from pgserver import PgServer, pg_bin_dir

    bin_dir = pg_bin_dir()
    if bin_dir is None:
        pytest.skip("PostgreSQL binaries not installed (apt-get install -y postgresql)")
    server = PgServer(bin_dir)
    try:
        yield server
    finally:
        server.stop()


#: Test files that drive a simulator at speed-up on a shared 2-core machine besides those
#: marked ``real_autopilot`` (sitl_mock's 0.1 s step is CPU-bound: ~60x idle, 7-12x loaded).
_RERUN_FILES = ("test_executor_sitl.py", "test_api_e2e.py", "test_api_instances.py")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """One rerun (pytest-rerunfailures) for the tests that fly a real ArduCopter/PX4 SITL or
    the simulator at speed-up: their timing depends on the machine's load, not on socplan.
    A failure that repeats still fails the run; a rerun is reported as such (``R``)."""
    for item in items:
        if item.get_closest_marker("flaky") is not None:
            continue
        if item.get_closest_marker("real_autopilot") is not None or item.path.name in _RERUN_FILES:
            item.add_marker(pytest.mark.flaky(reruns=1, reruns_delay=5))


#: The first failure of each test that was rerun: (node id, its report's text).
_RERUN_FAILURES: list[tuple[str, str]] = []


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    """Keep the failure that made a test rerun: pytest-rerunfailures reports only the last
    attempt's traceback, so a flaky test's first cause would be lost from the log."""
    if report.outcome == "rerun":
        _RERUN_FAILURES.append((report.nodeid, str(report.longrepr)))


def pytest_terminal_summary(terminalreporter: Any) -> None:
    """Print the last lines of each rerun test's first failure (CI keeps only the log)."""
    if not _RERUN_FAILURES:
        return
    terminalreporter.section("first failures of the tests that were rerun")
    for nodeid, text in _RERUN_FAILURES:
        terminalreporter.write_line(f"--- {nodeid}")
        for line in text.splitlines()[-25:]:
            terminalreporter.write_line(line)
