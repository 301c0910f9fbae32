"""The ``paper`` reproduction preset against the seed paper's outcomes (Section VI-D).

Targets of issue 4, item 5, each from the seed text: set A (Table VIII) ends at 7.81 % on its
best order (Fig. 11, "the battery SOC is 7.81 % after delivering all the tasks") and the mirrored
order fails; Table IX ends at 15 % under the classic model while the battery-aware model runs
flat during the last task (Fig. 12). Tolerances are the issue's: ±2 % and ±3 % of SOC.
"""

from __future__ import annotations

import pytest

from planner.drone.airframe import get_airframe
from planner.schedule import plan
from planner.schedule.continuous import continuous_check
from planner.schedule.paper import (
    PAPER_SET_A_BEST_FINAL_SOC,
    PAPER_TABLE_IX_CLASSIC_FINAL_SOC,
    SET_A,
    SET_A_BEST_ORDER,
    TABLE_IX,
    TABLE_IX_HLF_ORDER,
)
from planner.schedule.presets import PAPER_AXES, get_model_preset
from planner.table import DeltaSocTable


def test_paper_preset_is_registered(paper_table: DeltaSocTable) -> None:
    assert get_airframe("paper").name == "paper"
    model, axes = get_model_preset("paper")
    assert paper_table.model == model and axes == PAPER_AXES
    assert model.mission.dwell_s == 65.0 and model.mission.dwell_hover


def test_set_a_best_order_ends_near_7_8_percent(paper_table: DeltaSocTable) -> None:
    best = plan(list(SET_A), paper_table, policy="optimal", reserve_soc=0.0, sorties=False)
    hlf = plan(list(SET_A), paper_table, policy="hlf", reserve_soc=0.0, sorties=False)
    assert tuple(hlf.order) == SET_A_BEST_ORDER  # the paper's best order is HLF
    for p in (best, hlf):
        assert p.depleted_during is None
        assert p.final_soc == pytest.approx(PAPER_SET_A_BEST_FINAL_SOC, abs=0.02)
    # HLF is within 0.1 % of the brute-force optimum here (docs/reproduction.md)
    assert hlf.final_soc == pytest.approx(best.final_soc, abs=1e-3)


def test_set_a_mirrored_order_fails(paper_table: DeltaSocTable) -> None:
    by_id = {t.id: t for t in SET_A}
    mirrored = [by_id[i] for i in reversed(SET_A_BEST_ORDER)]
    p = plan(mirrored, paper_table, policy="given", reserve_soc=0.0, sorties=False)
    assert p.depleted_during == 6 and p.tasks[-1].decision == "NO-GO"
    # every speed reaches cut-off: the row carries the classic (minimum-energy) speed, not the
    # speed that merely fails soonest
    assert p.tasks[-1].speed_mps == pytest.approx(p.tasks[-1].classic.speed_mps)
    # The continuous simulation (RC and unavailable charge carried over, task 6 at the classic
    # speed) is marginal instead: it ends a little lower than the best order's, not flat
    # (docs/reproduction.md reports both).
    best = plan(list(SET_A), paper_table, policy="hlf", reserve_soc=0.0, sorties=False)
    c_mirror = continuous_check(p, paper_table.model)
    c_best = continuous_check(best, paper_table.model)
    end_m, end_b = c_mirror.continuous_soc_end[-1], c_best.continuous_soc_end[-1]
    assert end_b is not None and (end_m is None or end_m < end_b)


def test_table_ix_classic_leaves_15_percent_aware_runs_flat(paper_table: DeltaSocTable) -> None:
    p = plan(list(TABLE_IX), paper_table, policy="hlf", reserve_soc=0.1)
    assert tuple(p.order) == TABLE_IX_HLF_ORDER
    assert p.classic_final_soc == pytest.approx(PAPER_TABLE_IX_CLASSIC_FINAL_SOC, abs=0.03)
    assert all(row.classic.decision == "GO" for row in p.tasks)  # classic: "15 % will be left"
    assert p.depleted_during is not None  # battery-aware: it runs flat before the end
    assert p.first_no_go is not None


@pytest.mark.xfail(
    strict=True,
    reason="closest calibration runs flat one task early, during task 6 (900 m), not during "
    "the last task 2; see docs/reproduction.md",
)
def test_table_ix_runs_flat_during_the_last_task(paper_table: DeltaSocTable) -> None:
    p = plan(list(TABLE_IX), paper_table, policy="hlf", reserve_soc=0.0, sorties=False)
    assert p.depleted_during == p.tasks[-1].id


def test_go_no_go_flips_where_the_models_disagree(paper_table: DeltaSocTable) -> None:
    # Table IX: the classic model says GO for every task; the battery-aware one says NO-GO
    # from the first task it predicts below the 10 % reserve or into cut-off.
    p = plan(list(TABLE_IX), paper_table, policy="hlf", reserve_soc=0.1)
    first = p.tasks.index(next(r for r in p.tasks if not r.go))
    assert all(r.go for r in p.tasks[:first])
    assert all(not r.go for r in p.tasks[first:])
    assert p.feasible_task_ids == [r.id for r in p.tasks[:first]]
    assert len(p.sorties) == 2 and all(s.all_go for s in p.sorties)
