"""Conformance: an RTL commanded in a delivery's cruise, with the parameters the executor sets
(:func:`planner.mission.delivery_params`, then :func:`planner.mission.rtl_params` for the
task), flies home at the task's speed and height and takes no longer than the in-flight
rule's forecast of a turn back (:func:`planner.safety.options.rtl_pieces`), from 300 m out.

Without those parameters the real autopilots flew their own RTL: ArduCopter 4.7 SITL came home
at ``WPNAV_SPEED`` (10 m/s) from a cruise at 8 m/s and hovered ``RTL_LOIT_TIME`` over home,
PX4 1.18 SIH at ``MPC_XY_CRUISE`` (5 m/s), 1.6x as long as the forecast's cruise. Both brake
12-15 m past the point of the command before they turn (sitl_mock now brakes too).

Times are the vehicle's own (``time_boot_ms``). The model's duration must not be shorter
than the real RTL's: that is what makes the rule's forecast of the option not optimistic
(the turn and the hold are flown at the loaded hover power in the forecast).
"""

from __future__ import annotations

import math
import time
from types import SimpleNamespace
from typing import Any

import pytest
from support.mission_items import Item, distance_m, offset

from conformance.conftest import Vehicle
from planner import mission as pm
from planner.safety.options import rtl_pieces

pytestmark = [pytest.mark.sitl, pytest.mark.real_autopilot]

REL, MISSION = 6, 2
CRUISE_M = 40.0
OUT_M = 500.0
RTL_AT_M = 300.0


def _set(link: Any, wanted: dict[str, float], old: dict[str, float]) -> None:
    for name, value in wanted.items():
        old.setdefault(name, link.get_param(name))
        link.set_param(name, value)


@pytest.mark.parametrize("speed", [8.0, 11.0])
def test_rtl_flies_the_task_speed_and_within_the_forecast(vehicle: Vehicle, speed: float) -> None:
    link = vehicle.link
    kind = vehicle.kind
    if kind == "ardupilot":
        link.request_flight_streams()
    home = link.home()
    old: dict[str, float] = {}
    try:
        _set(link, pm.delivery_params(kind), old)
        _set(link, pm.rtl_params(kind, speed, CRUISE_M), old)
        lat, lon = offset(home[0], home[1], 30.0, OUT_M)
        items = [
            Item(REL, 22, lat=home[0], lon=home[1], z=CRUISE_M),
            Item(MISSION, 178, 1.0, speed, -1.0),
            Item(REL, 16, lat=lat, lon=lon, z=CRUISE_M),
            Item(REL, 21, lat=lat, lon=lon),
        ]
        if kind == "ardupilot":
            items = [Item(0, 16, lat=home[0], lon=home[1]), Item(REL, 22, z=CRUISE_M), *items[1:]]
        assert link.upload(items) == 0
        t0 = time.monotonic()
        link.start_mission()

        def out(s: Any) -> bool:
            p = s.positions[-1] if s.positions else None
            return p is not None and distance_m((p.lat_deg, p.lon_deg), home[:2]) > RTL_AT_M

        link.obs.wait_for(out, link.wall_for(120.0), f"{RTL_AT_M:g} m out")
        t_rtl = time.monotonic()
        assert link.set_mode("RTL") == 0
        link.wait_disarmed(300.0, since=t0)
        if kind == "px4":  # the descent was not lowered behind our back (caps set first)
            assert link.get_param("MPC_Z_V_AUTO_DN") == pytest.approx(3.0)
    finally:
        for name, value in old.items():
            link.set_param(name, value)
    rows = []
    for m in link.obs.messages("GLOBAL_POSITION_INT", since=t_rtl):
        d = distance_m((m.lat / 1e7, m.lon / 1e7), home[:2])
        rows.append(
            (m.time_boot_ms / 1000.0, d, m.relative_alt / 1000.0, math.hypot(m.vx, m.vy) / 100.0)
        )
    t_cmd, d0, alt0, _ = rows[0]
    arrived = next(r[0] for r in rows if r[1] < 2.0)
    down = next(r[0] for r in rows if r[0] > arrived and r[2] < 0.5)
    real_s = down - t_cmd
    # home at the task's speed (RTL_SPEED / MPC_XY_CRUISE), not WPNAV_SPEED (10 m/s) or 5 m/s:
    # the median over the cruise back, clear of the turn and the stop, within 0.85-1.05 of the
    # task's speed. Never faster; slower by up to 12 % at 11 m/s: both real vehicles top out
    # near 10 m/s in level flight (session 15: ArduCopter 10.1 m/s, PX4 SIH 9.7-10.0 m/s at 11
    # and 13 m/s, with WPNAV_SPEED / MPC_XY_VEL_MAX raised to 15 m/s; 9.68 m/s seen once). 8 m/s
    # tells the task's speed from ArduPilot's 10 m/s, 11 m/s from PX4's 5 m/s.
    cruise = sorted(r[3] for r in rows if 30.0 < r[1] < d0 - 100.0)
    assert cruise, rows[:5]
    assert 0.85 * speed <= cruise[len(cruise) // 2] <= 1.05 * speed, cruise
    # at the cruise height (no climb to a higher return altitude); PX4 wanders ±2 m
    assert max(r[2] for r in rows) <= CRUISE_M + 3.0
    # the forecast's RTL: turn, cruise from where it was, hold, descent
    seg = SimpleNamespace(name="segment", power_w=1.0)
    vv = pm.DeliveryConfig().vertical_speed_mps
    pieces = rtl_pieces([seg, seg, seg], d0, alt0, speed, CRUISE_M, vv, away_mps=speed)
    model_s = sum(p.duration_s for p in pieces)
    print(f"{vehicle.name} {speed:g} m/s from {d0:.0f} m: real RTL {real_s:.1f} s, forecast "
          f"{model_s:.1f} s (over home after {arrived - t_cmd:.1f} s)")  # fmt: skip
    assert real_s <= model_s, (real_s, model_s, [p.duration_s for p in pieces])
