"""Flight modes on the wire: the ArduCopter and PX4 custom-mode numbers, generic intents
("mission", "rtl", "land", "hold") and the parameters of MAV_CMD_DO_SET_MODE (mavlink.md
section 2). :mod:`api.link.convert` re-exports every name."""

from __future__ import annotations

MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12
MAV_AUTOPILOT_INVALID = 8
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1

#: ArduCopter custom modes (ArduCopter ``mode.h``; mavlink.md section 2).
ARDUCOPTER_MODES: dict[str, int] = {
    "STABILIZE": 0,
    "ALT_HOLD": 2,
    "AUTO": 3,
    "GUIDED": 4,
    "LOITER": 5,
    "RTL": 6,
    "LAND": 9,
    "POSHOLD": 16,
    "BRAKE": 17,
    "SMART_RTL": 21,
}
#: PX4 (main, sub) modes; custom_mode = main << 16 | sub << 24 (``px4_custom_mode.h``).
PX4_MODES: dict[str, tuple[int, int]] = {
    "MANUAL": (1, 0),
    "ALTCTL": (2, 0),
    "POSCTL": (3, 0),
    "AUTO.READY": (4, 1),
    "AUTO.TAKEOFF": (4, 2),
    "AUTO.LOITER": (4, 3),
    "AUTO.MISSION": (4, 4),
    "AUTO.RTL": (4, 5),
    "AUTO.LAND": (4, 6),
    "OFFBOARD": (6, 0),
}
#: Generic intents → the mode name of each autopilot.
MODE_ALIASES: dict[str, dict[str, str]] = {
    "ardupilot": {"mission": "AUTO", "rtl": "RTL", "land": "LAND", "hold": "LOITER"},
    "px4": {
        "mission": "AUTO.MISSION",
        "rtl": "AUTO.RTL",
        "land": "AUTO.LAND",
        "hold": "AUTO.LOITER",
    },
}


def autopilot_name(autopilot_id: int) -> str | None:
    """MAV_AUTOPILOT → "ardupilot" / "px4" (GENERIC is handled like PX4, as MAVSDK does)."""
    if autopilot_id == MAV_AUTOPILOT_ARDUPILOTMEGA:
        return "ardupilot"
    if autopilot_id in (MAV_AUTOPILOT_PX4, 0):
        return "px4"
    return None


def mode_name(autopilot: str | None, custom_mode: int) -> str:
    """Custom mode number → name for the personality (``"UNKNOWN(n)"`` when not listed)."""
    if autopilot == "ardupilot":
        for name, num in ARDUCOPTER_MODES.items():
            if num == custom_mode:
                return name
    elif autopilot == "px4":
        main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
        for name, (m, s) in PX4_MODES.items():
            if m == main and (s == sub or (s == 0 and main != 4)):
                return name
    return f"UNKNOWN({custom_mode})"


def custom_mode_of(autopilot: str, name: str) -> int:
    """Mode name (or generic alias "mission"/"rtl"/"land"/"hold") → HEARTBEAT custom_mode."""
    name = MODE_ALIASES.get(autopilot, {}).get(name.lower(), name).upper()
    if autopilot == "ardupilot":
        if name not in ARDUCOPTER_MODES:
            raise ValueError(f"mode: unknown ArduCopter mode {name!r}")
        return ARDUCOPTER_MODES[name]
    if name not in PX4_MODES:
        raise ValueError(f"mode: unknown PX4 mode {name!r}")
    main, sub = PX4_MODES[name]
    return main << 16 | sub << 24


def set_mode_params(autopilot: str, name: str, *, armed: bool) -> tuple[float, float, float]:
    """(p1, p2, p3) of MAV_CMD_DO_SET_MODE (176) for a mode (mavlink.md section 2)."""
    base = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    cm = custom_mode_of(autopilot, name)
    if autopilot == "ardupilot":
        return float(base), float(cm), 0.0
    return float(base), float((cm >> 16) & 0xFF), float((cm >> 24) & 0xFF)
