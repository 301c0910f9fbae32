"""The compiled preparation of tasks never seen (:mod:`planner.schedule.table_kernels`; since
session 15 in one call, ``_task_kernels.prepare``) against the numpy path, to the last bit
(issue 17, session 8).

Both paths evaluate the same interpolant with the same floating-point operations in the same
order, so everything a task's preparation holds (the scan, its cut-off flags, each node's
winner, the scan envelopes, the classic best speed, the refinement windows and their lines)
and every answer (scalar and vectorised best speeds, at nodes and inside intervals) must be
equal with ``==``: no tolerance.
The tasks include payloads and distances between the table's nodes, the payload axis' ends and
the cut-off corner (low SOC, heavy, far), where the cut-off flags decide.
"""

from __future__ import annotations

import random
from typing import Any

import numpy as np
import pytest

import planner.schedule.table_best as table_best
import planner.schedule.table_curves as table_curves
from planner.schedule.table_cost import TableCostModel
from planner.schedule.table_kernels import kernels
from planner.table import DeltaSocTable


def _numpy_path(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(table_curves, "kernels", lambda: None)
    monkeypatch.setattr(table_best, "kernels", lambda: None)
    monkeypatch.setattr(table_best, "task_kernels", lambda: None)
    monkeypatch.setattr(table_curves, "task_kernels", lambda: None)


def _answers(model: TableCostModel, tasks: list[tuple[float, float]], socs: list[float]) -> Any:
    out: list[Any] = []
    lo, hi = model.soc_range
    for w, d in tasks:
        c = model._curves(w, d)
        out.append(
            (c.scan_f.tobytes(), c.scan_bad.tobytes(), c.node_best.tolist(), c.scan_i.tolist())
        )
        out.append((c.u.tobytes(), c.m.tobytes(), c.cut.tobytes(), c.u.shape, c.m.shape))
        out.append((c.classic_speed_mps, c.classic_delta_soc, c.delta_floor, c.v_min, c.v_max))
        for s in socs:
            if lo <= s <= hi:
                got = model.best_speed(w, d, s)
                out.append((s, got.speed_mps, got.delta_soc, got.soc_end, got.hits_cutoff))
        classic = model.best_speed(w, d, 0.5, classic=True)
        out.append((classic.speed_mps, classic.delta_soc))
        inside = np.array([s for s in socs if lo <= s <= hi] * 2)  # > _ONE_BY_ONE: vectorised
        end, hits = model.best_end_soc(w, d, inside)
        out.append((end.tobytes(), hits.tobytes()))
        # the windows and envelopes made (a compiled first query makes none: compared where
        # both paths made one, test_first_interior_queries_are_the_envelope_path's)
        out.append(
            {
                key: (ref.v.tobytes(), ref.f0.tobytes(), ref.f1.tobytes(), ref.active)
                for key, ref in c.refines.items()
            }
        )
        out.append(sorted(c.at_node.items()))
        out.append({k: (ts.tobytes(), js.tobytes()) for k, (ts, js) in c.envelopes.items()})
    return out


def _same(a: Any, b: Any) -> bool:
    """Equal answers; the dicts of windows and envelopes equal on the keys both made."""
    if isinstance(a, dict) and isinstance(b, dict):
        common = a.keys() & b.keys()
        return bool(common or not (a or b)) and all(a[k] == b[k] for k in common)
    return bool(a == b)


def _random_cut(table: DeltaSocTable, seed: int, random_cut: bool) -> np.ndarray | None:
    """A third of the table's cells flagged cut-off at random (both paths read the same flags),
    or None (the table's own)."""
    if not random_cut:
        return None
    flags: np.ndarray = np.random.default_rng(seed).random(table.hit_cutoff.shape) < 0.33
    return flags


def _model(table: DeltaSocTable, cut: np.ndarray | None) -> TableCostModel:
    model = TableCostModel(table)
    if cut is not None:
        model._cut_all = cut  # the same cut-off cells for both paths
    return model


@pytest.mark.parametrize(("seed", "random_cut"), [(1, False), (2, False), (3, True), (4, True)])
def test_compiled_preparation_is_the_numpy_path_to_the_last_bit(
    default_table: DeltaSocTable, seed: int, random_cut: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    # random_cut: a third of the table's cells flagged cut-off at random (both paths read the
    # same flags), so that the flags decide in most refinement windows and node queries; the
    # table's own cells reach cut-off only at low SOC for heavy or far tasks
    if kernels() is None:
        pytest.skip("numba is not installed (the `fast` extra) or SOCPLAN_NO_NUMBA is set")
    axes = default_table.axes
    rng = random.Random(seed)
    w_lo, w_hi = axes.payload_kg[0], axes.payload_kg[-1]
    d_lo, d_hi = axes.distance_m[0], axes.distance_m[-1]
    tasks = [(rng.uniform(w_lo, w_hi), rng.uniform(d_lo, d_hi)) for _ in range(10)]
    tasks += [(w_hi, d_hi), (w_lo, d_lo), (axes.payload_kg[1], rng.uniform(d_lo, d_hi))]
    socs = [rng.uniform(0.0, 1.0) for _ in range(25)] + [float(s) for s in axes.soc]
    socs += [rng.uniform(axes.soc[0], axes.soc[3]) for _ in range(15)]  # near cut-off
    rng.shuffle(socs)
    cut = _random_cut(default_table, seed, random_cut)
    compiled = _answers(_model(default_table, cut), tasks, socs)
    with monkeypatch.context() as m:
        _numpy_path(m)
        numpy_path = _answers(_model(default_table, cut), tasks, socs)
    assert len(compiled) == len(numpy_path)
    for a, b in zip(compiled, numpy_path, strict=True):
        assert _same(a, b)


@pytest.mark.parametrize(("seed", "random_cut"), [(5, False), (6, True)])
def test_first_interior_queries_are_the_envelope_path(
    default_table: DeltaSocTable, seed: int, random_cut: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    # A task's first queries inside a SOC interval are answered by one compiled pass
    # (table_kernels.task_kernels) instead of the interval's scan envelope and the window's
    # cached points: the same speed, ΔSOC and cut-off flag to the last bit, at random start
    # SOCs (a tie of two scan speeds' blends to the last bit, where the two may pick either,
    # has probability ~1e-16 per query), and near cut-off with random cut-off cells.
    from planner.schedule.table_kernels import task_kernels

    if task_kernels() is None:
        pytest.skip("numba is not installed (the `fast` extra) or SOCPLAN_NO_NUMBA is set")
    axes = default_table.axes
    rng = random.Random(seed)
    cut = _random_cut(default_table, seed, random_cut)
    first, envelope = _model(default_table, cut), _model(default_table, cut)
    monkeypatch.setattr(table_best, "_ENVELOPE_AFTER", 10**9)  # every query: the first pass
    asked = 0
    for _ in range(40):
        w = rng.uniform(axes.payload_kg[0], axes.payload_kg[-1])
        d = rng.uniform(axes.distance_m[0], axes.distance_m[-1])
        ca, cb = first._curves(w, d), envelope._curves(w, d)
        for _ in range(30):
            k = rng.randrange(len(axes.soc) - 1)
            fs = rng.random()
            if not 0.0 < fs < 1.0:
                continue
            got = first._interior_first(ca, k, fs)
            assert got is not None
            env = envelope._scan_lists(cb, k)  # the envelope path (_interior made it first)
            want = envelope._interior(cb, k, fs)
            assert env and got == want, (w, d, k, fs)
            asked += 1
    assert asked > 1000


def test_table_classic_best_speed_is_the_prepared_one(default_table: DeltaSocTable) -> None:
    # the compiled classic best speed against the table's own query (numpy), and the table's
    # query with the payload's maximum speed given against it computed
    rng = random.Random(7)
    axes = default_table.axes
    model = TableCostModel(default_table)
    top = float(axes.soc[-1])
    for _ in range(8):
        w = rng.uniform(axes.payload_kg[0], axes.payload_kg[-1])
        d = rng.uniform(axes.distance_m[0], axes.distance_m[-1])
        ref = default_table.best_speed(w, d, top, classic=True)
        given = default_table.best_speed(
            w, d, top, classic=True, max_speed_mps=default_table.max_speed_mps(w)
        )
        assert ref == given
        c = model._curves(w, d)
        assert (c.classic_speed_mps, c.classic_delta_soc) == (ref.speed_mps, ref.delta_soc)


def test_compiled_line_envelope_is_the_numpy_one() -> None:
    # random lines (crossings out of order: the hull sweep), rounded ones (equal slopes and
    # values: the lexsort's ties), lines out of the competition (inf), and none
    from planner.schedule import table_envelope

    if kernels() is None:
        pytest.skip("numba is not installed (the `fast` extra) or SOCPLAN_NO_NUMBA is set")
    rng = np.random.default_rng(8)
    for trial in range(600):
        n = int(rng.integers(0, 40))
        f0, f1 = rng.normal(size=n), rng.normal(size=n)
        if trial % 3 == 0:
            f0, f1 = np.round(f0, 1), np.round(f1, 1)
        if trial % 5 == 0 and n:
            f0[rng.integers(0, n)] = np.inf
        if trial % 7 == 0:  # a refinement window's shape: the best point moving along it
            x = np.linspace(-1.0, 1.0, n)
            f0, f1 = (x - 0.3) ** 2, (x + 0.2) ** 2
        got = table_envelope.line_envelope(f0, f1)
        assert got == table_envelope._numpy_line_envelope(f0, f1), trial


def test_prepared_columns_and_flags_are_the_tables(default_table: DeltaSocTable) -> None:
    # the classic columns at the top SOC (a blend of four corners, in the einsum's order:
    # TableCurves._classic_columns, which _task_kernels.prepare repeats) are
    # SocTable.speed_columns', and _prepare's cut-off flags the corners in use: == at
    # random tasks, on payload and distance nodes, and with random cut-off cells
    from planner.schedule.table_curves import _bracket1

    axes = default_table.axes
    rng = random.Random(13)
    flags = np.random.default_rng(13).random(default_table.hit_cutoff.shape) < 0.33
    for cut in (None, flags):
        model = _model(default_table, cut)
        for _ in range(300):
            w = rng.choice([rng.uniform(axes.payload_kg[0], axes.payload_kg[-1]), *axes.payload_kg])
            d = rng.choice([rng.uniform(axes.distance_m[0], axes.distance_m[-1]), *axes.distance_m])
            iw, fw = _bracket1(model._gw_list, w)
            i_d, fd = _bracket1(model._gd_list, d)
            col_u, col_m = model._classic_columns(iw, fw, i_d, fd)
            ref_u, ref_m, _ = default_table.speed_columns(w, d, axes.soc[-1], classic=True)
            assert col_u.tolist() == ref_u.tolist() and col_m.tolist() == ref_m.tolist(), (w, d)
            used = np.array([[1.0 - fw, fw]]).T * np.array([[1.0 - fd, fd]]) > 0
            block = model._cut_all[iw : iw + 2, i_d : i_d + 2]
            ref = np.any(block & used[:, :, None, None], axis=(0, 1)).T
            got = model._cut_of(iw, i_d, used)
            assert got.flags.c_contiguous and np.array_equal(got, ref), (w, d)


_WARM_PROBE = """
import random, sys
import planner.schedule.kernels_preload  # what the service loads at start-up
import planner.safety._bound_kernels as bound_kern
import planner.schedule._schedule_kernels as dp_kern
import planner.schedule._table_kernels as table_kern
import planner.schedule._task_kernels as task_kern
from planner.safety import SafetyInputs
from planner.schedule import Task, plan
from planner.schedule.table_cost import TableCostModel
from planner.schedule.table_kernels import kernels, task_kernels
from planner.table import DroneModel, TableAxes, build_table

if kernels() is None or task_kernels() is None:
    print("no numba"); sys.exit(0)
found = [getattr(m, n) for m in (table_kern, task_kern, dp_kern, bound_kern) for n in dir(m)
         if hasattr(getattr(m, n), "signatures") and not n.startswith("_")]
before = {d.__name__: len(d.signatures) for d in found}
table = build_table(DroneModel.default(), TableAxes.paper())
model, axes, rng = TableCostModel(table), table.axes, random.Random(12)
for _ in range(6):
    tasks = [Task(str(i), rng.uniform(axes.payload_kg[0], axes.payload_kg[-1]),
                  rng.uniform(axes.distance_m[0], axes.distance_m[-1]))
             for i in range(rng.randint(2, 6))]
    plan(tasks, model, policy=rng.choice(["hlf", "optimal"]), initial_soc=rng.uniform(0.3, 1),
         safety=SafetyInputs())
after = {d.__name__: len(d.signatures) for d in found}
print("same" if after == before and all(before.values()) else f"changed {before} -> {after}")
"""


def test_kernels_are_warmed_with_the_types_plans_call_them_with() -> None:
    # Each kernel is compiled (or loaded from numba's disk cache) at start-up for the argument
    # types the plans pass (read-only table nodes and scan speeds among them): a plan that
    # called one with other types would compile it again in the middle of a request (about
    # 0.3 s; seen in session 15 as 2.6 % of a profile). In a fresh process (no other test's
    # calls), plans of random tasks after the warm-up add no signature to any kernel.
    import subprocess
    import sys

    if kernels() is None:
        pytest.skip("numba is not installed (the `fast` extra) or SOCPLAN_NO_NUMBA is set")
    out = subprocess.run(
        [sys.executable, "-c", _WARM_PROBE], capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "same", out.stdout
