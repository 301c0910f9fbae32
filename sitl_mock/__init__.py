"""A simulated MAVLink multicopter (ArduPilot or PX4 personality) with a physics battery.

See ``docs/sitl_mock.md``. In-process use::

    from sitl_mock import SimConfig, SimVehicle
    with SimVehicle(SimConfig(connect="tcpin:127.0.0.1:0", speedup=20)) as veh:
        print(veh.client_url)
"""

from sitl_mock.config import BatteryStep, FaultConfig, SimConfig
from sitl_mock.mission import MissionItem
from sitl_mock.truth import TruthEvent, TruthLog, TruthSample
from sitl_mock.vehicle import SimVehicle

__all__ = [
    "BatteryStep",
    "FaultConfig",
    "MissionItem",
    "SimConfig",
    "SimVehicle",
    "TruthEvent",
    "TruthLog",
    "TruthSample",
]
