"""Mission items and the vehicle side of the MAVLink mission protocol, per personality.

ArduPilot (``libraries/GCS_MAVLink/MissionItemProtocol.cpp``): requests items with
MISSION_REQUEST (40); an item out of sequence is answered with MISSION_ACK(INVALID_SEQUENCE)
and the upload goes on; another sender (sysid/compid) during an upload gets DENIED, and so
do downloads during an upload; the pending request is repeated every 1 s; after 8 s without
progress the upload is cancelled (OPERATION_CANCELLED). Seq 0 is home.

PX4 (``src/modules/mavlink/mavlink_mission.cpp``): requests with MISSION_REQUEST_INT (51); an
item out of sequence is ignored (the expected one is requested again); another partner gets
MAV_MISSION_ERROR; a repeated last item after completion is acknowledged again; the request is
repeated every 250 ms and the transfer is abandoned after 5 s. Unknown commands are rejected
with UNSUPPORTED at upload.

In both personalities an upload replaces the mission only when complete (atomic staging);
real ArduPilot writes items in place (see docs/sitl_mock.md, "Differences").
Protocol timers run on wall time (the link is real even when the simulation is sped up).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

# Commands the executor understands (others: ArduPilot accepts and skips, PX4 rejects).
NAV_WAYPOINT = mavlink.MAV_CMD_NAV_WAYPOINT
NAV_LOITER_TIME = mavlink.MAV_CMD_NAV_LOITER_TIME
NAV_RETURN_TO_LAUNCH = mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH
NAV_LAND = mavlink.MAV_CMD_NAV_LAND
NAV_TAKEOFF = mavlink.MAV_CMD_NAV_TAKEOFF
NAV_DELAY = mavlink.MAV_CMD_NAV_DELAY
NAV_PAYLOAD_PLACE = mavlink.MAV_CMD_NAV_PAYLOAD_PLACE
DO_CHANGE_SPEED = mavlink.MAV_CMD_DO_CHANGE_SPEED
DO_GRIPPER = mavlink.MAV_CMD_DO_GRIPPER
DO_JUMP = mavlink.MAV_CMD_DO_JUMP
DO_AUX_FUNCTION = 218

PX4_SUPPORTED = frozenset(
    {
        NAV_WAYPOINT,
        NAV_LOITER_TIME,
        NAV_RETURN_TO_LAUNCH,
        NAV_LAND,
        NAV_TAKEOFF,
        NAV_DELAY,
        DO_CHANGE_SPEED,
        DO_GRIPPER,
        DO_JUMP,
        mavlink.MAV_CMD_NAV_LOITER_UNLIM,
        mavlink.MAV_CMD_DO_SET_SERVO,
        mavlink.MAV_CMD_DO_LAND_START,
    }
)

#: Frames with a global position (alt relative / AMSL / terrain) and the "no position" frame.
GLOBAL_FRAMES = frozenset({0, 3, 5, 6, 10, 11})
MISSION_FRAME = 2

#: Protocol timers [wall s].
AP_RETRY_S, AP_TIMEOUT_S = 1.0, 8.0
PX4_RETRY_S, PX4_TIMEOUT_S = 0.25, 5.0
MAX_ITEMS = 700  # ArduCopter on a typical board stores several hundred; assumption


def is_nav(command: int) -> bool:
    """MAV_CMD_NAV_* (ids below 100, as in ArduPilot's AP_Mission::is_nav_cmd)."""
    return command < int(mavlink.MAV_CMD_NAV_LAST)


@dataclass(frozen=True, slots=True)
class MissionItem:
    """One stored mission item in MISSION_ITEM_INT encoding (x, y in degE7 for global frames)."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int = 0

    @classmethod
    def from_msg(cls, msg: Any) -> MissionItem:
        if msg.get_type() == "MISSION_ITEM":  # legacy float encoding
            frame = int(msg.frame)
            if frame in GLOBAL_FRAMES:
                x, y = round(msg.x * 1e7), round(msg.y * 1e7)
            else:
                x, y = round(msg.x * 1e4), round(msg.y * 1e4)
        else:
            frame, x, y = int(msg.frame), int(msg.x), int(msg.y)
        return cls(
            seq=int(msg.seq),
            frame=frame,
            command=int(msg.command),
            current=int(msg.current),
            autocontinue=int(msg.autocontinue),
            param1=float(msg.param1),
            param2=float(msg.param2),
            param3=float(msg.param3),
            param4=float(msg.param4),
            x=x,
            y=y,
            z=float(msg.z),
            mission_type=int(getattr(msg, "mission_type", 0)),
        )

    @property
    def lat_deg(self) -> float:
        return self.x * 1e-7

    @property
    def lon_deg(self) -> float:
        return self.y * 1e-7


def validate_item(item: MissionItem, autopilot: str) -> int:
    """MAV_MISSION_RESULT for one received item (ACCEPTED if it may be stored)."""
    if item.frame in GLOBAL_FRAMES:
        if not -900_000_000 <= item.x <= 900_000_000:
            return int(mavlink.MAV_MISSION_INVALID_PARAM5_X)
        if not -1_800_000_000 <= item.y <= 1_800_000_000:
            return int(mavlink.MAV_MISSION_INVALID_PARAM6_Y)
    elif (
        item.frame != MISSION_FRAME
        and is_nav(item.command)
        and item.command != NAV_DELAY
        and item.command != NAV_RETURN_TO_LAUNCH
    ):
        return int(mavlink.MAV_MISSION_UNSUPPORTED_FRAME)
    if not math.isfinite(item.z) and item.frame in GLOBAL_FRAMES:
        return int(mavlink.MAV_MISSION_INVALID_PARAM7)
    if autopilot == "px4" and item.command not in PX4_SUPPORTED:
        return int(mavlink.MAV_MISSION_UNSUPPORTED)
    return int(mavlink.MAV_MISSION_ACCEPTED)


class MissionProtocol:
    """Vehicle end of upload / download / clear for ``mission_type`` MISSION.

    Parameters
    ----------
    autopilot
        ``"ardupilot"`` or ``"px4"``.
    codec
        The vehicle's pymavlink codec (``*_send`` methods).
    get_items
        Returns the stored mission as the vehicle reports it (ArduPilot: home at seq 0).
    commit
        Called with the complete new item list when an upload succeeds; returns a
        MAV_MISSION_RESULT (ACCEPTED, or e.g. DENIED).
    can_clear
        Returns whether a MISSION_CLEAR_ALL is allowed now.
    clear
        Clears the mission.
    on_event
        Receives (kind, detail) for the truth log.
    """

    def __init__(
        self,
        autopilot: str,
        codec: Any,
        get_items: Callable[[], list[MissionItem]],
        commit: Callable[[list[MissionItem]], int],
        can_clear: Callable[[], bool],
        clear: Callable[[], None],
        on_event: Callable[[str, str], None],
        statustext: Callable[[int, str], None],
    ) -> None:
        self.ap = autopilot == "ardupilot"
        self.autopilot = autopilot
        self.codec = codec
        self._get_items = get_items
        self._commit = commit
        self._can_clear = can_clear
        self._clear = clear
        self._event = on_event
        self._statustext = statustext
        self.retry_s = AP_RETRY_S if self.ap else PX4_RETRY_S
        self.timeout_s = AP_TIMEOUT_S if self.ap else PX4_TIMEOUT_S
        self.receiving = False
        self.partner: tuple[int, int] = (0, 0)
        self._count = 0
        self._next = 0
        self._staged: list[MissionItem] = []
        self._last_request = 0.0
        self._last_progress = 0.0
        self._last_done: tuple[tuple[int, int], int] | None = None  # PX4 duplicate-last-item ack
        self.stats = {"uploads_accepted": 0, "uploads_failed": 0, "nacks": 0}

    # -- helpers -----------------------------------------------------------------------------
    def _ack(self, dest: tuple[int, int], result: int, mission_type: int = 0) -> None:
        self.codec.mission_ack_send(dest[0], dest[1], result, mission_type)
        if result != mavlink.MAV_MISSION_ACCEPTED:
            self.stats["nacks"] += 1

    def _request(self) -> None:
        if self.ap:
            self.codec.mission_request_send(self.partner[0], self.partner[1], self._next, 0)
        else:
            self.codec.mission_request_int_send(self.partner[0], self.partner[1], self._next, 0)
        self._last_request = time.monotonic()

    def _finish(self) -> None:
        self.receiving = False
        self._staged = []

    # -- upload ------------------------------------------------------------------------------
    def handle_count(self, src: tuple[int, int], count: int, mission_type: int) -> None:
        if mission_type != mavlink.MAV_MISSION_TYPE_MISSION:
            self._ack(src, mavlink.MAV_MISSION_UNSUPPORTED, mission_type)
            return
        if self.receiving:
            if src != self.partner:
                # ArduPilot: "reject another upload until" done; PX4: "Request from another
                # partner while receiving" -> MAV_MISSION_ERROR.
                self._event(
                    "mission_denied",
                    f"second uploader {src} while receiving from {self.partner}",
                )
                self._ack(src, mavlink.MAV_MISSION_DENIED if self.ap else mavlink.MAV_MISSION_ERROR)
                return
            if not self.ap and self._next > 0:
                self._statustext(mavlink.MAV_SEVERITY_CRITICAL, "WPM: REJ. CMD: Busy")
                self._ack(src, mavlink.MAV_MISSION_ERROR)
                return
            # same partner restarts (ArduPilot) or repeats the count (PX4, request lost)
        if count > MAX_ITEMS:
            self._ack(src, mavlink.MAV_MISSION_NO_SPACE)
            if self.ap:
                self._statustext(
                    mavlink.MAV_SEVERITY_WARNING, f"Only {MAX_ITEMS} items are supported"
                )
            return
        if count == 0:
            result = self._commit([])
            self._ack(src, result)
            return
        self.receiving = True
        self.partner = src
        self._count = count
        self._next = 0
        self._staged = []
        self._last_progress = time.monotonic()
        self._last_done = None
        self._request()

    def handle_item(self, src: tuple[int, int], msg: Any) -> None:
        item = MissionItem.from_msg(msg)
        if item.mission_type != mavlink.MAV_MISSION_TYPE_MISSION:
            self._ack(src, mavlink.MAV_MISSION_UNSUPPORTED, item.mission_type)
            return
        if not self.receiving:
            if not self.ap and self._last_done == (src, item.seq):
                self._ack(src, mavlink.MAV_MISSION_ACCEPTED)  # GCS missed our final ack
            elif not self.ap:
                self._statustext(mavlink.MAV_SEVERITY_CRITICAL, "IGN MISSION_ITEM: No transfer")
                self._ack(src, mavlink.MAV_MISSION_ERROR)
            # ArduPilot: items outside a transfer are ignored (no link to answer on)
            return
        if src != self.partner:
            if self.ap:
                self._ack(src, mavlink.MAV_MISSION_DENIED)
            else:
                self._statustext(
                    mavlink.MAV_SEVERITY_CRITICAL, "REJ. MIS ITEM: partner id mismatch"
                )
            return
        if item.seq != self._next:
            if self.ap:
                self._ack(src, mavlink.MAV_MISSION_INVALID_SEQUENCE)
            self._event(
                "mission_item_out_of_sequence", f"got seq {item.seq}, expected {self._next}"
            )
            return
        result = validate_item(item, self.autopilot)
        if result != mavlink.MAV_MISSION_ACCEPTED:
            self._ack(src, result)
            self._event(
                "mission_rejected", f"item {item.seq} command {item.command}: result {result}"
            )
            self.stats["uploads_failed"] += 1
            self._finish()
            return
        self._staged.append(item)
        self._next += 1
        self._last_progress = time.monotonic()
        if self._next >= self._count:
            items = self._staged
            self._finish()
            result = self._commit(items)
            self._ack(src, result)
            if result == mavlink.MAV_MISSION_ACCEPTED:
                self.stats["uploads_accepted"] += 1
                self._last_done = (src, item.seq)
                if self.ap:
                    self._statustext(mavlink.MAV_SEVERITY_INFO, "Flight plan received")
            else:
                self.stats["uploads_failed"] += 1
            return
        self._request()

    def update(self) -> None:
        """Re-request the pending item, or give up after the protocol timeout."""
        if not self.receiving:
            return
        now = time.monotonic()
        if now - self._last_progress > self.timeout_s:
            self._finish()
            self.stats["uploads_failed"] += 1
            self._event("mission_upload_timeout", f"partner {self.partner}")
            if self.ap:
                self._statustext(mavlink.MAV_SEVERITY_WARNING, "Mission upload timeout")
                self._ack(self.partner, mavlink.MAV_MISSION_OPERATION_CANCELLED)
            return
        if now - self._last_request > self.retry_s:
            self._request()

    def start_foreign_upload(self, src: tuple[int, int], count: int) -> None:
        """Fault: another GCS starts an upload and falls silent (holds the transfer lock)."""
        if not self.receiving:
            self.handle_count(src, count, 0)

    # -- download / clear -------------------------------------------------------------------
    def handle_request_list(self, src: tuple[int, int], mission_type: int) -> None:
        if self.receiving:
            self._ack(
                src,
                mavlink.MAV_MISSION_DENIED if self.ap else mavlink.MAV_MISSION_ERROR,
                mission_type,
            )
            return
        n = len(self._get_items()) if mission_type == mavlink.MAV_MISSION_TYPE_MISSION else 0
        self.codec.mission_count_send(src[0], src[1], n, mission_type)

    def handle_request(
        self, src: tuple[int, int], seq: int, mission_type: int, as_int: bool
    ) -> None:
        if self.receiving:
            self._ack(
                src,
                mavlink.MAV_MISSION_DENIED if self.ap else mavlink.MAV_MISSION_ERROR,
                mission_type,
            )
            return
        items = self._get_items() if mission_type == mavlink.MAV_MISSION_TYPE_MISSION else []
        if not 0 <= seq < len(items):
            if self.ap:
                self.codec.mission_count_send(src[0], src[1], len(items), mission_type)
            self._ack(
                src,
                mavlink.MAV_MISSION_INVALID_SEQUENCE if not self.ap else mavlink.MAV_MISSION_ERROR,
                mission_type,
            )
            return
        it = items[seq]
        if as_int:
            self.codec.mission_item_int_send(
                src[0],
                src[1],
                it.seq,
                it.frame,
                it.command,
                it.current,
                it.autocontinue,
                it.param1,
                it.param2,
                it.param3,
                it.param4,
                it.x,
                it.y,
                it.z,
                it.mission_type,
            )
        else:
            scale = 1e-7 if it.frame in GLOBAL_FRAMES else 1e-4
            self.codec.mission_item_send(
                src[0],
                src[1],
                it.seq,
                it.frame,
                it.command,
                it.current,
                it.autocontinue,
                it.param1,
                it.param2,
                it.param3,
                it.param4,
                it.x * scale,
                it.y * scale,
                it.z,
                it.mission_type,
            )

    def handle_clear_all(self, src: tuple[int, int], mission_type: int) -> None:
        if mission_type not in (mavlink.MAV_MISSION_TYPE_MISSION, mavlink.MAV_MISSION_TYPE_ALL):
            self._ack(src, mavlink.MAV_MISSION_ACCEPTED, mission_type)  # nothing stored
            return
        if self.receiving or not self._can_clear():
            if not self.ap:
                self._statustext(mavlink.MAV_SEVERITY_CRITICAL, "WPM: IGN CLEAR CMD: Busy")
            self._ack(src, mavlink.MAV_MISSION_ERROR, mission_type)
            self._event("mission_clear_refused", "")
            return
        self._clear()
        self._ack(src, mavlink.MAV_MISSION_ACCEPTED, mission_type)
