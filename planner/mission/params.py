"""The autopilot parameters a delivery needs, and the rules behind their values.

ArduCopter: ``MIS_OPTIONS`` bit 2 (continue after a mid-mission land) and ``DISARM_DELAY`` above
the dwell (landed in AUTO it disarms after that many seconds; a dwell it cannot hold is refused).
PX4: ``MPC_Z_VEL_MAX_DN`` at least the descent speed (PX4 caps every descent at it).
"""

from __future__ import annotations

import math

from planner.errors import ParameterError
from planner.mission.items import check_autopilot, require_non_negative

#: ArduPilot ``MIS_OPTIONS`` bit 2, "ContinueAfterLand" (``AP_Mission.cpp``; mavlink.md 4.4).
MIS_OPTIONS_CONTINUE_AFTER_LAND = 4
#: ArduCopter ``DISARM_DELAY`` is an AP_Int8 [s]; 127 is its largest value (0 disables).
ARDUPILOT_DISARM_DELAY_MAX_S = 127
#: Time landed in AUTO besides the dwell before the take-off (touch-down detection, gripper
#: release, continue-after-land) [s]; assumption, about 3x the 2-3 s seen on ArduCopter SITL.
DISARM_DELAY_MARGIN_S = 10.0


#: :func:`delivery_params`).
DELIVERY_PARAMS: dict[str, dict[str, tuple[float, str, str]]] = {
    "ardupilot": {
        "MIS_OPTIONS": (
            MIS_OPTIONS_CONTINUE_AFTER_LAND,
            "bitmask",
            "AP_Mission.cpp continue_after_land_check_for_takeoff (bit 2)",
        ),
        "WPNAV_SPEED_UP": (300.0, "cm/s", "ArduCopter AC_WPNav; 3 m/s climb of the paper"),
        "WPNAV_SPEED_DN": (300.0, "cm/s", "ArduCopter AC_WPNav; 3 m/s descent (assumption)"),
        "LAND_SPEED_HIGH": (300.0, "cm/s", "ArduCopter land above LAND_ALT_LOW; 3 m/s"),
        "LAND_SPEED": (200.0, "cm/s", "ArduCopter final land stage; 200 is its maximum"),
        "DISARM_DELAY": (
            10.0,
            "s",
            "ArduCopter auto-disarm on the ground (default 10); raised above the dwell "
            "+ DISARM_DELAY_MARGIN_S, see delivery_params",
        ),
    },
    # PX4: the caps first. mc_pos_control's parameter update lowers MPC_Z_V_AUTO_DN to
    # MPC_Z_VEL_MAX_DN (and MPC_Z_V_AUTO_UP to MPC_Z_VEL_MAX_UP) and saves it, whenever it runs
    # between the two sets: a real PX4 1.18 SIH kept a 1.5 m/s descent once in three runs
    # with the speed set before its cap. Set in this order (dicts keep it).
    "px4": {
        "MPC_Z_VEL_MAX_DN": (
            3.0,
            "m/s",
            "PX4 caps every descent at this (default 1.5 m/s); >= the descent speeds below, "
            "set before them",
        ),
        "MPC_TKO_SPEED": (3.0, "m/s", "PX4 mc_pos_control; 3 m/s climb of the paper"),
        "MPC_Z_V_AUTO_UP": (3.0, "m/s", "PX4 mission climb speed; 3 m/s"),
        "MPC_Z_V_AUTO_DN": (3.0, "m/s", "PX4 mission descent speed; 3 m/s (assumption)"),
        "MPC_LAND_SPEED": (3.0, "m/s", "PX4 final landing descent; 3 m/s (assumption)"),
    },
}

#: The caps a real PX4 enforces on the parameters above by lowering them (mc_pos_control
#: ``parameters_update``): each capped parameter must be set after its cap.
PX4_CAPS: dict[str, str] = {
    "MPC_Z_V_AUTO_DN": "MPC_Z_VEL_MAX_DN",
    "MPC_Z_V_AUTO_UP": "MPC_Z_VEL_MAX_UP",
    "MPC_XY_CRUISE": "MPC_XY_VEL_MAX",
}


def descent_speed_mps(autopilot: str, params: dict[str, float] | None = None) -> float:
    """The fastest descent the delivery parameters ask for [m/s]."""
    check_autopilot(autopilot)
    p = params if params is not None else {k: v[0] for k, v in DELIVERY_PARAMS[autopilot].items()}
    if autopilot == "ardupilot":
        return max(p["WPNAV_SPEED_DN"], p["LAND_SPEED_HIGH"], p["LAND_SPEED"]) / 100.0
    return max(p["MPC_Z_V_AUTO_DN"], p["MPC_LAND_SPEED"])


def delivery_params(
    autopilot: str,
    current_mis_options: int | None = None,
    *,
    dwell_s: float = 0.0,
    current_disarm_delay_s: float | None = None,
) -> dict[str, float]:
    """Parameter values a delivery needs on this autopilot (name → value in wire units).

    Parameters
    ----------
    autopilot : {"ardupilot", "px4"}
    current_mis_options : int, optional
        The vehicle's ``MIS_OPTIONS`` as read; bit 2 is OR-ed into it so other bits survive.
    dwell_s : float
        The longest dwell on the ground at a destination [s]. ArduCopter disarms after
        ``DISARM_DELAY`` seconds landed in AUTO, so it is raised to
        ceil(dwell + :data:`DISARM_DELAY_MARGIN_S`) when the vehicle's is shorter.
    current_disarm_delay_s : float, optional
        The vehicle's ``DISARM_DELAY`` [s]; kept when already long enough, or 0 (auto-disarm
        off). Default: ArduCopter's 10 s.

    Raises
    ------
    ParameterError
        A dwell ArduCopter cannot hold: dwell + margin above ``DISARM_DELAY``'s maximum 127 s.

    Examples
    --------
    >>> delivery_params("ardupilot", current_mis_options=1)["MIS_OPTIONS"]
    5.0
    >>> delivery_params("ardupilot", dwell_s=20.0)["DISARM_DELAY"]
    30.0
    """
    check_autopilot(autopilot)
    require_non_negative("dwell_s", dwell_s)
    out = {name: float(v[0]) for name, v in DELIVERY_PARAMS[autopilot].items()}
    if autopilot == "ardupilot":
        base = int(current_mis_options or 0)
        if base < 0:
            raise ParameterError(f"current_mis_options must be >= 0, got {base}")
        out["MIS_OPTIONS"] = float(base | MIS_OPTIONS_CONTINUE_AFTER_LAND)
        current = (
            out["DISARM_DELAY"] if current_disarm_delay_s is None else float(current_disarm_delay_s)
        )
        need = float(math.ceil(dwell_s + DISARM_DELAY_MARGIN_S))
        if need > ARDUPILOT_DISARM_DELAY_MAX_S and current != 0:
            raise ParameterError(
                f"dwell_s {dwell_s:g} s cannot be held on ArduCopter: landed in AUTO it disarms "
                f"after DISARM_DELAY, at most {ARDUPILOT_DISARM_DELAY_MAX_S} s, and the dwell "
                f"needs {need:g} s (dwell + {DISARM_DELAY_MARGIN_S:g} s margin)"
            )
        out["DISARM_DELAY"] = current if current == 0 or current >= need else need
    return out


#: ArduCopter ``RTL_SPEED`` is an AP_Int16 in cm/s; its documented range is 0-2000.
ARDUPILOT_RTL_SPEED_MAX_MPS = 20.0


def rtl_params(autopilot: str, speed_mps: float, cruise_height_m: float) -> dict[str, float]:
    """Parameters that make the autopilot's own RTL fly what the in-flight rule forecasts for
    a turn back (:func:`planner.safety.options.rtl_pieces`): home at the task's speed and
    cruise height, and down there without waiting (name → value in wire units).

    Without them the real autopilots fly their own RTL: ArduCopter 4.7 SITL came home at
    ``WPNAV_SPEED`` (10 m/s) from a cruise at 8 m/s, hovered ``RTL_LOIT_TIME`` (5 s) over
    home; PX4 1.18 SIH at ``MPC_XY_CRUISE`` (5 m/s), which made the loaded cruise back 1.6x
    as long as the rule's forecast; PX4's ``RTL_RETURN_ALT`` (firmware default 60 m) above
    the cruise height adds a climb the forecast does not have, and ``RTL_LAND_DELAY`` −1
    would hover over home forever.

    Parameters
    ----------
    autopilot : {"ardupilot", "px4"}
    speed_mps : the task's cruise speed [m/s]
    cruise_height_m : its cruise height above home [m]

    Examples
    --------
    >>> rtl_params("ardupilot", 8.0, 40.0)["RTL_SPEED"]
    800.0
    >>> rtl_params("px4", 8.0, 40.0)["MPC_XY_CRUISE"]
    8.0
    """
    check_autopilot(autopilot)
    require_non_negative("speed_mps", speed_mps)
    require_non_negative("cruise_height_m", cruise_height_m)
    if autopilot == "ardupilot":
        if speed_mps > ARDUPILOT_RTL_SPEED_MAX_MPS:
            raise ParameterError(
                f"speed_mps {speed_mps:g} is above ArduCopter's RTL_SPEED range "
                f"(at most {ARDUPILOT_RTL_SPEED_MAX_MPS:g} m/s)"
            )
        return {
            "RTL_SPEED": float(round(speed_mps * 100.0)),  # cm/s (0 would be WPNAV_SPEED)
            "RTL_ALT": float(round(cruise_height_m * 100.0)),  # cm; higher returns as it is
            "RTL_CLIMB_MIN": 0.0,  # no extra climb before the return
            "RTL_LOIT_TIME": 0.0,  # ms over home before the descent
            "RTL_ALT_FINAL": 0.0,  # land (a positive value hovers there)
        }
    return {
        "MPC_XY_CRUISE": float(speed_mps),  # PX4's RTL flies home at it (no RTL speed)
        "RTL_RETURN_ALT": float(cruise_height_m),  # m; higher returns as it is
        "RTL_LAND_DELAY": 0.0,  # s over RTL_DESCEND_ALT before landing (−1: never)
    }
