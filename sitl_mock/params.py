"""The small parameter set each personality exposes over the MAVLink parameter protocol.

Defaults are the autopilots' documented defaults (ArduCopter 4.x and PX4 1.14 parameter
references, from memory, **unverified** unless noted) except where a delivery drone needs a
different value (marked). ``SIM_*`` parameters are the mock's own (like ArduPilot SITL's).
Integer parameters are sent C-cast in ArduPilot and byte-wise in PX4, as each stack does.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

INT32 = mavlink.MAV_PARAM_TYPE_INT32
INT16 = mavlink.MAV_PARAM_TYPE_INT16
INT8 = mavlink.MAV_PARAM_TYPE_INT8
REAL32 = mavlink.MAV_PARAM_TYPE_REAL32


@dataclass
class Param:
    name: str
    value: float
    ptype: int


#: ArduCopter parameters: (name, default, type). Speeds in cm/s, altitudes in cm.
ARDUPILOT_PARAMS: tuple[tuple[str, float, int], ...] = (
    ("SYSID_THISMAV", 1, INT16),
    ("MIS_OPTIONS", 0, INT16),  # bit 2 = ContinueAfterLand (AP_Mission.cpp)
    ("MIS_RESTART", 0, INT8),
    ("DISARM_DELAY", 10, INT8),  # landed and armed: disarm after this long, 0 = never [s]
    ("AUTO_OPTIONS", 0, INT32),  # bit 0 allow arming in AUTO, bit 1 takeoff w/o throttle
    ("WPNAV_SPEED", 1000, REAL32),  # horizontal speed in AUTO [cm/s]
    ("WPNAV_SPEED_UP", 250, REAL32),  # climb speed [cm/s]
    ("WPNAV_SPEED_DN", 150, REAL32),  # descent speed [cm/s]
    ("WPNAV_ACCEL", 250, REAL32),  # horizontal acceleration [cm/s²]
    ("WPNAV_ACCEL_Z", 100, REAL32),  # vertical acceleration [cm/s²]
    ("WPNAV_RADIUS", 200, REAL32),  # waypoint radius [cm] (reported only)
    ("LAND_SPEED", 50, INT16),  # final descent [cm/s]
    ("LAND_SPEED_HIGH", 0, INT16),  # descent above LAND_ALT_LOW, 0 = WPNAV_SPEED_DN [cm/s]
    ("LAND_ALT_LOW", 1000, INT16),  # [cm]
    ("RTL_ALT", 1500, INT32),  # [cm]
    ("RTL_SPEED", 0, INT16),  # 0 = WPNAV_SPEED [cm/s]
    ("RTL_CLIMB_MIN", 0, INT16),  # climb before the return [cm] (accepted; not flown)
    ("RTL_LOIT_TIME", 5000, INT32),  # hover over home before the descent [ms]
    ("RTL_ALT_FINAL", 0, INT16),  # 0 = land; > 0 hover there [cm]
    ("PLDP_SPEED_DN", 0, REAL32),  # payload-place descent, 0 = LAND_SPEED [cm/s]
    ("PLDP_DELAY", 0, REAL32),  # wait after release [s]
    ("BATT_CAPACITY", 3300, INT32),  # [mAh]; set from the pack at start
    ("BATT_LOW_VOLT", 10.5, REAL32),  # [V]
    ("BATT_LOW_TIMER", 10, INT8),  # [s]
    ("BATT_LOW_MAH", 0, REAL32),  # [mAh] 0 = off
    ("BATT_CRT_VOLT", 0, REAL32),  # [V] 0 = off
    ("BATT_CRT_MAH", 0, REAL32),  # [mAh]
    ("BATT_FS_LOW_ACT", 0, INT8),  # 0 none, 1 land, 2 RTL, 3/4 SmartRTL (→ RTL), 5 terminate
    ("BATT_FS_CRT_ACT", 0, INT8),
    ("SIM_SPEEDUP", 1, REAL32),  # read-only here: the simulation speed-up
    ("SIM_PLD_KG", 0, REAL32),  # mock: payload on board [kg]; setting it loads a parcel
)

#: PX4 parameters (SI units, as PX4 uses them).
PX4_PARAMS: tuple[tuple[str, float, int], ...] = (
    ("MAV_SYS_ID", 1, INT32),
    ("MPC_XY_CRUISE", 5.0, REAL32),  # mission and RTL horizontal speed [m/s]
    ("MPC_XY_VEL_MAX", 12.0, REAL32),  # caps MPC_XY_CRUISE [m/s]
    ("MPC_TKO_SPEED", 1.5, REAL32),  # take-off climb [m/s]
    ("MPC_Z_V_AUTO_UP", 3.0, REAL32),  # climb in missions [m/s]
    ("MPC_Z_VEL_MAX_UP", 3.0, REAL32),  # caps MPC_Z_V_AUTO_UP [m/s]
    ("MPC_Z_V_AUTO_DN", 1.5, REAL32),  # descent in missions [m/s]
    ("MPC_Z_VEL_MAX_DN", 1.5, REAL32),  # caps every descent, missions included [m/s]
    ("MPC_LAND_SPEED", 0.7, REAL32),  # final landing descent [m/s]
    ("MPC_LAND_ALT2", 5.0, REAL32),  # below it land at MPC_LAND_SPEED [m]
    ("MPC_ACC_HOR", 3.0, REAL32),  # [m/s²]
    ("MPC_ACC_UP_MAX", 4.0, REAL32),  # [m/s²]
    ("MIS_TAKEOFF_ALT", 2.5, REAL32),  # [m]
    ("RTL_RETURN_ALT", 30.0, REAL32),  # [m]; 30 on the real SIH (firmware default 60)
    ("RTL_DESCEND_ALT", 10.0, REAL32),  # RTL descends to it, waits RTL_LAND_DELAY [m]
    ("RTL_LAND_DELAY", 0.0, REAL32),  # [s]; −1 hovers there until told otherwise
    ("COM_DISARM_LAND", 2.0, REAL32),  # disarm this long after landing [s]
    ("BAT1_CAPACITY", -1.0, REAL32),  # [mAh]; set from the pack at start
    ("BAT1_N_CELLS", 3, INT32),
    ("BAT_LOW_THR", 0.15, REAL32),
    ("BAT_CRIT_THR", 0.07, REAL32),
    ("BAT_EMERGEN_THR", 0.05, REAL32),
    ("COM_LOW_BAT_ACT", 0, INT32),  # 0 warning, 2 land, 3 RTL at critical / land at emergency
    ("SIM_SPEEDUP", 1.0, REAL32),
    ("SIM_PLD_KG", 0.0, REAL32),
)

READ_ONLY = frozenset({"SIM_SPEEDUP", "SYSID_THISMAV", "MAV_SYS_ID"})

#: autopilot -> (its parameters, PARAM_VALUE encoded bytewise (PX4) rather than C-cast)
PARAM_SETS = {"ardupilot": (ARDUPILOT_PARAMS, False), "px4": (PX4_PARAMS, True)}


class ParamStore:
    """Ordered parameters of one personality, with the stack's wire encoding."""

    def __init__(self, autopilot: str) -> None:
        table, self.bytewise = PARAM_SETS[autopilot]
        self._params: dict[str, Param] = {n: Param(n, float(v), t) for n, v, t in table}
        self._order = [n for n, _, _ in table]

    def __contains__(self, name: str) -> bool:
        return name in self._params

    def __getitem__(self, name: str) -> float:
        return self._params[name].value

    def set(self, name: str, value: float) -> None:
        p = self._params[name]
        p.value = float(round(value)) if p.ptype != REAL32 else float(value)

    def names(self) -> list[str]:
        return list(self._order)

    def index(self, name: str) -> int:
        return self._order.index(name)

    def by_index(self, i: int) -> str | None:
        return self._order[i] if 0 <= i < len(self._order) else None

    def ptype(self, name: str) -> int:
        return self._params[name].ptype

    def encode(self, name: str) -> float:
        """Value as carried in PARAM_VALUE.param_value."""
        p = self._params[name]
        if p.ptype == REAL32 or not self.bytewise:
            return p.value
        return float(struct.unpack("<f", struct.pack("<i", int(p.value)))[0])

    def decode(self, name: str, wire_value: float, wire_type: int) -> float:
        """Value from PARAM_SET.param_value (handles PX4's byte-wise integers)."""
        if self.bytewise and wire_type in (
            INT32,
            INT16,
            INT8,
            mavlink.MAV_PARAM_TYPE_UINT8,
            mavlink.MAV_PARAM_TYPE_UINT16,
            mavlink.MAV_PARAM_TYPE_UINT32,
        ):
            return float(struct.unpack("<i", struct.pack("<f", wire_value))[0])
        return float(wire_value)
