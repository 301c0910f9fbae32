"""SOC from telemetry: an extended Kalman filter (EKF) on the ECM, with its uncertainty.

* :mod:`~planner.battery.estimator.ekf` — the filter (:class:`SocEstimator`) and its estimate
  (:class:`SocEstimate`); the equations are in its module docstring;
* :mod:`~planner.battery.estimator.defaults` — its default noise, priors and random walks;
* :mod:`~planner.battery.estimator.initial` — the starting SOC from one voltage sample (a rested
  pack, or one under load);
* :mod:`~planner.battery.estimator.executor` — the filter as the executor drives it
  (:func:`for_executor`).
"""

from planner.battery.estimator.defaults import (
    CAPACITY_SIGMA_FRAC,
    CURRENT_SIGMA_FRAC,
    CURRENT_SIGMA_OFFSET_A,
    INV_CAPACITY_WALK_FRAC_PER_SQRT_S,
    RESISTANCE_SIGMA_FRAC,
    RESISTANCE_WALK_PER_SQRT_S,
    REST_SIGMA_FLOOR,
    SOC_RANDOM_WALK_PER_SQRT_S,
    VOLTAGE_SIGMA_PER_CELL_V,
)
from planner.battery.estimator.ekf import SocEstimate, SocEstimator
from planner.battery.estimator.executor import (
    LOADED_START_SIGMA,
    REST_C_RATE,
    ExecutorSocEstimator,
    for_executor,
)
from planner.battery.estimator.initial import soc_from_loaded_voltage, soc_from_rest_voltage

__all__ = [
    "CAPACITY_SIGMA_FRAC",
    "CURRENT_SIGMA_FRAC",
    "CURRENT_SIGMA_OFFSET_A",
    "INV_CAPACITY_WALK_FRAC_PER_SQRT_S",
    "LOADED_START_SIGMA",
    "RESISTANCE_SIGMA_FRAC",
    "RESISTANCE_WALK_PER_SQRT_S",
    "REST_C_RATE",
    "REST_SIGMA_FLOOR",
    "SOC_RANDOM_WALK_PER_SQRT_S",
    "VOLTAGE_SIGMA_PER_CELL_V",
    "ExecutorSocEstimator",
    "SocEstimate",
    "SocEstimator",
    "for_executor",
    "soc_from_loaded_voltage",
    "soc_from_rest_voltage",
]
