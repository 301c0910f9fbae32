"""Faults: packet loss with MAVSDK retries, corrupt frames, duplicates, blackouts, battery steps.

The invariant behind every test: whatever the link does, the vehicle only ever accepts the
exact mission that was sent (``SimVehicle.accepted_missions`` records every acceptance).
"""

from __future__ import annotations

import asyncio
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink
from sitl_helpers import HOME, Client, delivery_items, encode, item_int_args, offset

from sitl_mock import FaultConfig, MissionItem, SimConfig, SimVehicle
from sitl_mock.ardupilot import FRAME_DOWN as AP_FRAME_DOWN

pytestmark = pytest.mark.sitl

STOPS = [offset(HOME[0], HOME[1], 90.0, 80.0), offset(HOME[0], HOME[1], 200.0, 90.0)]


def _fields(autopilot: str) -> list[dict[str, object]]:
    return encode(delivery_items(STOPS, (HOME[0], HOME[1]), 10.0, 8.0, autopilot))


def _matches(
    stored: list[MissionItem],
    fields: list[dict[str, object]],
    autopilot: str,
    downloaded: bool = False,
) -> bool:
    """The stored items are exactly the sent ones (ArduPilot: seq 0 is replaced by home)."""
    if len(stored) != len(fields):
        return False
    start = 1 if autopilot == "ardupilot" else 0
    keys = ("seq", "frame", "command", "param1", "param2", "param3", "x", "y", "z")
    # a download from ArduPilot reads frames back as real ArduCopter does
    frames = AP_FRAME_DOWN if autopilot == "ardupilot" and downloaded else {}
    for it, f in zip(stored[start:], fields[start:], strict=True):
        want = {**f, "frame": frames.get(f["frame"], f["frame"])}
        if any(getattr(it, k) != want[k] for k in keys):
            return False
    return True


async def _mavsdk_upload_with_retries(
    url: str, fields: list[dict[str, object]], attempts: int
) -> tuple[int, list[str]]:
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.mission_raw import MissionItem as MItem
    from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync, MissionRawError

    errors: list[str] = []
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as mavsdk:
        await mavsdk.add_any_connection(url)
        system = await mavsdk.first_autopilot(timeout_s=15.0)
        assert system is not None
        mission = MissionRawAsync(system)
        items = [MItem(**f) for f in fields]
        for attempt in range(1, attempts + 1):
            try:
                await asyncio.wait_for(mission.upload_mission(items), 20.0)
                return attempt, errors
            except (TimeoutError, MissionRawError) as exc:  # the client retries
                errors.append(type(exc).__name__ + ":" + str(getattr(exc, "result", "")))
                # A vehicle still inside the failed transfer refuses a new MISSION_COUNT
                # (PX4: "WPM: REJ. CMD: Busy") until its own timeout; back off a little.
                await asyncio.sleep(1.0)
    return 0, errors


# MAVSDK waits 0.5 s × 5 retries for each item and only resends on the vehicle's request.
# PX4 re-requests every 250 ms, so an item fails only if ~5 round trips in a row lose a packet
# (0.36^5 ≈ 0.6 % at 20 % loss each way): a 17-item delivery gets through in one or two tries.
# ArduPilot re-requests every 1 s, which leaves MAVSDK about two round trips per item
# (0.36^2 ≈ 13 % failure per item), so the client needs more attempts; we send ArduPilot a
# one-leg mission and give it more attempts (the 3-leg mission would need ~10 on average).
@pytest.mark.parametrize(("autopilot", "legs", "attempts"), [("ardupilot", 1, 12), ("px4", 3, 8)])
def test_mavsdk_upload_succeeds_under_20pct_loss_each_way(
    autopilot: str, legs: int, attempts: int
) -> None:
    pytest.importorskip("mavsdk.asyncio")
    faults = FaultConfig(loss_in_frac=0.2, loss_out_frac=0.2, seed=7)
    cfg = SimConfig(
        autopilot=autopilot, connect="tcpin:127.0.0.1:0", home_deg=HOME, speedup=5.0, faults=faults
    )
    fields = (
        encode(delivery_items(STOPS[: legs - 1], (HOME[0], HOME[1]), 10.0, 8.0, autopilot))
        if legs > 1
        else encode(delivery_items([], (HOME[0], HOME[1]), 10.0, 8.0, autopilot))
    )
    with SimVehicle(cfg) as veh:
        attempt, errors = asyncio.run(_mavsdk_upload_with_retries(veh.mavsdk_url, fields, attempts))
        stats = veh.link_stats
        accepted = list(veh.accepted_missions)
        stored = veh.mission_items()
    assert attempt >= 1, f"no successful upload in {attempts} attempts: {errors}"
    assert stats["dropped_in"] > 0 and stats["dropped_out"] > 0  # the loss really happened
    assert accepted, "vehicle accepted nothing"
    assert all(_matches(m, fields, autopilot) for m in accepted)
    assert _matches(stored, fields, autopilot, downloaded=True)


def test_corrupt_frame_is_dropped_and_the_item_requested_again() -> None:
    cfg = SimConfig(autopilot="px4", connect="tcpin:127.0.0.1:0", home_deg=HOME, speedup=5.0)
    fields = _fields("px4")
    with SimVehicle(cfg) as veh:
        cli = Client(veh.client_url)
        try:
            cli.heartbeat()
            mav = cli.conn.mav
            mav.mission_count_send(1, 1, len(fields), 0)
            assert cli.wait("MISSION_REQUEST_INT").seq == 0
            f = fields[0]
            msg = mavlink.MAVLink_mission_item_int_message(
                *item_int_args(f, z=f["z"] + 1000.0)  # an altitude the CRC error hides
            )
            buf = bytearray(msg.pack(mav))
            buf[12] ^= 0xFF  # a bit error inside the payload: the CRC no longer matches
            cli.conn.write(bytes(buf))
            assert cli.wait("MISSION_REQUEST_INT", 2.0).seq == 0  # re-requested, not stored
            assert cli.upload(fields)[0] == mavlink.MAV_MISSION_ACCEPTED
            assert all(_matches(m, fields, "px4") for m in veh.accepted_missions)
            assert veh.link_stats["bad_crc"] >= 1
        finally:
            cli.close()


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_duplicated_and_delayed_packets_never_yield_a_wrong_mission(autopilot: str) -> None:
    faults = FaultConfig(duplicate_frac=0.3, delay_frac=0.2, delay_s=0.05, seed=3)
    cfg = SimConfig(
        autopilot=autopilot, connect="tcpin:127.0.0.1:0", home_deg=HOME, speedup=5.0, faults=faults
    )
    fields = _fields(autopilot)
    with SimVehicle(cfg) as veh:
        cli = Client(veh.client_url)
        try:
            cli.heartbeat()
            results = []
            # ArduPilot answers a duplicate item with INVALID_SEQUENCE and keeps the transfer
            # going (MissionItemProtocol::handle_mission_item); a client must not give up.
            tolerate = (mavlink.MAV_MISSION_INVALID_SEQUENCE,) if autopilot == "ardupilot" else ()
            for _ in range(6):  # a naive client: answers every request, duplicates included
                try:
                    results.append(cli.upload(fields, timeout_s=4.0, tolerate=tolerate)[0])
                except TimeoutError:
                    results.append(-1)
                if results[-1] == mavlink.MAV_MISSION_ACCEPTED:
                    break
                time.sleep(0.3)
            accepted = list(veh.accepted_missions)
        finally:
            cli.close()
    assert mavlink.MAV_MISSION_ACCEPTED in results
    assert accepted and all(_matches(m, fields, autopilot) for m in accepted)


def test_blackout_and_link_drop() -> None:
    cfg = SimConfig(autopilot="ardupilot", connect="tcpin:127.0.0.1:0", home_deg=HOME, speedup=20.0)
    with SimVehicle(cfg) as veh:
        cli = Client(veh.client_url)
        try:
            cli.heartbeat()
            veh.inject(blackout_s=6.0)  # 6 simulated s = 0.3 wall s
            t0 = veh.sim_time_s
            cli.drain("HEARTBEAT")
            cli.pump(0.15)
            during = cli.drain("HEARTBEAT")
            assert veh.wait_until(lambda v: v.sim_time_s > t0 + 7.0, 5.0)
            cli.pump(0.2)
            after = cli.drain("HEARTBEAT")
            assert during == [] and after, "telemetry must stop in the window and come back"
            veh.inject(link_drop_s=6.0)
            t1 = veh.sim_time_s
            with pytest.raises(TimeoutError):  # nothing gets through either way
                cli.command(mavlink.MAV_CMD_REQUEST_MESSAGE, 242, timeout_s=0.15)
            assert veh.wait_until(lambda v: v.sim_time_s > t1 + 7.0, 5.0)
            assert cli.command(mavlink.MAV_CMD_REQUEST_MESSAGE, 242).result == 0
            kinds = [e.detail for e in veh.truth.events_of("fault")]
            assert any("blackout" in k for k in kinds) and any("link drop" in k for k in kinds)
        finally:
            cli.close()


def test_battery_resistance_step_sags_the_voltage() -> None:
    # Ohm's law on the series resistance: a step of R by a factor (1 + g) at current I lowers
    # the terminal voltage by at least I·R_series·g (the RC elements add more over time).
    cfg = SimConfig(autopilot="ardupilot", connect="tcpin:127.0.0.1:0", home_deg=HOME, speedup=50.0)
    with SimVehicle(cfg) as veh:
        cli = Client(veh.client_url)
        try:
            cli.heartbeat()
            cli.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 4)  # GUIDED
            assert cli.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
            assert cli.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5.0).result == 0
            assert veh.wait_until(
                lambda v: v.body.alt_m >= 5.0 - 1e-6 and v.sim_time_s > 20.0, 10.0
            )
            before = veh.truth.samples[-1]
            r_series = float(veh.physics.pack.r_series_ohm(before.soc_eff))
            veh.inject(resistance_growth_frac=1.0)
            t_step = veh.sim_time_s
            assert veh.wait_until(lambda v: v.sim_time_s > t_step + 0.5, 5.0)
            after = next(s for s in veh.truth.samples if s.time_s > t_step)
        finally:
            cli.close()
    assert before.voltage_v - after.voltage_v >= 0.9 * before.current_a * r_series
    assert after.current_a > before.current_a  # same power at a lower voltage
