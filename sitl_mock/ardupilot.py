"""ArduCopter's own behaviour, as seen on the real ArduCopter 4.7 SITL (issue 12).

The pieces of the ArduPilot personality that a naive simulator gets wrong, each checked by the
conformance suite (``tests/conformance``) against the real autopilot:

- **Download normalisation**: AP_Mission stores no ``_INT`` frame distinction and no "mission"
  frame, so frame 6 (GLOBAL_RELATIVE_ALT_INT) reads back as 3, 5 (GLOBAL_INT) and 2 (MISSION)
  as 0, 11 as 10; NAV_LAND's yaw (param4) 0 reads back as 1.
- **NAV_DELAY**: param1 > 0 is a delay in seconds; param1 <= 0 is a time of day in UTC from
  param2..4 (hour, minute, second; -1 = any), as ``AP_RTC::get_time_utc(h, m, s, 0)``: the
  largest given field decides what is added when the time has passed, so second 0 with hour
  and minute "any" waits until the next full minute (0-59 s), and all three "any" waits less
  than one second. The vehicle says ``Delaying N sec``.
- **Auto-disarm**: armed and landed (any mode, a mission delay included) it disarms after
  ``DISARM_DELAY`` seconds (0 = never); on every disarm the mission restarts from item 1
  (MISSION_CURRENT falls back).
- **Home on arming**: home moves to where the vehicle arms.
- **Streams only on request**: nothing but HEARTBEAT until a client asks
  (SET_MESSAGE_INTERVAL / REQUEST_DATA_STREAM); HOME_POSITION once when it is set.
- **Battery failsafe latch**: once ``BATT_LOW_VOLT`` (under load, ``BATT_LOW_TIMER`` s) has
  latched charge state LOW, arming is refused with ``Arm: Battery failsafe`` until reboot.
"""

from __future__ import annotations

import math
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from sitl_mock import mission as mis
from sitl_mock.mission import MAX_ITEMS, MissionItem
from sitl_mock.mission_protocol import MissionProtocol
from sitl_mock.personality import Limits, Personality
from sitl_mock.streams import ALWAYS_STREAMED
from sitl_mock.vehicle_state import ON_GROUND, _asdict, _nan_to

# ArduCopter mode numbers (ArduCopter/mode.h) -> (name, behaviour)
AP_MODES: dict[int, tuple[str, str]] = {
    0: ("STABILIZE", "hold"),
    2: ("ALT_HOLD", "hold"),
    3: ("AUTO", "auto"),
    4: ("GUIDED", "guided"),
    5: ("LOITER", "hold"),
    6: ("RTL", "rtl"),
    9: ("LAND", "land"),
    16: ("POSHOLD", "hold"),
    17: ("BRAKE", "hold"),
    21: ("SMART_RTL", "rtl"),
}
AP_ARMABLE = {0, 2, 4, 5, 16}
MODE_AUTO, MODE_GUIDED, MODE_RTL, MODE_LAND = 3, 4, 6, 9

#: Uploaded frame -> downloaded frame (AP_Mission's storage).
FRAME_DOWN = {6: 3, 5: 0, 2: 0, 11: 10}

#: STATUSTEXT of a refused arm while the battery failsafe is latched.
ARM_BATTERY_FAILSAFE = "Arm: Battery failsafe"

#: Messages ArduPilot sends on a link before any stream request.
UNREQUESTED = ALWAYS_STREAMED


def download_item(item: MissionItem, fields: dict[str, object]) -> MissionItem:
    """``item`` as ArduCopter returns it in a download (``fields``: its attributes)."""
    out = dict(fields)
    out["frame"] = FRAME_DOWN.get(item.frame, item.frame)
    if item.command == mavlink.MAV_CMD_NAV_LAND and item.param4 == 0:
        out["param4"] = 1.0
    return MissionItem(**out)  # type: ignore[arg-type]


def _field(v: float) -> int:
    return -1 if v is None or math.isnan(v) else int(v)


def nav_delay_s(p1: float, p2: float, p3: float, p4: float, utc_s: float) -> float:
    """How long [s] ArduCopter's NAV_DELAY waits at UTC time ``utc_s`` [s since the epoch]."""
    if p1 is not None and not math.isnan(p1) and p1 > 0:
        return float(p1)
    hour, minute, sec = _field(p2), _field(p3), _field(p4)
    ms_of_day = round((utc_s % 86400.0) * 1000.0)
    ch, rem = divmod(ms_of_day, 3_600_000)
    cm, rem = divmod(rem, 60_000)
    cs, cms = divmod(rem, 1000)
    if hour != -1:
        largest = 4
    elif minute != -1:
        largest = 3
    elif sec != -1:
        largest = 2
    else:
        largest = 1  # ms = 0 is always given
    hour = ch if hour == -1 else hour
    minute = cm if minute == -1 else minute
    sec = cs if sec == -1 else sec
    total = (hour * 3_600_000 + minute * 60_000 + sec * 1000) - (
        ch * 3_600_000 + cm * 60_000 + cs * 1000 + cms
    )
    if total < 0:
        total += {4: 86_400_000, 3: 3_600_000, 2: 60_000, 1: 1000}[largest]
    return max(total, 0) / 1000.0


class ArduPilotMissionProtocol(MissionProtocol):
    """ArduPilot's mission protocol (``libraries/GCS_MAVLink/MissionItemProtocol.cpp``).

    Items are requested with MISSION_REQUEST (40); an item out of sequence is answered with
    MISSION_ACK(INVALID_SEQUENCE) and the upload goes on; another sender (sysid/compid) during
    an upload gets DENIED, and so do downloads during an upload; the pending request is
    repeated every 1 s; after 8 s without progress the upload is cancelled
    (OPERATION_CANCELLED). Seq 0 is home.
    """

    retry_s, timeout_s = 1.0, 8.0
    busy_result = mavlink.MAV_MISSION_DENIED

    def _send_request(self, partner: tuple[int, int], seq: int) -> None:
        self.codec.mission_request_send(partner[0], partner[1], seq, 0)

    def _count_while_receiving(self, src: tuple[int, int]) -> bool:
        return False  # the same partner restarts the upload

    def _no_space(self) -> None:
        self._statustext(mavlink.MAV_SEVERITY_WARNING, f"Only {MAX_ITEMS} items are supported")

    def _item_without_transfer(self, src: tuple[int, int], item: MissionItem) -> None:
        return None  # ignored (no link to answer on)

    def _item_from_other(self, src: tuple[int, int]) -> None:
        self._ack(src, mavlink.MAV_MISSION_DENIED)

    def _out_of_sequence(self, src: tuple[int, int]) -> None:
        self._ack(src, mavlink.MAV_MISSION_INVALID_SEQUENCE)

    def _upload_accepted(self) -> None:
        self._statustext(mavlink.MAV_SEVERITY_INFO, "Flight plan received")

    def _upload_timeout(self) -> None:
        self._statustext(mavlink.MAV_SEVERITY_WARNING, "Mission upload timeout")
        self._ack(self.partner, mavlink.MAV_MISSION_OPERATION_CANCELLED)

    def _request_out_of_range(self, src: tuple[int, int], n: int, mission_type: int) -> None:
        self.codec.mission_count_send(src[0], src[1], n, mission_type)
        self._ack(src, mavlink.MAV_MISSION_ERROR, mission_type)

    def _clear_refused(self) -> None:
        return None


class ArduPilot(Personality):
    """ArduCopter 4.x behind the vehicle core (the hooks of :class:`Personality`)."""

    name = "ardupilot"
    mav_autopilot = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    capacity_param = "BATT_CAPACITY"
    sysid_param = "SYSID_THISMAV"
    boot_mode = 0
    first_seq = 1
    mode_land = MODE_LAND
    mode_rtl = MODE_RTL
    mode_reposition = MODE_GUIDED
    item_reached_copies = 1
    payload_place = True
    param_encoding_capability = mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
    flight_sw_version = 4 << 24 | 5 << 16 | 7 << 8 | 255
    vendor_id = 0x1209
    product_id = 0x5740
    mission_protocol = ArduPilotMissionProtocol

    # ------------------------------------------------------------------ boot
    def configure(self, v: Any, capacity_mah: float) -> None:
        v.params.set("BATT_CAPACITY", capacity_mah)

    def boot_intervals(self, defaults: dict[int, float]) -> dict[int, float]:
        # ArduPilot streams nothing but HEARTBEAT until a client asks
        return {k: iv for k, iv in defaults.items() if k in UNREQUESTED}

    # ------------------------------------------------------------------ modes and arming
    def mode_info(self, custom_mode: int) -> tuple[str, str]:
        return AP_MODES.get(custom_mode, (f"MODE_{custom_mode}", "hold"))

    def normalise_mode(self, custom_mode: int) -> tuple[int | None, str]:
        return (custom_mode, "") if custom_mode in AP_MODES else (None, "Unknown mode")

    def custom_mode_from_command(self, p: list[float]) -> int:
        return int(_nan_to(p[1], -1))

    def auto_refusal(self, v: Any) -> str | None:
        # ModeAuto::init: needs a mission; on the ground it must start with a takeoff
        if v._n_items() <= 1:
            return "Auto: Missing Takeoff Cmd" if v.armed else "No mission"
        return None

    def restart_on_auto(self, v: Any) -> bool:
        return int(v.params["MIS_RESTART"]) == 1

    def auto_while_disarmed(self, v: Any) -> None:
        v.mission_state = (
            mavlink.MISSION_STATE_NOT_STARTED if not v._mission_ran else v.mission_state
        )
        v._set_ctrl(v._ground_gen())

    def arm_refusal(self, v: Any, kind: str, force: bool) -> tuple[int, str] | None:
        if force:
            return None
        if v.custom_mode not in AP_ARMABLE and not (
            kind == "auto" and int(v.params["AUTO_OPTIONS"]) & 1
        ):
            return mavlink.MAV_RESULT_FAILED, "Arm: Mode not armable"
        if v._fs_level >= 1:  # latched until reboot
            return mavlink.MAV_RESULT_FAILED, ARM_BATTERY_FAILSAFE
        return None

    def auto_armed_on_arm(self, v: Any) -> bool:
        return bool(int(v.params["AUTO_OPTIONS"]) & 2)

    def on_disarm(self, v: Any) -> None:
        v._send_statustext(mavlink.MAV_SEVERITY_INFO, "Disarming motors")
        if v._n_items() > 1:  # the mission restarts from its first item
            v.mission_seq = -1
            v._set_current(1)

    # ------------------------------------------------------------------ commands
    def mission_start(self, v: Any, p: list[float]) -> tuple[int, str]:
        failed = mavlink.MAV_RESULT_FAILED
        if not v.armed:
            return failed, "Mission start: not armed"
        accepted, text = v._set_mode_raw(MODE_AUTO, reason="MISSION_START")
        if not accepted:
            return failed, text
        v.auto_armed = True
        if v.mission_state == mavlink.MISSION_STATE_COMPLETE:
            v.mission_seq = v._first_seq()
        if v._mission_running is None or v._ctrl is not v._mission_running:
            v._start_mission_ctrl()
        return mavlink.MAV_RESULT_ACCEPTED, ""

    def takeoff_command(self, v: Any, alt: float) -> tuple[int, str]:
        failed = mavlink.MAV_RESULT_FAILED
        if v._mode_info()[1] != "guided":
            return failed, "Takeoff: not in GUIDED"
        if alt <= 0:
            return failed, "Takeoff: altitude must be > 0"
        v._set_ctrl(v._takeoff_mode_gen(alt))
        return mavlink.MAV_RESULT_ACCEPTED, ""

    def set_current_seq(self, seq: int) -> int:
        return 1 if seq == 0 else seq

    # ------------------------------------------------------------------ flight
    def limits_auto(self, v: Any) -> Limits:
        p = v.params
        vh = v._speed_override_h or p["WPNAV_SPEED"] / 100.0
        up = v._speed_override_up or p["WPNAV_SPEED_UP"] / 100.0
        dn = v._speed_override_dn or p["WPNAV_SPEED_DN"] / 100.0
        return vh, up, dn, p["WPNAV_ACCEL"] / 100.0, p["WPNAV_ACCEL_Z"] / 100.0

    def limits_takeoff(self, v: Any, auto: Limits) -> Limits:
        return auto

    def limits_rtl(self, v: Any, auto: Limits) -> Limits:
        # RTL_SPEED, else WPNAV_SPEED: not the mission's DO_CHANGE_SPEED (real ArduCopter 4.7
        # SITL came home at 10 m/s from a cruise at 8)
        _vh, up, dn, ah, az = auto
        p = v.params
        vh = (p["RTL_SPEED"] if p["RTL_SPEED"] > 0 else p["WPNAV_SPEED"]) / 100.0
        return vh, up, dn, ah, az

    def landing_speeds(self, v: Any) -> tuple[float, float, float]:
        p = v.params
        high = (p["LAND_SPEED_HIGH"] or p["WPNAV_SPEED_DN"]) / 100.0
        return high, p["LAND_ALT_LOW"] / 100.0, p["LAND_SPEED"] / 100.0

    def rtl_alt_m(self, v: Any) -> float:
        return float(v.params["RTL_ALT"]) / 100.0

    def rtl_over_home(self, v: Any) -> tuple[float, float]:
        final = float(v.params["RTL_ALT_FINAL"]) / 100.0
        if final > 0:  # descends to RTL_ALT_FINAL and stays there
            return math.inf, final
        return float(v.params["RTL_LOIT_TIME"]) / 1000.0, -1.0

    def takeoff_mode_done(self, v: Any) -> bool:
        return False  # GUIDED take-off: hovers at the altitude

    # ------------------------------------------------------------------ mission execution
    def waits_for_mission_start(self, v: Any) -> bool:
        return not v.auto_armed

    def takeoff_item_alt(self, v: Any, alt: float) -> float:
        return alt

    def ground_waypoint_alt(self, v: Any, item_alt: float) -> float:
        return item_alt  # a waypoint on the ground takes off to its altitude

    def nav_delay_s(self, v: Any, item: MissionItem) -> float:
        delay = nav_delay_s(item.param1, item.param2, item.param3, item.param4, v.utc_s)
        v._send_statustext(mavlink.MAV_SEVERITY_INFO, f"Delaying {int(delay)} sec")
        return delay

    def after_land(self, v: Any, item: MissionItem) -> str:
        last = item.seq >= v._n_items() - 1
        if (
            (int(v.params["MIS_OPTIONS"]) & 4)
            and v._takeoff_next(item.seq)
            and item.command == mis.NAV_LAND
        ):
            v._event("continue_after_land", f"seq {item.seq}")
            return "next"
        # ModeAuto::verify_land: disarm and stop; the LAND item is never "reached"
        v._disarm(
            "mission land complete"
            if last
            else "landed mid-mission (MIS_OPTIONS bit 2 not set or no takeoff next)"
        )
        v.mission_state = mavlink.MISSION_STATE_COMPLETE if last else mavlink.MISSION_STATE_PAUSED
        v._mission_ctrl = None
        v._set_ctrl(v._ground_gen())
        return "stop"

    def mission_complete(self, v: Any) -> None:
        if v.landed_state != ON_GROUND:
            v._set_ctrl(v._hold_gen())  # hovers at the last waypoint, still AUTO
        else:
            v._set_ctrl(v._ground_gen())

    def auto_disarm_check(self, v: Any) -> None:
        # DISARM_DELAY s after it armed or landed, in any mode (a mission delay included)
        delay = v.params["DISARM_DELAY"]
        since = v._landed_since
        if delay > 0 and since is not None and v.sim_time_s - since >= delay:
            v._disarm("auto disarm (DISARM_DELAY)")

    # ------------------------------------------------------------------ mission storage
    def download(self, v: Any) -> list[MissionItem]:
        lat, lon, alt = v.home
        home = MissionItem(
            seq=0,
            frame=0,
            command=mis.NAV_WAYPOINT,
            current=int(v.mission_seq == 0),
            autocontinue=1,
            param1=0.0,
            param2=0.0,
            param3=0.0,
            param4=0.0,
            x=round(lat * 1e7),
            y=round(lon * 1e7),
            z=float(alt),
        )
        rest = [
            download_item(
                it, {**_asdict(it), "current": int(it.seq == v.mission_seq), "autocontinue": 1}
            )
            for it in v.mission[1:]
        ]
        return [home, *rest]

    def on_upload(self, v: Any, items: list[MissionItem]) -> None:
        return None

    def accepted(self, v: Any, items: list[MissionItem], running: bool) -> None:
        if running:
            v.mission_seq = min(v.mission_seq, len(items))
        else:
            v.mission_seq = 0
            v.mission_state = mavlink.MISSION_STATE_NOT_STARTED
            v._mission_ran = False

    def can_clear(self, v: Any) -> bool:
        # AP_Mission::clear() fails while the mission is running
        return not (v._mission_running is not None and v._ctrl is v._mission_running)

    # ------------------------------------------------------------------ battery
    def failsafe_level(self, v: Any, voltage_v: float) -> int:
        p = v.params
        low_v = p["BATT_LOW_VOLT"]
        if low_v > 0 and voltage_v < low_v:
            if v._low_volt_since is None:
                v._low_volt_since = v.sim_time_s
        else:
            v._low_volt_since = None
        timed = (
            v._low_volt_since is not None
            and v.sim_time_s - v._low_volt_since >= p["BATT_LOW_TIMER"]
        )
        low = timed or (p["BATT_LOW_MAH"] > 0 and v._remaining_mah() < p["BATT_LOW_MAH"])
        crit = (p["BATT_CRT_VOLT"] > 0 and voltage_v < p["BATT_CRT_VOLT"] and timed) or (
            p["BATT_CRT_MAH"] > 0 and v._remaining_mah() < p["BATT_CRT_MAH"]
        )
        return 2 if crit else (1 if low else 0)

    def failsafe_action(self, v: Any, level: int, voltage_v: float) -> None:
        p = v.params
        name = "low" if level == 1 else "critical"
        v._send_statustext(
            mavlink.MAV_SEVERITY_CRITICAL,
            f"Battery 1 is {name} {voltage_v:.2f}V used {v.consumed_mah:.0f} mAh",
        )
        act = int(p["BATT_FS_LOW_ACT"] if level == 1 else p["BATT_FS_CRT_ACT"])
        if v.landed_state == ON_GROUND or v._mode_info()[1] in ("rtl", "land"):
            return
        if act == 1:
            v._set_mode_raw(MODE_LAND, reason="battery failsafe")
        elif act in (2, 3, 4):
            v._set_mode_raw(MODE_RTL, reason="battery failsafe")
        elif act == 5:
            v._disarm("battery failsafe terminate", force=True)

    # ------------------------------------------------------------------ telemetry
    def base_mode_flags(self, kind: str) -> int:
        base = mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED | mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        if kind in ("auto", "guided", "rtl"):
            base |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
        return int(base)

    def battery_time_remaining_s(self, v: Any, remaining_pct: int) -> int:
        return 0  # ArduPilot does not estimate it
