"""The telemetry streams of the simulated autopilots: one table of default intervals keyed by
autopilot, and the few rules around it. Every interval is in simulated seconds.

* **PX4** streams its column on the GCS link unasked. Where the row says "PX4 normal mode" the
  figure is PX4's own default for that link (``Mavlink::configure_streams_to_default``,
  ``MAVLINK_MODE_NORMAL``, in ``src/modules/mavlink/mavlink_main.cpp``).
* **ArduPilot** sends only HEARTBEAT until a client asks (as the real ArduCopter does): its
  column is the interval a SET_MESSAGE_INTERVAL with interval 0 ("default") or a
  REQUEST_DATA_STREAM gives. ArduCopter's real defaults are its ``SRn_*`` stream-rate
  parameters per group, set by the ground station; the column is an assumption (typical
  ground-station rates), not a figure from ArduPilot's code.

What the service asks for on connect is :data:`api.link.connection.DEFAULT_STREAMS_US`, the same
for both autopilots (sitl_mock does not import the service).
"""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink

_HB = mavlink.MAVLINK_MSG_ID_HEARTBEAT
_SYS = mavlink.MAVLINK_MSG_ID_SYS_STATUS
_BATT = mavlink.MAVLINK_MSG_ID_BATTERY_STATUS
_GPI = mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
_GPS = mavlink.MAVLINK_MSG_ID_GPS_RAW_INT
_HUD = mavlink.MAVLINK_MSG_ID_VFR_HUD
_MC = mavlink.MAVLINK_MSG_ID_MISSION_CURRENT
_ESS = mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE
_TIME = mavlink.MAVLINK_MSG_ID_SYSTEM_TIME
_HOME = mavlink.MAVLINK_MSG_ID_HOME_POSITION

#: Default interval [simulated s] of every streamed message: autopilot -> message id -> interval.
DEFAULT_RATES_S: dict[str, dict[int, float]] = {
    "ardupilot": {
        _HB: 1.0,  # 1 Hz: the MAVLink heartbeat service
        _SYS: 1.0,  # assumption (group EXTENDED_STATUS, SRn_EXT_STAT)
        _BATT: 1.0,  # assumption (group EXTRA3, SRn_EXTRA3); MAVLink: "around 0.5 Hz"
        _GPI: 0.25,  # assumption (group POSITION, SRn_POSITION)
        _GPS: 1.0,  # assumption (group EXTENDED_STATUS)
        _HUD: 0.5,  # assumption (group EXTRA2, SRn_EXTRA2)
        _MC: 1.0,  # MAVLink: streamed "nominally at 1Hz" (and on every change)
        _ESS: 1.0,  # assumption (group EXTENDED_STATUS)
        _TIME: 5.0,  # assumption (group EXTRA3)
    },
    "px4": {
        _HB: 1.0,  # 1 Hz: the MAVLink heartbeat service
        _SYS: 1.0,  # PX4 normal mode: 1 Hz
        _BATT: 2.0,  # PX4 normal mode: 0.5 Hz
        _GPI: 0.2,  # PX4 normal mode: 5 Hz
        _GPS: 1.0,  # PX4 normal mode: 1 Hz
        _HUD: 0.25,  # PX4 normal mode: 4 Hz
        _MC: 1.0,  # MAVLink: streamed "nominally at 1Hz" (PX4: its mission manager sends it)
        _ESS: 1.0,  # PX4 normal mode: 1 Hz
        _TIME: 1.0,  # assumption (not in PX4's normal-mode list)
        _HOME: 5.0,  # assumption; PX4 normal mode has 0.5 Hz (2 s): the mock sends it less often
    },
}

#: Messages sent once on request (MAV_CMD_REQUEST_MESSAGE), never streamed by default.
ONE_SHOT = {
    mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
    mavlink.MAVLINK_MSG_ID_HOME_POSITION,
}
#: Shortest interval a request can set [simulated s] (assumption: 50 Hz, a bound on the mock's
#: load; real autopilots cap by their loop and link rates).
MIN_INTERVAL_S = 0.02
#: Messages a stream stop request never stops.
ALWAYS_STREAMED = frozenset({_HB})


def streamable() -> set[int]:
    """Every message id either autopilot can stream [message ids]."""
    return set().union(*DEFAULT_RATES_S.values()) | {_HOME}


def requested_by_a_gcs(autopilot: str) -> dict[int, float]:
    """What a ground station asks for to get ``autopilot``'s default streams: every message of
    its column but the ones it always sends [message id -> interval s]."""
    return {m: iv for m, iv in DEFAULT_RATES_S[autopilot].items() if m not in ALWAYS_STREAMED}
