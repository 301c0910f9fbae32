"""Conformance, PX4: the same test on sitl_mock and on the real PX4 1.18 SIH."""

from __future__ import annotations

import time
from collections import Counter

import pytest
from pymavlink.dialects.v20 import common as mavlink
from support.mission_items import Item, offset

from conformance.conftest import Vehicle

pytestmark = [pytest.mark.sitl, pytest.mark.real_autopilot]

REL, MISSION = 6, 2


def test_streams_without_request(px4: Vehicle) -> None:
    """PX4's API link streams positions unasked (unlike ArduPilot)."""
    link = px4.link
    t0 = time.monotonic()
    link.obs.wait_message("GLOBAL_POSITION_INT", link.wall_for(3.0), since=t0)


def test_second_takeoff_rejected(px4: Vehicle) -> None:
    """Upload accepted, then arming refused (TEMPORARILY_REJECTED, `Arming denied: ...`).

    The lead saw ``Mission rejected: takeoff not first waypoint item`` on this PX4; on its API
    link we see only the arming refusal, so that is what the test requires.
    """
    link = px4.link
    home = link.home()
    lat, lon = offset(home[0], home[1], 90.0, 20.0)
    items = [
        Item(REL, 22, z=5.0),
        Item(REL, 16, lat=lat, lon=lon, z=5.0),
        Item(REL, 21, lat=lat, lon=lon),
        Item(REL, 22, z=5.0),
        Item(REL, 16, lat=home[0], lon=home[1], z=5.0),
        Item(REL, 21, lat=home[0], lon=home[1]),
    ]
    t0 = time.monotonic()
    assert link.upload(items) == mavlink.MAV_MISSION_ACCEPTED
    assert link.set_mode("MISSION") == 0
    result = link.arm_once()
    assert result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    link.obs.wait_statustext(r"^Arming denied", link.wall_for(5.0), since=t0)
    assert link.obs.armed() is False


def test_descent_capped_and_items_reached_repeatedly(px4: Vehicle) -> None:
    """MPC_Z_VEL_MAX_DN caps the descent whatever the mission speeds; ITEM_REACHED repeats."""
    link = px4.link
    cap = link.set_param("MPC_Z_VEL_MAX_DN", 1.5)
    old_dn, old_land = link.get_param("MPC_Z_V_AUTO_DN"), link.get_param("MPC_LAND_SPEED")
    link.set_param("MPC_Z_V_AUTO_DN", 3.0)
    link.set_param("MPC_LAND_SPEED", 3.0)
    try:
        home = link.home()
        lat, lon = offset(home[0], home[1], 0.0, 15.0)
        items = [
            Item(REL, 22, lat=home[0], lon=home[1], z=15.0),
            Item(REL, 16, lat=lat, lon=lon, z=15.0),
            Item(REL, 21, lat=lat, lon=lon),
        ]
        assert link.upload(items) == mavlink.MAV_MISSION_ACCEPTED
        t0 = time.monotonic()
        link.start_mission()
        link.wait_disarmed(120.0, since=t0)
        # the vehicle's own vertical speed (GLOBAL_POSITION_INT.vz, down positive [cm/s]), in
        # the air only (> 2 m: on the ground the real rel_alt wanders)
        rates = [
            m.vz / 100.0
            for m in link.obs.messages("GLOBAL_POSITION_INT", since=t0)
            if m.relative_alt > 2000
        ]
        # the fastest descent: at the cap, not the 3 m/s asked for; +25 % because the real
        # controller overshoots it for a moment (1.8 m/s seen against 1.5) - still far from 3
        assert max(rates) <= cap * 1.25, max(rates)
        assert max(rates) >= cap * 0.8, max(rates)
        # PX4 re-sends each ITEM_REACHED for a while after the item: the land item's copies
        # follow the disarm (one copy seen at disarm on the real SIH, 7-11 for the others), so
        # wait a bounded 5 vehicle-seconds for them before counting
        deadline = time.monotonic() + link.wall_for(5.0)
        while True:
            reached = Counter(link.obs.items_reached(since=t0))
            if all(n >= 2 for n in reached.values()) or time.monotonic() > deadline:
                break
            time.sleep(0.05)
        assert set(reached) >= {0, 1}
        assert all(n >= 2 for n in reached.values()), reached
    finally:
        link.set_param("MPC_Z_V_AUTO_DN", old_dn)
        link.set_param("MPC_LAND_SPEED", old_land)


def test_home_moves_on_arming(px4: Vehicle) -> None:
    link = px4.link
    home = link.home()
    lat, lon = offset(home[0], home[1], 45.0, 20.0)
    # the take-off carries home's position: real PX4 hovers for ever on a NAV_TAKEOFF at
    # lat/lon 0 (seen on the SIH: the item is never reached)
    items = [
        Item(REL, 22, lat=home[0], lon=home[1], z=5.0),
        Item(REL, 16, lat=lat, lon=lon, z=5.0),
        Item(REL, 21, lat=lat, lon=lon),
    ]
    assert link.upload(items) == mavlink.MAV_MISSION_ACCEPTED
    t0 = time.monotonic()
    link.start_mission()
    off = link.wait_disarmed(90.0, since=t0)
    assert off.position is not None
    t1 = time.monotonic()
    assert link.set_mode("HOLD") == 0
    assert link.arm() == 0
    from support.mission_items import distance_m

    new_home = link.obs.wait_for(
        lambda s: s.home and distance_m(s.home[:2], home[:2]) > 15.0 and s.home,
        link.wall_for(5.0),
        "home at the landing spot",
    )
    assert distance_m(new_home[:2], (off.position.lat_deg, off.position.lon_deg)) < 3.0
    assert t1 > t0
    link.wait_disarmed(30.0, since=t1)
