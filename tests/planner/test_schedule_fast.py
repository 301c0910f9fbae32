"""The planner's fast paths give the same answers as the point-by-point computation (issue 17).

Reference: :class:`DirectCost`, the same table adapter answering every query by evaluating all
201 refinement points around the scan's winner (``TableCostModel._best_direct``, the
computation the planner used before the envelopes) and, for the sortie advice, the subsets'
feasibility from ``fixed_order_values`` without the reserve floor (every subset evaluated, the
computation before :func:`fixed_order_feasible`). The plans compared are whole plan documents of
100 random task sets: orders, decisions, reasons and sorties must be identical, and every number
equal to 1e-12 (the two evaluate the same interpolant; only a near-tie between two refinement
points could pick the neighbouring point, which moves a ΔSOC by far less than that).
"""

from __future__ import annotations

import bisect
import itertools
import random
import re
from typing import Any

import numpy as np
import pytest

from planner.schedule import Task, as_cost_model, hlf_order, plan
from planner.schedule import order as order_module
from planner.schedule.order import fixed_order_feasible, fixed_order_values
from planner.schedule.table_cost import TableCostModel
from planner.schedule.table_envelope import line_envelope
from planner.table import DeltaSocTable

TOL = 1e-12


class DirectCost(TableCostModel):
    """Every query evaluated point by point (no envelopes, no per-node memo)."""

    def _best(self, c: Any, s: Any) -> Any:
        return self._best_direct(c, s)

    def _one(self, c: Any, s: float) -> tuple[float, float, bool]:
        v, d, h = self._best_direct(c, np.array([s]))
        return float(v[0]), float(d[0]), bool(h[0])


def _compare(a: Any, b: Any, path: str = "") -> None:
    if isinstance(a, dict):
        assert a.keys() == b.keys(), path
        for key in a:
            _compare(a[key], b[key], f"{path}.{key}")
    elif isinstance(a, list):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _compare(x, y, f"{path}[{i}]")
    elif isinstance(a, float) and isinstance(b, float):
        assert abs(a - b) <= TOL, (path, a, b)
    else:
        assert a == b, (path, a, b)


def _random_set(rng: random.Random, n: int) -> list[Task]:
    weights = [0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4]
    return [
        Task(str(i), rng.choice(weights), float(rng.randrange(100, 1001, 25))) for i in range(n)
    ]


def test_queries_match_point_by_point(default_table: DeltaSocTable) -> None:
    fast, direct = TableCostModel(default_table), DirectCost(default_table)
    rng = np.random.default_rng(17)
    nodes = np.asarray(default_table.axes.soc)
    for _ in range(20):
        w, d = float(rng.uniform(0.1, 0.4)), float(rng.uniform(100, 1000))
        socs = np.concatenate([rng.uniform(0.1, 1.0, 40), nodes])  # inside intervals and nodes
        e1, h1 = fast.best_end_soc(w, d, socs)
        e2, h2 = direct.best_end_soc(w, d, socs)
        np.testing.assert_array_equal(h1, h2)
        np.testing.assert_allclose(e1, e2, rtol=0, atol=TOL)
        for s in socs[::7]:
            a, b = fast.best_speed(w, d, float(s)), direct.best_speed(w, d, float(s))
            assert a.hits_cutoff == b.hits_cutoff
            assert abs(a.delta_soc - b.delta_soc) <= TOL
            # the same speed, or (near-tie) the neighbouring refinement point
            assert abs(a.speed_mps - b.speed_mps) <= 2e-4


def test_reserve_floor_keeps_the_feasible_subsets(default_table: DeltaSocTable) -> None:
    cost = as_cost_model(default_table)
    rng = random.Random(3)
    for _ in range(12):
        tasks = _random_set(rng, rng.randint(2, 8))
        rank = hlf_order(tasks)
        soc0, reserve = rng.choice([1.0, 0.47, 0.6]), rng.choice([0.1, 0.2])
        full = fixed_order_values(cost, tasks, rank, soc0)
        floored = fixed_order_values(cost, tasks, rank, soc0, floor_soc=reserve)
        np.testing.assert_array_equal(full >= reserve, floored >= reserve)
        kept = floored >= reserve
        np.testing.assert_array_equal(full[kept], floored[kept])


def _every_subset_feasible(
    cost: Any, tasks: Any, rank: Any, soc0: float, floor_soc: float
) -> list[bool]:
    """The reference for :func:`fixed_order_feasible`: every subset chained, no floor."""
    out: list[bool] = (fixed_order_values(cost, tasks, rank, soc0) >= floor_soc).tolist()
    out[0] = True
    return out


def test_feasible_subsets_without_evaluating_them_all(default_table: DeltaSocTable) -> None:
    # fixed_order_feasible skips subsets by monotonicity (subsets of feasible ones, supersets
    # of infeasible ones); the answer must be the one of evaluating every subset.
    cost = as_cost_model(default_table)
    rng = random.Random(5)
    for _ in range(40):
        tasks = _random_set(rng, rng.randint(1, 9))
        rank = hlf_order(tasks) if rng.random() < 0.5 else tuple(range(len(tasks)))
        soc0 = rng.choice([1.0, 0.47, 0.3, 0.12, 0.05, round(rng.uniform(0.1, 1.0), 3)])
        reserve = rng.choice([0.1, 0.15, 0.2, 0.3])
        got = fixed_order_feasible(cost, tasks, rank, soc0, reserve)
        assert got == _every_subset_feasible(cost, tasks, rank, soc0, reserve), (soc0, reserve)


@pytest.mark.parametrize("seed", range(1, 11))
def test_plans_identical_to_the_direct_computation(
    default_table: DeltaSocTable, seed: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    # 10 seeds x 10 random plans = 100 plans, each planned twice: by the service's path and
    # by the reference path (point-by-point queries, every subset evaluated for the sorties).
    fast, direct = TableCostModel(default_table), DirectCost(default_table)
    rng = random.Random(seed)
    for case in range(10):
        n = rng.randint(1, 9)
        tasks = _random_set(rng, n)
        policy = rng.choice(["hlf", "given", "optimal"] if n <= 7 else ["hlf", "given"])
        soc0 = rng.choice([1.0, 0.47, round(rng.uniform(0.15, 1.0), 3)])
        reserve = rng.choice([0.1, 0.15, 0.2])
        a = plan(tasks, fast, policy=policy, initial_soc=soc0, reserve_soc=reserve)
        with monkeypatch.context() as m:
            m.setattr(order_module, "fixed_order_feasible", _every_subset_feasible)
            b = plan(tasks, direct, policy=policy, initial_soc=soc0, reserve_soc=reserve)
        _compare(a.to_dict(), b.to_dict(), f"case {case}")


def test_line_envelope_is_the_argmin_of_the_lines() -> None:
    # Random lines (most not on the envelope: the convex-hull sweep), lines that all are (the
    # refinement windows' usual case: the vectorised path), equal lines and inf entries;
    # against numpy's argmin at 400 random t each (the lowest index among exact ties).
    rng = np.random.default_rng(11)
    cases = [(rng.normal(size=50), rng.normal(size=50)) for _ in range(30)]
    v = np.linspace(10.0, 11.0, 201)
    cases += [((v - 10.2) ** 2, (v - 10.9) ** 2 + 0.01 * k) for k in range(5)]
    f0, f1 = rng.normal(size=40), rng.normal(size=40)
    f0[[3, 9]], f1[[3, 9]] = f0[1], f1[1]  # three equal lines: the lowest index wins
    f0[5], f1[7] = np.inf, np.inf  # out of the competition
    cases.append((f0, f1))
    for f0, f1 in cases:
        ts, js = line_envelope(f0, f1)
        assert ts[0] == 0.0 and all(a < b < 1.0 for a, b in itertools.pairwise(ts))
        for t in rng.uniform(0.0, 1.0, 400):
            want = int(np.argmin((1.0 - t) * f0 + t * f1))
            got = js[bisect.bisect_right(ts, t) - 1]
            assert (
                got == want
                or (1.0 - t) * f0[got] + t * f1[got] == (1.0 - t) * f0[want] + t * f1[want]
            ), (t, got, want)


def test_repeated_scalar_queries_match_point_by_point(default_table: DeltaSocTable) -> None:
    # A refinement window asked the first few times is answered by the blend of its 201
    # points, from the _LINES_AFTER-th time on by its lines' envelope (RefineLines): passes over
    # the same queries (the per-SOC memo cleared) give the point-by-point answer exactly
    # (speed, ΔSOC, cut-off).
    from planner.schedule.table_best import _LINES_AFTER

    fast, direct = TableCostModel(default_table), DirectCost(default_table)
    rng = random.Random(23)
    tasks = [(rng.uniform(0.1, 0.4), rng.uniform(100, 1000)) for _ in range(60)]  # cached
    queries = [(w, d, rng.uniform(0.1, 1.0)) for w, d in tasks for _ in range(5)]
    for _ in range(_LINES_AFTER + 1):
        for c in fast._cache.values():
            c.scalar.clear()
        for w, d, s in queries:
            a, b = fast.best_speed(w, d, s), direct.best_speed(w, d, s)
            assert (a.speed_mps, a.delta_soc, a.hits_cutoff) == (
                b.speed_mps,
                b.delta_soc,
                b.hits_cutoff,
            ), (w, d, s)
    assert fast._lines_count > 0  # the envelopes were in use


@pytest.mark.parametrize("seed", range(1, 6))
def test_plans_on_the_safety_rule_identical_to_the_direct_computation(
    default_table: DeltaSocTable, seed: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The service's path (POST /v1/plans): the executor's rule (k·σ, the validity envelope,
    # a consumption multiplier) on 5 seeds x 10 random plans, against the reference path
    # (point-by-point queries, every subset evaluated, every validity computed afresh).
    from planner.safety import ConsumptionCorrection, SafetyInputs
    from planner.safety import decision as decision_module
    from planner.safety import validity as validity_module

    fast, direct = TableCostModel(default_table), DirectCost(default_table)
    rng = random.Random(100 + seed)
    for case in range(10):
        n = rng.randint(1, 9)
        tasks = _random_set(rng, n)
        policy = rng.choice(["hlf", "given", "optimal"] if n <= 7 else ["hlf", "given"])
        soc0 = rng.choice([1.0, 0.47, round(rng.uniform(0.15, 1.0), 3)])
        reserve = rng.choice([0.1, 0.15, 0.2])
        mult = rng.choice([1.0, 1.0, 1.12])
        safety = SafetyInputs(
            sigma_soc=rng.choice([0.0, 0.019]),
            correction=ConsumptionCorrection(mult, 0.05 if mult != 1.0 else 0.1, int(mult != 1)),
        )
        kw: dict[str, Any] = {"policy": policy, "initial_soc": soc0, "reserve_soc": reserve}
        a = plan(tasks, fast, safety=safety, **kw)
        with monkeypatch.context() as m:
            m.setattr(order_module, "fixed_order_feasible", _every_subset_feasible)
            m.setattr(decision_module, "task_validities", validity_module._validities)
            b = plan(tasks, direct, safety=safety, **kw)
        _compare(a.to_dict(), b.to_dict(), f"case {case}")


def test_vectorised_queries_match_point_by_point_exactly(default_table: DeltaSocTable) -> None:
    # The vectorised query (the optimal policy's subset DP) looks each refinement window's
    # queries up in its lines' envelope: speeds, ΔSOC and cut-off flags equal to the blend of
    # all 201 points, twice over (the envelopes made, then reused).
    fast = TableCostModel(default_table)
    rng = np.random.default_rng(29)
    for _ in range(12):
        c = fast._curves(float(rng.uniform(0.1, 0.4)), float(rng.uniform(100, 1000)))
        socs = rng.uniform(0.1, 1.0, 300)
        for _ in range(2):
            got, want = fast._best(c, socs), fast._best_direct(c, socs)
            for g, w in zip(got, want, strict=True):
                np.testing.assert_array_equal(g, w)


def test_first_fit_sorties_of_the_optimal_policy_keep_their_orders(
    default_table: DeltaSocTable,
) -> None:
    # Above SORTIE_EXACT_LIMIT the sorties are first-fit; with an exact policy each sortie's
    # order is the one its search found (not ordered a second time): it must be the exact
    # order of that sortie's tasks from its start SOC, and the whole plan the reference
    # path's (point-by-point queries).
    from planner.schedule import optimal_order

    fast, direct = TableCostModel(default_table), DirectCost(default_table)
    rng = random.Random(41)
    for n, soc0 in ((11, 0.5), (12, 0.6)):
        tasks = _random_set(rng, n)
        a = plan(tasks, fast, policy="optimal", initial_soc=soc0, reserve_soc=0.1)
        assert a.sortie_method == "first-fit (heuristic)" and len(a.sorties) > 1
        by_id = {t.id: t for t in tasks}
        for sortie in a.sorties:
            group = [by_id[i] for i in sorted(sortie.order, key=lambda i: int(i))]
            want = optimal_order(direct, group, sortie.initial_soc).order
            assert sortie.order == [group[i].id for i in want]
        b = plan(tasks, direct, policy="optimal", initial_soc=soc0, reserve_soc=0.1)
        _compare(a.to_dict(), b.to_dict(), f"{n} tasks")


#: The voltage sentence of a reason: the ECM's forecast or the closed-form bound's (the one
#: documented difference between the two paths; everything else must be identical).
_VOLTAGE_SENTENCE = re.compile(r"(?:predicted|[≥≤]) [^;]*?under load.*?from SOC \d+\.\d{3}\)")


def _unvoltaged(doc: Any) -> Any:
    if isinstance(doc, dict):
        return {k: _unvoltaged(v) for k, v in doc.items()}
    if isinstance(doc, list):
        return [_unvoltaged(v) for v in doc]
    if isinstance(doc, str):
        return _VOLTAGE_SENTENCE.sub("<voltage>", doc)
    return doc


def test_voltage_screen_keeps_every_decision(default_table: DeltaSocTable) -> None:
    # The service's rule with the closed-form voltage bound (the default) against the same rule
    # running the ECM on every GO row: 40 random plans with sags (R x1-x5), heavy
    # airframes (power x1-x2.5) and an estimator's sigma. Orders, decisions, sorties and every
    # number identical; a reason differs only in its voltage sentence, and the screen must
    # have answered for rows of these plans (and the ECM decided others).
    from planner.safety import ConsumptionCorrection, SafetyInputs, SafetyPolicy
    from planner.safety import voltage as voltage_module

    rng = random.Random(300)
    seen = {"lower": 0, "upper": 0, "ecm": 0}
    for case in range(40):
        n = rng.randint(1, 9)
        tasks = _random_set(rng, n)
        policy = rng.choice(["hlf", "given", "optimal"] if n <= 6 else ["hlf", "given"])
        soc0 = rng.choice([1.0, 0.47, round(rng.uniform(0.15, 1.0), 3)])
        mult = rng.choice([1.0, 1.0, 1.12, rng.uniform(1.0, 2.5)])
        rf = rng.choice([1.0, 1.0, 2.0, rng.uniform(1.0, 5.0)])
        margin = rng.choice([0.2, 0.2, 0.0, 0.5])
        sigma = rng.choice([0.0, 0.019])
        docs = []
        for screen in (True, False):
            voltage_module._REMEMBERED.clear()
            safety = SafetyInputs(
                policy=SafetyPolicy(voltage_margin_v=margin, voltage_screen=screen),
                sigma_soc=sigma,
                correction=ConsumptionCorrection(mult, 0.05, int(mult != 1)),
                resistance_factor=rf,
            )
            cost = TableCostModel(default_table)
            p = plan(tasks, cost, policy=policy, initial_soc=soc0, reserve_soc=0.1, safety=safety)
            docs.append(p.to_dict())
            if screen:
                for row in p.tasks:
                    v = row.decision_detail.voltage
                    if v is not None:
                        seen[v.bound or "ecm"] += 1
        _compare(_unvoltaged(docs[0]), _unvoltaged(docs[1]), f"case {case}")
    assert min(seen.values()) > 0, seen


def test_compiled_envelope_walk_is_the_numpy_walk_to_the_last_bit(
    default_table: DeltaSocTable,
) -> None:
    # planner.schedule.envelope_walk (numba) against table_envelope._numpy_walk, tolerance 0:
    # every SOC interval's scan envelope of 30 random tasks, and random line sets with many
    # exact ties (small integer intercepts and slopes: equal values, equal crossings)
    from planner.schedule import envelope_walk
    from planner.schedule.table_envelope import _numpy_walk, allowed

    if not envelope_walk.available():
        pytest.skip("numba is not installed (the `fast` extra) or SOCPLAN_NO_NUMBA is set")
    fast = TableCostModel(default_table)
    rng = np.random.default_rng(41)
    cases = []
    for _ in range(30):
        c = fast._curves(float(rng.uniform(0.1, 0.4)), float(rng.uniform(100, 1000)))
        for kk in range(c.scan_f.shape[0] - 1):
            ok = allowed(c.scan_bad[kk] | c.scan_bad[kk + 1])
            idx = np.flatnonzero(ok)
            cases.append((c.scan_f[kk][idx], (c.scan_f[kk + 1] - c.scan_f[kk])[idx], idx))
    for _ in range(300):
        n = int(rng.integers(1, 60))
        a = rng.integers(0, 6, n).astype(np.float64) / 4.0
        b = rng.integers(-8, 8, n).astype(np.float64) / 2.0
        cases.append((a, b, np.arange(n) * 2))
    steps = 0
    for a, b, idx in cases:
        got = envelope_walk.walk(a, b)
        assert got is not None
        ts, js = _numpy_walk(a, b, idx)
        np.testing.assert_array_equal(got[0], ts)
        np.testing.assert_array_equal(idx[got[1]], js)
        steps += ts.shape[0]
    assert steps > 2 * len(cases)  # the walks do cross lines
    # lines that are not all finite: the numpy walk
    assert envelope_walk.walk(np.array([0.0, np.inf]), np.array([0.0, -1.0])) is None


def test_remembered_scalar_answers_are_the_point_by_point_answers(
    default_table: DeltaSocTable, monkeypatch: pytest.MonkeyPatch
) -> None:
    # best_speed remembers each prepared task's scalar answers by start SOC (cleared when
    # full): the same queries asked again, interleaved with new ones and across clears (a
    # bound of 7), give exactly the point-by-point answer; the memo is in use and bounded.
    from planner.schedule import table_cost

    monkeypatch.setattr(table_cost, "_SCALAR_MEMO", 7)
    fast, direct = TableCostModel(default_table), DirectCost(default_table)
    rng = random.Random(31)
    tasks = [(rng.uniform(0.1, 0.4), rng.uniform(100, 1000)) for _ in range(8)]
    socs = [rng.uniform(0.1, 1.0) for _ in range(12)] + list(default_table.axes.soc)
    reused = 0
    for _ in range(4):
        for w, d in tasks:
            for s in rng.sample(socs, 9):
                memo = fast._curves(w, d).scalar
                reused += s in memo
                a, b = fast.best_speed(w, d, s), direct.best_speed(w, d, s)
                assert (a.speed_mps, a.delta_soc, a.soc_end, a.hits_cutoff) == (
                    b.speed_mps,
                    b.delta_soc,
                    b.soc_end,
                    b.hits_cutoff,
                ), (w, d, s)
                assert len(memo) <= 7
    assert reused > 10


def test_remembered_at_speed_answers_are_the_tables(
    default_table: DeltaSocTable, monkeypatch: pytest.MonkeyPatch
) -> None:
    # at_speed remembers its answers by their exact inputs (cleared when full, here at 5):
    # asked again and interleaved, each equals the table's own at_speed of that query.
    from planner.schedule import table_cost

    monkeypatch.setattr(table_cost, "_AT_SPEED_MEMO", 5)
    fast = TableCostModel(default_table)
    rng = random.Random(37)
    v_min = float(default_table.axes.speed_mps[0])
    queries = []
    for _ in range(3):  # each speed from three nearby SOCs
        w, d = rng.uniform(0.1, 0.4), rng.uniform(100, 1000)
        v, s0 = rng.uniform(v_min, fast._max_speed(w)), rng.uniform(0.2, 1.0)
        queries += [(w, d, v, s0 - 0.01 * j) for j in range(3)]
    for _ in range(3):
        for w, d, v, s in rng.sample(queries, 9):
            got = fast.at_speed(w, d, v, s)
            c = default_table.at_speed(w, d, v, s, max_speed_mps=fast._max_speed(w))
            want = (float(c.speed_mps), float(c.delta_soc), float(c.soc_end), bool(c.hits_cutoff))
            assert (got.speed_mps, got.delta_soc, got.soc_end, got.hits_cutoff) == want
            assert len(fast._at_speed) <= 5
