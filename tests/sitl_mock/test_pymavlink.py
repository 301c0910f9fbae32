"""pymavlink as the client: the personalities' mission protocol, commands, params, MIS_OPTIONS.

Behaviours checked against the autopilot sources named in ``docs/sitl_mock.md``:
ArduPilot MissionItemProtocol.cpp (MISSION_REQUEST, INVALID_SEQUENCE, DENIED), AP_Mission.cpp
(home at seq 0, continue_after_land_check_for_takeoff), ArduCopter GCS_Mavlink.cpp
(MISSION_START only when armed); PX4 mavlink_mission.cpp (MISSION_REQUEST_INT, ignore out of
sequence).
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from pymavlink.dialects.v20 import common as mavlink
from sitl_helpers import HOME, Client, Item, delivery_items, encode, item_int_args, offset

from planner.battery import get_pack
from sitl_mock import SimConfig, SimVehicle
from sitl_mock.ardupilot import FRAME_DOWN as AP_FRAME_DOWN

pytestmark = pytest.mark.sitl

A = offset(HOME[0], HOME[1], 90.0, 60.0)
B = offset(HOME[0], HOME[1], 0.0, 60.0)


def _vehicle(autopilot: str, **kw: object) -> SimVehicle:
    cfg = SimConfig(
        autopilot=autopilot,
        connect="tcpin:127.0.0.1:0",
        home_deg=HOME,
        speedup=kw.pop("speedup", 50.0),
        **kw,
    )  # type: ignore[arg-type]
    return SimVehicle(cfg).start()


def _connected(autopilot: str) -> Iterator[tuple[SimVehicle, Client]]:
    """A vehicle with 0.1 kg on board and a client that has heard its heartbeat."""
    veh = _vehicle(autopilot, payload_kg=0.1)
    cli = Client(veh.client_url)
    cli.heartbeat()
    yield veh, cli
    cli.close()
    veh.stop()


@pytest.fixture
def ap() -> Iterator[tuple[SimVehicle, Client]]:
    yield from _connected("ardupilot")


@pytest.fixture
def px4() -> Iterator[tuple[SimVehicle, Client]]:
    yield from _connected("px4")


def _two_stop(autopilot: str) -> list[Item]:
    return delivery_items(
        [A], (HOME[0], HOME[1]), alt_m=10.0, speed_mps=10.0, autopilot=autopilot, delay_s=2.0
    )


def _start_ap(veh: SimVehicle, cli: Client) -> None:
    assert cli.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
    assert cli.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 3).result == 0  # AUTO
    assert cli.command(mavlink.MAV_CMD_MISSION_START, 0, 0).result == 0


def test_heartbeat_and_version(
    ap: tuple[SimVehicle, Client], px4: tuple[SimVehicle, Client]
) -> None:
    for (_veh, cli), autopilot in (
        (ap, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA),
        (px4, mavlink.MAV_AUTOPILOT_PX4),
    ):
        hb = cli.wait("HEARTBEAT")
        assert (hb.autopilot, hb.type) == (autopilot, mavlink.MAV_TYPE_QUADROTOR)
        assert hb.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        assert hb.get_srcComponent() == 1 and hb.get_srcSystem() == 1
        assert cli.conn.mavlink20()
        ack = cli.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED
        ver = cli.wait("AUTOPILOT_VERSION")
        assert ver.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
        ack = cli.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_HOME_POSITION)
        home = cli.wait("HOME_POSITION")
        assert (home.latitude, home.longitude) == (round(HOME[0] * 1e7), round(HOME[1] * 1e7))
        # a command the vehicle does not implement is answered, not ignored
        assert (
            cli.command(mavlink.MAV_CMD_DO_SET_ROI_LOCATION, 0).result
            == mavlink.MAV_RESULT_UNSUPPORTED
        )


def test_set_message_interval_changes_the_rate(ap: tuple[SimVehicle, Client]) -> None:
    veh, cli = ap
    ack = cli.command(
        mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_BATTERY_STATUS, 100_000
    )  # 10 Hz in simulated time
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    cli.drain("BATTERY_STATUS")
    t0 = veh.sim_time_s
    cli.pump(0.4)
    n = len(cli.drain("BATTERY_STATUS"))
    span = veh.sim_time_s - t0
    # 10 Hz of simulated time; ±2 messages for the window edges
    assert abs(n - 10 * span) <= 2 + 0.1 * 10 * span
    assert (
        cli.command(
            mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_BATTERY_STATUS, -1
        ).result
        == 0
    )
    cli.pump(0.1)
    cli.drain("BATTERY_STATUS")
    cli.pump(0.2)
    assert cli.drain("BATTERY_STATUS") == []


def test_ardupilot_upload_uses_mission_request_and_home_at_seq0(
    ap: tuple[SimVehicle, Client],
) -> None:
    _veh, cli = ap
    fields = encode(_two_stop("ardupilot"))
    fields[0]["x"], fields[0]["y"], fields[0]["z"] = 0, 0, 123.0  # placeholder AP overwrites
    result, requests = cli.upload(fields)
    assert result == mavlink.MAV_MISSION_ACCEPTED
    assert set(requests) == {"MISSION_REQUEST"} and len(requests) == len(fields)
    down = cli.download()
    assert len(down) == len(fields)
    assert (down[0].frame, down[0].x, down[0].y) == (0, round(HOME[0] * 1e7), round(HOME[1] * 1e7))
    assert down[0].z == pytest.approx(HOME[2])
    for f, d in zip(fields[1:], down[1:], strict=True):
        assert (d.command, d.frame, d.x, d.y, d.z) == (
            f["command"],
            AP_FRAME_DOWN.get(f["frame"], f["frame"]),  # as real ArduCopter reads them back
            f["x"],
            f["y"],
            pytest.approx(f["z"]),
        )
    cli.drain("MISSION_CURRENT")
    cur = cli.wait("MISSION_CURRENT")
    assert cur.total == len(fields) - 1  # excludes home
    assert cur.mission_state == mavlink.MISSION_STATE_NOT_STARTED


def test_px4_upload_uses_mission_request_int(px4: tuple[SimVehicle, Client]) -> None:
    _veh, cli = px4
    fields = encode(_two_stop("px4"))
    result, requests = cli.upload(fields)
    assert result == mavlink.MAV_MISSION_ACCEPTED
    assert set(requests) == {"MISSION_REQUEST_INT"}
    down = cli.download()
    assert [d.command for d in down] == [f["command"] for f in fields]
    cli.drain("MISSION_CURRENT")
    assert cli.wait("MISSION_CURRENT").total == len(fields)


def test_out_of_sequence_item_ardupilot_nacks_and_continues(ap: tuple[SimVehicle, Client]) -> None:
    _veh, cli = ap
    fields = encode(_two_stop("ardupilot"))
    c = cli.conn.mav
    c.mission_count_send(1, 1, len(fields), 0)
    req = cli.wait("MISSION_REQUEST")
    assert req.seq == 0

    def send(i: int) -> None:
        f = fields[i]
        c.mission_item_int_send(*item_int_args(f))

    send(2)  # skips ahead
    ack = cli.wait("MISSION_ACK")
    assert ack.type == mavlink.MAV_MISSION_INVALID_SEQUENCE
    for i in range(len(fields)):
        send(i)
        if i < len(fields) - 1:
            assert cli.wait("MISSION_REQUEST").seq == i + 1
    assert cli.wait("MISSION_ACK").type == mavlink.MAV_MISSION_ACCEPTED
    assert [d.command for d in cli.download()][1:] == [f["command"] for f in fields][1:]


def test_out_of_sequence_item_px4_is_ignored_and_rerequested(
    px4: tuple[SimVehicle, Client],
) -> None:
    veh, cli = px4
    fields = encode(_two_stop("px4"))
    c = cli.conn.mav
    c.mission_count_send(1, 1, len(fields), 0)
    assert cli.wait("MISSION_REQUEST_INT").seq == 0
    f = fields[3]
    c.mission_item_int_send(*item_int_args(f))  # seq 3 first
    # no ACK; the vehicle asks for seq 0 again (250 ms retry)
    assert cli.wait("MISSION_REQUEST_INT", 2.0).seq == 0
    assert not cli.drain("MISSION_ACK")
    assert veh.mission_items() == []  # nothing accepted


def test_second_uploader_denied_while_receiving(ap: tuple[SimVehicle, Client]) -> None:
    veh, cli = ap
    other = Client(veh.client_url, sysid=246, compid=190)
    try:
        other.heartbeat()
        fields = encode(_two_stop("ardupilot"))
        cli.conn.mav.mission_count_send(1, 1, len(fields), 0)
        cli.wait("MISSION_REQUEST")
        other.conn.mav.mission_count_send(1, 1, 3, 0)
        ack = other.wait("MISSION_ACK", cond=lambda m: m.target_system == 246)
        assert ack.type == mavlink.MAV_MISSION_DENIED
        # downloads are refused during an upload too
        other.conn.mav.mission_request_list_send(1, 1, 0)
        assert (
            other.wait("MISSION_ACK", cond=lambda m: m.target_system == 246).type
            == mavlink.MAV_MISSION_DENIED
        )
    finally:
        other.close()


def test_injected_second_uploader_px4_answers_error(px4: tuple[SimVehicle, Client]) -> None:
    veh, cli = px4
    veh.inject(second_uploader=True)
    result, _ = cli.upload(encode(_two_stop("px4")), timeout_s=3.0)
    assert result == mavlink.MAV_MISSION_ERROR
    assert veh.truth.events_of("mission_denied")


def test_params_over_the_parameter_protocol(ap: tuple[SimVehicle, Client]) -> None:
    _veh, cli = ap
    cli.conn.mav.param_request_list_send(1, 1)
    first = cli.wait("PARAM_VALUE")
    names = {first.param_id}
    while len(names) < first.param_count:
        names.add(cli.wait("PARAM_VALUE").param_id)
    assert {"MIS_OPTIONS", "WPNAV_SPEED", "WPNAV_SPEED_UP", "BATT_CAPACITY"} <= names
    pv = cli.set_param("WPNAV_SPEED", 550.0)
    assert pv.param_value == pytest.approx(550.0)
    cli.conn.mav.param_request_read_send(1, 1, b"BATT_CAPACITY", -1)
    cap = cli.wait("PARAM_VALUE", cond=lambda m: m.param_id == "BATT_CAPACITY")
    # set from the configured pack's nominal capacity, rounded (INT32): the default pack
    # ecker3s1p holds 5.485 A·h (its fitted cell, planner/battery/data/ecker2015_5ah.json)
    nominal_mah = get_pack(_veh.config.pack).capacity_ah * 1000.0
    assert cap.param_value == pytest.approx(round(nominal_mah)) == 5485.0


def test_mission_start_needs_arming_and_clear_refused_in_auto(
    ap: tuple[SimVehicle, Client],
) -> None:
    veh, cli = ap
    assert cli.upload(encode(_two_stop("ardupilot")))[0] == 0
    assert cli.command(mavlink.MAV_CMD_MISSION_START, 0, 0).result == mavlink.MAV_RESULT_FAILED
    _start_ap(veh, cli)
    assert veh.wait_until(lambda v: v.body.alt_m > 2.0, 10.0)
    cli.drain("MISSION_ACK")
    cli.conn.mav.mission_clear_all_send(1, 1, 0)
    assert cli.wait("MISSION_ACK").type == mavlink.MAV_MISSION_ERROR
    assert len(veh.mission_items()) > 1


def test_px4_clear_allowed_in_mission(px4: tuple[SimVehicle, Client]) -> None:
    veh, cli = px4
    assert cli.upload(encode(_two_stop("px4")))[0] == 0
    assert cli.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
    assert cli.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 4, 4).result == 0  # AUTO.MISSION
    assert veh.wait_until(lambda v: v.body.alt_m > 2.0, 10.0)
    cli.drain("MISSION_ACK")
    cli.conn.mav.mission_clear_all_send(1, 1, 0)
    assert cli.wait("MISSION_ACK").type == mavlink.MAV_MISSION_ACCEPTED


@pytest.mark.parametrize(("mis_options", "continues"), [(0, False), (4, True)])
def test_mis_options_continue_after_land(mis_options: int, continues: bool) -> None:
    veh = _vehicle("ardupilot", payload_kg=0.1)
    cli = Client(veh.client_url)
    try:
        cli.heartbeat()
        pv = cli.set_param("MIS_OPTIONS", mis_options, mavlink.MAV_PARAM_TYPE_INT16)
        assert pv.param_value == mis_options
        items = _two_stop("ardupilot")
        assert cli.upload(encode(items))[0] == 0
        _start_ap(veh, cli)
        first_land = next(i for i, it in enumerate(items) if it.command == mavlink.MAV_CMD_NAV_LAND)
        assert veh.wait_until(lambda v: not v.armed, 30.0)
        landings = veh.truth.events_of("landed")
        reached = {int(e.detail) for e in veh.truth.events_of("item_reached")}
        if continues:
            assert len(landings) == 2  # destination, then home
            assert first_land in reached
            assert veh.truth.events_of("payload_released")
            assert veh.truth.events_of("continue_after_land")
        else:
            # ModeAuto::verify_land: disarms at the first landing, LAND never "reached"
            assert len(landings) == 1
            assert first_land not in reached and max(reached) < first_land
            assert not veh.truth.events_of("payload_released")
    finally:
        cli.close()
        veh.stop()


def test_mis_options_needs_a_takeoff_next() -> None:
    # MIS_OPTIONS bit 2 set, but the item after LAND is a waypoint: AP_Mission's
    # is_takeoff_next() is false, so the copter disarms (PR #18520).
    veh = _vehicle("ardupilot", params={"MIS_OPTIONS": 4})
    cli = Client(veh.client_url)
    try:
        cli.heartbeat()
        rel = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
        items = [
            Item(0, 16, lat=HOME[0], lon=HOME[1]),
            Item(rel, 22, z=10.0),
            Item(rel, 16, lat=A[0], lon=A[1], z=10.0),
            Item(rel, 21, lat=A[0], lon=A[1]),
            Item(rel, 16, lat=B[0], lon=B[1], z=10.0),
        ]
        assert cli.upload(encode(items))[0] == 0
        _start_ap(veh, cli)
        assert veh.wait_until(lambda v: not v.armed, 30.0)
        assert len(veh.truth.events_of("landed")) == 1
        assert not veh.truth.events_of("continue_after_land")
    finally:
        cli.close()
        veh.stop()


def test_px4_continues_after_land_and_disarms_at_the_end(px4: tuple[SimVehicle, Client]) -> None:
    veh, cli = px4
    items = _two_stop("px4")
    assert cli.upload(encode(items))[0] == 0
    assert cli.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
    assert cli.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 4, 4).result == 0
    assert veh.wait_until(lambda v: not v.armed and v.sim_time_s > 5, 40.0)
    assert len(veh.truth.events_of("landed")) == 2
    reached = [int(e.detail) for e in veh.truth.events_of("item_reached")]
    assert reached == list(range(len(items)))
    cur = cli.wait(
        "MISSION_CURRENT", cond=lambda m: m.mission_state == mavlink.MISSION_STATE_COMPLETE
    )
    assert cur.total == len(items)


def test_udpin_vehicle_answers_a_udpout_client() -> None:
    cfg = SimConfig(autopilot="ardupilot", connect="udpin:127.0.0.1:0", speedup=10.0)
    with SimVehicle(cfg) as veh:
        cli = Client(veh.client_url)  # udpout: the client speaks first
        try:
            hb = cli.heartbeat()
            assert hb.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
            assert cli.command(mavlink.MAV_CMD_REQUEST_MESSAGE, 242).result == 0
        finally:
            cli.close()


def test_set_current_and_its_range(ap: tuple[SimVehicle, Client]) -> None:
    veh, cli = ap
    fields = encode(_two_stop("ardupilot"))
    assert cli.upload(fields)[0] == 0
    ack = cli.command(mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, 3)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    assert cli.wait("MISSION_CURRENT", cond=lambda m: m.seq == 3).total == len(fields) - 1
    ack = cli.command(mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, len(fields) + 5)
    assert ack.result == mavlink.MAV_RESULT_FAILED  # out of range (mission protocol §1.7)
    assert veh.mission_seq == 3


@pytest.mark.parametrize(
    ("autopilot", "expected"),
    [
        ("ardupilot", mavlink.MAV_MISSION_ACCEPTED),  # accepted, skipped when flown
        ("px4", mavlink.MAV_MISSION_UNSUPPORTED),  # rejected at upload
    ],
)
def test_unknown_mission_command(autopilot: str, expected: int) -> None:
    veh = _vehicle(autopilot)
    cli = Client(veh.client_url)
    try:
        cli.heartbeat()
        items = _two_stop(autopilot)
        items.insert(2, Item(2, mavlink.MAV_CMD_DO_SET_CAM_TRIGG_DIST, 10.0))
        assert cli.upload(encode(items))[0] == expected
    finally:
        cli.close()
        veh.stop()
