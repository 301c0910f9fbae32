"""The route parameters every delivery shares (seed sec. VI-B): cruise height, vertical speed
and the dwell at the destination. :mod:`planner.drone.profile` turns them, with a task's
payload, distance and speed, into the delivery's power profile."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from planner.errors import ParameterError

__all__ = ["DeliveryMission"]


@dataclass(frozen=True, slots=True)
class DeliveryMission:
    """Route parameters of a delivery shared by all tasks (seed sec. VI-B).

    Parameters
    ----------
    cruise_height_m : float
        Cruise height h (seed: 40 m). [m]
    vertical_speed_mps : float
        Climb and descent speed v_v (seed: 3 m/s, the AR.Drone 2.0 maximum). [m/s]
    dwell_s : float
        Time at the destination between landing and the empty take-off (unloading). [s]
    dwell_power_w : float
        Power drawn while landed at the destination. Default 0 W: motors stopped, avionics
        neglected as in the seed's motor-only model (assumption). [W]
    dwell_hover : bool
        If True the drone hovers during the dwell (e.g. lowering the parcel) and draws the hover
        power with the payload still on board (conservative; assumption); ``dwell_power_w`` is
        then ignored.
    """

    cruise_height_m: float = 40.0
    vertical_speed_mps: float = 3.0
    dwell_s: float = 0.0
    dwell_power_w: float = 0.0
    dwell_hover: bool = False

    def __post_init__(self) -> None:
        for name in ("cruise_height_m", "vertical_speed_mps"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ParameterError(f"{name} must be a finite number > 0, got {value!r}")
        for name in ("dwell_s", "dwell_power_w"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise ParameterError(f"{name} must be a finite number ≥ 0, got {value!r}")
        if not isinstance(self.dwell_hover, bool):
            raise ParameterError(f"dwell_hover must be a bool, got {self.dwell_hover!r}")

    @property
    def vertical_time_s(self) -> float:
        """Duration of one take-off or landing, h / v_v. [s]"""
        return self.cruise_height_m / self.vertical_speed_mps

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe dictionary of every field."""
        return {
            "cruise_height_m": self.cruise_height_m,
            "vertical_speed_mps": self.vertical_speed_mps,
            "dwell_s": self.dwell_s,
            "dwell_power_w": self.dwell_power_w,
            "dwell_hover": self.dwell_hover,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> DeliveryMission:
        """Inverse of :meth:`to_dict` (missing keys take their defaults).

        Raises
        ------
        ParameterError
            Not a mapping, unknown keys or invalid values.
        """
        if not isinstance(data, dict):
            raise ParameterError(f"mission must be a mapping, got {type(data).__name__}")
        unknown = sorted(set(data) - set(cls().to_dict()))
        if unknown:
            raise ParameterError(f"mission: unknown field(s) {', '.join(unknown)}")
        return cls(**data)
