"""The fewest-sorties cover (:func:`planner.schedule.sorties._exact_partition`) against the
walk over every submask as it was written before (issue 17): the same batteries, ties included,
on feasibility closed under subsets and on arbitrary patterns, walked in Python and
vectorised; and the hlf / given feasibility walk on 10-12 tasks."""

from __future__ import annotations

import random

import pytest

from planner.schedule import Task
from planner.table import DeltaSocTable


def _reference_partition(
    n: int, feas_fresh: list[bool], feas_current: list[bool]
) -> tuple[int, list[int]] | None:
    """The fewest-sorties cover as written before (every submask walked)."""
    full, inf = (1 << n) - 1, n + 1
    cover, choice = [inf] * (1 << n), [0] * (1 << n)
    cover[0] = 0
    for s in range(1, 1 << n):
        low = s & -s
        rest = sub = s ^ low
        best, pick = inf, 0
        while True:
            t = sub | low
            if feas_fresh[t] and cover[s ^ t] + 1 < best:
                best, pick = cover[s ^ t] + 1, t
            if sub == 0:
                break
            sub = (sub - 1) & rest
        cover[s], choice[s] = best, pick
    best_total, best_first = inf, -1
    sub = full
    while True:
        if feas_current[sub]:
            total = cover[full ^ sub]
            if total < best_total or (
                total == best_total and bin(sub).count("1") > bin(best_first).count("1")
            ):
                best_total, best_first = total, sub
        if sub == 0:
            break
        sub = (sub - 1) & full
    if best_total >= inf:
        return None
    masks, s = [best_first], full ^ best_first
    while s:
        masks.append(choice[s])
        s ^= choice[s]
    return best_total, masks


@pytest.mark.parametrize("path", ["python", "numpy"])
def test_exact_partition_is_the_submask_walk(path: str, monkeypatch: pytest.MonkeyPatch) -> None:
    # The cover that tries only the fresh battery's feasible subsets (when fewer than a set's
    # submasks) picks the same batteries as the walk over every submask, ties included: on
    # feasibility closed under subsets (as the planner's are) and on arbitrary patterns.
    from planner.schedule import sortie_cover
    from planner.schedule.sorties import _exact_partition

    monkeypatch.setattr(sortie_cover, "_PYTHON_UP_TO", 99 if path == "python" else 0)
    monkeypatch.setattr(sortie_cover, "_KEPT", 0)  # every table computed on this path
    rng = random.Random(23)
    for case in range(60):
        n = rng.randint(1, 10) if case % 4 else 10
        cap = rng.randint(1, n)
        w = [rng.uniform(0.1, 1.0) for _ in range(n)]
        load = [sum(w[b] for b in range(n) if m >> b & 1) for m in range(1 << n)]
        if case % 3:  # closed under subsets: a load and a task-count limit
            fresh = [load[m] <= 1.5 and m.bit_count() <= cap for m in range(1 << n)]
            current = [load[m] <= 0.7 and m.bit_count() <= cap for m in range(1 << n)]
        else:
            fresh = [rng.random() < 0.4 for _ in range(1 << n)]
            current = [rng.random() < 0.4 for _ in range(1 << n)]
        fresh[0] = current[0] = True
        assert _exact_partition(n, fresh, current) == _reference_partition(n, fresh, current)


def test_fixed_order_walk_on_10_to_12_tasks(default_table: DeltaSocTable) -> None:
    # The feasibility walk of the hlf / given sorties (the infeasible subsets' supersets
    # marked as they are found, in Python or, for many supersets, vectorised) against every
    # subset chained, on larger sets than test_schedule_fast's.
    from test_schedule_fast import _every_subset_feasible

    from planner.schedule import as_cost_model, hlf_order
    from planner.schedule.order import fixed_order_feasible

    cost = as_cost_model(default_table)
    rng = random.Random(8)
    for _ in range(6):
        n = rng.randint(10, 12)
        weights = [0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4]
        tasks = [
            Task(str(i), rng.choice(weights), float(rng.randrange(100, 1001, 25))) for i in range(n)
        ]
        rank = hlf_order(tasks) if rng.random() < 0.5 else tuple(range(n))
        soc0 = rng.choice([1.0, 0.47, 0.6])
        reserve = rng.choice([0.1, 0.2])
        got = fixed_order_feasible(cost, tasks, rank, soc0, reserve)
        assert got == _every_subset_feasible(cost, tasks, rank, soc0, reserve), (n, soc0)


def test_remembered_walks_are_the_walks_of_each_group(default_table: DeltaSocTable) -> None:
    # The hlf / given sorties' feasibility walk is remembered by the tasks' payloads and
    # distances in rank order (the walk run over rank positions, then relabelled): for random
    # groups of 1-10 tasks, asked first, again, as another group with the same tasks in another
    # input order, and with another reserve or start SOC, the answer is the walk of that very
    # group in its rank (fixed_order_feasible as the sorties called it before), and the
    # second ask is remembered.
    from planner.schedule import hlf_order
    from planner.schedule import sorties as sorties_module
    from planner.schedule.order import fixed_order_feasible
    from planner.schedule.table_cost import TableCostModel

    cost = TableCostModel(default_table)
    rng = random.Random(5)
    weights = [0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4]
    remembered = 0
    for case in range(24):
        n = rng.randint(1, 10)
        tasks = [
            Task(str(i), rng.choice(weights), float(rng.randrange(100, 1001, 25))) for i in range(n)
        ]
        policy = rng.choice(["hlf", "given"])
        soc0 = rng.choice([1.0, 0.47, round(rng.uniform(0.2, 1.0), 3)])
        shuffled = rng.sample(tasks, n)
        asks = [(tasks, soc0, 0.1), (tasks, soc0, 0.1), (shuffled, soc0, 0.1)]
        asks += [(tasks, soc0, 0.15), (tasks, 0.9 * soc0, 0.1)]  # another reserve, SOC
        for group, soc0, reserve in asks:
            members = list(range(n))
            before = len(sorties_module._walked(cost)[0])
            got = sorties_module._feasible_subsets(cost, group, members, policy, soc0, reserve)
            remembered += len(sorties_module._walked(cost)[0]) == before
            rank = hlf_order(group) if policy == "hlf" else tuple(range(n))
            want = fixed_order_feasible(cost, group, rank, soc0, reserve)
            assert got == want, (case, policy, n)
    assert remembered >= 24  # the second ask of every case at least


def test_walks_between_two_equal_walks_are_the_walks(
    default_table: DeltaSocTable, monkeypatch: pytest.MonkeyPatch
) -> None:
    # A vehicle re-plans the same tasks from start SOCs drawn anew: a walk from a SOC between
    # two walked SOCs whose answers are equal is that answer (the monotonicity condition).
    # For random groups of 2-8 tasks, 40 start SOCs each in random order in a range where
    # subsets change feasibility, every answer must equal fixed_order_feasible from that very
    # SOC, and some must come from the brackets (fewer walks than asks).
    from planner.schedule import hlf_order
    from planner.schedule import order as order_module
    from planner.schedule import sorties as sorties_module
    from planner.schedule.order import fixed_order_feasible
    from planner.schedule.table_cost import TableCostModel

    monkeypatch.setattr(sorties_module, "_SERIES_MAX", 24)  # series started anew too
    cost = TableCostModel(default_table)
    walks = []

    def counted(*args: object) -> list[bool]:
        walks.append(1)
        return fixed_order_feasible(*args)  # type: ignore[arg-type]

    monkeypatch.setattr(order_module, "fixed_order_feasible", counted)
    rng = random.Random(23)
    weights = [0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4]
    asks = 0
    distinct = 0
    for case in range(8):
        n = rng.randint(2, 8)
        tasks = [
            Task(str(i), rng.choice(weights), float(rng.randrange(100, 1001, 25))) for i in range(n)
        ]
        policy = rng.choice(["hlf", "given"])
        reserve = rng.choice([0.1, 0.15])
        lo = rng.uniform(0.2, 0.6)
        socs = [round(rng.uniform(lo, lo + 0.15), 6) for _ in range(40)]
        rank = hlf_order(tasks) if policy == "hlf" else tuple(range(n))
        answers = set()
        for soc0 in socs:
            got = sorties_module._feasible_subsets(
                cost, tasks, list(range(n)), policy, soc0, reserve
            )
            want = fixed_order_feasible(cost, tasks, rank, soc0, reserve)
            assert got == want, (case, soc0)
            answers.add(tuple(want))
            asks += 1
        distinct += len(answers)
    assert distinct > 8 * 2  # the ranges cross feasibility changes
    assert len(walks) < asks * 2 // 3, (len(walks), asks, distinct)


def test_a_full_series_keeps_the_ends_of_its_runs() -> None:
    # _prune keeps the first and last start SOC of each run of equal answers; a SOC inside a
    # run is still bracketed by them, one between two runs is not; of more run ends than half
    # the bound, the half nearest the SOC just walked.
    from planner.schedule import sorties as sorties_module

    a, b, c = [True, False], [True, True], [False, False]
    socs = [0.1 * i for i in range(10)]
    series: tuple[list[float], list[list[bool]]] = (list(socs), [a, a, a, b, b, b, b, c, c, c])
    sorties_module._prune(series, 0.5)
    assert series[0] == [socs[i] for i in (0, 2, 3, 6, 7, 9)]
    assert series[1] == [a, a, b, b, c, c]
    assert sorties_module._bracketed(series, 0.05) == a
    assert sorties_module._bracketed(series, 0.45) == b
    assert sorties_module._bracketed(series, 0.25) is None  # between the runs of a and b
    # 70 SOCs, each its own run: the 32 nearest the SOC just walked stay
    many = ([0.1 * i for i in range(70)], [[i % 2 == 0] for i in range(70)])
    sorties_module._prune(many, 0.1 * 35)
    assert many == ([0.1 * i for i in range(19, 51)], [[i % 2 == 0] for i in range(19, 51)])


def test_drawn_start_socs_need_fewer_and_fewer_walks(
    default_table: DeltaSocTable, monkeypatch: pytest.MonkeyPatch
) -> None:
    # A vehicle re-plans Table IX's tasks from start SOCs drawn anew in [0.45, 0.49] (as
    # benchmarks/bench_api.py's replan-047; the answer changes at 7 SOCs there): every answer
    # is the walk from that SOC, and a full series keeps where its answer changes, so the last
    # 100 of 400 asks walk at most 10 times (5 on this table; a series cleared when full, as
    # up to session 11, walked 20 times there).
    from planner.schedule import hlf_order
    from planner.schedule import order as order_module
    from planner.schedule import sorties as sorties_module
    from planner.schedule.order import fixed_order_feasible
    from planner.schedule.table_cost import TableCostModel

    monkeypatch.setattr(sorties_module, "_WALKED", {})
    cost = TableCostModel(default_table)
    walks: list[int] = []
    asked: list[float] = []

    def counted(*args: object) -> list[bool]:
        walks.append(len(asked))
        return fixed_order_feasible(*args)  # type: ignore[arg-type]

    monkeypatch.setattr(order_module, "fixed_order_feasible", counted)
    table_ix = [(0.3, 100.0), (0.1, 200.0), (0.4, 300.0), (0.3, 400.0), (0.4, 600.0), (0.2, 900.0)]
    tasks = [Task(str(i + 1), w, d) for i, (w, d) in enumerate(table_ix)]
    rank = hlf_order(tasks)
    rng = random.Random(47)
    for _ in range(400):
        soc0 = rng.uniform(0.45, 0.49)
        got = sorties_module._feasible_subsets(cost, tasks, list(range(6)), "hlf", soc0, 0.1)
        assert got == fixed_order_feasible(cost, tasks, rank, soc0, 0.1), soc0
        asked.append(soc0)
    late = sum(1 for w in walks if w >= 300)
    assert late <= 10, (late, len(walks))


def test_remembered_cover_tables_are_the_tables(monkeypatch: pytest.MonkeyPatch) -> None:
    # Patterns asked again and again in random order (a re-plan asks its fresh battery's
    # again), with the memo bounded to 5 tables: each answer == the table computed afresh.
    from planner.schedule import sortie_cover

    monkeypatch.setattr(sortie_cover, "_TABLES", {})
    monkeypatch.setattr(sortie_cover, "_KEPT", 5)
    rng = random.Random(31)
    patterns = []
    for n in (3, 6, 9):  # per size a pattern and two that differ from it in one subset
        fresh = [rng.random() < 0.5 for _ in range(1 << n)]
        fresh[0] = True
        patterns.append((n, fresh))
        for _ in range(2):
            other = list(fresh)
            j = rng.randrange(1, 1 << n)
            other[j] = not other[j]
            patterns.append((n, other))
    for _ in range(4):
        for n, fresh in rng.sample(patterns, len(patterns)):
            got = sortie_cover.cover_table(n, list(fresh))
            want = sortie_cover._cover_python(n, fresh)
            assert got == want
            assert len(sortie_cover._TABLES) <= 5
    assert sortie_cover._TABLES  # the memo was in use
