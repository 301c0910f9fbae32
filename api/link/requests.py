"""Requests a :class:`~api.link.connection.VehicleLink` makes of the vehicle: commands (with
their COMMAND_ACK), arming and modes, parameters and the mission transfer.

Every request has a timeout and a bounded number of retries, and a timeout always raises
:class:`~api.link.errors.LinkTimeout`.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterable, Sequence
from typing import TYPE_CHECKING, Any, cast

from api.link import convert
from api.link.errors import CommandDenied, CommandRejected, LinkError, LinkTimeout, ParamError
from api.link.telemetry import TelemetrySnapshot, TelemetryState
from planner.mission import MissionItem

if TYPE_CHECKING:
    from api.link.connection import VehicleLink
    from api.link.subscription import Subscription

log = logging.getLogger(__name__)
log.addHandler(logging.NullHandler())

MAV_CMD_DO_SET_MODE = 176
MAV_CMD_DO_SET_MISSION_CURRENT = 224
MAV_CMD_MISSION_START = 300
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_TEMPORARILY_REJECTED = 1
MAV_RESULT_DENIED = 2
MAV_RESULT_IN_PROGRESS = 5


class LinkRequests:
    """The request methods of :class:`~api.link.connection.VehicleLink` (a mixin over its
    ``send``, ``subscribe``, ``snapshot``, ``telemetry`` and retry settings)."""

    if TYPE_CHECKING:  # provided by VehicleLink
        retry_timeout_s: float
        max_retries: int
        closed: bool
        telemetry: TelemetryState
        _param_types: dict[str, int]

        @property
        def autopilot(self) -> str | None: ...

        def send(self, method: str, *args: Any, **kwargs: Any) -> None: ...

        def subscribe(
            self, types: Iterable[str], pred: Callable[[Any], bool] | None = None
        ) -> Subscription: ...

        def snapshot(self) -> TelemetrySnapshot: ...

        def _target(self) -> tuple[int, int]: ...

    # ----------------------------------------------------------------- commands

    def send_command(
        self,
        command: int,
        *params: float,
        wait: bool = True,
        timeout_s: float | None = None,
    ) -> int:
        """COMMAND_LONG with up to 7 params; resend until COMMAND_ACK (MAVSDK: 4 sends).

        Returns the MAV_RESULT (0) when accepted.

        Raises
        ------
        CommandDenied
            MAV_RESULT DENIED or TEMPORARILY_REJECTED.
        CommandRejected
            Any other non-accepted result (UNSUPPORTED, FAILED, ...).
        LinkTimeout
            No COMMAND_ACK after all sends.
        """
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        if len(p) != 7:
            raise ValueError("params: at most 7 command parameters")
        ts, tc = self._target()
        if not wait:
            self.send("command_long_send", ts, tc, command, 0, *p)
            return MAV_RESULT_ACCEPTED
        per_try = timeout_s if timeout_s is not None else self.retry_timeout_s
        with self.subscribe(["COMMAND_ACK"], lambda m: int(m.command) == command) as sub:
            for confirmation in range(max(self.max_retries, 1)):
                self.send("command_long_send", ts, tc, command, min(confirmation, 255), *p)
                deadline = time.monotonic() + per_try
                while True:
                    left = deadline - time.monotonic()
                    if left <= 0:
                        break
                    try:
                        ack = sub.get(left, f"COMMAND_ACK for command {command}")
                    except LinkTimeout:
                        break
                    result = int(ack.result)
                    if result == MAV_RESULT_IN_PROGRESS:
                        deadline = time.monotonic() + per_try
                        continue
                    if result == MAV_RESULT_ACCEPTED:
                        return result
                    if result in (MAV_RESULT_DENIED, MAV_RESULT_TEMPORARILY_REJECTED):
                        raise CommandDenied(result, command, tuple(p))
                    raise CommandRejected(result, command, tuple(p))
        raise LinkTimeout(
            f"no COMMAND_ACK for command {command} after {max(self.max_retries, 1)} sends"
        )

    def wait_for(
        self, cond: Callable[[TelemetrySnapshot], bool], timeout_s: float, what: str
    ) -> TelemetrySnapshot:
        """Poll the snapshot until ``cond`` holds; LinkTimeout after ``timeout_s`` [wall s]."""
        deadline = time.monotonic() + timeout_s
        while True:
            snap = self.snapshot()
            if cond(snap):
                return snap
            if time.monotonic() > deadline:
                raise LinkTimeout(f"{what} not seen within {timeout_s:.1f} s")
            if self.closed:
                raise LinkError(f"link closed while waiting for {what}")
            time.sleep(0.01)

    def arm(self, *, force: bool = False, timeout_s: float = 5.0) -> None:
        """MAV_CMD_COMPONENT_ARM_DISARM(1), then wait for the armed flag in HEARTBEAT."""
        self.send_command(MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196 if force else 0)
        self.wait_for(lambda s: bool(s.armed), timeout_s, "armed heartbeat")

    def disarm(self, *, force: bool = False) -> None:
        """MAV_CMD_COMPONENT_ARM_DISARM(0)."""
        self.send_command(MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196 if force else 0)

    def set_mode(self, name: str, *, timeout_s: float = 5.0) -> None:
        """MAV_CMD_DO_SET_MODE for a mode name (ArduCopter or PX4) or a generic alias
        ("mission", "rtl", "land", "hold"); waits until the heartbeat shows it."""
        ap = self.autopilot
        if ap is None:
            raise LinkError("autopilot personality unknown (no heartbeat yet)")
        want = convert.custom_mode_of(ap, name)
        armed = bool(self.snapshot().armed)
        self.send_command(MAV_CMD_DO_SET_MODE, *convert.set_mode_params(ap, name, armed=armed))
        want_name = convert.mode_name(ap, want)
        self.wait_for(lambda s: s.mode == want_name, timeout_s, f"mode {want_name}")

    def start_mission(self, first_seq: int | None = None) -> None:
        """Arm and start the uploaded mission the way each autopilot needs it.

        ArduPilot: GUIDED → arm → AUTO → MAV_CMD_MISSION_START (needs ``auto_armed``).
        PX4: DO_SET_MODE AUTO.MISSION → arm (mavlink.md section 2).
        """
        ap = self.autopilot
        start = first_seq if first_seq is not None else (1 if ap == "ardupilot" else 0)
        self.telemetry.reset_reached()
        try:
            self.send_command(MAV_CMD_DO_SET_MISSION_CURRENT, start, 1)
        except CommandRejected as exc:
            log.info("DO_SET_MISSION_CURRENT not accepted (%s); relying on mission start", exc)
        if ap == "ardupilot":
            if not self.snapshot().armed:
                self.set_mode("GUIDED")
                self.arm()
            self.set_mode("AUTO")
            self.send_command(MAV_CMD_MISSION_START, 0, 0)
        else:
            # Mode first, then arm: an armed PX4 idling on the ground auto-disarms
            # (COM_DISARM_PRFLT); arming in AUTO.MISSION starts the mission.
            self.set_mode("AUTO.MISSION")
            if not self.snapshot().armed:
                self.arm()

    def rtl(self) -> None:
        """Return to launch (mode RTL / AUTO.RTL)."""
        self.set_mode("rtl")

    def land(self) -> None:
        """Land here (mode LAND / AUTO.LAND)."""
        self.set_mode("land")

    # ----------------------------------------------------------------- parameters

    @property
    def _bytewise(self) -> bool:
        return self.autopilot == "px4"

    def get_param(self, name: str) -> float:
        """PARAM_REQUEST_READ → value (integer params decoded per autopilot)."""
        if len(name) > 16:
            raise ValueError(f"name: parameter ids are at most 16 characters, got {name!r}")
        ts, tc = self._target()
        with self.subscribe(["PARAM_VALUE"], lambda m: _pid(m) == name) as sub:
            for _ in range(self.max_retries + 1):
                self.send("param_request_read_send", ts, tc, name.encode(), -1)
                try:
                    msg = sub.get(self.retry_timeout_s, f"PARAM_VALUE {name}")
                except LinkTimeout:
                    continue
                pname, value, ptype = convert.decode_param_value(msg, bytewise=self._bytewise)
                self._param_types[pname] = ptype
                return value
        raise LinkTimeout(f"no PARAM_VALUE for {name} after {self.max_retries + 1} requests")

    def set_param(self, name: str, value: float) -> float:
        """PARAM_SET and wait for the echoed PARAM_VALUE; returns the value the vehicle kept.

        Raises
        ------
        ParamError
            The vehicle kept a different value (unknown name or out of range).
        LinkTimeout
            No PARAM_VALUE after all retries.
        """
        if name not in self._param_types:
            self.get_param(name)
        ptype = self._param_types.get(name, convert.MAV_PARAM_TYPE_REAL32)
        wire = convert.encode_param_value(value, ptype, bytewise=self._bytewise)
        ts, tc = self._target()
        with self.subscribe(["PARAM_VALUE"], lambda m: _pid(m) == name) as sub:
            for _ in range(self.max_retries + 1):
                self.send("param_set_send", ts, tc, name.encode(), wire, ptype)
                try:
                    msg = sub.get(self.retry_timeout_s, f"PARAM_VALUE {name}")
                except LinkTimeout:
                    continue
                _, got, _ = convert.decode_param_value(msg, bytewise=self._bytewise)
                if not convert.floats_close(got, float(value), rel=1e-6, abs_=1e-6):
                    raise ParamError(f"parameter {name}: set {value}, vehicle kept {got}")
                return got
        raise LinkTimeout(f"no PARAM_VALUE echo for {name} after {self.max_retries + 1} sends")

    # ----------------------------------------------------------------- missions

    def upload_mission(
        self, items: Sequence[MissionItem], timeout_s: float = 30.0, *, verify: bool = True
    ) -> list[MissionItem]:
        """Upload, then (by default) download and compare. See :mod:`api.link.mission`."""
        from api.link import mission

        return mission.upload_and_verify(
            cast("VehicleLink", self), items, timeout_s=timeout_s, verify=verify
        )

    def download_mission(self, timeout_s: float = 30.0) -> list[MissionItem]:
        """Download the vehicle's mission (ArduPilot includes home at seq 0)."""
        from api.link import mission

        return mission.download(cast("VehicleLink", self), timeout_s=timeout_s)

    def clear_mission(self, timeout_s: float = 10.0) -> None:
        """MISSION_CLEAR_ALL → MISSION_ACK."""
        from api.link import mission

        mission.clear(cast("VehicleLink", self), timeout_s=timeout_s)


def _pid(msg: Any) -> str:
    raw = msg.param_id
    s = raw.decode("ascii", "replace") if isinstance(raw, bytes) else str(raw)
    return s.rstrip("\x00")
