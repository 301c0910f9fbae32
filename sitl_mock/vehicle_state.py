"""Constants shared by the vehicle modules: landed states, sensor flags, helpers (the stream
defaults are :mod:`sitl_mock.streams`)."""

from __future__ import annotations

import math
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.mission import MissionItem

ON_GROUND = mavlink.MAV_LANDED_STATE_ON_GROUND
IN_AIR = mavlink.MAV_LANDED_STATE_IN_AIR
TAKEOFF = mavlink.MAV_LANDED_STATE_TAKEOFF
LANDING = mavlink.MAV_LANDED_STATE_LANDING

FORCE_MAGIC = 21196
UINT16_MAX = 65535

SENSORS = (
    mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG
    | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mavlink.MAV_SYS_STATUS_SENSOR_GPS
    | mavlink.MAV_SYS_STATUS_SENSOR_BATTERY
)

FOREIGN_GCS = (200, 190)


def _nan_to(value: float, default: float) -> float:
    return default if value is None or math.isnan(value) else float(value)


def _asdict(item: MissionItem) -> dict[str, Any]:
    return {f: getattr(item, f) for f in item.__slots__}
