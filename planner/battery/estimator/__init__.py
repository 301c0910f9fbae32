"""SOC from telemetry: an extended Kalman filter (EKF) on the ECM, with its uncertainty.

* :mod:`~planner.battery.estimator.ekf` — the filter (:class:`SocEstimator`) and its estimate
  (:class:`SocEstimate`); the equations are in its module docstring;
* :mod:`~planner.battery.estimator.initial` — the starting SOC from one voltage sample (a rested
  pack, or one under load);
* :mod:`~planner.battery.estimator.executor` — the filter as the executor drives it
  (:func:`for_executor`).
"""

from planner.battery.estimator.ekf import (
    CURRENT_SIGMA_FRAC,
    CURRENT_SIGMA_OFFSET_A,
    SOC_RANDOM_WALK_PER_SQRT_S,
    VOLTAGE_SIGMA_PER_CELL_V,
    SocEstimate,
    SocEstimator,
)
from planner.battery.estimator.executor import REST_C_RATE, ExecutorSocEstimator, for_executor
from planner.battery.estimator.initial import soc_from_loaded_voltage, soc_from_rest_voltage

__all__ = [
    "CURRENT_SIGMA_FRAC",
    "CURRENT_SIGMA_OFFSET_A",
    "REST_C_RATE",
    "SOC_RANDOM_WALK_PER_SQRT_S",
    "VOLTAGE_SIGMA_PER_CELL_V",
    "ExecutorSocEstimator",
    "SocEstimate",
    "SocEstimator",
    "for_executor",
    "soc_from_loaded_voltage",
    "soc_from_rest_voltage",
]
