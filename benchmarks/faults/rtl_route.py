"""An RTL's route in the fault matrix: the pieces the truth flies after one, and where the
vehicle is along them (:mod:`benchmarks.faults.inflight`, :mod:`benchmarks.faults.watch`)."""

from __future__ import annotations

from typing import Any

from planner.drone.power import hover_power_w
from planner.drone.profile import delivery_profile
from planner.safety.options import rtl_pieces
from planner.safety.voltage import Piece


def rtl_route(table: Any, w: float, d: float, speed: float, act: Any) -> list[Piece]:
    """The pieces the truth flies after the RTL ``act`` (an ``Action``): :func:`rtl_pieces`
    from where the vehicle was, the turn in the cruise out, at the loaded hover power (as the
    autopilot flies it with ``planner.mission.rtl_params``)."""
    m = table.model
    segs = delivery_profile(m.airframe, w, d, speed, m.mission).segments
    h, vv = m.mission.cruise_height_m, m.mission.vertical_speed_mps
    return rtl_pieces(segs, act.from_base_m, act.alt_m, speed, h, vv,
                      away_mps=speed if act.seg == 1 else 0.0,
                      hover_w=float(hover_power_w(m.airframe, w)))  # fmt: skip


def rtl_where(
    pieces: list[Piece], t_s: float, from_base_m: float, alt_m: float, speed_mps: float,
    vertical_mps: float, height_m: float,
) -> tuple[float, float, bool]:  # fmt: skip
    """(distance from base [m], height [m], on the ground) ``t_s`` [s] into the RTL route
    ``pieces`` begun at ``from_base_m``, ``alt_m``: the turn in place, the climb, the cruise
    back at ``speed_mps``, the hold over home, the descent at ``vertical_mps``."""
    fb, alt, left = float(from_base_m), float(alt_m), float(t_s)
    for p in pieces:
        dt = min(left, p.duration_s)
        if p.name == "rtl_climb":
            alt = min(alt + vertical_mps * dt, height_m)
        elif p.name == "rtl_cruise":
            fb = max(fb - speed_mps * dt, 0.0)
        elif p.name == "rtl_descent":
            alt = max(alt - vertical_mps * dt, 0.0)
        left -= dt
        if left <= 0.0:
            return fb, alt, alt < 0.01 * height_m
    return 0.0, 0.0, True
