"""Opt-in: the same client checks against a real ArduPilot or PX4 SITL (reference §8).

Skipped unless ``SOCPLAN_REAL_SITL_URL`` names a MAVSDK URL (e.g. ``tcpout://127.0.0.1:5760``
for ``sim_vehicle.py``, ``udpin://0.0.0.0:14540`` for PX4 SITL) and
``SOCPLAN_REAL_SITL_AUTOPILOT`` is ``ardupilot`` or ``px4``. It uploads and downloads a one-leg
delivery mission (no flight), so that behaviour the mock claims can be compared with the real
stack on a machine that has one.
"""

from __future__ import annotations

import asyncio
import os

import pytest
from sitl_helpers import delivery_items, encode, offset

URL = os.environ.get("SOCPLAN_REAL_SITL_URL")
AUTOPILOT = os.environ.get("SOCPLAN_REAL_SITL_AUTOPILOT", "ardupilot")

pytestmark = [pytest.mark.sitl, pytest.mark.skipif(not URL, reason="SOCPLAN_REAL_SITL_URL not set")]


def test_real_sitl_upload_download_roundtrip() -> None:
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.mission_raw import MissionItem, MissionRawAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

    async def run() -> tuple[list[MissionItem], list[MissionItem]]:
        config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        async with Mavsdk(config) as mavsdk:
            await mavsdk.add_any_connection(URL)
            system = await mavsdk.first_autopilot(timeout_s=30.0)
            assert system is not None
            pos = await asyncio.wait_for(TelemetryAsync(system).position(), 10.0)
            home = (pos.latitude_deg, pos.longitude_deg)
            stop = offset(home[0], home[1], 90.0, 50.0)
            items = [
                MissionItem(**f) for f in encode(delivery_items([stop], home, 10.0, 5.0, AUTOPILOT))
            ]
            mission = MissionRawAsync(system)
            await asyncio.wait_for(mission.upload_mission(items), 30.0)
            down = await asyncio.wait_for(mission.download_mission(), 30.0)
            return items, down

    items, down = asyncio.run(run())
    start = 1 if AUTOPILOT == "ardupilot" else 0
    assert len(down) == len(items)
    for u, d in zip(items[start:], down[start:], strict=True):
        assert (u.command, u.frame, u.x, u.y) == (d.command, d.frame, d.x, d.y)
        assert d.z == pytest.approx(u.z, abs=0.01)
