"""The layered subset DP and its batched table queries give the task-by-task answers (issue 17).

References, computed independently of :mod:`planner.schedule.subset_dp`:

- :func:`_reference_dp`: the DP as it was written before (one ``best_end_soc`` call per layer
  and task, a subset's value replaced only by a strictly better one, tasks in index order);
- :meth:`TableCostModel.best_end_soc` for the batched queries of :class:`TableEnds`;
- for the group readers, the DP run on the group alone (its own task list and order).

Values must be equal to 1e-12 (the batched queries evaluate the same interpolant with the same
operations; only a refinement window's first scalar query in the model is answered by the blend
of its points instead of its lines' envelope, which can pick a neighbouring point in a near-tie),
and predecessors, orders and failure patterns identical.
"""

from __future__ import annotations

import random
from typing import Any

import numpy as np
import pytest

from planner.schedule import Task, optimal_order, worst_order
from planner.schedule.subset_dp import SubsetDP, popcount, step, subset_dp
from planner.schedule.table_cost import TableCostModel
from planner.schedule.task_ends import TableEnds, table_ends
from planner.table import DeltaSocTable

TOL = 1e-12


def _random_set(rng: random.Random, n: int) -> list[Task]:
    weights = [0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4]
    return [
        Task(str(i), rng.choice(weights), float(rng.randrange(100, 1001, 25))) for i in range(n)
    ]


def _reference_dp(cost: Any, tasks: list[Task], soc0: float, mode: str) -> tuple[Any, Any]:
    """The subset DP task by task (the computation before the batched layers)."""
    n = len(tasks)
    size = 1 << n
    value = np.full(size, -np.inf if mode == "max" else np.inf)
    value[0] = soc0
    last = np.full(size, -1, dtype=np.int64)
    pc = popcount(n)
    idx = np.arange(size, dtype=np.int64)
    for k in range(n):
        layer = idx[pc == k]
        if mode == "max":
            layer = layer[np.isfinite(value[layer])]
        if layer.size == 0:
            break
        for j in range(n):
            src = layer[((layer >> j) & 1) == 0]
            start = value[src]
            end = np.full(src.size, -np.inf)
            live = np.isfinite(start)
            if live.any():
                end[live] = step(cost, tasks[j], start[live])
            dst = src | (1 << j)
            better = end > value[dst] if mode == "max" else end < value[dst]
            value[dst[better]] = end[better]
            last[dst[better]] = j
    if mode == "min":
        value[np.isposinf(value)] = -np.inf
    return value, last


def _same_values(a: Any, b: Any) -> None:
    np.testing.assert_array_equal(np.isfinite(a), np.isfinite(b))
    ok = np.isfinite(a)
    np.testing.assert_allclose(a[ok], b[ok], rtol=0, atol=TOL)


def test_batched_queries_match_best_end_soc(default_table: DeltaSocTable) -> None:
    # All tasks' queries in one call, in random order, at random SOCs, exactly on the SOC
    # nodes and outside the axis, twice (windows gathered, then reused).
    cost = TableCostModel(default_table)
    rng = np.random.default_rng(7)
    tasks = [
        Task(str(i), float(rng.uniform(0.1, 0.4)), float(rng.uniform(100, 1000))) for i in range(9)
    ]
    nodes = np.asarray(default_table.axes.soc)
    socs = np.concatenate([rng.uniform(0.0, 1.0, 300), nodes, [1.2, -0.1, 0.05]])
    q = rng.integers(0, len(tasks), socs.shape[0])
    for _ in range(2):
        got = TableEnds(cost, tasks).ends(q, socs)
        want = np.empty_like(got)
        for j, task in enumerate(tasks):
            sel = q == j
            want[sel] = step(cost, task, socs[sel])
        _same_values(got, want)


@pytest.mark.parametrize("mode", ["max", "min"])
def test_dp_equals_the_task_by_task_dp(default_table: DeltaSocTable, mode: str) -> None:
    # 24 random task sets of 1..12 tasks from random start SOCs: values, predecessors.
    cost = TableCostModel(default_table)
    rng = random.Random(11 if mode == "max" else 12)
    for case in range(24):
        tasks = _random_set(rng, 12 if case < 2 else rng.randint(1, 10))
        soc0 = rng.choice([1.0, 0.6, 0.47, round(rng.uniform(0.15, 1.0), 3)])
        dp = subset_dp(cost, tasks, soc0, mode)
        value, last = _reference_dp(cost, tasks, soc0, mode)
        _same_values(dp.value, value)
        np.testing.assert_array_equal(dp.last, last)


def test_per_task_path_equals_the_batched_path(default_table: DeltaSocTable) -> None:
    # A cost model that is not exactly a TableCostModel takes one best_end_soc call per task.
    class Other(TableCostModel):
        pass

    fast, other = TableCostModel(default_table), Other(default_table)
    assert table_ends(other, [Task("a", 0.1, 100.0)]) is None
    rng = random.Random(13)
    for _ in range(6):
        tasks = _random_set(rng, rng.randint(2, 9))
        for mode in ("max", "min"):
            a, b = subset_dp(fast, tasks, 0.8, mode), subset_dp(other, tasks, 0.8, mode)
            _same_values(a.value, b.value)
            np.testing.assert_array_equal(a.last, b.last)


def _group_alone(dp: SubsetDP, cost: Any, tasks: list[Task], members: list[int]) -> None:
    group = [tasks[j] for j in members]
    if dp.mode == "max":
        got, key = dp.best_of(members)
        want = optimal_order(cost, group, dp.soc0)
    else:
        got, key = dp.worst_of(members)
        want = worst_order(cost, group, dp.soc0)
    assert key[0] == want.key[0]
    assert abs(key[1] - want.key[1]) <= TOL
    assert tuple(got) == want.order[: len(got)]


@pytest.mark.parametrize("mode", ["max", "min"])
def test_any_group_read_from_one_dp_is_the_groups_own_dp(
    default_table: DeltaSocTable, mode: str
) -> None:
    # Groups of the tasks in any order (with equal tasks: ties resolved in the group's order),
    # read from one DP over all of them, against the exact order of the group alone.
    cost = TableCostModel(default_table)
    rng = random.Random(21 if mode == "max" else 22)
    for _ in range(8):
        tasks = _random_set(rng, rng.randint(3, 10))
        tasks.append(Task("twin", tasks[0].payload_kg, tasks[0].distance_m))
        soc0 = rng.choice([1.0, 0.6, round(rng.uniform(0.2, 1.0), 3)])
        dp = subset_dp(cost, tasks, soc0, mode)
        for _ in range(6):
            members = rng.sample(range(len(tasks)), rng.randint(1, len(tasks)))
            _group_alone(dp, cost, tasks, members)
        _group_alone(dp, cost, tasks, [len(tasks) - 1, 0])  # the twins, reversed


def _old_feasible_subsets(
    cost: Any, tasks: Any, members: Any, policy: str, soc0: float, reserve: float
) -> list[bool]:
    """Each sortie search's feasible subsets from a DP over the servable tasks alone."""
    from planner.schedule.order import fixed_order_feasible, hlf_order

    group = [tasks[j] for j in members]
    if policy in ("optimal", "worst"):
        value, _ = _reference_dp(cost, group, soc0, "max" if policy == "optimal" else "min")
        out: list[bool] = (value >= reserve).tolist()
        out[0] = True
        return out
    rank = hlf_order(group) if policy == "hlf" else tuple(range(len(group)))
    return fixed_order_feasible(cost, group, rank, soc0, reserve)


@pytest.mark.parametrize("seed", range(1, 5))
def test_sorties_of_exact_policies_equal_one_dp_per_sortie(
    default_table: DeltaSocTable, seed: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Whole plan documents of the exact policies (8 to 12 tasks: exact partitions and
    # first-fit sorties) on the executor's rule (k·σ, a consumption multiplier), against the
    # computation before: point-by-point queries, every order and every sortie's feasible
    # subsets from a DP of that sortie's own tasks (no DP shared within the plan).
    from test_schedule_fast import DirectCost, _compare

    from planner.safety import ConsumptionCorrection, SafetyInputs
    from planner.schedule import plan
    from planner.schedule import sorties as sorties_module
    from planner.schedule.plan import _order_for

    fast, direct = TableCostModel(default_table), DirectCost(default_table)
    rng = random.Random(300 + seed)
    for case in range(3):
        n = rng.choice([8, 10, 11, 12])
        tasks = _random_set(rng, n)
        policy = rng.choice(["optimal", "worst"])
        soc0 = rng.choice([0.6, 0.47, round(rng.uniform(0.3, 0.9), 3)])
        mult = rng.choice([1.0, 1.12])
        safety = SafetyInputs(
            sigma_soc=rng.choice([0.0, 0.019]),
            correction=ConsumptionCorrection(mult, 0.05 if mult != 1.0 else 0.1, int(mult != 1)),
        )
        kw: dict[str, Any] = {"policy": policy, "initial_soc": soc0, "reserve_soc": 0.1}
        a = plan(tasks, fast, safety=safety, **kw)
        assert a.sorties
        with monkeypatch.context() as m:
            m.setattr(sorties_module, "_feasible_subsets", _old_feasible_subsets)
            m.setattr(
                sorties_module,
                "_group_order",
                lambda cost, ts, members, pol, s0: (
                    _order_for(cost, [ts[j] for j in members], pol, s0).order
                ),
            )
            b = plan(tasks, direct, safety=safety, **kw)
        _compare(a.to_dict(), b.to_dict(), f"case {case} ({n} tasks, {policy})")


def test_compiled_queries_are_the_numpy_path_to_the_last_bit(default_table: DeltaSocTable) -> None:
    # numba's kernels (the `fast` extra) against the numpy path, tolerance 0: the same
    # operations in the same order; both gather their windows on their own copy of the model.
    from planner.schedule.task_ends_compiled import ends_kernels

    if ends_kernels() is None:
        pytest.skip("numba is not installed (the `fast` extra) or SOCPLAN_NO_NUMBA is set")
    rng = np.random.default_rng(31)
    tasks = [
        Task(str(i), float(rng.uniform(0.1, 0.4)), float(rng.uniform(100, 1000))) for i in range(12)
    ]
    socs = np.concatenate([rng.uniform(0.0, 1.0, 2000), np.asarray(default_table.axes.soc)])
    q = rng.integers(0, len(tasks), socs.shape[0])
    numpy_cost, numba_cost = TableCostModel(default_table), TableCostModel(default_table)
    for _ in range(2):
        a = TableEnds(numpy_cost, tasks, compiled=False).ends(q, socs)
        b = TableEnds(numba_cost, tasks).ends(q, socs)
        np.testing.assert_array_equal(a, b)
    for soc0, mode in ((1.0, "max"), (0.6, "min")):
        dp = SubsetDP(len(tasks), soc0, mode)
        dp.run(TableEnds(numpy_cost, tasks, compiled=False).ends, compiled=False)
        other = subset_dp(numba_cost, tasks, soc0, mode)
        np.testing.assert_array_equal(dp.value, other.value)
        np.testing.assert_array_equal(dp.last, other.last)
        np.testing.assert_array_equal(dp.ends_table, other.ends_table)


def test_layers_in_one_compiled_call_are_the_layer_by_layer_dp(
    default_table: DeltaSocTable,
) -> None:
    # The DP's layers run by one compiled call (TableEnds.dp_layers, session 9), which hands a
    # layer back when a query is on a SOC node or its table parts are not gathered yet, against
    # the layer-by-layer compiled path and the numpy path, tolerance 0: values, predecessors and
    # every transition. A fresh model per case, so the first DPs stop and resume.
    from planner.schedule.task_ends_compiled import layers_kernel

    if layers_kernel() is None:
        pytest.skip("numba is not installed (the `fast` extra) or SOCPLAN_NO_NUMBA is set")
    rng = random.Random(41)
    nodes = [float(x) for x in default_table.axes.soc]
    resumed = 0
    for case in range(6):
        tasks = _random_set(rng, rng.choice([5, 9, 12]))
        one, by_layer, numpy_cost = (TableCostModel(default_table) for _ in range(3))
        for soc0 in (rng.choice(nodes[3:]), round(rng.uniform(0.3, 1.0), 6), 1.0):
            for mode in ("max", "min"):
                calls = []
                table = TableEnds(one, tasks)
                real = table.dp_layers

                def counted(*a: Any, _real: Any = real, _calls: Any = calls) -> Any:
                    got = _real(*a)
                    _calls.append(got)
                    return got

                table.dp_layers = counted  # type: ignore[method-assign]
                a = SubsetDP(len(tasks), soc0, mode)
                a.run(table.ends, table=table)
                resumed += len(calls) > 1
                b = SubsetDP(len(tasks), soc0, mode)
                b.run(TableEnds(by_layer, tasks).ends)
                c = SubsetDP(len(tasks), soc0, mode)
                c.run(TableEnds(numpy_cost, tasks, compiled=False).ends, compiled=False)
                for other in (b, c):
                    np.testing.assert_array_equal(a.value, other.value, f"case {case}")
                    np.testing.assert_array_equal(a.last, other.last)
                    np.testing.assert_array_equal(a.ends_table, other.ends_table)
    assert resumed > 0


@pytest.mark.parametrize("listing", ["python", "numpy"])
def test_dp_filled_group_by_group_is_the_whole_dp(
    default_table: DeltaSocTable, listing: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    # A "max" DP filled only for the groups asked (the first-fit trials on a full battery),
    # group after group as a sortie grows, then for all the tasks: every computed subset's
    # value, predecessor and transitions equal the whole DP's with tolerance 0, the subsets of
    # each group are computed when it is read, and each group's best order is the whole DP's;
    # with the compiled reduction and with numpy's, both listings.
    from planner.schedule.order import exact_order_of

    if listing == "numpy":
        monkeypatch.setattr(SubsetDP, "_LIST_IN_PYTHON", 0)
    cost = TableCostModel(default_table)
    rng = random.Random(91)
    for case in range(6):
        n = rng.randint(4, 12)
        tasks = _random_set(rng, n)
        soc0 = rng.choice([1.0, 0.8, 0.6])
        whole = subset_dp(cost, tasks, soc0, "max")
        ends = TableEnds(cost, tasks).ends
        for compiled in (None, False):
            dp = SubsetDP(n, soc0, "max")
            members: list[int] = []
            for j in rng.sample(range(n), n):
                members.append(j)
                dp.fill(ends, members, compiled=compiled)
                gm = dp.group_masks(members)
                assert dp.done[gm].all()
                np.testing.assert_array_equal(dp.value[gm], whole.value[gm])
                assert exact_order_of(dp, tasks, members) == exact_order_of(whole, tasks, members)
            assert dp.done.all()
            np.testing.assert_array_equal(dp.value, whole.value)
            np.testing.assert_array_equal(dp.last, whole.last)
            reached = np.isfinite(whole.value)  # the transitions from completable subsets
            np.testing.assert_array_equal(dp.ends_table[:, reached], whole.ends_table[:, reached])
            assert np.isnan(dp.ends_table[:, ~reached]).all(), f"case {case}"


def test_shared_dp_fills_what_each_group_needs(default_table: DeltaSocTable) -> None:
    # shared_dp asked for groups of one task list from a full battery computes only their
    # subsets, then the rest when asked for all the tasks; its answers are the whole DP's.
    from planner.schedule.subset_memo import shared_dp

    cost = TableCostModel(default_table)
    tasks = _random_set(random.Random(5), 10)
    whole = subset_dp(cost, tasks, 1.0, "max")
    dp = shared_dp(cost, tasks, 1.0, "max", [2, 7])
    assert not dp.complete and int(dp.done.sum()) == 4
    assert shared_dp(cost, tasks, 1.0, "max", [2, 7, 3]) is dp and int(dp.done.sum()) == 8
    gm = dp.group_masks([2, 7, 3])
    np.testing.assert_array_equal(dp.value[gm], whole.value[gm])
    assert shared_dp(cost, tasks, 1.0, "max") is dp and dp.done.all()
    np.testing.assert_array_equal(dp.value, whole.value)
    np.testing.assert_array_equal(dp.last, whole.last)
