"""First-fit trials of the exact policies decided from the subset DP's own end SOCs.

A first-fit trial of the ``optimal`` (``worst``) policy (:func:`planner.schedule.sorties`)
plans a sortie with one task added: its order is read from the subset DP over the plan's tasks
(:func:`planner.schedule.subset_memo.shared_dp`), its rows are chained on the paper rule (no
safety rule, ground time 0), and the task joins the sortie when every row is GO. The DP already
holds the end SOC of that order: the group's value ``f(G)`` is the end of the path the order
follows. So the trial's answer is known without its chain when:

1. **the chain ends at the DP's value.** Each row starts where the previous one ended and asks
   the table at that SOC: the DP's transitions are the table model's own answers
   (:class:`planner.schedule.task_ends.TableEnds`: the same interpolant and operations as
   :meth:`TableCostModel.best_speed`, tested to 1e-12 and in practice equal), *if* the chain
   adds nothing to ``start − ΔSOC``. The chain carries the unavailable charge
   (:mod:`planner.schedule.recovery`) and credits back, during a flight, the part of it that
   recovered, times how far the pack relaxed since the last landing, ``1 − e^(−g/τ)``. At
   ground time ``g = 0`` that is 0 when the pack's relaxation time ``τ`` is above zero, and the
   first task of a chain carries nothing. So :func:`credit_free_back_to_back` requires
   ``τ > 0`` (``relaxation_time_s`` of the table's pack, the ``τ`` every split carries), and
   ``tests/planner/test_trial_dp.py`` pins what this relies on: a chain's rows at ground
   time 0 end at their start minus the table's ΔSOC, bit for bit;
2. **the end decides every row.** The SOC falls along the chain (every task's lowest ΔSOC
   from any SOC, ``delta_lower_bound``, is ≥ 0), so each row ends at or above the last one: all
   rows are GO exactly when the last one is (paper rule: end ≥ reserve, no cut-off, start
   inside the table). A group the DP cannot complete in any order (``f(G) = −inf``; for
   ``worst``: some order fails) has a failing row in the policy's order: NO-GO. A start below
   the table's lowest SOC cannot end at or above a reserve that is itself at or above it, so
   the chain's own range check (1e-12 below the axis) and the DP's agree on every answer;
3. **the value is not at the reserve.** Within :data:`BAND_SOC` of the reserve the two
   computations' last bits could decide differently, so the chain decides.

The trial's rows are then not computed (they are never shown: the sorties are chained again
with the safety rule). Any other case (another cost model, ``τ`` = 0, a start outside the
table, a task whose ΔSOC can be negative, a reserve below the table) keeps the chains.
"""

from __future__ import annotations

import math
import threading
import weakref
from collections.abc import Sequence

from planner.schedule.recovery import relaxation_time_s
from planner.schedule.subset_dp import EXACT_LIMIT, SubsetDP
from planner.schedule.subset_memo import shared_dp
from planner.schedule.table_cost import TableCostModel
from planner.schedule.tasks import Task

__all__ = ["BAND_SOC", "TrialJudge", "credit_free_back_to_back", "trial_judge"]

#: Within this of the reserve a trial is decided by its chain (assumption: the DP's
#: transitions agree with the scalar model to 1e-12 per task, tested; 14 tasks stay below
#: 2e-11, so 1e-9 leaves a factor 50). [1]
BAND_SOC = 1e-9

_RELAX: weakref.WeakKeyDictionary[TableCostModel, float] = weakref.WeakKeyDictionary()
_RELAX_LOCK = threading.Lock()


def credit_free_back_to_back(cost: TableCostModel) -> bool:
    """Does a chain on ``cost`` at ground time 0 credit no recovered charge, so that every row
    ends at its start minus the table's ΔSOC? True when the table's pack relaxes with a time
    constant above zero (module docstring, item 1)."""
    with _RELAX_LOCK:
        tau = _RELAX.get(cost)
    if tau is None:
        try:
            tau = float(relaxation_time_s(cost.table.model))
        except (AttributeError, TypeError, ValueError):
            tau = math.nan  # no pack to relax: the chains decide
        with _RELAX_LOCK:
            _RELAX[cost] = tau
    return tau > 0.0


class TrialJudge:
    """The answer of a first-fit trial from the DP (module docstring): :meth:`outcome`."""

    def __init__(
        self, cost: TableCostModel, tasks: Sequence[Task], mode: str, reserve: float
    ) -> None:
        self._cost, self._tasks, self._mode, self._reserve = cost, tasks, mode, reserve
        self._dps: dict[float, SubsetDP] = {}  # per start SOC, the DP last asked

    def value(self, members: Sequence[int], soc0: float) -> float:
        """The DP's value of the group ``members`` from ``soc0``: the end SOC of the policy's
        order of it, −inf when that order has a failing row. [1]"""
        dp = self._dps.get(soc0)
        # a group once filled never changes (subset_memo): read it without asking again
        if dp is None or not (dp.complete or tuple(sorted(members)) in dp._groups):
            dp = self._dps[soc0] = shared_dp(self._cost, self._tasks, soc0, self._mode, members)
        mask = 0
        for j in members:
            mask |= 1 << j
        return float(dp.value[mask])

    def outcome(self, members: Sequence[int], soc0: float) -> tuple[bool, float] | None:
        """(every row GO, the last row's end SOC) of the trial's chain, or None when its chain
        must decide (the value within :data:`BAND_SOC` of the reserve). [-, 1]"""
        v = self.value(members, soc0)
        if v == -math.inf or v < self._reserve - BAND_SOC:
            return False, v
        if v >= self._reserve + BAND_SOC:
            return True, v
        return None

    def near_reserve(self, soc: float) -> bool:
        """Is ``soc`` (a DP value less a floor) too close to the reserve to stand for the
        chain's own number in a comparison with the reserve?"""
        return abs(soc - self._reserve) <= BAND_SOC


def trial_judge(
    cost: object,
    tasks: Sequence[Task],
    servable: Sequence[int],
    policy: str,
    initial: float,
    reserve: float,
) -> TrialJudge | None:
    """A :class:`TrialJudge` when the first-fit trials of ``policy`` over ``tasks[servable]``
    from ``initial`` (and a full battery) may be decided by the DP (module docstring), else
    None."""
    if policy not in ("optimal", "worst") or len(tasks) > EXACT_LIMIT:
        return None
    if type(cost) is not TableCostModel or not tasks:
        return None
    low, high = cost.soc_range
    if not (low <= initial <= high and low <= 1.0 <= high and reserve >= low):
        return None
    for j in servable:
        if not cost.delta_lower_bound(tasks[j].payload_kg, tasks[j].distance_m) >= 0.0:
            return None
    if not credit_free_back_to_back(cost):
        return None
    return TrialJudge(cost, tasks, "max" if policy == "optimal" else "min", reserve)
