"""Electric-car range estimation along a route (seed paper section V, use case 1).

* :mod:`planner.car.power` — the car power model, eqs (1)–(3), and the Model S preset;
* :mod:`planner.car.route` — the route model (segments) and its builders: points, CSV, GPX;
* :mod:`planner.car.profile` — a route's power demand on a uniform time grid;
* :mod:`planner.car.estimate` — SOC along the route (battery-aware and classic), run-out
  point, ranges for consumed-SOC budgets, route comparison with Pareto marking;
* :mod:`planner.car.benchmarks` — the shipped synthetic benchmark routes (204, 226, 210, 615 km).

See ``docs/car.md``.
"""

from planner.car.benchmarks import BENCHMARK_ROUTES, load_benchmark_route
from planner.car.estimate import (
    DriveEstimate,
    DriveResult,
    RangeResult,
    RouteComparison,
    compare_routes,
    estimate_drive,
    estimate_drives,
)
from planner.car.power import (
    CAR_PRESETS,
    MODEL_S,
    CarParams,
    car_from_dict,
    car_to_dict,
    dynamic_power_w,
    ev_power_w,
    get_car,
    motor_speed_rad_s,
    motor_torque_nm,
    regen_power_w,
    traction_power_w,
)
from planner.car.profile import RoutePowerProfile, route_power_profile
from planner.car.route import (
    CSV_COLUMNS,
    Route,
    Segment,
    load_route_csv,
    load_route_gpx,
    parse_route_csv,
    parse_route_gpx,
    route_from_dict,
    route_from_points,
    simplify_altitude,
)

__all__ = [
    "BENCHMARK_ROUTES",
    "CAR_PRESETS",
    "CSV_COLUMNS",
    "MODEL_S",
    "CarParams",
    "DriveEstimate",
    "DriveResult",
    "RangeResult",
    "Route",
    "RouteComparison",
    "RoutePowerProfile",
    "Segment",
    "car_from_dict",
    "car_to_dict",
    "compare_routes",
    "dynamic_power_w",
    "estimate_drive",
    "estimate_drives",
    "ev_power_w",
    "get_car",
    "load_benchmark_route",
    "load_route_csv",
    "load_route_gpx",
    "motor_speed_rad_s",
    "motor_torque_nm",
    "parse_route_csv",
    "parse_route_gpx",
    "regen_power_w",
    "route_from_dict",
    "route_from_points",
    "route_power_profile",
    "simplify_altitude",
    "traction_power_w",
]
