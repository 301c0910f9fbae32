"""PX4's own behaviour, as seen on the real PX4 1.18 SIH (issue 12).

The pieces of the PX4 personality that a naive simulator gets wrong, each checked by the
conformance suite (``tests/conformance``) against the real autopilot:

- **A second NAV_TAKEOFF** later in a mission: the upload is ACCEPTED, but the mission fails
  its feasibility check (``Mission rejected: takeoff not first waypoint item``) and arming is
  refused with TEMPORARILY_REJECTED (``Arming denied: Resolve system health failures
  first``).
- **Descent cap**: every descent, missions and landings included, is capped at
  ``MPC_Z_VEL_MAX_DN`` whatever ``MPC_Z_V_AUTO_DN`` / ``MPC_LAND_SPEED`` ask for.
- **MISSION_ITEM_REACHED** is re-sent: the real stack repeats it about 10 times per item.
- **Streams unasked** on the API link (unlike ArduPilot).
- **Home on arming**: home moves to where the vehicle arms (as ArduPilot).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from sitl_mock import mission as mis
from sitl_mock.mission import MissionItem
from sitl_mock.mission_protocol import MissionProtocol
from sitl_mock.personality import Limits, Personality
from sitl_mock.vehicle_state import ON_GROUND, _asdict, _nan_to

# PX4 (main, sub) -> (name, behaviour); custom_mode = main << 16 | sub << 24 (px4_custom_mode.h)
PX4_MODES: dict[tuple[int, int], tuple[str, str]] = {
    (1, 0): ("MANUAL", "hold"),
    (2, 0): ("ALTCTL", "hold"),
    (3, 0): ("POSCTL", "hold"),
    (7, 0): ("STABILIZED", "hold"),
    (4, 2): ("AUTO.TAKEOFF", "takeoff"),
    (4, 3): ("AUTO.LOITER", "hold"),
    (4, 4): ("AUTO.MISSION", "auto"),
    (4, 5): ("AUTO.RTL", "rtl"),
    (4, 6): ("AUTO.LAND", "land"),
}


def custom_mode(main: int, sub: int) -> int:
    """PX4 ``custom_mode`` of a (main, sub) mode."""
    return main << 16 | sub << 24


AUTO_TAKEOFF, AUTO_LOITER, AUTO_MISSION = custom_mode(4, 2), custom_mode(4, 3), custom_mode(4, 4)
AUTO_RTL, AUTO_LAND = custom_mode(4, 5), custom_mode(4, 6)

#: Commands PX4 stores; any other is refused with UNSUPPORTED at upload.
PX4_SUPPORTED = frozenset(
    {
        mis.NAV_WAYPOINT,
        mis.NAV_LOITER_TIME,
        mis.NAV_RETURN_TO_LAUNCH,
        mis.NAV_LAND,
        mis.NAV_TAKEOFF,
        mis.NAV_DELAY,
        mis.DO_CHANGE_SPEED,
        mis.DO_GRIPPER,
        mis.DO_JUMP,
        mavlink.MAV_CMD_NAV_LOITER_UNLIM,
        mavlink.MAV_CMD_DO_SET_SERVO,
        mavlink.MAV_CMD_DO_LAND_START,
    }
)

TAKEOFF_NOT_FIRST = "Mission rejected: takeoff not first waypoint item"
ARM_DENIED_HEALTH = "Arming denied: Resolve system health failures first"
#: Copies of each MISSION_ITEM_REACHED (real PX4: about 10).
ITEM_REACHED_COPIES = 10


def feasibility_error(mission: Sequence[MissionItem]) -> str | None:
    """Why PX4's mission feasibility check fails ``mission``, or None."""
    takeoffs = [i for i, it in enumerate(mission) if it.command == mavlink.MAV_CMD_NAV_TAKEOFF]
    nav = [i for i, it in enumerate(mission) if it.command < mavlink.MAV_CMD_NAV_LAST]
    if takeoffs and (len(takeoffs) > 1 or (nav and takeoffs[0] != nav[0])):
        return TAKEOFF_NOT_FIRST
    return None


#: (speed, its cap, the text PX4 sends when it lowers the speed) of mc_pos_control.
PX4_SPEED_CAPS = (
    ("MPC_XY_CRUISE", "MPC_XY_VEL_MAX", "Cruise speed has been constrained by max speed"),
    ("MPC_Z_V_AUTO_UP", "MPC_Z_VEL_MAX_UP", "Ascent speed has been constrained by max speed"),
    ("MPC_Z_V_AUTO_DN", "MPC_Z_VEL_MAX_DN", "Descent speed has been constrained by max speed"),
)


def capped_descent_mps(requested_mps: float, cap_mps: float) -> float:
    """A descent speed [m/s] after PX4's MPC_Z_VEL_MAX_DN cap (0 or less: no cap)."""
    return min(requested_mps, cap_mps) if cap_mps > 0 else requested_mps


class PX4MissionProtocol(MissionProtocol):
    """PX4's mission protocol (``src/modules/mavlink/mavlink_mission.cpp``).

    Items are requested with MISSION_REQUEST_INT (51); an item out of sequence is ignored (the
    expected one is requested again); another partner gets MAV_MISSION_ERROR; a repeated last
    item after completion is acknowledged again; the request is repeated every 250 ms and the
    transfer is abandoned after 5 s. Unknown commands are rejected with UNSUPPORTED at upload.
    """

    retry_s, timeout_s = 0.25, 5.0
    busy_result = mavlink.MAV_MISSION_ERROR
    supported_commands = PX4_SUPPORTED

    def _send_request(self, partner: tuple[int, int], seq: int) -> None:
        self.codec.mission_request_int_send(partner[0], partner[1], seq, 0)

    def _count_while_receiving(self, src: tuple[int, int]) -> bool:
        if self._next == 0:
            return False  # the count repeated (its request was lost)
        self._statustext(mavlink.MAV_SEVERITY_CRITICAL, "WPM: REJ. CMD: Busy")
        self._ack(src, mavlink.MAV_MISSION_ERROR)
        return True

    def _no_space(self) -> None:
        return None

    def _item_without_transfer(self, src: tuple[int, int], item: MissionItem) -> None:
        if self._last_done == (src, item.seq):
            self._ack(src, mavlink.MAV_MISSION_ACCEPTED)  # the GCS missed our final ack
        else:
            self._statustext(mavlink.MAV_SEVERITY_CRITICAL, "IGN MISSION_ITEM: No transfer")
            self._ack(src, mavlink.MAV_MISSION_ERROR)

    def _item_from_other(self, src: tuple[int, int]) -> None:
        self._statustext(mavlink.MAV_SEVERITY_CRITICAL, "REJ. MIS ITEM: partner id mismatch")

    def _out_of_sequence(self, src: tuple[int, int]) -> None:
        return None  # ignored; the expected item is requested again

    def _upload_accepted(self) -> None:
        return None

    def _upload_timeout(self) -> None:
        return None

    def _request_out_of_range(self, src: tuple[int, int], n: int, mission_type: int) -> None:
        self._ack(src, mavlink.MAV_MISSION_INVALID_SEQUENCE, mission_type)

    def _clear_refused(self) -> None:
        self._statustext(mavlink.MAV_SEVERITY_CRITICAL, "WPM: IGN CLEAR CMD: Busy")


class PX4(Personality):
    """PX4 1.x multicopter behind the vehicle core (the hooks of :class:`Personality`)."""

    name = "px4"
    mav_autopilot = mavlink.MAV_AUTOPILOT_PX4
    capacity_param = "BAT1_CAPACITY"
    sysid_param = "MAV_SYS_ID"
    boot_mode = AUTO_LOITER
    first_seq = 0
    mode_land = AUTO_LAND
    mode_rtl = AUTO_RTL
    mode_reposition = AUTO_LOITER
    item_reached_copies = ITEM_REACHED_COPIES
    payload_place = False
    param_encoding_capability = mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    flight_sw_version = 1 << 24 | 14 << 16 | 0 << 8 | 255
    vendor_id = 0x26AC
    product_id = 0x11
    mission_protocol = PX4MissionProtocol

    # ------------------------------------------------------------------ boot
    def configure(self, v: Any, capacity_mah: float) -> None:
        v.params.set("BAT1_CAPACITY", capacity_mah)
        v.params.set("BAT1_N_CELLS", v.physics.n_series)

    def boot_intervals(self, defaults: dict[int, float]) -> dict[int, float]:
        return dict(defaults)  # streams unasked on the API link

    # ------------------------------------------------------------------ modes and arming
    def mode_info(self, custom_mode: int) -> tuple[str, str]:
        main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
        return PX4_MODES.get((main, sub), (f"MODE_{main}_{sub}", "hold"))

    def normalise_mode(self, custom_mode: int) -> tuple[int | None, str]:
        key = ((custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF)
        if key == (4, 0):  # AUTO without a sub mode: AUTO.LOITER
            return AUTO_LOITER, ""
        return (custom_mode, "") if key in PX4_MODES else (None, "Unsupported mode")

    def custom_mode_from_command(self, p: list[float]) -> int:
        return custom_mode(int(_nan_to(p[1], 0)) & 0xFF, int(_nan_to(p[2], 0)) & 0xFF)

    def auto_refusal(self, v: Any) -> str | None:
        return "Mission rejected: no mission" if v._n_items() == 0 else None

    def restart_on_auto(self, v: Any) -> bool:
        return False

    def auto_while_disarmed(self, v: Any) -> None:
        return None  # PX4 starts the mission when armed in AUTO.MISSION

    def arm_refusal(self, v: Any, kind: str, force: bool) -> tuple[int, str] | None:
        if force:
            return None
        if kind in ("rtl", "land"):
            return mavlink.MAV_RESULT_FAILED, "Arming denied: switch to a manual mode"
        if feasibility_error(v.mission):
            return mavlink.MAV_RESULT_TEMPORARILY_REJECTED, ARM_DENIED_HEALTH
        return None

    def auto_armed_on_arm(self, v: Any) -> bool:
        return False

    def on_disarm(self, v: Any) -> None:
        return None

    # ------------------------------------------------------------------ commands
    def mission_start(self, v: Any, p: list[float]) -> tuple[int, str]:
        first = int(_nan_to(p[0], 0))
        if 0 < first < v._n_items():
            v.mission_seq = first
        accepted, text = v._set_mode_raw(AUTO_MISSION, reason="MISSION_START")
        return (mavlink.MAV_RESULT_ACCEPTED, "") if accepted else (mavlink.MAV_RESULT_FAILED, text)

    def takeoff_command(self, v: Any, alt: float) -> tuple[int, str]:
        rel = alt - v.home[2] if math.isfinite(alt) and alt != 0 else v.params["MIS_TAKEOFF_ALT"]
        v.custom_mode = AUTO_TAKEOFF
        v._event("mode", "-> AUTO.TAKEOFF (command)")
        v._set_ctrl(v._takeoff_mode_gen(max(rel, 1.0)))
        return mavlink.MAV_RESULT_ACCEPTED, ""

    def set_current_seq(self, seq: int) -> int:
        return seq

    # ------------------------------------------------------------------ flight
    def limits_auto(self, v: Any) -> Limits:
        p = v.params
        vh = v._speed_override_h or p["MPC_XY_CRUISE"]
        up = v._speed_override_up or p["MPC_Z_V_AUTO_UP"]
        dn = capped_descent_mps(v._speed_override_dn or p["MPC_Z_V_AUTO_DN"], p["MPC_Z_VEL_MAX_DN"])
        return vh, up, dn, p["MPC_ACC_HOR"], p["MPC_ACC_UP_MAX"]

    def limits_takeoff(self, v: Any, auto: Limits) -> Limits:
        vh, _up, dn, ah, az = auto
        return vh, v._speed_override_up or v.params["MPC_TKO_SPEED"], dn, ah, az

    def limits_rtl(self, v: Any, auto: Limits) -> Limits:
        # MPC_XY_CRUISE: not the mission's DO_CHANGE_SPEED (real PX4 1.18 SIH came home at
        # 5 m/s from a cruise at 8)
        _vh, up, dn, ah, az = auto
        return min(v.params["MPC_XY_CRUISE"], v.params["MPC_XY_VEL_MAX"]), up, dn, ah, az

    def landing_speeds(self, v: Any) -> tuple[float, float, float]:
        p = v.params
        cap = p["MPC_Z_VEL_MAX_DN"]
        high = capped_descent_mps(v._speed_override_dn or p["MPC_Z_V_AUTO_DN"], cap)
        return high, p["MPC_LAND_ALT2"], capped_descent_mps(p["MPC_LAND_SPEED"], cap)

    def rtl_alt_m(self, v: Any) -> float:
        return float(v.params["RTL_RETURN_ALT"])

    def rtl_over_home(self, v: Any) -> tuple[float, float]:
        delay = float(v.params["RTL_LAND_DELAY"])
        return (math.inf if delay < 0 else delay), float(v.params["RTL_DESCEND_ALT"])

    def after_param_set(self, v: Any, name: str) -> list[tuple[str, str]]:
        # mc_pos_control's parameter update: a speed above its cap is lowered to it and saved
        # (PX4 1.18 MulticopterPositionControl::parameters_update; the real one runs it within
        # 0.1 s of the change, here at once after the echo)
        out = []
        for speed, cap, text in PX4_SPEED_CAPS:
            if v.params[speed] > v.params[cap]:
                v.params.set(speed, v.params[cap])
                out.append((speed, text))
        return out

    def takeoff_mode_done(self, v: Any) -> bool:
        v._set_mode_raw(AUTO_LOITER, reason="takeoff complete")  # AUTO.TAKEOFF ends in LOITER
        return True

    # ------------------------------------------------------------------ mission execution
    def waits_for_mission_start(self, v: Any) -> bool:
        return False

    def takeoff_item_alt(self, v: Any, alt: float) -> float:
        return alt if alt > 0 else float(v.params["MIS_TAKEOFF_ALT"])

    def ground_waypoint_alt(self, v: Any, item_alt: float) -> float:
        return float(v.params["MIS_TAKEOFF_ALT"])

    def nav_delay_s(self, v: Any, item: MissionItem) -> float:
        return _nan_to(item.param1, 0.0)

    def after_land(self, v: Any, item: MissionItem) -> str:
        return "next"  # stays armed in a mission; auto-disarms after the last item

    def mission_complete(self, v: Any) -> None:
        if v.landed_state == ON_GROUND:
            v._landed_since = v.sim_time_s
            v._set_ctrl(v._ground_gen())
        else:
            v._set_mode_raw(AUTO_LOITER, reason="mission complete")

    def auto_disarm_check(self, v: Any) -> None:
        # COM_DISARM_LAND s after landing when no mission is going on
        if v._landed_since is None:
            v._landed_since = v.sim_time_s
            return
        in_mission = v._mission_running is not None and v._ctrl is v._mission_running
        delay = v.params["COM_DISARM_LAND"]
        if not in_mission and delay > 0 and v.sim_time_s - v._landed_since >= delay:
            v._disarm("auto disarm after landing")

    # ------------------------------------------------------------------ mission storage
    def download(self, v: Any) -> list[MissionItem]:
        return [
            MissionItem(**{**_asdict(it), "current": int(it.seq == v.mission_seq)})
            for it in v.mission
        ]

    def on_upload(self, v: Any, items: list[MissionItem]) -> None:
        if why := feasibility_error(items):
            v._send_statustext(mavlink.MAV_SEVERITY_CRITICAL, why)

    def accepted(self, v: Any, items: list[MissionItem], running: bool) -> None:
        v.mission_seq = next((it.seq for it in items if it.current), 0)
        if running:
            v._start_mission_ctrl()
        else:
            v.mission_state = mavlink.MISSION_STATE_NOT_STARTED
            v._mission_ran = False

    def can_clear(self, v: Any) -> bool:
        return True

    # ------------------------------------------------------------------ battery
    def failsafe_level(self, v: Any, voltage_v: float) -> int:
        p = v.params
        frac = v.remaining_pct() / 100.0
        if frac < p["BAT_EMERGEN_THR"]:
            return 3
        if frac < p["BAT_CRIT_THR"]:
            return 2
        return 1 if frac < p["BAT_LOW_THR"] else 0

    def failsafe_action(self, v: Any, level: int, voltage_v: float) -> None:
        text = {
            1: "Low battery level!",
            2: "Critical battery level!",
            3: "Dangerously low battery level!",
        }[level]
        v._send_statustext(mavlink.MAV_SEVERITY_CRITICAL, text)
        act = int(v.params["COM_LOW_BAT_ACT"])
        if v.landed_state == ON_GROUND:
            return
        if (act == 2 and level >= 2) or (act == 3 and level >= 3):
            v._set_mode_raw(AUTO_LAND, reason="battery failsafe")
        elif act == 3 and level == 2:
            v._set_mode_raw(AUTO_RTL, reason="battery failsafe")

    # ------------------------------------------------------------------ telemetry
    def base_mode_flags(self, kind: str) -> int:
        base = mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
        if kind != "hold":
            base |= mavlink.MAV_MODE_FLAG_AUTO_ENABLED | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
        return int(base)

    def battery_time_remaining_s(self, v: Any, remaining_pct: int) -> int:
        if remaining_pct >= 0 and v._avg_current_a > 0.1:
            return int(max(v._remaining_mah(), 0) * 3.6 / v._avg_current_a)
        return 0
