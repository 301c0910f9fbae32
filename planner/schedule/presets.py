"""Named drone-model and table-grid presets the scheduler plans with.

``default``
    :meth:`planner.table.DroneModel.default` (AR.Drone 2.0 with the constants of
    battery-and-drone-models.md §8.6, 3S 5000 mAh LiPo) on the grid of Algorithm 1
    (:meth:`planner.table.TableAxes.paper`).
``paper``
    The calibrated reproduction preset of issue 4 (``docs/reproduction.md``): the ``paper``
    airframe and :func:`paper_model`, on :data:`PAPER_AXES` (Algorithm 1's grid with extra
    low-SOC nodes, so that tasks started below 10 % can still be predicted).
"""

from __future__ import annotations

import dataclasses

from planner.battery import KimQiaoRateCapacity, PackParams, get_pack
from planner.drone.airframe import get_airframe
from planner.drone.profile import DeliveryMission
from planner.errors import ParameterError
from planner.table import DroneModel, TableAxes

__all__ = [
    "MODEL_PRESETS",
    "PAPER_AXES",
    "PAPER_CD_AF_M2",
    "PAPER_DWELL_S",
    "PAPER_RATE_C",
    "get_model_preset",
    "paper_model",
]

#: Calibrated constants of the ``paper`` preset (benchmarks/calibrate_paper.py; assumptions).
PAPER_CD_AF_M2 = 0.10  # searched 0.08–0.14; the ardrone2 value stays best
PAPER_DWELL_S = 65.0  # hover at the destination with the parcel (winch/hand-over)
PAPER_RATE_C = 0.78  # Kim & Qiao c; 0.9248 published for the PL-383562 LiPo

#: Algorithm 1's grid (payload 0.1–0.4 kg, distance 100–1000 m, speed 1–11 m/s) with start SOCs
#: 0.02 and 0.05–1.0 in steps of 0.05 (assumption: twice the paper's SOC resolution and extra
#: low-SOC nodes, so that the cut-off flag, taken from the interpolation stencil, is sharp and
#: tasks started below 10 % can still be predicted).
PAPER_AXES = TableAxes(
    payload_kg=(0.1, 0.2, 0.3, 0.4),
    distance_m=tuple(100.0 * i for i in range(1, 11)),
    speed_mps=tuple(float(i) for i in range(1, 12)),
    soc=(0.02, *(round(0.05 * i, 10) for i in range(1, 21))),
)


def _pack_with_rate_c(rate_c: float) -> PackParams:
    pack = get_pack("lipo3s5000")
    rc = pack.cell.rate_capacity
    if not isinstance(rc, KimQiaoRateCapacity):
        raise ParameterError("the lipo3s5000 pack has no Kim & Qiao rate-capacity term")
    cell = dataclasses.replace(
        pack.cell,
        rate_capacity=dataclasses.replace(rc, c=rate_c),
        assumptions=(
            *pack.cell.assumptions,
            f"rate_capacity.c = {rate_c:g}: calibrated for the seed's Figs. 11-12 "
            "(benchmarks/calibrate_paper.py, docs/reproduction.md)",
        ),
    )
    return dataclasses.replace(pack, cell=cell, name=f"lipo3s5000-c{rate_c:g}")


def paper_model(
    cd_af_m2: float = PAPER_CD_AF_M2,
    dwell_s: float = PAPER_DWELL_S,
    rate_c: float = PAPER_RATE_C,
) -> DroneModel:
    """The ``paper`` drone model, or a calibration candidate with other constants.

    Parameters
    ----------
    cd_af_m2 : float
        Horizontal drag area C_d·A_f; the vertical one stays at the ``ardrone2`` value
        (0.20 m²: a larger one would stop the 400 g take-off at ω_max). [m²]
    dwell_s : float
        Hover time at the destination with the parcel on board. [s]
    rate_c : float
        Kim & Qiao capacity-distribution constant c of the cell (0 < c ≤ 1). [-]
    """
    base = get_airframe("paper")
    airframe = base if cd_af_m2 == base.cd_af_m2 else dataclasses.replace(base, cd_af_m2=cd_af_m2)
    mission = DeliveryMission(dwell_s=dwell_s, dwell_hover=dwell_s > 0)
    pack = get_pack("lipo3s5000") if rate_c == 0.9248 else _pack_with_rate_c(rate_c)
    return DroneModel(airframe=airframe, pack=pack, mission=mission)


def _default() -> tuple[DroneModel, TableAxes]:
    return DroneModel.default(), TableAxes.paper()


def _paper() -> tuple[DroneModel, TableAxes]:
    return paper_model(), PAPER_AXES


#: Preset name → factory of (model, axes).
MODEL_PRESETS = {"default": _default, "paper": _paper}


def get_model_preset(name: str) -> tuple[DroneModel, TableAxes]:
    """(DroneModel, TableAxes) of a named preset.

    Raises
    ------
    ParameterError
        Unknown name (the message lists the known ones).
    """
    try:
        factory = MODEL_PRESETS[name]
    except (KeyError, TypeError):
        known = ", ".join(sorted(MODEL_PRESETS))
        raise ParameterError(f"preset: unknown preset {name!r}; known: {known}") from None
    return factory()
