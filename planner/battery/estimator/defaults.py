"""The filter's defaults: measurement noise, priors and random walks, each with its source (all
of them assumptions; ``docs/battery.md`` section 11 lists them)."""

#: Default voltage-measurement noise per cell [V] (assumption: 10 mV per cell covers the
#: MAVLink mV resolution, ADC noise and ECM model error).
VOLTAGE_SIGMA_PER_CELL_V = 0.01

#: Default current-sensor noise as a fraction of the reading plus an offset (assumption:
#: typical hobby-grade hall/shunt sensors, 2 % and 0.1 A).
CURRENT_SIGMA_FRAC = 0.02
CURRENT_SIGMA_OFFSET_A = 0.1

#: Default SOC random walk [1/√s] (assumption, tuned on the tests' faded-battery flight for a
#: 2σ coverage ≈ 0.9): lets the filter follow model error such as an unknown capacity fade.
SOC_RANDOM_WALK_PER_SQRT_S = 5e-4

#: Default prior standard deviations, as fractions, of the capacity and of the resistance factor
#: when they are estimated (assumptions: an unknown fade, an unknown ageing).
CAPACITY_SIGMA_FRAC = 0.2
RESISTANCE_SIGMA_FRAC = 0.3

#: Random walks of the estimated states (assumption: slow ageing): 1/Q by this fraction of
#: itself [1/√s], the resistance factor by this much [1/√s].
INV_CAPACITY_WALK_FRAC_PER_SQRT_S = 1e-6
RESISTANCE_WALK_PER_SQRT_S = 1e-4

#: Least starting sigma of :meth:`SocEstimator.from_rest_voltage` [-] (assumption: the residual
#: polarisation of a pack that has not fully rested).
REST_SIGMA_FLOOR = 0.02
