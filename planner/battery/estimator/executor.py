"""The estimator as the executor (``api.executor``) drives it, started from the first sample."""

from __future__ import annotations

from planner.battery.estimator.ekf import SocEstimate, SocEstimator
from planner.battery.estimator.initial import soc_from_loaded_voltage
from planner.battery.parameters import PackParams
from planner.battery.parameters.checks import finite

#: A first sample with |I| below this many C counts as rested for :func:`for_executor` [1/h]
#: (assumption: 0.02 C, e.g. 0.1 A for the 5 Ah drone pack: avionics only).
REST_C_RATE = 0.02

#: Starting sigma of a filter started under load [-] (assumption: the RC polarisation is
#: unknown under load).
LOADED_START_SIGMA = 0.05


class ExecutorSocEstimator:
    """The estimator as the executor (``api.executor``) drives it.

    ``update(dt_s, voltage_v, current_a)`` (note the order), ``soc`` and ``soc_std``. The filter
    estimates the capacity and a resistance factor as well (a faded, aged battery that the plan
    does not know), and ``soc`` is the *effective* SOC — the quantity the planner's ΔSOC table
    is defined in, conservative after a load (it rises back during a rest).
    """

    name = "EKF on the ECM (SOC, RC voltages, capacity, resistance factor)"

    def __init__(self, pack: PackParams, voltage_v: float, current_a: float) -> None:
        i = finite("current_a", current_a)
        if abs(i) <= REST_C_RATE * pack.capacity_ah:
            self.filter = SocEstimator.from_rest_voltage(
                pack, voltage_v, estimate_capacity=True, estimate_resistance=True
            )
        else:
            self.filter = SocEstimator(
                pack,
                initial_soc=soc_from_loaded_voltage(pack, voltage_v, i),
                initial_sigma=LOADED_START_SIGMA,
                estimate_capacity=True,
                estimate_resistance=True,
            )

    #: ``update`` takes ``current_sigma_a`` (an inferred current's σ).
    supports_current_sigma = True
    #: ``update`` takes ``mean_current_a`` (the counted mean current over a telemetry gap).
    supports_mean_current = True

    def update(
        self,
        dt_s: float,
        voltage_v: float,
        current_a: float,
        *,
        current_sigma_a: float | None = None,
        mean_current_a: float | None = None,
        tail_s: float | None = None,
    ) -> SocEstimate:
        """One sample: interval since the previous one [s], voltage [V], current [A] (and,
        over a gap, the mean current the autopilot counted, see :meth:`SocEstimator.update`)."""
        return self.filter.update(
            voltage_v,
            current_a,
            dt_s,
            current_sigma_a=current_sigma_a,
            mean_current_a=mean_current_a,
            tail_s=tail_s,
        )

    @property
    def estimate(self) -> SocEstimate:
        return self.filter.estimate

    @property
    def soc(self) -> float:
        """Effective SOC [-]."""
        return self.filter.estimate.soc_eff

    @property
    def soc_std(self) -> float:
        """Its standard deviation [-]."""
        return self.filter.estimate.sigma

    @property
    def capacity_ah(self) -> float:
        """Estimated capacity [A·h]."""
        return self.filter.estimate.capacity_ah


def for_executor(pack: PackParams, voltage_v: float, current_a: float) -> ExecutorSocEstimator:
    """Factory used by ``api.executor``: an estimator started from the first sample."""
    return ExecutorSocEstimator(pack, voltage_v, current_a)
