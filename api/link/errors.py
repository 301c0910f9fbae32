"""Typed errors of the MAVLink link. A timeout always raises :class:`LinkTimeout`."""

from __future__ import annotations

#: MAV_RESULT names (common.xml).
MAV_RESULT_NAMES = {
    0: "ACCEPTED",
    1: "TEMPORARILY_REJECTED",
    2: "DENIED",
    3: "UNSUPPORTED",
    4: "FAILED",
    5: "IN_PROGRESS",
    6: "CANCELLED",
    7: "COMMAND_LONG_ONLY",
    8: "COMMAND_INT_ONLY",
    9: "COMMAND_UNSUPPORTED_MAV_FRAME",
}

#: MAV_MISSION_RESULT names (common.xml; mavlink.md 1.5).
MAV_MISSION_RESULT_NAMES = {
    0: "ACCEPTED",
    1: "ERROR",
    2: "UNSUPPORTED_FRAME",
    3: "UNSUPPORTED",
    4: "NO_SPACE",
    5: "INVALID",
    6: "INVALID_PARAM1",
    7: "INVALID_PARAM2",
    8: "INVALID_PARAM3",
    9: "INVALID_PARAM4",
    10: "INVALID_PARAM5_X",
    11: "INVALID_PARAM6_Y",
    12: "INVALID_PARAM7",
    13: "INVALID_SEQUENCE",
    14: "DENIED",
    15: "OPERATION_CANCELLED",
}


class LinkError(Exception):
    """Any failure of the MAVLink link (connection, protocol, verification)."""


class LinkTimeout(LinkError, TimeoutError):
    """No answer within the protocol's timeout after all retries (names what was awaited)."""


class CommandRejected(LinkError):
    """A COMMAND_LONG was answered with a MAV_RESULT other than ACCEPTED.

    Attributes
    ----------
    result : int
        MAV_RESULT code; ``result_name`` is its name.
    command : int
        The MAV_CMD number.
    params : tuple of float
        The command's seven parameters as sent.
    """

    def __init__(self, result: int, command: int, params: tuple[float, ...] = ()) -> None:
        self.result = int(result)
        self.command = int(command)
        self.params = tuple(params)
        self.result_name = MAV_RESULT_NAMES.get(self.result, str(self.result))
        super().__init__(f"command {self.command} rejected: MAV_RESULT {self.result_name}")


class CommandDenied(CommandRejected):
    """A command answered ``MAV_RESULT_DENIED`` (2) or ``TEMPORARILY_REJECTED`` (1)."""


class MissionRejected(LinkError):
    """The vehicle answered a mission operation with an error MISSION_ACK.

    Attributes
    ----------
    result : int
        MAV_MISSION_RESULT code (``MISSION_ACK.type``); ``result_name`` is its name.
    operation : str
        "upload", "download" or "clear".
    """

    def __init__(self, result: int, operation: str = "upload") -> None:
        self.result = int(result)
        self.operation = operation
        self.result_name = MAV_MISSION_RESULT_NAMES.get(self.result, str(self.result))
        super().__init__(
            f"mission {operation} rejected by the vehicle: MAV_MISSION_RESULT "
            f"{self.result} ({self.result_name})"
        )


class MissionMismatch(LinkError):
    """The mission read back from the vehicle differs from the one uploaded (names the item)."""


class ParamError(LinkError):
    """A parameter could not be set or read (unknown name, or the vehicle kept another value)."""
