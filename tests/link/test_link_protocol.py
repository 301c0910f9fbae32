"""Link protocol paths against a scripted loopback vehicle (tests/link/fake_vehicle.py)."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from api.link import CommandRejected, LinkTimeout, MissionRejected, VehicleLink
from planner.mission import build_delivery_mission, planned_speeds_mps

from .fake_vehicle import FakeVehicle

pytestmark = pytest.mark.sitl

TASK = SimpleNamespace(distance_m=400.0, speed_mps=9.5, bearing_deg=10.0)
BASE = (45.0, 7.6)


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_upload_download_verify(autopilot: str) -> None:
    with FakeVehicle(autopilot) as veh, VehicleLink(veh.url).connect(5.0) as link:
        assert link.autopilot == autopilot
        items = build_delivery_mission(TASK, BASE, autopilot)
        got = link.upload_mission(items, timeout_s=10.0)
        assert planned_speeds_mps(got) == pytest.approx([9.5, 9.5], rel=1e-6)
        sent = "MISSION_ITEM_INT"
        assert sent in veh.received
        if autopilot == "ardupilot":
            assert got[0].lat_deg != BASE[0]  # home rewritten by the vehicle, still verified
        snap = link.snapshot()
        assert snap.link_state == "alive"
        assert snap.battery_voltage_v == pytest.approx(12.3)  # 3 × 4100 mV
        assert snap.battery_current_a == pytest.approx(1.2)  # 120 cA
        assert snap.battery_remaining_frac == pytest.approx(0.99)


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_upload_under_20_percent_loss(autopilot: str) -> None:
    with FakeVehicle(autopilot, loss_frac=0.2, seed=7) as veh:
        link = VehicleLink(veh.url, retry_timeout_s=0.1, max_retries=8)
        with link.connect(5.0):
            items = build_delivery_mission(TASK, BASE, autopilot)
            got = link.upload_mission(items, timeout_s=20.0)
            assert len(got) == len(items)


def test_a_late_nack_of_an_uploaded_item_does_not_fail_the_read_back() -> None:
    # Under loss the link re-sends an item the vehicle already has; ArduPilot NACKs it
    # (INVALID_SEQUENCE), and that NACK can arrive after the upload's ACK, while the
    # read-back asks for the mission's count (a CI run failed this way under 20 % loss).
    # The read-back takes it for what it is and reads the mission; before, it raised
    # MissionRejected and the verified upload failed.
    with FakeVehicle("ardupilot") as veh, VehicleLink(veh.url).connect(5.0) as link:
        items = build_delivery_mission(TASK, BASE, "ardupilot")
        veh.stale_nack = True
        got = link.upload_mission(items, timeout_s=10.0)
        assert not veh.stale_nack  # the NACK was sent
        assert len(got) == len(items)
        assert planned_speeds_mps(got) == pytest.approx([9.5, 9.5], rel=1e-6)


def test_rejected_upload_is_typed() -> None:
    with FakeVehicle("px4", reject_upload=4) as veh, VehicleLink(veh.url).connect(5.0) as link:
        with pytest.raises(MissionRejected) as err:
            link.upload_mission(build_delivery_mission(TASK, BASE, "px4"))
        assert err.value.result == 4 and err.value.result_name == "NO_SPACE"


def test_commands_params_and_rejection() -> None:
    with (
        FakeVehicle("ardupilot") as veh,
        VehicleLink(veh.url, retry_timeout_s=0.1).connect(5.0) as link,
    ):
        assert link.set_param("MIS_OPTIONS", 4) == 4.0
        assert veh.params["MIS_OPTIONS"][0] == 4.0
        with pytest.raises(CommandRejected) as err:
            link.send_command(300, 0, 0)  # MISSION_START while disarmed → FAILED
        assert err.value.result == 4 and err.value.command == 300
        link.set_mode("GUIDED")
        link.arm()
        assert link.snapshot().armed is True and link.snapshot().mode == "GUIDED"
        with pytest.raises(LinkTimeout):
            link.get_param("NO_SUCH_PARAM")


def test_connect_timeout_raises() -> None:
    with FakeVehicle("px4", loss_frac=1.0) as veh:
        with pytest.raises(LinkTimeout, match="heartbeat"):
            VehicleLink(veh.url).connect(0.5)
