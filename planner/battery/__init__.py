"""Battery model: Chen & Rincón-Mora ECM with rate-capacity and load-frequency terms.

See ``docs/battery.md`` for the equations, the parameters and their sources.
"""

from planner.battery.classic import classic_delta_soc
from planner.battery.estimator import SocEstimate, SocEstimator, soc_from_rest_voltage
from planner.battery.frequency import LoadFrequencyEstimator, load_frequency_hz
from planner.battery.parameters import (
    CellParams,
    ChenExpFit,
    FrequencyLossTable,
    KimQiaoRateCapacity,
    PackParams,
    SocCurve,
    SocTable,
    UsableCapacityTable,
    cell_from_dict,
    cell_to_dict,
    load_cell,
    pack_from_dict,
    pack_to_dict,
    save_cell,
)
from planner.battery.presets import CELL_PRESETS, PACK_PRESETS, get_cell, get_pack
from planner.battery.simulate import (
    BatteryState,
    SimResult,
    StepResult,
    simulate_current,
    simulate_power,
    step_current,
    step_power,
)

__all__ = [
    "CELL_PRESETS",
    "PACK_PRESETS",
    "BatteryState",
    "CellParams",
    "ChenExpFit",
    "FrequencyLossTable",
    "KimQiaoRateCapacity",
    "LoadFrequencyEstimator",
    "PackParams",
    "SimResult",
    "SocCurve",
    "SocEstimate",
    "SocEstimator",
    "SocTable",
    "StepResult",
    "UsableCapacityTable",
    "cell_from_dict",
    "cell_to_dict",
    "classic_delta_soc",
    "get_cell",
    "get_pack",
    "load_cell",
    "load_frequency_hz",
    "pack_from_dict",
    "pack_to_dict",
    "save_cell",
    "simulate_current",
    "simulate_power",
    "soc_from_rest_voltage",
    "step_current",
    "step_power",
]
