"""The parameters an execution sets: read back after they settle, and the autopilot's RTL set
per task to what the in-flight rule forecasts for a turn back.

A real PX4 1.18 SIH lowered ``MPC_Z_V_AUTO_DN`` to its cap ``MPC_Z_VEL_MAX_DN`` (1.5 m/s)
once in three runs when the speed was set before the cap, after echoing 3.0: its position
controller's parameter update runs between the two sets and saves the lowered value.
sitl_mock's PX4 does the same at once after the echo, so the wrong order fails every time.
"""

from __future__ import annotations

from typing import Any

import pytest

from api.executor import ExecutionEvent, Executor
from api.executor.vehicle import ParamNotHeld
from api.link import VehicleLink
from planner import mission as pm
from planner.schedule import Task

sitl_mock = pytest.importorskip("sitl_mock")
pytestmark = pytest.mark.sitl

SPEEDUP = 50.0


def _mock_px4() -> Any:
    cfg = sitl_mock.SimConfig(
        autopilot="px4", connect="tcpin:127.0.0.1:0", home_deg=(47.4, 8.5, 0.0), speedup=SPEEDUP
    )
    return sitl_mock.SimVehicle(cfg)


def test_a_speed_lowered_after_its_echo_is_caught_before_any_flight(default_table: Any) -> None:
    events: list[ExecutionEvent] = []
    with _mock_px4() as veh:
        link = VehicleLink(veh.client_url, clock_scale=SPEEDUP, retry_timeout_s=0.2)
        with link.connect(10.0):
            ex = Executor([Task("a", 0.2, 300.0)], link, default_table, sink=events.append)
            try:
                # the descent before its cap: echoed as set, then lowered by the vehicle
                with pytest.raises(ParamNotHeld, match=r"MPC_Z_V_AUTO_DN = 1\.5 \(set 3\)"):
                    ex._apply_params({"MPC_Z_V_AUTO_DN": 3.0, "MPC_Z_VEL_MAX_DN": 3.0})
                said = [e for e in events if e.kind == "params_not_kept"]
                assert len(said) == 1 and said[0].data["not_kept"] == {"MPC_Z_V_AUTO_DN": 1.5}
                assert said[0].decision == "NO-GO"
                assert "Descent speed has been constrained by max speed" in " ".join(
                    said[0].data["statustext"]
                )
                # the delivery parameters' own order (caps first) is kept as set
                ex._apply_params(pm.delivery_params("px4"))
                assert link.get_param("MPC_Z_V_AUTO_DN") == pytest.approx(3.0)
                assert len([e for e in events if e.kind == "params_not_kept"]) == 1
            finally:
                ex._restore_params()
                ex._texts.close()
        # the vehicle's own values are back (1.5 both, the SIH's)
        assert veh.params["MPC_Z_V_AUTO_DN"] == 1.5 and veh.params["MPC_Z_VEL_MAX_DN"] == 1.5


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_each_task_sets_the_rtl_to_its_speed_and_restores_it(
    default_table: Any, autopilot: str
) -> None:
    from support.sitl_flight import fly

    tasks = [Task("a", 0.2, 300.0), Task("b", 0.1, 150.0)]
    f = fly(default_table, tasks, 1.0, reserve_soc=0.1, autopilot=autopilot, policy="given")
    ex = f.executor
    assert f.finished and ex.flown == ["a", "b"], (ex.state, repr(ex.error))
    speed_name, scale = ("RTL_SPEED", 100.0) if autopilot == "ardupilot" else ("MPC_XY_CRUISE", 1.0)
    decided = {e.task_id: e.data["speed_mps"] for e in f.events if e.decision == "GO"}
    set_to = [(e.task_id, e.data["value"]) for e in f.events
              if e.kind == "params" and e.data.get("name") == speed_name]  # fmt: skip
    # before each task's upload, its own speed (wire units), set and then read back
    assert [t for t, _ in set_to] == ["a", "b"] or decided["a"] == decided["b"]
    for task_id, value in set_to:
        assert value == pytest.approx(decided[task_id] * scale, abs=0.51 if scale > 1 else 1e-5)
    uploads = [e for e in f.events if e.kind in ("params", "mission")]
    first_mission = next(i for i, e in enumerate(uploads) if e.kind == "mission")
    assert any(e.data.get("name") == speed_name for e in uploads[first_mission:])
    assert not [e for e in f.events if e.kind == "params_not_kept"]
    # and put back at the end, with everything else this execution changed
    restored = next(e for e in f.events if e.kind == "params_restored").data["restored"]
    assert speed_name in restored
    height = "RTL_ALT" if autopilot == "ardupilot" else "RTL_RETURN_ALT"
    assert height in restored
