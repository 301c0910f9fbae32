"""Drone model: airframe constants, the power model (seed eqs 4–10) and the delivery profile
(eq 11, Fig 8) that turns a task into a power waveform for :mod:`planner.battery`."""

from planner.drone.airframe import (
    AIRFRAME_PRESETS,
    ARDRONE2,
    Airframe,
    airframe_from_dict,
    airframe_to_dict,
    get_airframe,
)
from planner.drone.power import (
    horizontal_power_w,
    hover_power_w,
    is_feasible_horizontal,
    is_feasible_vertical,
    max_horizontal_speed_mps,
    omega_horizontal_rad_s,
    omega_vertical_rad_s,
    rotor_power_w,
    rotor_thrust_n,
    vertical_power_w,
)
from planner.drone.profile import (
    SEGMENT_NAMES,
    DeliveryMission,
    PowerProfile,
    Segment,
    delivery_profile,
    sample_segments,
    segment_table,
)

__all__ = [
    "AIRFRAME_PRESETS",
    "ARDRONE2",
    "SEGMENT_NAMES",
    "Airframe",
    "DeliveryMission",
    "PowerProfile",
    "Segment",
    "airframe_from_dict",
    "airframe_to_dict",
    "delivery_profile",
    "get_airframe",
    "horizontal_power_w",
    "hover_power_w",
    "is_feasible_horizontal",
    "is_feasible_vertical",
    "max_horizontal_speed_mps",
    "omega_horizontal_rad_s",
    "omega_vertical_rad_s",
    "rotor_power_w",
    "rotor_thrust_n",
    "sample_segments",
    "segment_table",
    "vertical_power_w",
]
