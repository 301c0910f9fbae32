"""Planned delivery task → MAVLink mission items, per autopilot, and QGC file exports.

One delivery (the paper's eq 11 profile: vertical take-off to the cruise height, cruise to the
destination, land, dwell, take off, cruise back, land) becomes the item list each autopilot
needs to fly it without a ground station in the loop:

* **ArduPilot** (Copter): seq 0 is the home placeholder (ArduPilot overwrites it), then
  ``DO_CHANGE_SPEED`` (climb) · ``NAV_TAKEOFF`` · ``DO_CHANGE_SPEED`` (out) · ``NAV_WAYPOINT``
  (destination) · ``NAV_LAND`` [· ``DO_GRIPPER`` release] [· ``NAV_DELAY`` (dwell > 0)] ·
  ``NAV_TAKEOFF`` · ``DO_CHANGE_SPEED`` (back) · ``NAV_WAYPOINT`` (home) · ``NAV_LAND``.
  Continuing after the mid-mission land needs ``MIS_OPTIONS`` bit 2 (ContinueAfterLand) and a
  following take-off (ArduPilot ``AP_Mission::continue_after_land_check_for_takeoff``);
  see :func:`delivery_params`. ArduCopter reads ``NAV_DELAY`` param1 ≤ 0 as a time of day
  (param2..4 = hour, minute, second; −1 = any), so a dwell of 0 has no ``NAV_DELAY`` at all and
  a positive dwell is param1 = seconds with param2..4 = −1. Landed in AUTO, ArduCopter
  disarms after ``DISARM_DELAY`` seconds: :func:`delivery_params` raises it above the dwell
  (and refuses a dwell it cannot hold).
  With ``release="payload_place"`` the land/dwell/take-off triple is one ``NAV_PAYLOAD_PLACE``.
* **PX4**: no placeholder; ``NAV_TAKEOFF`` · ``DO_CHANGE_SPEED`` · ``NAV_WAYPOINT`` · ``NAV_LAND``
  [· ``NAV_DELAY``] [· ``DO_GRIPPER``] · ``NAV_WAYPOINT`` (over the destination at cruise
  height) · ``DO_CHANGE_SPEED`` · ``NAV_WAYPOINT`` · ``NAV_LAND``. PX4 rejects a mission with a
  second ``NAV_TAKEOFF`` ("takeoff not first waypoint item"); the waypoint over the
  destination gives the vertical climb the profile assumes. PX4 caps every descent at
  ``MPC_Z_VEL_MAX_DN``, so :func:`delivery_params` raises it to the descent speed. Never RTL
  right after a land: "Return To Launch is disabled when vehicle is landed" (PX4
  package-delivery docs, PR #20044).

Pure: no pymavlink here (the few MAVLink numbers used are module constants, checked against
pymavlink's enums in the tests). Positions stay in degrees and metres; the wire encoding
(1e7 degrees, int32) lives only in :mod:`api.link.convert`. Geodesy: WGS-84 via geographiclib.

Modules: :mod:`~planner.mission.items` (``MissionItem``, MAVLink numbers, input checks),
:mod:`~planner.mission.geo` (geodesy), :mod:`~planner.mission.config` (``DeliveryConfig``, the
task protocol, the destination), :mod:`~planner.mission.build` (the item patterns),
:mod:`~planner.mission.params` (the autopilot parameters and the dwell/``DISARM_DELAY``/descent
rules), :mod:`~planner.mission.qgc` (QGC exports). Everything public is re-exported here.
"""

from __future__ import annotations

from planner.mission.build import (
    build_delivery_mission,
    planned_speeds_mps,
)
from planner.mission.config import (
    DeliveryConfig,
    PlannedTaskLike,
    destination_of,
)
from planner.mission.geo import (
    geodesic_distance_m,
    offset_position,
)
from planner.mission.items import (
    AUTOPILOTS,
    GRIPPER_ACTION_RELEASE,
    MAV_AUTOPILOT_ARDUPILOTMEGA,
    MAV_AUTOPILOT_PX4,
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_DO_GRIPPER,
    MAV_CMD_NAV_DELAY,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_PAYLOAD_PLACE,
    MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    MAV_FRAME_MISSION,
    SPEED_TYPE_CLIMB_SPEED,
    SPEED_TYPE_GROUNDSPEED,
    Autopilot,
    MissionItem,
)
from planner.mission.params import (
    ARDUPILOT_DISARM_DELAY_MAX_S,
    DELIVERY_PARAMS,
    DISARM_DELAY_MARGIN_S,
    MIS_OPTIONS_CONTINUE_AFTER_LAND,
    PX4_CAPS,
    delivery_params,
    descent_speed_mps,
    rtl_params,
)
from planner.mission.qgc import (
    from_qgc_wpl,
    plan_json,
    to_qgc_plan,
    to_qgc_wpl,
)

__all__ = [
    "ARDUPILOT_DISARM_DELAY_MAX_S",
    "AUTOPILOTS",
    "DELIVERY_PARAMS",
    "DISARM_DELAY_MARGIN_S",
    "GRIPPER_ACTION_RELEASE",
    "MAV_AUTOPILOT_ARDUPILOTMEGA",
    "MAV_AUTOPILOT_PX4",
    "MAV_CMD_DO_CHANGE_SPEED",
    "MAV_CMD_DO_GRIPPER",
    "MAV_CMD_NAV_DELAY",
    "MAV_CMD_NAV_LAND",
    "MAV_CMD_NAV_PAYLOAD_PLACE",
    "MAV_CMD_NAV_RETURN_TO_LAUNCH",
    "MAV_CMD_NAV_TAKEOFF",
    "MAV_CMD_NAV_WAYPOINT",
    "MAV_FRAME_GLOBAL",
    "MAV_FRAME_GLOBAL_RELATIVE_ALT",
    "MAV_FRAME_GLOBAL_RELATIVE_ALT_INT",
    "MAV_FRAME_MISSION",
    "MIS_OPTIONS_CONTINUE_AFTER_LAND",
    "PX4_CAPS",
    "SPEED_TYPE_CLIMB_SPEED",
    "SPEED_TYPE_GROUNDSPEED",
    "Autopilot",
    "DeliveryConfig",
    "MissionItem",
    "PlannedTaskLike",
    "build_delivery_mission",
    "delivery_params",
    "descent_speed_mps",
    "destination_of",
    "from_qgc_wpl",
    "geodesic_distance_m",
    "offset_position",
    "plan_json",
    "planned_speeds_mps",
    "rtl_params",
    "to_qgc_plan",
    "to_qgc_wpl",
]
