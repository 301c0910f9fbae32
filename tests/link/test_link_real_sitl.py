"""Opt-in profile against a real ArduPilot or PX4 SITL (mavlink.md section 8).

Set ``SOCPLAN_SITL_URL`` (e.g. ``tcp:127.0.0.1:5760`` for ``sim_vehicle.py``, or
``udpin:0.0.0.0:14540`` for PX4 SITL); skipped when unset. It uploads one delivery mission,
reads it back and compares; it does not arm or fly.
"""

from __future__ import annotations

import os
from types import SimpleNamespace

import pytest

from api.link import VehicleLink
from api.link.mission import compare
from planner.mission import build_delivery_mission, planned_speeds_mps

URL = os.environ.get("SOCPLAN_SITL_URL")

pytestmark = [
    pytest.mark.sitl,
    pytest.mark.skipif(not URL, reason="SOCPLAN_SITL_URL not set (real SITL profile)"),
]


def test_real_sitl_upload_download_compare() -> None:
    assert URL is not None
    with VehicleLink(URL).connect(30.0) as link:
        snap = link.wait_for(lambda s: s.home_lat_deg is not None, 30.0, "HOME_POSITION")
        assert snap.home_lat_deg is not None and snap.home_lon_deg is not None
        items = build_delivery_mission(
            SimpleNamespace(distance_m=300.0, speed_mps=7.5),
            (snap.home_lat_deg, snap.home_lon_deg),
            link.autopilot or "ardupilot",
        )
        got = link.upload_mission(items, timeout_s=60.0)
        assert compare(items, got, link.autopilot) == []
        assert planned_speeds_mps(got) == pytest.approx([7.5, 7.5], rel=1e-6)
