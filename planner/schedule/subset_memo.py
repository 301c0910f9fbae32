"""The subset DPs of the exact policies, shared by the callers of a plan and remembered across
requests by their exact inputs.

A plan of the ``optimal`` or ``worst`` policy asks for two DPs (:mod:`planner.schedule.subset_dp`):
one from the current SOC (its own order, the current battery's first-fit trials) and one from a
full battery (the fresh sorties' trials, filled group by group). A DP is a pure function of the
cost model, the mode, the start SOC and each task's payload and distance, in list order (the
ΔSOC table answers a task by its payload and distance; ties are broken by list index). So on the
service's table model (exactly a :class:`TableCostModel`) a DP is remembered by these inputs:

- a re-plan of the same tasks from a new SOC finds the full battery's DP, with every group an
  earlier request filled, and each group's answer (:meth:`SubsetDP.best_of`);
- the same request again finds both.

The memo is bounded by the bytes its DPs hold (:data:`MEMO_BYTES` per model) and by
:data:`MEMO_MODELS` models, the least recently used dropped first in both; each model is kept
beside its DPs, so a reused ``id`` cannot match. A DP is filled under its own lock (the service
plans in several threads); a subset once filled never changes, so readers of a filled group
need no lock.

A DP remembered in one process can be handed to another (the service's work pool, issue 17):
inside :func:`recording` a plan notes every table-model DP it reads and whether it had to compute
any part of one; :func:`install` puts such DPs (pickled copies) into this process's memo, and
inside :func:`remembered_only` a plan reads remembered DPs only and raises :class:`NotRemembered`
before it would compute any part of one. So a plan found complete in a worker's memo can be
answered next time in the service's own process at the cost of reading it.

Any other cost model keeps the request-local sharing: the last DPs of this thread, matched by
the identity of the cost model, the task list and each of its tasks.
"""

from __future__ import annotations

import operator
import threading
from collections import OrderedDict
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

from planner.schedule.cost import CostModel
from planner.schedule.subset_dp import SubsetDP, subset_dp
from planner.schedule.table_cost import TableCostModel
from planner.schedule.task_ends import table_ends
from planner.schedule.tasks import Task

__all__ = [
    "MEMO_BYTES",
    "MEMO_MODELS",
    "NotRemembered",
    "Reads",
    "clear_memo",
    "install",
    "memo_bytes",
    "recording",
    "remembered_only",
    "shared_dp",
]

#: Bytes of remembered DPs per model (assumption: a DP of 12 tasks holds about 0.46 MB, so
#: about 17 of them; a re-plan reuses the full battery's).
MEMO_BYTES = 8_000_000
#: Models whose DPs are remembered (assumption: the service plans on one table at a time).
MEMO_MODELS = 4

_DPKey = tuple[str, float, tuple[tuple[float, float], ...]]


class _ModelMemo:
    def __init__(self, cost: TableCostModel) -> None:
        self.cost = cost  # kept beside its DPs: a reused id cannot match
        self.dps: OrderedDict[_DPKey, SubsetDP] = OrderedDict()
        self.nbytes = 0


_MEMO: dict[int, _ModelMemo] = {}
_MEMO_LOCK = threading.Lock()


def _nbytes(dp: SubsetDP) -> int:
    return int(dp.value.nbytes + dp.last.nbytes + dp.done.nbytes + dp.ends_table.nbytes)


def clear_memo() -> None:
    """Forget every remembered DP (tests)."""
    with _MEMO_LOCK:
        _MEMO.clear()


def _held_memo(cost: TableCostModel) -> _ModelMemo | None:
    """``cost``'s memo if there is one (under ``_MEMO_LOCK``; a reused ``id`` does not match)."""
    hit = _MEMO.get(id(cost))
    return hit if hit is not None and hit.cost is cost else None


def memo_bytes(cost: TableCostModel) -> int:
    """Bytes of the DPs remembered for ``cost`` (0 if none)."""
    with _MEMO_LOCK:
        hit = _held_memo(cost)
        return 0 if hit is None else hit.nbytes


_LAST_KEY = threading.local()  # per thread: the last task list's key, by identity


def _tasks_key(tasks: Sequence[Task]) -> tuple[tuple[float, float], ...]:
    """Each task's (payload, distance) in list order; the last list's is found by the
    identity of the list and of each of its tasks (a plan asks about 20 times for its own)."""
    last: tuple[Any, tuple[Task, ...], tuple[tuple[float, float], ...]] | None = getattr(
        _LAST_KEY, "last", None
    )
    if (
        last is not None
        and last[0] is tasks
        and len(last[1]) == len(tasks)
        and all(map(operator.is_, last[1], tasks))
    ):
        return last[2]
    key = tuple([(float(t.payload_kg), float(t.distance_m)) for t in tasks])
    _LAST_KEY.last = (tasks, tuple(tasks), key)
    return key


def _model_memo(cost: TableCostModel) -> _ModelMemo:
    """``cost``'s memo, made if need be, as the most recently used (under ``_MEMO_LOCK``)."""
    memo = _MEMO.pop(id(cost), None)  # put back last: the least recently used goes first
    if memo is None or memo.cost is not cost:
        if len(_MEMO) >= MEMO_MODELS:
            _MEMO.pop(next(iter(_MEMO)))
        memo = _ModelMemo(cost)
    _MEMO[id(cost)] = memo
    return memo


def _keep(memo: _ModelMemo, key: _DPKey, dp: SubsetDP) -> None:
    """Remember ``dp`` under ``key``, within :data:`MEMO_BYTES` (under ``_MEMO_LOCK``)."""
    memo.dps[key] = dp
    memo.nbytes += _nbytes(dp)
    while memo.nbytes > MEMO_BYTES and len(memo.dps) > 1:
        _, old = memo.dps.popitem(last=False)
        memo.nbytes -= _nbytes(old)


def _remembered(cost: TableCostModel, key: _DPKey, n: int) -> SubsetDP:
    """The remembered DP of these inputs, or a new empty one, remembered from now on."""
    with _MEMO_LOCK:
        memo = _model_memo(cost)
        dp = memo.dps.get(key)
        if dp is not None:
            memo.dps.move_to_end(key)
            return dp
        dp = SubsetDP(n, key[1], key[0])
        _keep(memo, key, dp)
        return dp


class NotRemembered(Exception):
    """Inside :func:`remembered_only`, a plan asked for a subset DP (or a group of one) that this
    process does not hold computed. Not a :class:`~planner.errors.PlannerError`: the input is
    fine, the plan just has work to do (where the caller wants it done)."""


@dataclass
class Reads:
    """What a plan read inside :func:`recording`: each table-model DP by its key, and whether
    any part of one was computed (or a DP of another cost model was used, which no other
    process can be handed)."""

    dps: dict[_DPKey, SubsetDP] = field(default_factory=dict)
    computed: bool = False

    def handed(self) -> list[tuple[_DPKey, SubsetDP]]:
        """The DPs to hand to another process: all of them when the plan computed none (that
        plan can then be made there from them alone), else none."""
        return [] if self.computed or not self.dps else list(self.dps.items())


class _Share(threading.local):
    only = False
    reads: Reads | None = None


_SHARE = _Share()


@contextmanager
def remembered_only() -> Iterator[None]:
    """In this block (this thread), a plan reads remembered DPs only: one that would compute any
    part of a subset DP raises :class:`NotRemembered` first, and leaves the memo as it was."""
    before = _SHARE.only
    _SHARE.only = True
    try:
        yield
    finally:
        _SHARE.only = before


@contextmanager
def recording() -> Iterator[Reads]:
    """In this block (this thread), note the DPs a plan reads (:class:`Reads`)."""
    before = _SHARE.reads
    reads = _SHARE.reads = Reads()
    try:
        yield reads
    finally:
        _SHARE.reads = before


def install(cost: TableCostModel, handed: Sequence[tuple[_DPKey, SubsetDP]]) -> int:
    """Remember DPs handed from another process (:meth:`Reads.handed`, pickled there) for
    ``cost``, which must be the same table model as theirs (the caller checks its
    ``content_hash``). A key already remembered keeps its own DP. Returns how many were added."""
    if type(cost) is not TableCostModel:
        return 0
    added = 0
    with _MEMO_LOCK:
        memo = _model_memo(cost)
        for key, dp in handed:
            mode, soc0, tasks = key
            if key in memo.dps or (dp.mode, dp.soc0, dp.n) != (mode, soc0, len(tasks)):
                continue
            _keep(memo, key, dp)
            added += 1
    return added


def _held(dp: SubsetDP, members: Sequence[int] | None) -> bool:
    """Whether ``dp`` answers for ``members`` (None: all its tasks) without computing."""
    if dp.complete:
        return True
    return members is not None and tuple(sorted(members)) in dp._groups


def _read_only(cost: TableCostModel, key: _DPKey, members: Sequence[int] | None) -> SubsetDP:
    with _MEMO_LOCK:
        hit = _held_memo(cost)
        dp = None if hit is None else hit.dps.get(key)
    if dp is None or not _held(dp, members):
        raise NotRemembered(f"the {key[0]} DP of {len(key[2])} tasks from SOC {key[1]:.6g}")
    return dp


def _filled(
    cost: TableCostModel,
    tasks: Sequence[Task],
    soc0: float,
    mode: str,
    members: Sequence[int] | None,
) -> SubsetDP:
    key: _DPKey = (mode, float(soc0), _tasks_key(tasks))
    reads = _SHARE.reads
    if _SHARE.only:
        dp = _read_only(cost, key, members)
        if reads is not None:
            reads.dps[key] = dp
        return dp
    dp = _remembered(cost, key, len(tasks))
    if reads is not None:
        reads.dps[key] = dp
        if not _held(dp, members):
            reads.computed = True
    if dp.complete:
        return dp
    n = len(tasks)
    with dp.lock:
        if dp.complete:
            return dp
        if dp._ends is None:
            fast = table_ends(cost, tasks)
            assert fast is not None
            dp._ends, dp._table = fast.ends, fast
        if mode == "max" and ((members is not None and len(members) < n) or int(dp.done.sum()) > 1):
            dp.fill(dp._ends, range(n) if members is None else members)
        else:
            dp.run(dp._ends, table=dp._table)
    return dp


_RECENT = threading.local()  # per thread: the DPs of the last task list, by identity
#: DPs kept per thread (assumption: a plan asks for two, from its SOC and from a full battery).
_RECENT_SIZE = 2


def shared_dp(
    cost: CostModel,
    tasks: Sequence[Task],
    soc0: float,
    mode: str,
    members: Sequence[int] | None = None,
) -> SubsetDP:
    """:func:`subset_dp`, shared by the callers of one plan (its order and its sorties ask for
    the DP of the same task list from the same start SOC) and, on the table model, remembered
    across requests (module docstring). ``members``: the group whose subsets the caller reads
    (None: all the tasks); a DP filled group by group computes those it does not hold yet.
    The answer is the one of :func:`subset_dp`.

    Other cost models: the last few DPs of this thread are kept with the very objects they were
    computed from (the cost model, the task list and each of its frozen tasks, compared by
    identity: a new request validates its tasks into new objects, so nothing is shared between
    requests; a list changed in between is recomputed).
    """
    if type(cost) is TableCostModel and tasks:
        return _filled(cost, tasks, soc0, mode, members)
    if _SHARE.only:
        raise NotRemembered(f"a DP on {type(cost).__name__}, which is not remembered")
    if _SHARE.reads is not None:
        _SHARE.reads.computed = True
    recent: list[Any] | None = getattr(_RECENT, "entries", None)
    if recent is None:
        recent = _RECENT.entries = []
    for c, t, items, s0, m, hit in recent:
        if (
            c is cost
            and t is tasks
            and s0 == soc0
            and m == mode
            and len(items) == len(tasks)
            and all(a is b for a, b in zip(items, tasks, strict=True))
        ):
            found: SubsetDP = hit
            if not found.complete:
                assert found._ends is not None
                found.fill(found._ends, range(len(tasks)) if members is None else members)
            return found
    dp = subset_dp(cost, tasks, soc0, mode, members)
    # only the DPs of this task list stay (an earlier request's are dropped, not kept alive)
    recent[:] = [e for e in recent if e[1] is tasks][-(_RECENT_SIZE - 1) :]
    recent.append((cost, tasks, tuple(tasks), float(soc0), mode, dp))
    return dp
