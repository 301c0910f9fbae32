"""A route's power demand as a uniformly sampled profile for the battery simulation.

:func:`route_power_profile` evaluates the car model (eqs 1–3, :func:`traction_power_w`) on every
segment of a :class:`~planner.car.route.Route` and resamples the piecewise-constant power onto
a uniform time grid of step ``dt_s``, conserving energy exactly: the power of step *k* is the
route energy between ``k·dt`` and ``(k+1)·dt`` divided by ``dt``. A step that straddles a segment
boundary therefore carries the time-weighted mean of the two powers, and the last step, which
may run past the end of the route, carries the remaining energy spread over a full ``dt``
(so the simulated driving time is rounded up to a whole step; the reported times and distances
are the route's own). Speed ramps (segments with ``accel_mps2 ≠ 0``) are split into pieces of
at most ``min(dt_s, 1 s)`` and evaluated at each piece's mid-speed (midpoint rule).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner.car.power import CarParams, dynamic_power_w, traction_power_w
from planner.car.route import Route
from planner.errors import InfeasibleError, ParameterError
from planner.types import FloatArray

__all__ = ["RoutePowerProfile", "route_power_profile"]


@dataclass(frozen=True, slots=True, eq=False)
class RoutePowerProfile:
    """Motor-side power of a route on a uniform time grid.

    Attributes
    ----------
    dt_s : float
        Step. [s]
    power_w : array (T,)
        Mean power of each step (positive = discharge, negative = regeneration). [W]
    time_s : array (T+1,)
        Grid times ``k·dt``. [s]
    distance_m : array (T+1,)
        Distance driven at each grid time (clamped at the route's length). [m]
    duration_s : float
        Driving time of the route (≤ ``time_s[-1]``). [s]
    route_distance_m : float
        Length of the route. [m]
    energy_j : float
        ``Σ power_w·dt``, equal to the route's energy. [J]
    """

    dt_s: float
    power_w: FloatArray
    time_s: FloatArray
    distance_m: FloatArray
    duration_s: float
    route_distance_m: float
    energy_j: float

    def distance_at(self, time_s: float) -> float:
        """Distance driven at a time (linear between grid points). [m]"""
        return float(np.interp(time_s, self.time_s, self.distance_m))


def route_power_profile(car: CarParams, route: Route, dt_s: float = 1.0) -> RoutePowerProfile:
    """Sample a route's power demand (eqs 1–3) on a uniform grid of step ``dt_s``.

    Parameters
    ----------
    car : CarParams
        Vehicle model.
    route : Route
        The route.
    dt_s : float
        Time step (> 0). [s]

    Returns
    -------
    RoutePowerProfile

    Raises
    ------
    ParameterError
        If ``dt_s`` is not a positive finite number.
    InfeasibleError
        If a segment needs more than ``car.max_power_w`` at the wheels (names the segment).

    Examples
    --------
    >>> from planner.car.power import MODEL_S
    >>> from planner.car.route import Route, Segment
    >>> prof = route_power_profile(MODEL_S, Route((Segment(20.0, 0.0, 10.0),)), dt_s=4.0)
    >>> [round(float(p), 1) for p in prof.power_w]  # 10 s of 11546.6 W over 3 steps of 4 s
    [11546.6, 11546.6, 5773.3]
    """
    if not (isinstance(dt_s, int | float) and math.isfinite(dt_s) and dt_s > 0):
        raise ParameterError(f"dt_s must be a finite number > 0, got {dt_s!r}")
    piece_s = min(float(dt_s), 1.0)
    durations: list[FloatArray] = []
    speeds: list[FloatArray] = []
    slopes: list[FloatArray] = []
    accels: list[FloatArray] = []
    owners: list[FloatArray] = []
    for i, seg in enumerate(route.segments):
        if seg.accel_mps2 == 0:
            k = 1
        else:
            k = max(1, math.ceil(seg.duration_s / piece_s - 1e-9))
        tau = seg.duration_s / k
        mid = seg.speed_mps + seg.accel_mps2 * tau * (np.arange(k) + 0.5)
        durations.append(np.full(k, tau))
        speeds.append(np.maximum(mid, 0.0))
        slopes.append(np.full(k, seg.slope_rad))
        accels.append(np.full(k, seg.accel_mps2))
        owners.append(np.full(k, float(i)))
    tau_all = np.concatenate(durations)
    v_all = np.concatenate(speeds)
    th_all = np.concatenate(slopes)
    a_all = np.concatenate(accels)
    try:
        p_all = np.asarray(traction_power_w(car, v_all, th_all, a_all), dtype=np.float64)
    except InfeasibleError:
        p_dyna = np.asarray(dynamic_power_w(car, v_all, th_all, a_all))
        i = int(np.concatenate(owners)[int(np.argmax(p_dyna))])
        raise InfeasibleError(
            f"route segment {i} needs {float(np.max(p_dyna)) / 1e3:.1f} kW at the wheels, more "
            f"than car {car.name!r} max_power_w = {car.max_power_w / 1e3:.1f} kW"
        ) from None
    t_knots = np.concatenate([[0.0], np.cumsum(tau_all)])
    e_knots = np.concatenate([[0.0], np.cumsum(p_all * tau_all)])
    d_knots = np.concatenate([[0.0], np.cumsum(v_all * tau_all)])
    duration = float(t_knots[-1])
    n = max(1, math.ceil(duration / dt_s - 1e-9))
    grid = np.arange(n + 1, dtype=np.float64) * float(dt_s)
    e_grid = np.interp(grid, t_knots, e_knots)
    power = np.diff(e_grid) / float(dt_s)
    dist = np.interp(grid, t_knots, d_knots)
    return RoutePowerProfile(
        dt_s=float(dt_s),
        power_w=power,
        time_s=grid,
        distance_m=dist,
        duration_s=duration,
        route_distance_m=float(d_knots[-1]),
        energy_j=float(e_knots[-1]),
    )
