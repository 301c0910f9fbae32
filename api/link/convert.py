"""The only place that reads MAVLink fields: wire units and sentinels ↔ SI dataclasses.

Every decoder takes a pymavlink message (attribute access only) and returns a frozen dataclass in
SI units with the unit in each name; every encoder returns the keyword arguments of the
matching pymavlink ``<msg>_encode`` / ``<msg>_send`` call. "Not available" sentinels come from
the message XML (common.xml, pymavlink 2.4.50): BATTERY_STATUS ``voltages`` UINT16_MAX,
``current_battery`` −1, ``current_consumed`` −1, ``battery_remaining`` −1, ``temperature``
INT16_MAX, ``time_remaining`` 0; SYS_STATUS ``voltage_battery`` UINT16_MAX.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from typing import Any

# the flight-mode names (api.link.modes) are part of this module's API: re-exported
from api.link.modes import ARDUCOPTER_MODES as ARDUCOPTER_MODES
from api.link.modes import MAV_AUTOPILOT_ARDUPILOTMEGA as MAV_AUTOPILOT_ARDUPILOTMEGA
from api.link.modes import MAV_AUTOPILOT_INVALID as MAV_AUTOPILOT_INVALID
from api.link.modes import MAV_AUTOPILOT_PX4 as MAV_AUTOPILOT_PX4
from api.link.modes import MAV_MODE_FLAG_CUSTOM_MODE_ENABLED as MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
from api.link.modes import MAV_MODE_FLAG_SAFETY_ARMED as MAV_MODE_FLAG_SAFETY_ARMED
from api.link.modes import MODE_ALIASES as MODE_ALIASES
from api.link.modes import PX4_MODES as PX4_MODES
from api.link.modes import autopilot_name as autopilot_name
from api.link.modes import custom_mode_of as custom_mode_of
from api.link.modes import mode_name as mode_name
from api.link.modes import set_mode_params as set_mode_params
from planner.mission import MissionItem

UINT16_MAX = 65535
INT16_MAX = 32767

MAV_PARAM_TYPE_REAL32 = 9


def deg_from_e7(value: int) -> float:
    """degE7 (int32) → degrees. [deg]"""
    return int(value) * 1e-7


def e7_from_deg(value_deg: float) -> int:
    """Degrees → degE7, rounded to nearest (mavlink.md 4.1: 69.69° → 696900000)."""
    return round(value_deg * 1e7)


def m_from_mm(value: int) -> float:
    """mm → m. [m]"""
    return int(value) * 1e-3


def mm_from_m(value_m: float) -> int:
    """m → mm, rounded."""
    return round(value_m * 1e3)


@dataclass(frozen=True, slots=True)
class BatteryReading:
    """One battery message in SI. ``None`` where the vehicle reports "not available".

    Attributes
    ----------
    voltage_v : float or None
        Pack voltage (sum of cells) [V].
    current_a : float or None
        Battery current, discharge positive [A].
    consumed_ah : float or None
        Charge consumed since start [Ah].
    remaining_frac : float or None
        Autopilot's remaining-capacity estimate, 0–1 [-].
    time_remaining_s : float or None
        Autopilot's remaining-time estimate [s].
    temperature_degc : float or None
        Battery temperature [°C].
    charge_state : int
        MAV_BATTERY_CHARGE_STATE (0 undefined, 1 OK, 2 LOW, 3 CRITICAL, ...).
    cell_voltages_v : tuple of float
        Cell voltages [V] (one total when cells are unknown).
    battery_id : int
        Instance number.
    source : str
        "BATTERY_STATUS" or "SYS_STATUS".
    """

    voltage_v: float | None
    current_a: float | None
    consumed_ah: float | None
    remaining_frac: float | None
    time_remaining_s: float | None = None
    temperature_degc: float | None = None
    charge_state: int = 0
    cell_voltages_v: tuple[float, ...] = ()
    battery_id: int = 0
    source: str = "BATTERY_STATUS"


def decode_battery_status(msg: Any) -> BatteryReading:
    """BATTERY_STATUS (147) → :class:`BatteryReading` (mV, cA, mAh, %, cdegC → SI)."""
    cells: list[float] = []
    for mv in list(msg.voltages):
        if int(mv) == UINT16_MAX:
            break
        cells.append(int(mv) * 1e-3)
    for mv in list(getattr(msg, "voltages_ext", ()) or ()):
        if int(mv) in (0, UINT16_MAX):  # 0 = not supported (ext field)
            break
        cells.append(int(mv) * 1e-3)
    cur = int(msg.current_battery)
    used = int(msg.current_consumed)
    rem = int(msg.battery_remaining)
    temp = int(msg.temperature)
    tr = int(getattr(msg, "time_remaining", 0) or 0)
    return BatteryReading(
        voltage_v=sum(cells) if cells else None,
        current_a=None if cur == -1 else cur * 1e-2,
        consumed_ah=None if used == -1 else used * 1e-3,
        remaining_frac=None if rem == -1 else rem / 100.0,
        time_remaining_s=None if tr == 0 else float(tr),
        temperature_degc=None if temp == INT16_MAX else temp * 1e-2,
        charge_state=int(getattr(msg, "charge_state", 0) or 0),
        cell_voltages_v=tuple(cells),
        battery_id=int(msg.id),
        source="BATTERY_STATUS",
    )


def battery_status_fields(r: BatteryReading, *, n_cells: int | None = None) -> dict[str, Any]:
    """Keyword arguments of ``battery_status_encode`` for a reading (SI → mV, cA, mAh, %).

    With ``n_cells`` the pack voltage is split evenly over that many cells; by default the
    cell tuple is used, or the total goes in cell 0 (common.xml).
    """
    if r.cell_voltages_v:
        cells_v = list(r.cell_voltages_v)
    elif r.voltage_v is None:
        cells_v = []
    elif n_cells:
        cells_v = [r.voltage_v / n_cells] * n_cells
    else:
        cells_v = [r.voltage_v]
    mv = [round(v * 1e3) for v in cells_v[:10]]
    ext = [round(v * 1e3) for v in cells_v[10:14]]
    return {
        "id": r.battery_id,
        "battery_function": 0,
        "type": 1,
        "temperature": INT16_MAX if r.temperature_degc is None else round(r.temperature_degc * 100),
        "voltages": mv + [UINT16_MAX] * (10 - len(mv)),
        "current_battery": -1 if r.current_a is None else round(r.current_a * 100),
        "current_consumed": -1 if r.consumed_ah is None else round(r.consumed_ah * 1e3),
        "energy_consumed": -1,
        "battery_remaining": -1 if r.remaining_frac is None else round(r.remaining_frac * 100),
        "time_remaining": 0 if r.time_remaining_s is None else round(r.time_remaining_s),
        "charge_state": r.charge_state,
        "voltages_ext": ext + [0] * (4 - len(ext)),
    }


def decode_sys_status(msg: Any) -> BatteryReading:
    """SYS_STATUS (1) battery fields → :class:`BatteryReading` (voltage, current, % only)."""
    mv = int(msg.voltage_battery)
    cur = int(msg.current_battery)
    rem = int(msg.battery_remaining)
    v = None if mv == UINT16_MAX else mv * 1e-3
    return BatteryReading(
        voltage_v=v,
        current_a=None if cur == -1 else cur * 1e-2,
        consumed_ah=None,
        remaining_frac=None if rem == -1 else rem / 100.0,
        cell_voltages_v=() if v is None else (v,),
        source="SYS_STATUS",
    )


def sys_status_battery_fields(r: BatteryReading) -> dict[str, int]:
    """The battery fields of ``sys_status_encode`` for a reading."""
    return {
        "voltage_battery": UINT16_MAX if r.voltage_v is None else round(r.voltage_v * 1e3),
        "current_battery": -1 if r.current_a is None else round(r.current_a * 100),
        "battery_remaining": -1 if r.remaining_frac is None else round(r.remaining_frac * 100),
    }


@dataclass(frozen=True, slots=True)
class Position:
    """GLOBAL_POSITION_INT in SI: degrees, metres, m/s (north, east, down)."""

    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    rel_alt_m: float
    vn_mps: float
    ve_mps: float
    vd_mps: float
    heading_deg: float | None
    time_boot_s: float


def decode_global_position_int(msg: Any) -> Position:
    """GLOBAL_POSITION_INT (33): degE7, mm, cm/s, cdeg (UINT16_MAX = unknown) → SI."""
    hdg = int(msg.hdg)
    return Position(
        lat_deg=deg_from_e7(msg.lat),
        lon_deg=deg_from_e7(msg.lon),
        alt_amsl_m=m_from_mm(msg.alt),
        rel_alt_m=m_from_mm(msg.relative_alt),
        vn_mps=int(msg.vx) * 1e-2,
        ve_mps=int(msg.vy) * 1e-2,
        vd_mps=int(msg.vz) * 1e-2,
        heading_deg=None if hdg == UINT16_MAX else hdg * 1e-2,
        time_boot_s=int(msg.time_boot_ms) * 1e-3,
    )


def global_position_int_fields(p: Position) -> dict[str, int]:
    """Keyword arguments of ``global_position_int_encode`` for a position."""
    return {
        "time_boot_ms": round(p.time_boot_s * 1e3),
        "lat": e7_from_deg(p.lat_deg),
        "lon": e7_from_deg(p.lon_deg),
        "alt": mm_from_m(p.alt_amsl_m),
        "relative_alt": mm_from_m(p.rel_alt_m),
        "vx": round(p.vn_mps * 100),
        "vy": round(p.ve_mps * 100),
        "vz": round(p.vd_mps * 100),
        "hdg": UINT16_MAX if p.heading_deg is None else round(p.heading_deg * 100) % 36000,
    }


@dataclass(frozen=True, slots=True)
class Home:
    """HOME_POSITION (242) in degrees and metres AMSL."""

    lat_deg: float
    lon_deg: float
    alt_amsl_m: float


def decode_home_position(msg: Any) -> Home:
    """HOME_POSITION: degE7, mm → SI."""
    return Home(deg_from_e7(msg.latitude), deg_from_e7(msg.longitude), m_from_mm(msg.altitude))


@dataclass(frozen=True, slots=True)
class Heartbeat:
    """A vehicle HEARTBEAT decoded: personality, armed state and mode name."""

    autopilot: str | None  # "ardupilot", "px4" or None (other)
    mav_type: int
    armed: bool
    custom_mode: int
    mode: str
    system_status: int


def decode_heartbeat(msg: Any) -> Heartbeat:
    """HEARTBEAT (0) → personality, armed flag, custom mode and its name."""
    ap = autopilot_name(int(msg.autopilot))
    cm = int(msg.custom_mode)
    return Heartbeat(
        autopilot=ap,
        mav_type=int(msg.type),
        armed=bool(int(msg.base_mode) & MAV_MODE_FLAG_SAFETY_ARMED),
        custom_mode=cm,
        mode=mode_name(ap, cm),
        system_status=int(msg.system_status),
    )


def mission_item_fields(
    item: MissionItem, target_system: int, target_component: int
) -> dict[str, Any]:
    """Keyword arguments of ``mission_item_int_encode`` (degrees → degE7 in x, y)."""
    return {
        "target_system": target_system,
        "target_component": target_component,
        "seq": item.seq,
        "frame": item.frame,
        "command": item.command,
        "current": item.current,
        "autocontinue": item.autocontinue,
        "param1": item.param1,
        "param2": item.param2,
        "param3": item.param3,
        "param4": item.param4,
        "x": e7_from_deg(item.lat_deg),
        "y": e7_from_deg(item.lon_deg),
        "z": item.alt_m,
        "mission_type": 0,
    }


def decode_mission_item(msg: Any) -> MissionItem:
    """MISSION_ITEM_INT (73, degE7) or legacy MISSION_ITEM (39, float degrees) → item."""
    is_int = msg.get_type() == "MISSION_ITEM_INT"
    lat = deg_from_e7(msg.x) if is_int else float(msg.x)
    lon = deg_from_e7(msg.y) if is_int else float(msg.y)
    return MissionItem(
        seq=int(msg.seq),
        frame=int(msg.frame),
        command=int(msg.command),
        current=1 if int(msg.current) else 0,
        autocontinue=1 if int(msg.autocontinue) else 0,
        param1=float(msg.param1),
        param2=float(msg.param2),
        param3=float(msg.param3),
        param4=float(msg.param4),
        lat_deg=lat,
        lon_deg=lon,
        alt_m=float(msg.z),
    )


@dataclass(frozen=True, slots=True)
class MissionProgress:
    """MISSION_CURRENT (42): current item, total and state (mavlink.md 1.1)."""

    seq: int
    total: int | None
    mission_state: int


def decode_mission_current(msg: Any) -> MissionProgress:
    """MISSION_CURRENT: ``total`` UINT16_MAX/0 → None (no mission or not reported)."""
    total = int(getattr(msg, "total", 0) or 0)
    return MissionProgress(
        seq=int(msg.seq),
        total=None if total in (0, UINT16_MAX) else total,
        mission_state=int(getattr(msg, "mission_state", 0) or 0),
    )


def _is_int_param(param_type: int) -> bool:
    return 1 <= param_type <= 8  # MAV_PARAM_TYPE_UINT8 … INT64


def decode_param_value(msg: Any, *, bytewise: bool) -> tuple[str, float, int]:
    """PARAM_VALUE → (name, value, param_type).

    ArduPilot sends integer parameters cast to float ("C cast"); PX4 sends them bytewise in
    the float's bytes (parameter protocol, ``PARAM_ENCODE_BYTEWISE`` capability).
    """
    raw = msg.param_id
    name = raw.decode("ascii", "replace") if isinstance(raw, bytes) else str(raw)
    name = name.rstrip("\x00")
    ptype = int(msg.param_type)
    value = float(msg.param_value)
    if bytewise and _is_int_param(ptype):
        value = float(struct.unpack("<i", struct.pack("<f", value))[0])
    return name, value, ptype


def encode_param_value(value: float, param_type: int, *, bytewise: bool) -> float:
    """The float to put in PARAM_SET.param_value (inverse of :func:`decode_param_value`)."""
    if bytewise and _is_int_param(param_type):
        if not float(value).is_integer():
            raise ValueError(f"value: integer parameter needs an integer, got {value}")
        return float(struct.unpack("<f", struct.pack("<i", int(value)))[0])
    return float(value)


def statustext_of(msg: Any) -> tuple[int, str]:
    """STATUSTEXT → (severity, text)."""
    raw = msg.text
    text = raw.decode("utf-8", "replace") if isinstance(raw, bytes) else str(raw)
    return int(msg.severity), text.rstrip("\x00")


def floats_close(a: float, b: float, *, rel: float = 1e-5, abs_: float = 1e-4) -> bool:
    """Tolerant float compare that treats NaN == NaN (ArduPilot stores some params rounded)."""
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return math.isclose(a, b, rel_tol=rel, abs_tol=abs_)
