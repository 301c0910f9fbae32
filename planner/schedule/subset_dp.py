"""The subset DP of the ``optimal`` and ``worst`` policies, one layer at a time.

For layer k (subsets of k tasks) every transition ``(task j, subset S ∌ j)`` is one query, and
all of a layer's queries go to the cost model together: one :meth:`TableEnds.ends` call on the
ΔSOC table (:mod:`planner.schedule.task_ends`), else one ``best_end_soc`` call per task. The
best (worst) of each new subset is then one sort: the same value and the same predecessor as
the task-by-task loop of :func:`planner.schedule.order.subset_values` (of equal values the
lowest task index, which that loop keeps because it only replaces a value by a strictly better
one).

:class:`SubsetDP` keeps the transitions (``worst`` reads the first failure from them), and
answers for any group of the tasks in any listed order what the DP over that group alone
would (:class:`planner.schedule.subset_groups.GroupReads`): the values of its subsets are the
same numbers (a subset's value depends only on its own subsets), and the predecessors and ties
are resolved in the group's order. So a plan's order, its sorties' feasible subsets and every
first-fit trial of a sortie are read from one DP per start SOC.
"""

from __future__ import annotations

import functools
import threading
from collections.abc import Callable, Iterator, Sequence

import numpy as np

from planner.errors import ParameterError
from planner.schedule.cost import CostModel
from planner.schedule.subset_groups import _ANSWERS_MAX, GroupReads, Key, _popcount, popcount
from planner.schedule.task_ends import TableEnds, table_ends
from planner.schedule.task_ends_compiled import dp_kernels
from planner.schedule.tasks import Task
from planner.types import BoolArray, FloatArray, IntArray

__all__ = ["EXACT_LIMIT", "SubsetDP", "popcount", "step", "subset_dp"]

#: Largest task count for which ``optimal`` and ``worst`` are exact (2ⁿ DP states).
EXACT_LIMIT = 14

Ends = Callable[[IntArray, FloatArray], FloatArray]


def step(cost: CostModel, task: Task, soc: FloatArray) -> FloatArray:
    """End SOC per start SOC; −inf where the task fails (cut-off or start outside the model)."""
    end, hits = cost.best_end_soc(task.payload_kg, task.distance_m, soc)
    bad = hits | ~np.isfinite(end)
    return np.where(bad, -np.inf, end)


@functools.cache
def _layers(n: int) -> tuple[IntArray, IntArray]:
    """The masks below 2ⁿ by popcount (stable), and where each layer starts (read-only)."""
    pc = _popcount(n)
    order = np.argsort(pc, kind="stable")
    cuts = np.searchsorted(pc[order], np.arange(n + 2))
    order.flags.writeable = False
    cuts.flags.writeable = False
    return order, cuts


def _per_task_ends(cost: CostModel, tasks: Sequence[Task]) -> Ends:
    """Queries answered by one ``best_end_soc`` call per task (any cost model)."""

    def ends(q: IntArray, s: FloatArray) -> FloatArray:
        out = np.full(s.shape[0], -np.inf)
        for j in np.unique(q).tolist():
            sel = np.flatnonzero(q == j)
            task = tasks[j]
            end, hits = cost.best_end_soc(task.payload_kg, task.distance_m, s[sel])
            bad = hits | ~np.isfinite(end)
            out[sel] = np.where(bad, -np.inf, end)
        return out

    return ends


class SubsetDP(GroupReads):
    """Best (``mode="max"``) or worst (``"min"``) end SOC of every subset of ``tasks`` from
    ``soc0``; see :func:`subset_dp`.

    Attributes
    ----------
    value : ndarray
        Per subset mask (bit i = ``tasks[i]``): the highest (lowest) SOC after its tasks in
        some order; −inf where it cannot be completed (max) or some order fails (min). [1]
    last : ndarray
        The task done last on that path (−1 for the empty set and unreached subsets).
    """

    def __init__(self, n: int, soc0: float, mode: str) -> None:
        self.n, self.soc0, self.mode = n, soc0, mode
        size = 1 << n
        self.value: FloatArray = np.full(size, -np.inf if mode == "max" else np.inf)
        self.value[0] = soc0
        self.last: IntArray = np.full(size, -1, dtype=np.int64)
        self.pc = popcount(n)
        # the end SOC of every transition evaluated: ends_table[j, S] = e_j(value[S]) (−inf on
        # failure), NaN where not evaluated
        self.ends_table: FloatArray = np.full((n, size), np.nan)
        # which subsets hold their final value: all after :meth:`run`; those of the groups
        # filled so far after :meth:`fill` (a "max" DP filled group by group)
        self.complete = False
        self.done: BoolArray = np.zeros(size, dtype=bool)
        self.done[0] = True
        self._ends: Ends | None = None
        self._table: TableEnds | None = None  # whose ``ends`` these are (its compiled layers)
        # held while the DP is filled (a remembered DP is shared by the service's threads)
        self.lock = threading.Lock()
        # the answers of best_of / worst_of per group (a group's subsets never change once
        # filled); bounded by _ANSWERS_MAX
        self._answers: dict[tuple[str, tuple[int, ...]], tuple[tuple[int, ...], Key]] = {}
        self._groups: set[tuple[int, ...]] = set()  # the groups filled so far (sorted members)

    def __getstate__(self) -> dict[str, object]:
        """What a copy in another process needs (:func:`planner.schedule.subset_memo.install`):
        the arrays, the groups filled and their answers; not the lock, nor the cost model's
        transition function (made again, from the copy's own table, if it is filled further)."""
        state = dict(self.__dict__)
        del state["lock"], state["pc"]  # (pc: the popcounts shared by every DP of n tasks)
        state["_ends"] = state["_table"] = None
        return state

    def __setstate__(self, state: dict[str, object]) -> None:
        self.__dict__.update(state)
        self.pc = popcount(self.n)
        self.lock = threading.Lock()

    def run(self, ends: Ends, compiled: bool | None = None, table: TableEnds | None = None) -> None:
        """Fill the DP, layer by layer; ``ends`` answers a layer's queries. With numba (the
        ``fast`` extra, unless ``compiled`` is False) a layer's transitions are listed and
        reduced by compiled loops (:mod:`planner.schedule.task_ends_compiled`) in the order of
        the task-by-task loop, one transition at a time; else by numpy (one sort a layer).
        ``table``: the :class:`TableEnds` whose ``ends`` these are; with numba its compiled
        kernel then runs the layers in one call (:meth:`TableEnds.dp_layers`), and ``ends``
        answers only a layer that kernel leaves (a query on a SOC node, or one whose table
        parts are not gathered yet): the same queries, answers and reductions."""
        n, value = self.n, self.value
        order, cuts = _layers(n)
        kern = dp_kernels() if compiled is not False else None
        if kern is None:
            self._run_numpy(ends, order, cuts)
        else:
            list_fn, reduce_fn = kern
            is_max = self.mode == "max"
            widest = int(max(cuts[k + 1] - cuts[k] for k in range(n))) if n else 0
            size = widest * n
            jj = np.empty(size, dtype=np.int64)
            src = np.empty(size, dtype=np.int64)
            scratch = (jj, src, np.empty(size), np.empty(size, dtype=np.int64),
                       np.empty(widest, dtype=np.int64), np.empty(widest, dtype=np.int64),
                       np.empty(widest))  # fmt: skip
            k = 0
            while k < n:
                if table is not None:
                    got = table.dp_layers(
                        order, cuts, k, value, self.last, self.ends_table, is_max, scratch
                    )
                    if got is None:  # no compiled kernel: layer by layer from here
                        table = None
                        continue
                    k, c = got
                    if k >= n:
                        break
                else:
                    layer = order[cuts[k] : cuts[k + 1]]
                    c = int(list_fn(layer, value, n, is_max, jj, src))
                    if c == 0:
                        if is_max:
                            break
                        k += 1
                        continue
                jk, sk = jj[:c], src[:c]
                start = value[sk]
                if is_max:  # every source listed is completable (finite)
                    end = np.asarray(ends(jk, start), dtype=np.float64)
                else:
                    end = np.full(c, -np.inf)
                    live = np.flatnonzero(np.isfinite(start))
                    if live.size:
                        end[live] = ends(jk[live], start[live])
                reduce_fn(jk, sk, end, value, self.last, self.ends_table, is_max)
                k += 1
        if self.mode == "min":
            value[np.isposinf(value)] = -np.inf
        self.complete = True

    def fill(self, ends: Ends, members: Sequence[int], compiled: bool | None = None) -> None:
        """Compute only the subsets of the group ``members`` that are not computed yet (a
        ``"max"`` DP): their values, predecessors and transitions are the ones :meth:`run` gives.

        A subset's value depends only on its own subsets, so the subsets of a group, layer by
        layer, need only transitions inside the group: for each new subset D every ``(j, D∖j)``
        whose source is completable, listed task by task in increasing task index and reduced
        by strict improvement, as :meth:`run` reduces each target's transitions. The first-fit
        trials of a sortie on a full battery ask for a few hundred of the 2ⁿ subsets.
        """
        if self.complete:
            return
        if self.mode != "max":
            raise ParameterError("subset DP: only a 'max' DP is filled group by group")
        group = tuple(sorted(members))
        if group in self._groups:
            return
        kern = dp_kernels() if compiled is not False else None
        for jk, sk in self._new_layers(members):
            end = np.asarray(ends(jk, self.value[sk]), dtype=np.float64)
            if kern is not None:
                _, reduce_fn = kern
                reduce_fn(jk, sk, end, self.value, self.last, self.ends_table, True)
            else:
                self._reduce_numpy(jk, sk, end)
        self.complete = bool(self.done.all())  # every subset computed: the whole DP's answer
        if len(self._groups) >= _ANSWERS_MAX:
            self._groups.clear()
        self._groups.add(group)

    #: Up to this many members a group's new subsets are listed in Python (cheaper than the
    #: array set-up for the few dozen subsets of a sortie); beyond, with numpy.
    _LIST_IN_PYTHON = 8

    def _new_layers(self, members: Sequence[int]) -> Iterator[tuple[IntArray, IntArray]]:
        """Per layer, the transitions ``(j, S)`` into the group's subsets not computed yet, from
        completable sources, each target's in increasing task index; marks them computed. A
        layer is listed only after the one before it is reduced (its sources' values)."""
        value, done = self.value, self.done
        order = sorted(members)  # the task-by-task order of run's transitions into one target
        m = len(order)
        if m <= self._LIST_IN_PYTHON:
            masks = [0] * (1 << m)
            by_size: list[list[int]] = [[] for _ in range(m + 1)]
            for g in range(1, 1 << m):
                low = g & -g
                masks[g] = masks[g ^ low] | (1 << order[low.bit_length() - 1])
                by_size[g.bit_count()].append(masks[g])
            for k in range(1, m + 1):
                new = [d for d in by_size[k] if not done[d]]
                if not new:
                    continue
                done[new] = True
                js: list[int] = []
                srcs: list[int] = []
                for d in new:
                    for j in order:
                        bit = 1 << j
                        if d & bit and value[d ^ bit] > -np.inf:
                            js.append(j)
                            srcs.append(d ^ bit)
                if js:
                    yield np.array(js, dtype=np.int64), np.array(srcs, dtype=np.int64)
            return
        gm = self.group_masks(order)
        pcg = popcount(m)
        for k in range(1, m + 1):
            layer = gm[pcg == k]
            layer = layer[~done[layer]]
            if layer.size == 0:
                continue
            done[layer] = True
            jparts, sparts = [], []
            for j in order:
                nbit = np.int64(1) << j
                src = layer[(layer & nbit) != 0] ^ nbit
                src = src[np.isfinite(value[src])]
                jparts.append(np.full(src.shape[0], j, dtype=np.int64))
                sparts.append(src)
            jk, sk = np.concatenate(jparts), np.concatenate(sparts)
            if jk.shape[0]:
                yield jk, sk

    def _reduce_numpy(
        self, jk: IntArray, sk: IntArray, end: FloatArray, is_max: bool = True
    ) -> None:
        """:func:`reduce_layer` with numpy: per target the best end SOC (the highest for a
        ``"max"`` DP, among the transitions that do not fail; else the lowest of all), of equal
        ones the lowest task index (what strict improvement in that order keeps)."""
        self.ends_table[jk, sk] = end
        dst = sk | (np.int64(1) << jk)
        if is_max:
            cand = np.flatnonzero(end > -np.inf)
            key = -end[cand]
        else:
            cand = np.arange(end.shape[0])
            key = end
        if cand.size == 0:
            return
        srt = cand[np.lexsort((jk[cand], key, dst[cand]))]
        d = dst[srt]
        first = np.ones(d.shape[0], dtype=bool)
        first[1:] = d[1:] != d[:-1]
        pick = srt[first]
        self.value[dst[pick]] = end[pick]
        self.last[dst[pick]] = jk[pick]

    def _run_numpy(self, ends: Ends, order: IntArray, cuts: IntArray) -> None:
        n, value = self.n, self.value
        bits = np.arange(n, dtype=np.int64)
        for k in range(n):
            layer = order[cuts[k] : cuts[k + 1]]
            if self.mode == "max":
                layer = layer[np.isfinite(value[layer])]
            if layer.size == 0:
                break
            free = ((layer[None, :] >> bits[:, None]) & 1) == 0  # (n, L): j not in S
            jj, pos = np.nonzero(free)  # task-major, then layer order
            src = layer[pos]
            start = value[src]
            end = np.full(src.shape[0], -np.inf)
            live = np.flatnonzero(np.isfinite(start))
            if live.size:
                end[live] = ends(jj[live], start[live])
            self._reduce_numpy(jj, src, end, self.mode == "max")

    # ---- reading a group of the tasks ------------------------------------------------------


def subset_dp(
    cost: CostModel,
    tasks: Sequence[Task],
    soc0: float,
    mode: str = "max",
    members: Sequence[int] | None = None,
) -> SubsetDP:
    """The layered subset DP of ``tasks`` from ``soc0`` (see the module docstring).

    ``members``: only the subsets of that group are needed for now. A ``"max"`` DP on the
    ΔSOC table (:class:`TableEnds`) then computes just those (:meth:`SubsetDP.fill`) and
    computes more when :func:`shared_dp` is asked for another group; otherwise all of them.
    """
    n = len(tasks)
    dp = SubsetDP(n, float(soc0), mode)
    fast = table_ends(cost, tasks)
    if fast is not None and mode == "max" and members is not None and len(members) < n:
        dp._ends, dp._table = fast.ends, fast
        dp.fill(fast.ends, members)
        return dp
    dp.run(fast.ends if fast is not None else _per_task_ends(cost, tasks), table=fast)
    return dp
