"""The executor flies round trips on real ArduCopter SITL (issue 12, Must show: dwell 0, 5, 20 s).

Ground truth is the independent observer on its own link: where the copter landed and
disarmed, the STATUSTEXT it sent, and its parameters read back after the execution. Real
ArduCopter reads ``NAV_DELAY`` param1 <= 0 as a time of day and disarms after
``DISARM_DELAY`` landed in AUTO: before issue 12 about 5 deliveries in 6 ended disarmed at the
destination. Here each dwell must end landed and disarmed at home, with the dwell held on the
ground at the destination and ``DISARM_DELAY`` back at its value.
"""

from __future__ import annotations

import time
from typing import Any

import pytest

from api.executor import ExecutionEvent, Executor
from api.link import VehicleLink
from executor.real_sitl_helpers import LAND_TOL_M, dist_m, read_param, small_table
from planner import mission as pm
from planner.schedule import Task

pytestmark = [pytest.mark.sitl, pytest.mark.real_autopilot, pytest.mark.slow]

DISTANCE_M = 150.0
BEARING_DEG = 45.0
#: Full rest voltages of the SITL battery [V] (its LiPo table scaled to 12.6 V; 12.599 V is
#: 99.9 %). ArduPilot re-initialises the simulated charge only when ``SIM_BATT_VOLTAGE``
#: differs from the value it last took, so each test sets the other one of the two.
FULL_V = (12.6, 12.599)


def _recharge(ap: Any) -> None:
    """Give the shared copter a full battery: the three tests (and a rerun, which flies again)
    share one copter, and each flight drains some of it. Without this a later test may start
    low enough for a correct NO-GO (CI, session 7: the 20 s dwell refused at an end SOC of
    0.147 - 2 sigma against the 0.10 reserve after a rerun of the 5 s dwell)."""
    now = read_param(ap, "SIM_BATT_VOLTAGE")
    target = FULL_V[1] if abs(now - FULL_V[0]) < 5e-4 else FULL_V[0]
    ap.set_param("SIM_BATT_VOLTAGE", target)
    ap.observer.wait_for(
        lambda s: s.voltage_v is not None and s.voltage_v > target - 0.05,
        ap.wall_s(10) + 10,
        f"the SITL battery at rest at {target} V",
    )


@pytest.mark.parametrize("dwell_s", [0.0, 5.0, 20.0])
def test_dwell_round_trip_on_real_ardupilot(dwell_s: float, real_ardupilot_module: Any) -> None:
    ap = real_ardupilot_module
    obs = ap.observer
    home = obs.home()
    assert home is not None
    base = (home[0], home[1])
    dest = pm.offset_position(base, DISTANCE_M, BEARING_DEG)
    disarm_delay_before = read_param(ap, "DISARM_DELAY")
    _recharge(ap)
    table = small_table(dwell_s)
    events: list[ExecutionEvent] = []
    t0 = time.monotonic()
    with VehicleLink(ap.url, clock_scale=ap.speedup).connect(30.0) as link:
        ex = Executor(
            [Task("d", 0.2, DISTANCE_M, bearing_deg=BEARING_DEG, dwell_s=dwell_s)],
            link,
            table,
            sink=events.append,
            reserve_soc=0.1,
            base=base,
        )
        ex.start()
        finished = ex.join(ap.wall_s(900) + 120)
        if not finished:
            ex.abort("test timeout")
            ex.join(10)
    kinds = [e.kind for e in events]
    assert finished, kinds[-8:]
    assert ex.state == "done", [(e.kind, e.reason) for e in events[-5:]]
    assert ex.flown == ["d"], [(e.kind, e.reason) for e in events if e.kind == "decision"]
    # the mission: no NAV_DELAY for dwell 0; else seconds in param1 (the executor's upload)
    cmds = next(e for e in events if e.kind == "mission").data["commands"]
    assert (pm.MAV_CMD_NAV_DELAY in cmds) == (dwell_s > 0)
    # ground truth: landed at the destination, then at home; the only disarm is at home
    landings = obs.landings(since=t0)
    at_dest = [e for e in landings if e.position and dist_m(e.position, dest) < LAND_TOL_M]
    at_home = [e for e in landings if e.position and dist_m(e.position, base) < LAND_TOL_M]
    assert at_dest and at_home and at_home[-1].t > at_dest[0].t, landings
    disarms = obs.disarm_events(since=t0)
    assert len(disarms) == 1, disarms
    assert disarms[0].position is not None and dist_m(disarms[0].position, base) < LAND_TOL_M
    texts = obs.statustexts(since=t0)
    if dwell_s > 0:
        assert f"Delaying {int(dwell_s)} sec" in texts, texts
        # time on the ground at the destination, simulated seconds: at least the dwell
        # (the landed-state change after the destination touch-down is the take-off)
        after = [e for e in obs.events("landed", since=at_dest[0].t) if e.t > at_dest[0].t]
        assert after, "no take-off seen after the destination landing"
        ground_s = ap.sim_s(after[0].t - at_dest[0].t)
        assert ground_s >= dwell_s - 1.0, ground_s  # 1 s: the observer's 0.5 s state interval x2
    else:
        assert not any(t.startswith("Delaying") for t in texts), texts
    # DISARM_DELAY raised above the dwell while flying, restored after (read independently)
    changed = ex.changed_params
    assert changed["DISARM_DELAY"] == (
        disarm_delay_before,
        max(disarm_delay_before, float(int(dwell_s + pm.DISARM_DELAY_MARGIN_S + 0.999))),
    )
    assert read_param(ap, "DISARM_DELAY") == disarm_delay_before
    assert read_param(ap, "MIS_OPTIONS") == changed["MIS_OPTIONS"][0]
    # the executor's account agrees with the observer
    done = next(e for e in events if e.kind == "task_done")
    assert done.data["from_base_m"] == pytest.approx(dist_m(disarms[0].position, base), abs=3.0)
