"""Mission builder: item patterns per autopilot, geodesy, QGC exports."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from types import SimpleNamespace

import pytest

from planner import mission as m
from planner.errors import ParameterError

BASE = (45.0, 7.0)


def _task(**kw: object) -> SimpleNamespace:
    d: dict[str, object] = {"id": "t1", "distance_m": 300.0, "speed_mps": 12.0}
    d.update(kw)
    return SimpleNamespace(**d)


def test_constants_equal_pymavlink_enums() -> None:
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink.dialects.v20 import common as c

    for name in m.__all__:
        if name.startswith(("MAV_CMD_", "MAV_FRAME_", "SPEED_TYPE_", "GRIPPER_ACTION_")) or (
            name.startswith("MAV_AUTOPILOT_")
        ):
            assert getattr(m, name) == getattr(c, name), name


def test_ardupilot_pattern_matches_reference_table() -> None:
    # mavlink.md 4.5 pattern A: home placeholder, climb speed, takeoff, speed, wp, land,
    # gripper release, [delay], takeoff, speed, wp home, land. Dwell 0: no NAV_DELAY at all
    # (ArduCopter reads param1 <= 0 as a time of day and waits up to 59 s).
    items = m.build_delivery_mission(_task(), BASE, "ardupilot")
    assert [i.command for i in items] == [16, 178, 22, 178, 16, 21, 211, 22, 178, 16, 21]
    assert items[6].param2 == m.GRIPPER_ACTION_RELEASE
    assert [i.seq for i in items] == list(range(len(items)))
    assert [i.current for i in items] == [1] + [0] * (len(items) - 1)
    assert items[0].frame == m.MAV_FRAME_GLOBAL and items[0].lat_deg == BASE[0]
    assert items[1].param1 == m.SPEED_TYPE_CLIMB_SPEED and items[1].param2 == 3.0
    assert items[2].alt_m == 40.0 and items[5].alt_m == 0.0
    assert m.planned_speeds_mps(items) == [12.0, 12.0]
    assert items[-2].lat_deg == BASE[0] and items[-2].lon_deg == BASE[1]


def test_px4_pattern_land_gripper_waypoint_never_rtl_never_second_takeoff() -> None:
    cfg = m.DeliveryConfig(release="gripper", dwell_s=20.0)
    items = m.build_delivery_mission(_task(return_speed_mps=14.0), BASE, "px4", config=cfg)
    cmds = [i.command for i in items]
    assert cmds == [22, 178, 16, 21, 93, 211, 16, 178, 16, 21]
    assert m.MAV_CMD_NAV_RETURN_TO_LAUNCH not in cmds
    # PX4 rejects a second take-off ("takeoff not first waypoint item").
    assert cmds.count(m.MAV_CMD_NAV_TAKEOFF) == 1 and cmds[0] == m.MAV_CMD_NAV_TAKEOFF
    land = cmds.index(21)
    climb = items[cmds.index(211) + 1]  # PX4: gripper → waypoint over the destination
    assert climb.command == m.MAV_CMD_NAV_WAYPOINT and climb.alt_m == 40.0
    assert (climb.lat_deg, climb.lon_deg) == (items[land].lat_deg, items[land].lon_deg)
    assert items[land + 1].param1 == 20.0
    assert [items[land + 1].param2, items[land + 1].param3, items[land + 1].param4] == [-1.0] * 3
    assert m.planned_speeds_mps(items) == [12.0, 14.0]
    assert math.isnan(items[0].param4)  # PX4 NaN yaw = keep heading


def test_ardupilot_gripper_and_payload_place() -> None:
    by_hand = m.build_delivery_mission(
        _task(), BASE, "ardupilot", config=m.DeliveryConfig(release="land")
    )
    assert [i.command for i in by_hand] == [16, 178, 22, 178, 16, 21, 22, 178, 16, 21]
    place = m.build_delivery_mission(
        _task(),
        BASE,
        "ardupilot",
        config=m.DeliveryConfig(release="payload_place", payload_place_max_descent_m=45.0),
    )
    cmds = [i.command for i in place]
    assert 21 not in cmds[:-1] and cmds[5] == m.MAV_CMD_NAV_PAYLOAD_PLACE
    assert place[5].param1 == 45.0
    with pytest.raises(ParameterError, match="ArduCopter only"):
        m.build_delivery_mission(
            _task(), BASE, "px4", config=m.DeliveryConfig(release="payload_place")
        )


@pytest.mark.parametrize("dwell_s", [0.0, 5.0, 20.0])
def test_ardupilot_nav_delay_is_never_a_time_of_day(dwell_s: float) -> None:
    # ArduCopter AP_Mission: NAV_DELAY param1 <= 0 -> wait for hour/min/sec in param2..4
    # (-1 = any). Every NAV_DELAY written must have param1 > 0 and param2..4 = -1, and the
    # delays add up to the dwell.
    for release in ("gripper", "land", "payload_place"):
        items = m.build_delivery_mission(
            _task(dwell_s=dwell_s), BASE, "ardupilot", config=m.DeliveryConfig(release=release)
        )
        delays = [i for i in items if i.command == m.MAV_CMD_NAV_DELAY]
        assert sum(i.param1 for i in delays) == dwell_s
        for d in delays:
            assert d.param1 > 0 and (d.param2, d.param3, d.param4) == (-1.0, -1.0, -1.0)


def test_delivery_params_hold_the_dwell_or_refuse_it() -> None:
    # DISARM_DELAY must outlast the time landed in AUTO: dwell + margin, rounded up.
    assert m.delivery_params("ardupilot")["DISARM_DELAY"] == 10.0
    assert m.delivery_params("ardupilot", dwell_s=0.5)["DISARM_DELAY"] == 11.0
    p = m.delivery_params("ardupilot", dwell_s=20.0)
    assert p["DISARM_DELAY"] == 20.0 + m.DISARM_DELAY_MARGIN_S
    # a vehicle already longer, or with auto-disarm off (0), keeps its value
    assert (
        m.delivery_params("ardupilot", dwell_s=5, current_disarm_delay_s=60)["DISARM_DELAY"] == 60
    )
    assert (
        m.delivery_params("ardupilot", dwell_s=500, current_disarm_delay_s=0)["DISARM_DELAY"] == 0
    )
    with pytest.raises(ParameterError, match="cannot be held"):
        m.delivery_params("ardupilot", dwell_s=120.0)
    # PX4: the descent cap is at least the descent speed asked for.
    px4 = m.delivery_params("px4")
    assert px4["MPC_Z_VEL_MAX_DN"] >= m.descent_speed_mps("px4", px4)
    assert m.descent_speed_mps("ardupilot") == 3.0


def test_px4_caps_are_set_before_the_speeds_they_cap() -> None:
    # A real PX4 lowers a speed above its cap (and saves it) whenever its position controller
    # updates between the two PARAM_SETs: the order of delivery_params and rtl_params, as
    # set one after another, must put every cap first (or leave it to the vehicle).
    order = [*m.delivery_params("px4"), *m.rtl_params("px4", 8.0, 40.0)]
    for speed, cap in m.PX4_CAPS.items():
        if speed in order and cap in order:
            assert order.index(cap) < order.index(speed), (speed, cap)
    assert order.index("MPC_Z_VEL_MAX_DN") < order.index("MPC_Z_V_AUTO_DN")


def test_rtl_params_fly_the_task_speed_and_height_without_a_wait() -> None:
    ap = m.rtl_params("ardupilot", 8.25, 40.0)
    # wire units: cm/s, cm, ms; the RTL ends in a landing (RTL_ALT_FINAL 0)
    assert ap == {"RTL_SPEED": 825.0, "RTL_ALT": 4000.0, "RTL_CLIMB_MIN": 0.0,
                  "RTL_LOIT_TIME": 0.0, "RTL_ALT_FINAL": 0.0}  # fmt: skip
    assert m.rtl_params("px4", 8.25, 40.0) == {
        "MPC_XY_CRUISE": 8.25, "RTL_RETURN_ALT": 40.0, "RTL_LAND_DELAY": 0.0
    }  # fmt: skip
    with pytest.raises(ParameterError, match="RTL_SPEED"):
        m.rtl_params("ardupilot", 21.0, 40.0)
    with pytest.raises(ParameterError, match="speed_mps"):
        m.rtl_params("px4", -1.0, 40.0)


@pytest.mark.parametrize("bearing", [0.0, 90.0, 215.0])
def test_destination_by_bearing_is_geodesic(bearing: float) -> None:
    items = m.build_delivery_mission(_task(distance_m=900.0, bearing_deg=bearing), BASE, "px4")
    wp = items[2]
    # Independent check: geographiclib inverse (distance and azimuth) of the generated point.
    from geographiclib.geodesic import Geodesic

    inv = Geodesic.WGS84.Inverse(BASE[0], BASE[1], wp.lat_deg, wp.lon_deg)
    assert inv["s12"] == pytest.approx(900.0, abs=1e-6)
    assert (inv["azi1"] - bearing + 180) % 360 - 180 == pytest.approx(0.0, abs=1e-6)


def test_north_offset_against_meridian_arc() -> None:
    # Closed form: WGS-84 meridian radius of curvature M = a(1−e²)/(1−e² sin²φ)^1.5 at 45°;
    # 1000 m north is 1000/M rad (second-order terms < 1e-9 deg over 1 km).
    a, f = 6378137.0, 1 / 298.257223563
    e2 = f * (2 - f)
    phi = math.radians(45.0)
    r_m = a * (1 - e2) / (1 - e2 * math.sin(phi) ** 2) ** 1.5
    lat, lon = m.offset_position(BASE, 1000.0, 0.0)
    assert lat - BASE[0] == pytest.approx(math.degrees(1000.0 / r_m), rel=1e-6)
    assert lon == pytest.approx(BASE[1], abs=1e-12)


def test_destination_given_must_match_distance() -> None:
    dest = m.offset_position(BASE, 300.0, 45.0)
    items = m.build_delivery_mission(_task(destination=dest), BASE, "px4")
    assert (items[2].lat_deg, items[2].lon_deg) == dest
    with pytest.raises(ParameterError, match="distance_m"):
        m.build_delivery_mission(_task(destination=dest, distance_m=600.0), BASE, "px4")


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"speed_mps": 0.0}, "speed_mps"),
        ({"speed_mps": float("nan")}, "speed_mps"),
        ({"distance_m": -1.0}, "distance_m"),
        ({"destination": (95.0, 0.0)}, "destination"),
    ],
)
def test_bad_task_input_names_the_field(kw: dict[str, object], match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        m.build_delivery_mission(_task(**kw), BASE, "ardupilot")


def test_bad_autopilot_and_base() -> None:
    with pytest.raises(ParameterError, match="autopilot"):
        m.build_delivery_mission(_task(), BASE, "inav")
    with pytest.raises(ParameterError, match="base"):
        m.build_delivery_mission(_task(), (45.0,), "px4")
    with pytest.raises(ParameterError, match="cruise_height_m"):
        m.DeliveryConfig(cruise_height_m=0.0)


def test_delivery_params_keep_other_mis_options_bits() -> None:
    assert m.delivery_params("ardupilot", 3)["MIS_OPTIONS"] == 7.0  # bits 0,1 kept, 2 added
    assert m.delivery_params("ardupilot")["WPNAV_SPEED_UP"] == 300.0  # 3 m/s in cm/s
    assert m.delivery_params("px4")["MPC_TKO_SPEED"] == 3.0
    assert m.delivery_params("px4")["MPC_Z_VEL_MAX_DN"] == 3.0  # PX4's default cap 1.5 m/s


def test_wpl_read_by_pymavlink_mavwp(tmp_path: Path) -> None:
    # Independent reader: pymavlink's MAVWPLoader parses our QGC WPL 110 text.
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavwp

    items = m.build_delivery_mission(_task(bearing_deg=30.0), BASE, "ardupilot")
    path = tmp_path / "d.waypoints"
    path.write_text(m.to_qgc_wpl(items))
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(path)) == len(items)
    for it, w in zip(items, loader.wpoints, strict=True):
        assert (w.seq, w.command, w.current, w.autocontinue) == (
            it.seq,
            it.command,
            it.current,
            it.autocontinue,
        )
        assert w.x == pytest.approx(it.lat_deg, abs=1e-8)  # 8 decimals written
        assert w.y == pytest.approx(it.lon_deg, abs=1e-8)
        assert w.z == pytest.approx(it.alt_m)
        assert w.param2 == pytest.approx(it.param2)
    back = m.from_qgc_wpl(path.read_text())
    assert [b.command for b in back] == [i.command for i in items]


def test_wpl_px4_gets_home_line() -> None:
    items = m.build_delivery_mission(_task(), BASE, "px4")
    back = m.from_qgc_wpl(m.to_qgc_wpl(items, home=BASE))
    assert len(back) == len(items) + 1
    assert back[0].command == 16 and back[0].current == 1 and back[1].command == 22
    assert [b.seq for b in back] == list(range(len(back)))
    with pytest.raises(ParameterError, match="header"):
        m.from_qgc_wpl("hello\n")


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_wpl_has_exactly_one_home_line(autopilot: str, tmp_path: Path) -> None:
    # ArduPilot: a second home line makes the first take-off a waypoint and AUTO refuses
    # ("Auto: Missing Takeoff Cmd"). With or without `home`, line 0 is the only home line and
    # the rest are the uploaded items in order, read by pymavlink's MAVWPLoader.
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavwp

    items = m.build_delivery_mission(_task(dwell_s=5.0), BASE, autopilot)
    elsewhere = (45.001, 7.001)
    path = tmp_path / "d.waypoints"
    path.write_text(m.to_qgc_wpl(items, home=elsewhere))
    loader = mavwp.MAVWPLoader()
    loader.load(str(path))
    pts = loader.wpoints
    homes = [w for w in pts if w.seq == 0 or (w.frame == 0 and w.command == 16)]
    assert len(homes) == 1 and pts[0].seq == 0
    assert (pts[0].x, pts[0].y) == pytest.approx(elsewhere)
    body = items[1:] if autopilot == "ardupilot" else items
    assert [w.command for w in pts[1:]] == [i.command for i in body]
    assert pts[1].command == (m.MAV_CMD_DO_CHANGE_SPEED if autopilot == "ardupilot" else 22)
    assert [w.seq for w in pts] == list(range(len(pts)))


def test_qgc_plan_document() -> None:
    items = m.build_delivery_mission(_task(), BASE, "ardupilot")
    doc = m.to_qgc_plan(items, autopilot="ardupilot")
    text = m.plan_json(doc)  # strict JSON: NaN must have become null
    doc2 = json.loads(text)
    mis = doc2["mission"]
    assert doc2["fileType"] == "Plan" and mis["firmwareType"] == 3
    assert mis["plannedHomePosition"][:2] == list(BASE)
    assert len(mis["items"]) == len(items) - 1  # the home placeholder is not an item
    assert [q["command"] for q in mis["items"]] == [i.command for i in items[1:]]
    assert all(q["frame"] in (2, 3) for q in mis["items"])
    px4 = m.to_qgc_plan(m.build_delivery_mission(_task(), BASE, "px4"), autopilot="px4")
    assert px4["mission"]["firmwareType"] == 12
    assert px4["mission"]["items"][0]["params"][3] is None
    json.dumps(px4, allow_nan=False)
