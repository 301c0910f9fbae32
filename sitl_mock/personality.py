"""The hooks the vehicle core calls where ArduPilot and PX4 behave differently.

The core (:mod:`sitl_mock.vehicle` and its mixins) holds no autopilot conditionals: each place
where the two real autopilots differ is one hook here, implemented once per autopilot in
:mod:`sitl_mock.ardupilot` and :mod:`sitl_mock.px4` (``docs/sitl_mock.md`` lists them).

Hooks receive the vehicle (``v``, a :class:`sitl_mock.vehicle.SimVehicle`) and read or change
its state as the real autopilot would; they are called with the vehicle lock held.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

from sitl_mock.mission import MissionItem
from sitl_mock.mission_protocol import MissionProtocol

#: (horizontal, up, down [m/s], horizontal, vertical acceleration [m/s^2])
Limits = tuple[float, float, float, float, float]


class Personality(ABC):
    """One real autopilot's behaviour behind the vehicle core (see the module doc)."""

    #: ``SimConfig.autopilot`` name.
    name: str
    #: HEARTBEAT ``autopilot`` (MAV_AUTOPILOT).
    mav_autopilot: int
    #: Parameter holding the pack capacity [mAh] for charge counting.
    capacity_param: str
    #: Parameter holding the MAVLink system id.
    sysid_param: str
    #: ``custom_mode`` at boot.
    boot_mode: int
    #: First executable mission seq (ArduPilot: 1, seq 0 is home; PX4: 0).
    first_seq: int
    #: ``custom_mode`` of the land, RTL and reposition (DO_REPOSITION) modes.
    mode_land: int
    mode_rtl: int
    mode_reposition: int
    #: Copies of each MISSION_ITEM_REACHED.
    item_reached_copies: int
    #: Whether NAV_PAYLOAD_PLACE is flown (else skipped).
    payload_place: bool
    #: AUTOPILOT_VERSION: param-encoding capability, flight_sw_version, vendor and product id.
    param_encoding_capability: int
    flight_sw_version: int
    vendor_id: int
    product_id: int
    #: The vehicle end of the mission protocol.
    mission_protocol: type[MissionProtocol]

    # ------------------------------------------------------------------ boot
    @abstractmethod
    def configure(self, v: Any, capacity_mah: float) -> None:
        """Set the boot parameters that depend on the simulated pack."""

    @abstractmethod
    def boot_intervals(self, defaults: dict[int, float]) -> dict[int, float]:
        """Streams sent at boot, before any client asks [message id -> interval s]."""

    # ------------------------------------------------------------------ modes and arming
    @abstractmethod
    def mode_info(self, custom_mode: int) -> tuple[str, str]:
        """(mode name, behaviour kind) of a ``custom_mode``."""

    @abstractmethod
    def normalise_mode(self, custom_mode: int) -> tuple[int | None, str]:
        """The ``custom_mode`` a mode request selects, or (None, refusal text)."""

    @abstractmethod
    def custom_mode_from_command(self, p: list[float]) -> int:
        """``custom_mode`` requested by MAV_CMD_DO_SET_MODE params."""

    @abstractmethod
    def auto_refusal(self, v: Any) -> str | None:
        """Why entering the mission mode is refused now, or None."""

    @abstractmethod
    def restart_on_auto(self, v: Any) -> bool:
        """Whether entering the mission mode restarts the mission from its first item."""

    @abstractmethod
    def auto_while_disarmed(self, v: Any) -> None:
        """Mission mode selected while disarmed."""

    @abstractmethod
    def arm_refusal(self, v: Any, kind: str, force: bool) -> tuple[int, str] | None:
        """(MAV_RESULT, STATUSTEXT) of a refused arm, or None to arm."""

    @abstractmethod
    def auto_armed_on_arm(self, v: Any) -> bool:
        """Whether a mission starts on arming in the mission mode without MISSION_START."""

    @abstractmethod
    def on_disarm(self, v: Any) -> None:
        """What the autopilot does on every disarm."""

    # ------------------------------------------------------------------ commands
    @abstractmethod
    def mission_start(self, v: Any, p: list[float]) -> tuple[int, str]:
        """MAV_CMD_MISSION_START: (MAV_RESULT, text)."""

    @abstractmethod
    def takeoff_command(self, v: Any, alt: float) -> tuple[int, str]:
        """MAV_CMD_NAV_TAKEOFF with param7 ``alt`` on an armed vehicle: (MAV_RESULT, text)."""

    @abstractmethod
    def set_current_seq(self, seq: int) -> int:
        """The seq a MISSION_SET_CURRENT request for ``seq`` selects."""

    # ------------------------------------------------------------------ flight
    @abstractmethod
    def limits_auto(self, v: Any) -> Limits:
        """Speed and acceleration limits in the mission mode."""

    @abstractmethod
    def limits_takeoff(self, v: Any, auto: Limits) -> Limits:
        """Limits during a take-off, from the mission-mode ``auto`` limits."""

    @abstractmethod
    def limits_rtl(self, v: Any, auto: Limits) -> Limits:
        """Limits during RTL, from the mission-mode ``auto`` limits."""

    @abstractmethod
    def landing_speeds(self, v: Any) -> tuple[float, float, float]:
        """(descent above the low altitude [m/s], low altitude [m], final descent [m/s])."""

    @abstractmethod
    def rtl_alt_m(self, v: Any) -> float:
        """Return altitude above home [m]."""

    @abstractmethod
    def rtl_over_home(self, v: Any) -> tuple[float, float]:
        """What an RTL does once over home: (hover this long [s], at this height [m]; the
        current height when negative), then it lands (an infinite hover never lands)."""

    def after_param_set(self, v: Any, name: str) -> list[tuple[str, str]]:
        """Parameters the stack changes on its own after ``name`` was set: (name, the text it
        sends) for each (none by default)."""
        return []

    @abstractmethod
    def takeoff_mode_done(self, v: Any) -> bool:
        """At the end of a take-off-mode climb: True if the mode ended (else it hovers)."""

    # ------------------------------------------------------------------ mission execution
    @abstractmethod
    def waits_for_mission_start(self, v: Any) -> bool:
        """Armed in the mission mode: whether the mission still waits for MISSION_START."""

    @abstractmethod
    def takeoff_item_alt(self, v: Any, alt: float) -> float:
        """Altitude [m] a NAV_TAKEOFF item with ``alt`` climbs to."""

    @abstractmethod
    def ground_waypoint_alt(self, v: Any, item_alt: float) -> float:
        """Altitude [m] a waypoint started on the ground first climbs to."""

    @abstractmethod
    def nav_delay_s(self, v: Any, item: MissionItem) -> float:
        """How long a NAV_DELAY item waits now [s]."""

    @abstractmethod
    def after_land(self, v: Any, item: MissionItem) -> str:
        """Once a mission LAND/RTL item has touched down: "next" or "stop"."""

    @abstractmethod
    def mission_complete(self, v: Any) -> None:
        """After the last item."""

    @abstractmethod
    def auto_disarm_check(self, v: Any) -> None:
        """Armed on the ground: disarm when the autopilot would."""

    # ------------------------------------------------------------------ mission storage
    @abstractmethod
    def download(self, v: Any) -> list[MissionItem]:
        """The stored mission as a download returns it."""

    @abstractmethod
    def on_upload(self, v: Any, items: list[MissionItem]) -> None:
        """An upload completed (before it is stored)."""

    @abstractmethod
    def accepted(self, v: Any, items: list[MissionItem], running: bool) -> None:
        """A non-empty uploaded mission was stored: set the current item and state."""

    @abstractmethod
    def can_clear(self, v: Any) -> bool:
        """Whether MISSION_CLEAR_ALL succeeds now."""

    # ------------------------------------------------------------------ battery
    @abstractmethod
    def failsafe_level(self, v: Any, voltage_v: float) -> int:
        """Battery failsafe level now (0 none, 1 low, 2 critical, 3 emergency)."""

    @abstractmethod
    def failsafe_action(self, v: Any, level: int, voltage_v: float) -> None:
        """The newly latched failsafe ``level``: STATUSTEXT and the configured action."""

    # ------------------------------------------------------------------ telemetry
    @abstractmethod
    def base_mode_flags(self, kind: str) -> int:
        """HEARTBEAT base_mode flags (besides CUSTOM_MODE_ENABLED and SAFETY_ARMED)."""

    @abstractmethod
    def battery_time_remaining_s(self, v: Any, remaining_pct: int) -> int:
        """BATTERY_STATUS.time_remaining [s] (0 = not reported)."""
