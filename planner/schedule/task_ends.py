"""Best end SOC of several tasks at once on the ΔSOC table: the subset DP's transitions.

:meth:`TableCostModel.best_end_soc` answers one task at a time, so a layer of the subset DP
(:mod:`planner.schedule.subset_dp`) costs one call per task, each paying the call's set-up
(~0.5 ms) for a few dozen start SOCs. :class:`TableEnds` answers queries of *all* the tasks of
a plan in one vectorised evaluation, with the same arithmetic element by element:

- the start SOC's interval k and blend weight t (``bracket`` on the SOC axis);
- the scan's winner from the interval's lower envelope, looked up for every (task, interval)
  at once in one sorted array of keys ``(pair number, breakpoint)`` (complex numbers order by
  real, then imaginary part);
- the refinement window around that winner, from its lines' lower envelope
  (:class:`RefineLines`), again in one sorted array over all windows in use;
- the interpolant at the chosen speed blended over the SOC stencil (``_at_speeds``).

Queries exactly on a SOC node use the model's own per-node answer. The per-task parts (the
prepared :class:`Curves`, scan envelopes, refinement windows) are the model's, read through its
internals; they are gathered into the flat arrays on first use (a query set touches only the
intervals and windows it needs) and kept per model (:class:`_Flat`, append-only, cleared past
:data:`_FLAT_LIMIT` segments), so a repeated task costs no gathering. They are pure functions of
the table and the task's payload and distance.
``tests/planner/test_subset_dp.py`` checks the answers
against :meth:`TableCostModel.best_end_soc` (speeds and cut-off flags exactly, ΔSOC to 1e-12:
the model answers a window's first scalar query by the blend of its 201 points, here its lines'
envelope; they agree but for a near-tie between two points).
"""

from __future__ import annotations

import threading
import weakref
from collections.abc import Sequence

import numpy as np

from planner.schedule.table_cost import TableCostModel
from planner.schedule.table_envelope import Curves, RefineLines, bracket
from planner.schedule.task_ends_compiled import ends_kernels, layers_kernel
from planner.schedule.tasks import Task
from planner.table.interp import hermite_value
from planner.types import BoolArray, FloatArray, IntArray

__all__ = ["TableEnds", "table_ends"]

#: Flat segments kept per model before its registry is cleared (≈ 50 bytes each).
_FLAT_LIMIT = 200_000
#: Task lists whose stacked interpolant arrays are kept per model (assumption: about 22 kB
#: each at 12 tasks; the oldest dropped first).
_STACKS_MAX = 64


def table_ends(cost: object, tasks: Sequence[Task]) -> TableEnds | None:
    """A :class:`TableEnds` for ``cost`` when it is exactly a :class:`TableCostModel` (a
    subclass may answer differently, e.g. the tests' point-by-point reference), else None."""
    if type(cost) is not TableCostModel or not tasks:
        return None
    return TableEnds(cost, tasks)


def _keys(owner: IntArray | int, t: FloatArray) -> np.ndarray:
    out = np.empty(np.shape(t), dtype=np.complex128)
    out.real = owner
    out.imag = t
    return out


class _Flat:
    """The gathered scan envelopes and refinement windows of every task seen on one model.

    Pairs (task row, SOC interval) and windows get increasing numbers as they are gathered, so
    the key arrays ``(number, breakpoint)`` stay sorted when appended to."""

    def __init__(self, cost: TableCostModel) -> None:
        self.cost = cost
        self.lock = threading.Lock()
        self.nk = cost._gs.shape[0] - 1
        self.generation = 0
        self.clear()

    def clear(self) -> None:
        # the task rows are numbered anew: a TableEnds made before finds them again
        self.generation += 1
        self.rows: dict[tuple[float, float], int] = {}
        # per task list (payloads and distances in order): its tasks' interpolant arrays stacked
        self.stacks: dict[tuple[tuple[float, float], ...], tuple[np.ndarray, ...]] = {}
        self.curves: list[Curves] = []
        self.pid = np.full((0, self.nk), -1, dtype=np.int64)  # (task row, interval) → pair
        self.npairs = 0
        # per scan-envelope segment: key, winner's ΔSOC at both nodes, speed, window number
        self.seg_key = np.empty(0, dtype=np.complex128)
        self.seg_t = np.empty(0)  # the keys' breakpoints, and where each pair's run starts
        self.pair_start = np.zeros(1, dtype=np.int64)
        self.seg_f0 = np.empty(0)
        self.seg_f1 = np.empty(0)
        self.seg_v = np.empty(0)
        self.seg_wid = np.empty(0, dtype=np.int64)
        self.seg_of: list[tuple[int, int, int]] = []  # (task row, interval, scan index)
        # per refinement window: active flag; per window line-envelope segment: key, v, f0, f1
        self.win_active = np.empty(0, dtype=bool)
        self.win_key = np.empty(0, dtype=np.complex128)
        self.win_t = np.empty(0)
        self.win_start = np.zeros(1, dtype=np.int64)
        self.win_v = np.empty(0)
        self.win_f0 = np.empty(0)
        self.win_f1 = np.empty(0)

    def row(self, key: tuple[float, float]) -> tuple[int, Curves]:
        """The task row of ``(payload_kg, distance_m)``, gathered on first use."""
        r = self.rows.get(key)
        if r is None:
            r = self.rows[key] = len(self.curves)
            self.curves.append(self.cost._curves(*key))
            self.pid = np.concatenate([self.pid, np.full((1, self.nk), -1, dtype=np.int64)])
        return r, self.curves[r]

    def add_pairs(self, q: IntArray, k: IntArray) -> None:
        keys, f0s, f1s, vs, tss = [], [], [], [], []
        for code in np.unique(q * self.nk + k).tolist():
            qq, kk = divmod(int(code), self.nk)
            c = self.curves[qq]
            ts, js = self.cost._scan_envelope(c, kk)
            pid = self.npairs
            self.npairs += 1
            self.pid[qq, kk] = pid
            keys.append(_keys(pid, ts))
            tss.append(ts)
            f0s.append(c.scan_f[kk, js])
            f1s.append(c.scan_f[kk + 1, js])
            vs.append(c.scan_v[js])
            self.seg_of.extend((qq, kk, j) for j in js.tolist())
        added = sum(x.shape[0] for x in keys)
        self.seg_key = np.concatenate([self.seg_key, *keys])
        self.seg_t = np.concatenate([self.seg_t, *tss])
        runs = np.cumsum([x.shape[0] for x in tss], dtype=np.int64) + self.pair_start[-1]
        self.pair_start = np.concatenate([self.pair_start, runs])
        self.seg_f0 = np.concatenate([self.seg_f0, *f0s])
        self.seg_f1 = np.concatenate([self.seg_f1, *f1s])
        self.seg_v = np.concatenate([self.seg_v, *vs])
        self.seg_wid = np.concatenate([self.seg_wid, np.full(added, -1, dtype=np.int64)])

    def _window(self, seg: int) -> RefineLines | None:
        qq, kk, j = self.seg_of[seg]
        c = self.curves[qq]
        lines = c.refine_lines.get((kk, j))
        if lines is not None:
            return lines
        ref = self.cost._refined(c, kk, j)
        if not ref.active:
            return None
        # kept in the model's cache when it has room (its later scalar queries use it too)
        made = self.cost._lines(c, kk, j, ref)
        if made is None:
            made = RefineLines.of(ref)
        return made if len(made.v) else None

    def add_windows(self, segs: IntArray) -> None:
        keys, vs, f0s, f1s, active, starts = [], [], [], [], [], []
        wid = self.win_active.shape[0]
        end = int(self.win_start[-1])
        for g in np.unique(segs).tolist():
            lines = self._window(int(g))
            self.seg_wid[g] = wid
            active.append(lines is not None)
            if lines is not None:
                keys.append(_keys(wid, lines.env_t_np))
                vs.append(lines.v_np)
                f0s.append(lines.f0_np)
                f1s.append(lines.f1_np)
                end += len(lines.env_t)
            starts.append(end)
            wid += 1
        self.win_active = np.concatenate([self.win_active, np.asarray(active, dtype=bool)])
        self.win_key = np.concatenate([self.win_key, *keys])
        self.win_t = np.concatenate([self.win_t, *(x.imag for x in keys)])
        self.win_start = np.concatenate([self.win_start, np.asarray(starts, dtype=np.int64)])
        self.win_v = np.concatenate([self.win_v, *vs])
        self.win_f0 = np.concatenate([self.win_f0, *f0s])
        self.win_f1 = np.concatenate([self.win_f1, *f1s])


_FLATS: weakref.WeakKeyDictionary[TableCostModel, _Flat] = weakref.WeakKeyDictionary()
_FLATS_LOCK = threading.Lock()


def _flat(cost: TableCostModel) -> _Flat:
    with _FLATS_LOCK:
        flat = _FLATS.get(cost)
        if flat is None:
            flat = _FLATS[cost] = _Flat(cost)
        return flat


class TableEnds:
    """Vectorised best end SOC of the tasks ``tasks`` (indices into it) on a table model.

    :meth:`ends` gives, per query, the end SOC, or −inf where the task fails (cut-off, or the
    start outside the SOC axis): the answer of ``planner.schedule.subset_dp.step``.
    """

    def __init__(
        self, cost: TableCostModel, tasks: Sequence[Task], compiled: bool | None = None
    ) -> None:
        self._cost = cost
        # numba's kernels (task_ends_compiled) unless ``compiled`` is False or numba is absent
        self._whole = ends_kernels() if compiled is not False else None
        self._flat = flat = _flat(cost)
        self._keys = [(float(t.payload_kg), float(t.distance_m)) for t in tasks]
        with flat.lock:
            if flat.seg_key.shape[0] + flat.win_key.shape[0] > _FLAT_LIMIT:
                flat.clear()
            rows = [flat.row(key) for key in self._keys]
            self._generation = flat.generation
        self._rows = np.asarray([r for r, _ in rows], dtype=np.int64)
        self._c = [c for _, c in rows]
        self._gs = cost._gs
        self._gv = cost._gv
        self._low, self._high = float(self._gs[0]), float(self._gs[-1])
        # (n, K, V), C order (the kernels index them element by element); the same task list
        # (a re-plan from a new SOC) finds them made
        key = tuple(self._keys)
        with flat.lock:
            stacks = flat.stacks.get(key) if self._generation == flat.generation else None
        if stacks is None:
            stacks = tuple(
                np.ascontiguousarray(np.stack([getattr(c, name) for c in self._c]))
                for name in ("u", "m", "cut")
            )
            stacks = (*stacks, np.ascontiguousarray(stacks[2].all(axis=2)))  # (n, K)
            for a in stacks:
                a.flags.writeable = False
            with flat.lock:
                if self._generation == flat.generation:
                    if len(flat.stacks) >= _STACKS_MAX:
                        flat.stacks.pop(next(iter(flat.stacks)))
                    flat.stacks[key] = stacks
        # _all_cut[j, k]: every speed node of task j at SOC node k reaches cut-off
        self._u, self._m, self._cut, self._all_cut = stacks

    def _current_rows(self) -> None:
        """Find the task rows again if the registry was cleared since (a TableEnds may outlive
        one request: a remembered subset DP keeps its own). Called with the registry's lock."""
        flat = self._flat
        if self._generation != flat.generation:
            rows = [flat.row(key)[0] for key in self._keys]
            self._rows = np.asarray(rows, dtype=np.int64)
            self._generation = flat.generation

    # ---- queries ---------------------------------------------------------------------------

    def ends(self, q: IntArray, s: FloatArray) -> FloatArray:
        """End SOC of task ``q[i]`` from start SOC ``s[i]``; −inf where it fails. [1]"""
        if self._whole is not None:
            return self._ends_compiled(q, s)
        out = np.full(s.shape[0], -np.inf)
        inside = np.flatnonzero((s >= self._low) & (s <= self._high))
        if inside.size == 0:
            return out
        qi, si = q[inside], s[inside]
        k, fs = bracket(self._gs, si)
        delta = np.empty(si.shape[0])
        hits = np.empty(si.shape[0], dtype=bool)
        inner = (fs > 0.0) & (fs < 1.0)
        for r in np.flatnonzero(~inner).tolist():
            node = int(k[r]) + int(fs[r] >= 1.0)
            _, delta[r], hits[r] = self._cost._node(self._c[int(qi[r])], node)
        rows = np.flatnonzero(inner)
        if rows.size:
            with self._flat.lock:
                delta[rows], hits[rows] = self._inner(qi[rows], k[rows], fs[rows])
        end = si - delta
        bad = hits | ~np.isfinite(end)
        out[inside] = np.where(bad, -np.inf, end)
        return out

    def _ends_compiled(self, q: IntArray, s: FloatArray) -> FloatArray:
        """:meth:`ends` with numba's kernels: locate every query, gather what is missing,
        answer the queries on a SOC node from the model, the others in compiled code."""
        assert self._whole is not None
        locate, end_socs = self._whole
        n = s.shape[0]
        out = np.empty(n)
        k = np.empty(n, dtype=np.int64)
        fs = np.empty(n)
        seg = np.empty(n, dtype=np.int64)
        status = np.empty(n, dtype=np.int64)
        flat = self._flat
        with flat.lock:
            self._current_rows()
            while True:  # twice at most: the missing pairs are gathered, then found
                locate(q, s, self._rows, self._gs, flat.pid, flat.pair_start, flat.seg_t,
                       flat.seg_wid, k, fs, seg, status)  # fmt: skip
                # the highest status says which of the checks below can find anything (each
                # costs a few µs, as much as the kernels on a small batch)
                top = int(status.max()) if n else 0
                miss = status == 3 if top >= 3 else None
                if miss is None or not miss.any():
                    break
                flat.add_pairs(self._rows[q[miss]], k[miss])
            if top >= 4:
                need = np.flatnonzero(status == 4)
                flat.add_windows(seg[need])
                status[need] = 0
            end_socs(
                status, s, q, k, fs, seg, flat.seg_f0, flat.seg_f1, flat.seg_v, flat.seg_wid,
                flat.win_active, flat.win_start, flat.win_t, flat.win_v, flat.win_f0,
                flat.win_f1, self._gv, self._u, self._m, self._cut, out,
            )  # fmt: skip
        for r in np.flatnonzero(status == 2).tolist() if top >= 2 else ():
            node = int(k[r]) + int(fs[r] >= 1.0)
            _, d, h = self._cost._node(self._c[int(q[r])], node)
            end = float(s[r]) - d
            out[r] = -np.inf if h or not np.isfinite(end) else end
        return out

    def dp_layers(
        self,
        order: IntArray,
        cuts: IntArray,
        k0: int,
        value: FloatArray,
        last: IntArray,
        ends_table: FloatArray,
        is_max: bool,
        scratch: tuple[IntArray, IntArray, FloatArray, IntArray, IntArray, IntArray, FloatArray],
    ) -> tuple[int, int] | None:
        """A subset DP's layers from ``k0`` on in one compiled call (``dp_layers`` of
        :mod:`planner.schedule._schedule_kernels`: each query as :meth:`ends` answers it, each
        layer reduced as ``reduce_layer`` does), until a layer has a query only :meth:`ends`
        can answer (a SOC node, a pair or window not gathered yet): ``(k, c)``, that layer with
        its ``c`` transitions listed in ``scratch``'s first two arrays (``scratch``: per
        transition task, source, end SOC and source position; per source a status, SOC
        interval and blend weight); ``k`` = the task count when all are done. None without the
        compiled kernels."""
        kern = layers_kernel() if self._whole is not None else None
        if kern is None:
            return None
        jj, src, end, pos, b_st, b_k, b_f = scratch
        n = self._rows.shape[0]
        flat = self._flat
        with flat.lock:
            self._current_rows()
            k, c = kern(
                order, cuts, k0, n, is_max, value, last, ends_table, self._rows, self._gs,
                flat.pid, flat.pair_start, flat.seg_t, flat.seg_f0, flat.seg_f1, flat.seg_v,
                flat.seg_wid, flat.win_active, flat.win_start, flat.win_t, flat.win_v,
                flat.win_f0, flat.win_f1, self._gv, self._u, self._m, self._cut,
                self._all_cut, jj, src, end, pos, b_st, b_k, b_f,
            )  # fmt: skip
        return int(k), int(c)

    def _inner(self, q: IntArray, k: IntArray, fs: FloatArray) -> tuple[FloatArray, BoolArray]:
        """(ΔSOC, cut-off) strictly inside SOC intervals: ``TableCostModel._inner_speeds`` and
        ``_at_speeds`` for all the tasks at once."""
        flat = self._flat
        self._current_rows()
        qr = self._rows[q]
        pid = flat.pid[qr, k]
        if (pid < 0).any():
            miss = pid < 0
            flat.add_pairs(qr[miss], k[miss])
            pid = flat.pid[qr, k]
        seg = np.searchsorted(flat.seg_key, _keys(pid, fs), side="right") - 1
        wid = flat.seg_wid[seg]
        if (wid < 0).any():
            flat.add_windows(seg[wid < 0])
        f_best = (1.0 - fs) * flat.seg_f0[seg] + fs * flat.seg_f1[seg]
        v = flat.seg_v[seg].copy()
        wid = flat.seg_wid[seg]
        act = np.flatnonzero(flat.win_active[wid])
        if act.size:
            t = fs[act]
            seg2 = np.searchsorted(flat.win_key, _keys(wid[act], t), side="right") - 1
            f2p = (1.0 - t) * flat.win_f0[seg2] + t * flat.win_f1[seg2]
            take = f2p <= f_best[act]
            v[act[take]] = flat.win_v[seg2[take]]
        # the interpolant at the chosen speeds (TableCostModel._at_speeds, both nodes in use)
        lo_w, hi_w = 1.0 - fs, fs
        i, t = bracket(self._gv, v)
        i1, k1 = i + 1, k + 1
        u, m, cut = self._u, self._m, self._cut
        u0 = lo_w * u[q, k, i] + hi_w * u[q, k1, i]
        u1 = lo_w * u[q, k, i1] + hi_w * u[q, k1, i1]
        m0 = lo_w * m[q, k, i] + hi_w * m[q, k1, i]
        m1 = lo_w * m[q, k, i1] + hi_w * m[q, k1, i1]
        h = self._gv[i1] - self._gv[i]
        out = hermite_value(u0, m0, u1, m1, h, t)
        delta = np.asarray(out / v, dtype=np.float64)
        cut0 = cut[q, k, i] | cut[q, k1, i]
        cut1 = cut[q, k, i1] | cut[q, k1, i1]
        hits = (cut0 & (t < 1)) | (cut1 & (t > 0))
        return delta, hits
