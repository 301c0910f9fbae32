"""Socket-free tests: configuration validation, flight kinematics against closed forms, CLI."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from geographiclib.geodesic import Geodesic

from api.cli import main as socplan
from sitl_mock import FaultConfig, SimConfig
from sitl_mock.flight import G_MPS2, Body, Fall, GoTo, Wait
from sitl_mock.params import ParamStore
from sitl_mock.transport import parse_url


class _Ctx:
    """Collects the motion pieces a primitive reports."""

    def __init__(self, body: Body) -> None:
        self.body = body
        self.pieces: list[tuple[float, float, float]] = []

    def account(
        self, duration_s: float, groundspeed_mps: float, course_deg: float, climb_mps: float
    ) -> None:
        self.pieces.append((duration_s, groundspeed_mps, climb_mps))


def _run(prim: GoTo | Wait | Fall, ctx: _Ctx, dt: float = 0.1, limit: int = 100_000) -> float:
    t = 0.0
    for _ in range(limit):
        used, done = prim.advance(ctx, dt)
        t += used
        if done:
            return t
    raise AssertionError("primitive did not finish")


def test_goto_trapezoid_time_and_distance() -> None:
    # Closed form of a rest-to-rest trapezoidal profile: t = d/v + v/a when d >= v²/a.
    lat0, lon0 = 45.0, 7.6
    d_m, v, a = 500.0, 10.0, 2.5
    g = Geodesic.WGS84.Direct(lat0, lon0, 60.0, d_m)
    body = Body(lat0, lon0, alt_m=40.0)
    ctx = _Ctx(body)
    t = _run(GoTo(g["lat2"], g["lon2"], 40.0, lambda: (v, 3.0, 3.0, a, 1.0)), ctx)
    # the phases are resolved exactly inside each 0.1 s step (tolerance: float round-off)
    assert t == pytest.approx(d_m / v + v / a, rel=1e-6)
    assert (body.lat_deg, body.lon_deg) == (pytest.approx(g["lat2"]), pytest.approx(g["lon2"]))
    travelled = sum(dur * gs for dur, gs, _ in ctx.pieces)
    assert travelled == pytest.approx(d_m, rel=1e-6)  # midpoint rule: exact for linear v(t)
    assert max(gs for _, gs, _ in ctx.pieces) == pytest.approx(v)


def test_goto_instant_acceleration_is_exact_in_time() -> None:
    # With a huge acceleration the arrival time is d/v exactly, whatever the step length.
    body = Body(45.0, 7.6, alt_m=0.0)
    ctx = _Ctx(body)
    t = _run(GoTo(45.0, 7.6, 40.0, lambda: (5.0, 3.0, 3.0, 1e5, 1e5)), ctx, dt=0.1)
    assert t == pytest.approx(40.0 / 3.0, rel=1e-4)
    assert body.alt_m == 40.0
    assert sum(d for d, _, c in ctx.pieces if c > 0) == pytest.approx(40.0 / 3.0, rel=1e-4)


def test_fall_time_is_free_fall() -> None:
    body = Body(45.0, 7.6, alt_m=20.0)
    t = _run(Fall(), _Ctx(body), dt=0.1)
    assert t == pytest.approx(math.sqrt(2 * 20.0 / G_MPS2), rel=1e-9)
    assert body.alt_m == 0.0 and body.climb_mps == pytest.approx(-math.sqrt(2 * G_MPS2 * 20.0))


def test_wait_reports_its_duration() -> None:
    ctx = _Ctx(Body(45.0, 7.6, alt_m=10.0))
    assert _run(Wait(2.35), ctx) == pytest.approx(2.35)


def test_config_rejects_bad_values_naming_the_field() -> None:
    with pytest.raises(ValueError, match="autopilot"):
        SimConfig(autopilot="inav")
    with pytest.raises(ValueError, match="start_soc"):
        SimConfig(start_soc=1.5)
    with pytest.raises(ValueError, match="speedup"):
        SimConfig(speedup=0.0)
    with pytest.raises(ValueError, match="system_id"):
        SimConfig(system_id=0)
    with pytest.raises(ValueError, match="loss_in_frac"):
        FaultConfig(loss_in_frac=-0.1)
    with pytest.raises(ValueError, match="unknown key"):
        SimConfig.from_dict({"autopilot": "px4", "sped_up": 3})
    with pytest.raises(ValueError, match="connect"):
        parse_url("serial:/dev/ttyUSB0")


def test_config_from_json_file(tmp_path: Path) -> None:
    doc = {
        "autopilot": "px4",
        "home_deg": [44.0, 8.0, 100.0],
        "speedup": 20,
        "pack": "lipo3s5000",
        "capacity_fade_frac": 0.2,
        "faults": {
            "loss_in_frac": 0.1,
            "blackouts_s": [[10, 20]],
            "battery_steps": [{"at_s": 30, "resistance_growth_frac": 0.5}],
        },
        "params": {"MPC_XY_CRUISE": 8.0},
    }
    path = tmp_path / "sim.json"
    path.write_text(json.dumps(doc))
    cfg = SimConfig.from_json_file(path)
    assert cfg.autopilot == "px4" and cfg.home_deg == (44.0, 8.0, 100.0)
    assert cfg.faults.blackouts_s == ((10.0, 20.0),)
    assert cfg.faults.battery_steps[0].resistance_growth_frac == 0.5


def test_px4_int_params_are_bytewise() -> None:
    # PX4 sends INT32 parameters as their bytes in the float field (PARAM_ENCODE_BYTEWISE).
    store = ParamStore("px4")
    store.set("COM_LOW_BAT_ACT", 3)
    wire = store.encode("COM_LOW_BAT_ACT")
    assert wire != 3.0
    assert store.decode("COM_LOW_BAT_ACT", wire, 6) == 3.0  # 6 = MAV_PARAM_TYPE_INT32


def test_cli_bad_input_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert socplan(["sim", "--home", "north"]) == 2
    assert "--home" in capsys.readouterr().err
    assert socplan(["sim", "--soc", "2", "--connect", "tcpin:127.0.0.1:0"]) == 2
    assert socplan(["sim", "--connect", "serial:/dev/tty0"]) == 2


@pytest.mark.sitl
def test_python_m_sitl_mock_serves_a_client(tmp_path: Path) -> None:
    import os
    import select
    import socket
    import subprocess
    import sys

    from sitl_helpers import Client

    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    cfg = tmp_path / "sim.json"
    cfg.write_text(json.dumps({"autopilot": "px4", "start_soc": 0.7}))
    root = Path(__file__).resolve().parents[2]
    env = {**os.environ, "PYTHONPATH": str(root)}
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "sitl_mock",
            "--connect",
            f"tcpin:127.0.0.1:{port}",
            "--config",
            str(cfg),
            "--sysid",
            "7",
            "--speedup",
            "10",
            "--duration",
            "4",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        cwd=root,
    )
    try:
        assert proc.stdout is not None
        ready, _, _ = select.select([proc.stdout], [], [], 20.0)  # bounded wait
        assert ready, "python -m sitl_mock printed nothing"
        first = proc.stdout.readline()  # printed once the socket is listening
        assert "px4 sysid 7" in first
        cli = Client(f"tcp:127.0.0.1:{port}")
        try:
            hb = cli.heartbeat()
            assert hb.get_srcSystem() == 7 and hb.autopilot == 12  # MAV_AUTOPILOT_PX4
            batt = cli.wait("BATTERY_STATUS", 5.0)
            assert 60 <= batt.battery_remaining <= 70  # counter starts at the 0.7 start SOC
        finally:
            cli.close()
        out, _err = proc.communicate(timeout=15)
        assert proc.returncode == 0
        assert "stopped at sim time" in out
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
