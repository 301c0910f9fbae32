"""``socplan serve``: bad flags and settings are one line and exit code 2, before anything runs."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _serve(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    full_env = {k: v for k, v in os.environ.items() if not k.startswith("SOCPLAN_")}
    full_env |= {"PYTHONPATH": str(ROOT), **(env or {})}
    return subprocess.run(
        [sys.executable, "-m", "api", "serve", *args],
        cwd=ROOT, env=full_env, capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--sim", "--sim-soc", "1.5"], "--sim-soc must be a fraction in (0, 1], got 1.5"),
        (["--sim", "--sim-speedup", "0"], "--sim-speedup must be > 0"),
        (["--sim", "--sim-config", "/nonexistent.json"], "no such file"),
        (["--port", "70000"], "setting port: Input should be less than or equal to 65535"),
    ],
)
def test_bad_flags_exit_2_with_one_line(tmp_path: Path, args: list[str], message: str) -> None:
    proc = _serve("--data-dir", str(tmp_path), *args)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], proc.stderr
    assert not (tmp_path / "socplan.db").exists()  # nothing started


def test_port_in_use_is_one_line(tmp_path: Path) -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen(1)
        port = s.getsockname()[1]
        proc = _serve("--data-dir", str(tmp_path), "--port", str(port))
    assert proc.returncode == 2
    assert (
        proc.stderr.strip()
        .splitlines()[-1]
        .startswith(f"socplan: error: cannot bind 127.0.0.1:{port}")
    )


def test_mismatched_table_file_is_refused_with_the_field(
    tmp_path: Path, default_table_file: Path
) -> None:
    # The default table was built for airframe "ardrone2"; ask for another airframe with the
    # same file named explicitly: the service must not start, and must say which field differs.
    proc = _serve(
        "--data-dir", str(tmp_path),
        env={"SOCPLAN_TABLE_PATH": str(default_table_file), "SOCPLAN_AIRFRAME": "paper"},
    )  # fmt: skip
    assert proc.returncode == 2
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("socplan: error:") and "model.airframe" in last, proc.stderr


@pytest.mark.sitl
def test_sim_config_file_sets_the_simulated_vehicle(
    tmp_path: Path, default_table_file: Path
) -> None:
    import json
    import time

    import httpx

    cfg = tmp_path / "sim.json"
    cfg.write_text(json.dumps({"autopilot": "px4", "start_soc": 0.8, "home_deg": [46.0, 8.0, 0]}))
    env = {k: v for k, v in os.environ.items() if not k.startswith("SOCPLAN_")}
    env |= {"PYTHONPATH": str(ROOT), "SOCPLAN_TABLE_PATH": str(default_table_file)}
    proc = subprocess.Popen(
        [sys.executable, "-m", "api", "serve", "--port", "0", "--data-dir", str(tmp_path / "d"),
         "--sim", "--sim-config", str(cfg), "--log-level", "warning"],
        cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
    )  # fmt: skip
    try:
        assert proc.stdout is not None
        url = proc.stdout.readline().split()[3]  # "socplan: serving on URL (docs: /docs)"
        link: dict[str, object] = {}
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            try:
                link = httpx.get(f"{url}/v1/vehicles/sim-1", timeout=5).json().get("link", {})
            except httpx.TransportError:
                link = {}
            if link.get("battery_remaining_frac") is not None and link.get("lat_deg"):
                break
            time.sleep(0.1)
        assert link["autopilot"] == "px4"
        assert link["battery_remaining_frac"] == pytest.approx(0.8, abs=0.01)  # 1 % on the wire
        assert link["lat_deg"] == pytest.approx(46.0, abs=1e-5)
    finally:
        proc.kill()
        proc.wait(timeout=10)
        if proc.stdout is not None:
            proc.stdout.close()


def test_serve_freezes_its_start_up_heap_once_ready(
    tmp_path: Path, default_table_file: Path
) -> None:
    """``socplan serve`` calls :func:`api.server.freeze_heap` when the app is ready: its log
    says how many objects were frozen, after "ready" and before the first request is served."""
    import httpx

    env = {k: v for k, v in os.environ.items() if not k.startswith("SOCPLAN_")}
    env |= {"PYTHONPATH": str(ROOT), "SOCPLAN_TABLE_PATH": str(default_table_file)}
    proc = subprocess.Popen(
        [sys.executable, "-m", "api", "serve", "--port", "0", "--data-dir", str(tmp_path / "d"),
         "--log-level", "info"],
        cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert proc.stdout is not None and proc.stderr is not None
        url = proc.stdout.readline().split()[3]  # "socplan: serving on URL (docs: /docs)"
        # the first request is served after the freeze: its log line is written by then
        assert httpx.get(f"{url}/v1/health", timeout=10).status_code == 200
    finally:
        proc.kill()
        _, err = proc.communicate(timeout=10)
    lines = err.splitlines()
    ready = next(i for i, line in enumerate(lines) if "api.app: ready in" in line)
    frozen = next(i for i, line in enumerate(lines) if "objects frozen" in line)
    assert frozen > ready
    count = int(lines[frozen].split("gc: ")[1].split()[0])
    assert count > 50_000, lines[frozen]  # the whole start-up heap, not a handful
