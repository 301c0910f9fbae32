"""Wire ↔ SI conversions: encode → pack → parse (pymavlink codec, in memory) → decode."""

from __future__ import annotations

import math
import os

import pytest

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mavlink2

from api.link import convert
from api.link.mission import compare
from planner.mission import build_delivery_mission


class _Fifo:
    def __init__(self) -> None:
        self.buf = bytearray()

    def write(self, data: bytes) -> None:
        self.buf += data


def _roundtrip(msg: object) -> object:
    """Pack with one MAVLink instance, parse with another: the real byte path."""
    fifo = _Fifo()
    tx = mavlink2.MAVLink(fifo, srcSystem=1, srcComponent=1)
    tx.send(msg)
    rx = mavlink2.MAVLink(None)
    out = rx.parse_buffer(bytes(fifo.buf))
    assert out is not None and len(out) == 1
    return out[0]


def _mav() -> mavlink2.MAVLink:
    return mavlink2.MAVLink(_Fifo(), srcSystem=1, srcComponent=1)


def test_battery_status_roundtrip_si() -> None:
    r = convert.BatteryReading(
        voltage_v=11.1,
        current_a=23.45,
        consumed_ah=1.234,
        remaining_frac=0.57,
        time_remaining_s=600.0,
        temperature_degc=31.5,
        charge_state=1,
        cell_voltages_v=(3.7, 3.7, 3.7),
    )
    msg = _roundtrip(_mav().battery_status_encode(**convert.battery_status_fields(r)))
    back = convert.decode_battery_status(msg)
    # Wire resolution: 1 mV per cell, 10 mA, 1 mAh, 1 %, 0.01 °C.
    assert back.voltage_v == pytest.approx(11.1, abs=3e-3)
    assert back.current_a == pytest.approx(23.45, abs=5e-3)
    assert back.consumed_ah == pytest.approx(1.234, abs=5e-4)
    assert back.remaining_frac == pytest.approx(0.57, abs=5e-3)
    assert back.time_remaining_s == 600.0 and back.charge_state == 1
    assert back.temperature_degc == pytest.approx(31.5, abs=5e-3)
    assert len(back.cell_voltages_v) == 3


def test_battery_status_sentinels_become_none() -> None:
    r = convert.BatteryReading(
        voltage_v=12.0, current_a=None, consumed_ah=None, remaining_frac=None
    )
    fields = convert.battery_status_fields(r)
    assert fields["current_battery"] == -1 and fields["battery_remaining"] == -1
    assert fields["voltages"][1:] == [convert.UINT16_MAX] * 9  # total in cell 0 (common.xml)
    back = convert.decode_battery_status(_roundtrip(_mav().battery_status_encode(**fields)))
    assert back.voltage_v == pytest.approx(12.0)
    assert back.current_a is None and back.consumed_ah is None and back.remaining_frac is None
    assert back.temperature_degc is None and back.time_remaining_s is None


def test_battery_14_cells_use_voltages_ext() -> None:
    r = convert.BatteryReading(12 * 3.8, 1.0, 0.0, 1.0, cell_voltages_v=(3.8,) * 12)
    back = convert.decode_battery_status(
        _roundtrip(_mav().battery_status_encode(**convert.battery_status_fields(r)))
    )
    assert back.voltage_v == pytest.approx(12 * 3.8, abs=1e-9 + 12e-3)
    assert len(back.cell_voltages_v) == 12


def test_sys_status_roundtrip() -> None:
    r = convert.BatteryReading(
        voltage_v=10.987, current_a=-1.5, consumed_ah=None, remaining_frac=1.0
    )
    args = dict.fromkeys(mavlink2.MAVLink_sys_status_message.fieldnames, 0)
    args.update(convert.sys_status_battery_fields(r))
    back = convert.decode_sys_status(_roundtrip(_mav().sys_status_encode(**args)))
    assert back.voltage_v == pytest.approx(10.987, abs=5e-4)
    assert back.current_a == pytest.approx(-1.5)  # charging is negative
    assert back.remaining_frac == 1.0 and back.source == "SYS_STATUS"


def test_global_position_roundtrip() -> None:
    p = convert.Position(45.1234567, -7.6543210, 321.456, 40.004, 12.34, -0.5, 3.0, 359.99, 12.5)
    back = convert.decode_global_position_int(
        _roundtrip(_mav().global_position_int_encode(**convert.global_position_int_fields(p)))
    )
    assert back.lat_deg == pytest.approx(p.lat_deg, abs=1e-7)  # 1 degE7 step
    assert back.lon_deg == pytest.approx(p.lon_deg, abs=1e-7)
    assert back.alt_amsl_m == pytest.approx(p.alt_amsl_m, abs=1e-3)  # mm
    assert back.rel_alt_m == pytest.approx(p.rel_alt_m, abs=1e-3)
    assert back.vn_mps == pytest.approx(12.34, abs=5e-3) and back.vd_mps == pytest.approx(3.0)
    assert back.heading_deg == pytest.approx(359.99, abs=5e-3)
    assert back.time_boot_s == pytest.approx(12.5)


def test_e7_encoding_reference_value() -> None:
    assert convert.e7_from_deg(69.69) == 696900000  # mavlink.md 4.1
    assert convert.deg_from_e7(-1234567890) == pytest.approx(-123.456789)


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_mission_items_roundtrip_and_compare(autopilot: str) -> None:
    from types import SimpleNamespace

    items = build_delivery_mission(
        SimpleNamespace(distance_m=600.0, speed_mps=11.3, bearing_deg=33.0), (45.0, 7.6), autopilot
    )
    back = []
    for it in items:
        fields = convert.mission_item_fields(it, 1, 1)
        back.append(
            convert.decode_mission_item(_roundtrip(_mav().mission_item_int_encode(**fields)))
        )
    assert compare(items, back, autopilot) == []
    for a, b in zip(items, back, strict=True):
        assert b.lat_deg == pytest.approx(a.lat_deg, abs=1e-7)
        assert b.param2 == pytest.approx(a.param2, rel=1e-7)  # float32 on the wire
    changed = list(back)
    changed[3 if autopilot == "ardupilot" else 1] = convert.decode_mission_item(
        _roundtrip(
            _mav().mission_item_int_encode(
                **(
                    convert.mission_item_fields(items[3 if autopilot == "ardupilot" else 1], 1, 1)
                    | {"param2": 9.0}
                )
            )
        )
    )
    diffs = compare(items, changed, autopilot)
    assert len(diffs) == 1 and "param2" in diffs[0]


def test_heartbeat_modes_both_personalities() -> None:
    hb = _roundtrip(_mav().heartbeat_encode(2, 3, 1 | 128, 3, 4))
    d = convert.decode_heartbeat(hb)
    assert (d.autopilot, d.armed, d.mode) == ("ardupilot", True, "AUTO")
    px4_mission = convert.custom_mode_of("px4", "mission")
    assert px4_mission == (4 << 16 | 4 << 24)  # px4_custom_mode.h
    d = convert.decode_heartbeat(_roundtrip(_mav().heartbeat_encode(2, 12, 1, px4_mission, 4)))
    assert (d.autopilot, d.armed, d.mode) == ("px4", False, "AUTO.MISSION")
    assert convert.set_mode_params("px4", "rtl", armed=True) == (129.0, 4.0, 5.0)
    assert convert.set_mode_params("ardupilot", "GUIDED", armed=False) == (1.0, 4.0, 0.0)
    with pytest.raises(ValueError, match="mode"):
        convert.custom_mode_of("ardupilot", "WARP")


def test_param_bytewise_roundtrip() -> None:
    # PX4 int32 bytewise; ArduPilot cast. MAV_PARAM_TYPE_INT32 = 6.
    wire = convert.encode_param_value(7, 6, bytewise=True)
    msg = _roundtrip(_mav().param_value_encode(b"MIS_OPTIONS", wire, 6, 10, 1))
    assert convert.decode_param_value(msg, bytewise=True) == ("MIS_OPTIONS", 7.0, 6)
    msg = _roundtrip(_mav().param_value_encode(b"MIS_OPTIONS", 7.0, 6, 10, 1))
    assert convert.decode_param_value(msg, bytewise=False)[1] == 7.0
    assert convert.floats_close(math.nan, math.nan) and not convert.floats_close(math.nan, 0.0)
