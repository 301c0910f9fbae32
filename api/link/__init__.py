"""MAVLink link to a vehicle (pymavlink): receive loop, mission transfer, commands, SI telemetry.

Public names: :class:`VehicleLink`, :class:`TelemetrySnapshot`, :class:`LinkEvent`, and the
errors :class:`LinkError`, :class:`LinkTimeout`, :class:`CommandRejected`,
:class:`CommandDenied`, :class:`MissionRejected`, :class:`MissionMismatch`, :class:`ParamError`.
Wire units are converted in :mod:`api.link.convert` only.
"""

from api.link.connection import LinkEvent, Subscription, VehicleLink
from api.link.errors import (
    CommandDenied,
    CommandRejected,
    LinkError,
    LinkTimeout,
    MissionMismatch,
    MissionRejected,
    ParamError,
)
from api.link.telemetry import BatterySample, TelemetrySnapshot

__all__ = [
    "BatterySample",
    "CommandDenied",
    "CommandRejected",
    "LinkError",
    "LinkEvent",
    "LinkTimeout",
    "MissionMismatch",
    "MissionRejected",
    "ParamError",
    "Subscription",
    "TelemetrySnapshot",
    "VehicleLink",
]
