"""The end-state loop: S start states × M profiles, only the end of each run kept.

The same step as :func:`planner.battery.simulate.batch` (module docstring of
:mod:`planner.battery.simulate`) with the same floating-point operations in the same order, so
its results are bit-identical to the general loop's (tested); it is the path taken whenever no
traces are asked for, the steps are even and the cell has no load-frequency table.

What makes it cheaper per step:

* the state lives in one ``(4, S, M)`` array whose columns (profiles) are sorted by length,
  longest first, so the profiles still running at step ``k`` are the first ``m_k`` columns: a
  view, never a compaction or a gather;
* the S start states of a profile share its power row (broadcast), so the power is never
  copied S times (the table build's S start SOCs);
* a parameter the lookup table holds constant over SOC (e.g. RC elements that do not depend on
  SOC) is a number, not two gathers per step;
* the power of a step is read for the running profiles only, once, not once per start state.

A run that stops (cut-off, empty, undeliverable power) has its state saved, then carries a
rested full state and zero power (a "zombie" that draws no current) until its column leaves.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.battery.ecm import current_from_power
from planner.battery.parameters import KimQiaoRateCapacity, PackParams, UsableCapacityTable
from planner.battery.simulate.exact import exact_params
from planner.types import BoolArray, FloatArray, IntArray


@dataclass(frozen=True, slots=True)
class GridEnds:
    """End of S × M runs (arrays of shape (S, M)).

    Attributes
    ----------
    soc, c_unavail_as, v_ts_v, v_tl_v : the state after each run's last simulated step
    soc_eff0, soc_eff : SOC_eff at the start and at the end [-]
    voltage_v, current_a : terminal voltage and current of the last step [V], [A]
    hit_cutoff, undeliverable : the run stopped (cut-off, empty or undeliverable power)
    cutoff_time_s : start time of the step at which it stopped (NaN if none) [s]
    snapshot : (4, S, K) the state (soc, c_unavail_as, v_ts_v, v_tl_v) of the asked columns
        at the asked steps (``snapshots``), or None; a run that stopped before holds its state
        at the stop
    snapshot_stopped : (S, K) whether the run had stopped by then
    """

    soc: FloatArray
    c_unavail_as: FloatArray
    v_ts_v: FloatArray
    v_tl_v: FloatArray
    soc_eff0: FloatArray
    soc_eff: FloatArray
    voltage_v: FloatArray
    current_a: FloatArray
    hit_cutoff: BoolArray
    undeliverable: BoolArray
    cutoff_time_s: FloatArray
    snapshot: FloatArray | None = None
    snapshot_stopped: BoolArray | None = None


class _Lookup:
    """The parameter lookup of the general loop (:func:`~.exact.table_evaluator`) with the same
    arithmetic, ``value[i] + slope[i]·w``, so the same values to the last bit, but cheaper:

    * the values and slopes of every parameter sit side by side in one record per grid point,
      so one gather per step reads them all (instead of two per parameter);
    * a parameter that is the same at every grid point (e.g. RC elements that do not depend
      on SOC) is a number: its slope is 0 there and ``c + 0·w = c`` exactly.
    """

    def __init__(self, pack: PackParams, dt_s: float, grid_points: int) -> None:
        s = np.linspace(0.0, 1.0, grid_points)
        self.m = float(grid_points - 1)
        cols = [np.asarray(c, dtype=np.float64) for c in exact_params(pack, s, dt_s)]
        self.const: list[float | None] = [float(c[0]) if np.all(c == c[0]) else None for c in cols]
        fields = [
            (f"{kind}{j}", np.float64)
            for j, k in enumerate(self.const)
            if k is None
            for kind in ("c", "d")
        ]
        self.table = np.zeros(grid_points, dtype=np.dtype(fields))
        for j, c in enumerate(cols):
            if self.const[j] is None:
                self.table[f"c{j}"] = c
                # slope of each interval, with a zero after SOC = 1 (index m needs no clamp)
                self.table[f"d{j}"] = np.append(np.diff(c), 0.0)

    def __call__(self, se: FloatArray, inside: bool = False) -> list[FloatArray | float]:
        """Parameters at ``se``; ``inside``: the caller knows 0 ≤ se ≤ 1 (no clip needed)."""
        if inside:
            x = se * self.m
        else:
            x = np.maximum(se, 0.0)
            np.minimum(x, 1.0, out=x)
            x *= self.m
        i = x.astype(np.intp)
        x -= i  # the weight inside the interval
        g = self.table.take(i) if self.table.dtype.names else None
        out: list[FloatArray | float] = []
        for j, k in enumerate(self.const):
            if k is not None or g is None:
                out.append(float(k))  # type: ignore[arg-type]
                continue
            y = g[f"d{j}"] * x
            y += g[f"c{j}"]
            out.append(y)
        return out


def _bury(st: FloatArray, alive: FloatArray, where: tuple[IntArray, ...]) -> None:
    """Make the runs at ``where`` zombies: a rested full battery with no power draws no
    current and never stops (their own state is saved before)."""
    rows, cols = where
    st[0, rows, cols] = 1.0
    st[1:, rows, cols] = 0.0
    alive[rows, cols] = 0.0


def run_ends(
    pack: PackParams,
    drive: FloatArray,
    dt_s: float,
    state0: tuple[FloatArray, FloatArray, FloatArray, FloatArray],
    lengths: IntArray,
    *,
    by_power: bool,
    rate_capacity: bool,
    grid_points: int | None,
    stopped: BoolArray | None = None,
    snapshots: tuple[IntArray, IntArray] | None = None,
) -> GridEnds:
    """Simulate S × M runs: run (s, j) drives profile ``drive[j]`` from start state (s, j).

    Parameters
    ----------
    pack : the pack (its cell has no load-frequency table)
    drive : (M, T) motor-side power [W] (``by_power``) or battery current [A]
    dt_s : step length, the same for every step [s]
    state0 : (soc, c_unavail_as, v_ts_v, v_tl_v), each of shape (S, M)
    lengths : (M,) own length of each profile in steps (≤ T)
    by_power, rate_capacity, grid_points : as in :func:`planner.battery.simulate_power`
    stopped : (S, M) runs that stopped before (e.g. in an earlier part of the same flight):
        they are not simulated; their end state is ``state0``, ``hit_cutoff`` is True and
        ``cutoff_time_s`` NaN (the stop was not in this call)
    snapshots : (columns, steps), each (K,): keep the state of run column ``columns[q]``
        after ``steps[q]`` steps (≤ T); returned as ``snapshot``
    """
    m_all, t = drive.shape
    n_s = state0[0].shape[0]
    q_as = pack.capacity_as
    inv_q = 1.0 / q_as
    v_cut = pack.v_cutoff_v
    dt_over_q = dt_s * inv_q
    rc_model = pack.cell.rate_capacity if rate_capacity else None
    kq = isinstance(rc_model, KimQiaoRateCapacity)
    kq_decay = kq_gain = 0.0
    if isinstance(rc_model, KimQiaoRateCapacity):
        d, g = rc_model.step_coefficients(dt_s)
        kq_decay, kq_gain = float(d), float(g)
    usable = rc_model if isinstance(rc_model, UsableCapacityTable) else None
    lookup = None if grid_points is None else _Lookup(pack, dt_s, int(grid_points))

    # Columns sorted by length, longest first: the first m_k columns run at step k.
    order = np.argsort(-lengths, kind="stable")
    running = np.searchsorted(-lengths[order], -np.arange(t + 1), side="left")
    # Battery side: 2·P/η discharging, 2·P·η regenerating. ×2 is exact (2·x·c and x·(2c) round
    # alike), so 4·R·P_batt = R·(2·P_batt)·2 and 2·P_batt/d are the general loop's values to
    # the last bit.
    two_inv_eta = 2.0 * (1.0 / pack.converter_efficiency)
    two_eta = 2.0 * pack.converter_efficiency

    st = np.stack([np.asarray(a, dtype=np.float64)[:, order] for a in state0])  # (4, S, M)
    se0 = st[0] - st[1] * inv_q
    saved = st.copy()  # the state of runs that stopped, at their stop
    se_end = se0.copy()
    volts = np.asarray(pack.voc_v(se0)) - st[2] - st[3]  # held by runs that never start
    amps = np.zeros((n_s, m_all))
    hit = np.zeros((n_s, m_all), dtype=bool)
    undeliv = np.zeros((n_s, m_all), dtype=bool)
    cutoff_t = np.full((n_s, m_all), np.nan)
    alive = np.ones((n_s, m_all))  # 0 for zombies (their power is multiplied by it)
    zombies = False
    if stopped is not None and stopped.any():
        gone = np.nonzero(np.asarray(stopped)[:, order])
        hit[gone] = True
        _bury(st, alive, gone)
        zombies = True

    if snapshots is not None:
        inverse = np.empty_like(order)
        inverse[order] = np.arange(m_all)
        snap_cols, snap_steps = (np.asarray(a, dtype=np.intp) for a in snapshots)
        snap_order = np.argsort(snap_steps, kind="stable")
        snap_at = np.searchsorted(snap_steps[snap_order], np.arange(t + 2), side="left")
        snap = np.empty((4, n_s, snap_cols.shape[0]))
        snap_stopped = np.empty((n_s, snap_cols.shape[0]), dtype=bool)

    def take_snapshots(first: int, last: int) -> None:
        """Snapshots asked after ``first`` .. ``last`` − 1 steps: the state now."""
        q = snap_order[snap_at[first] : snap_at[last]]
        if q.size:
            pos = inverse[snap_cols[q]]
            gone = hit[:, pos]
            snap[:, :, q] = np.where(gone[np.newaxis], saved[:, :, pos], st[:, :, pos])
            snap_stopped[:, q] = gone

    # With constant RC elements and a Kim-Qiao term (or none), the whole update is one
    # multiply-add of the (4, S, m) state block by per-row constants.
    fused: tuple[FloatArray, FloatArray] | None = None
    if lookup is not None and all(c is not None for c in lookup.const[2:]) and usable is None:
        d_ts_c, g_ts_c, d_tl_c, g_tl_c = (float(c) for c in lookup.const[2:])  # type: ignore[arg-type]
        decay = np.array([1.0, kq_decay if kq else 1.0, d_ts_c, d_tl_c])
        gain = np.array([-dt_over_q, kq_gain if kq else 0.0, g_ts_c, g_tl_c])
        fused = (decay[:, np.newaxis, np.newaxis], gain[:, np.newaxis, np.newaxis])

    snapped = 0  # snapshots after fewer steps are taken
    for k in range(t):
        if snapshots is not None:
            take_snapshots(k, k + 1)
            snapped = k + 1
        m = int(running[k])
        if m == 0:
            break
        soc, cu, v_rc = st[0, :, :m], st[1, :, :m], st[2:4, :, :m]
        se = np.multiply(cu, -inv_q)
        se += soc
        se_min = float(se.min())
        par: list[FloatArray | float]
        if lookup is None:
            par = list(exact_params(pack, se, dt_s))
        else:
            par = lookup(se, inside=se_min >= 0.0 and float(se.max()) <= 1.0)
        voc, r0, d_ts, g_ts, d_tl, g_tl = par
        e = voc - v_rc[0]
        e -= v_rc[1]
        drive_k = drive[order[:m], k]
        regen = bool(drive_k.min() < 0.0)
        if by_power:
            if regen:
                drive_k = np.where(drive_k > 0.0, drive_k * two_inv_eta, drive_k * two_eta)
            else:
                drive_k *= two_inv_eta
        if zombies:
            drive_k = drive_k * alive[:, :m]
        ok: BoolArray | None = None
        if by_power:
            disc = e * e
            tmp = r0 * (drive_k * 2.0)  # 4·R·P_batt (×2 is exact)
            disc -= tmp
            if disc.min() >= 0.0 and e.min() > 0.0:
                np.sqrt(disc, out=disc)
                disc += e
                i = np.divide(drive_k, disc, out=disc)
            else:
                i, ok = current_from_power(drive_k * 0.5, e, r0)
        else:
            i = np.broadcast_to(drive_k, e.shape)
        v = i * r0
        np.subtract(e, v, out=v)
        # Stop: below cut-off or empty while discharging, or undeliverable power (the mask is
        # built only when a run may stop; zombies sit at a rested full charge).
        p_stop = None
        empty = se_min <= 0.0
        if v.min() < v_cut or empty or ok is not None:
            stop = v < v_cut
            if empty:
                stop |= se <= 0.0
            if regen:
                stop &= i >= 0.0
            if ok is not None:
                stop |= ~ok
            if zombies:
                stop &= alive[:, :m] > 0.0
            p_stop = np.nonzero(stop) if stop.any() else None
        if p_stop is not None:
            rows, cols = p_stop
            saved[:, rows, cols] = st[:, rows, cols]
            se_end[p_stop] = se[p_stop]
            volts[p_stop] = v[p_stop]
            amps[p_stop] = 0.0
            hit[p_stop] = True
            cutoff_t[p_stop] = k * dt_s
            if ok is not None:
                undeliv[p_stop] = ~ok[p_stop]
        m_next = int(running[k + 1])
        if m_next < m:
            # Columns m_next..m end with this step: keep its voltage and current.
            live = alive[:, m_next:m] > 0.0
            if p_stop is not None:
                live &= ~stop[:, m_next:]
            np.copyto(volts[:, m_next:m], v[:, m_next:], where=live)
            np.copyto(amps[:, m_next:m], i[:, m_next:], where=live)
        # State update (exact RC step, coulomb count, rate capacity).
        if fused is not None and not regen:
            # (soc, c_unavail, v_ts, v_tl) · (1, decay, d_ts, d_tl) + i · (−dt/Q, gain, g_ts,
            # g_tl): soc·1 + (−c)·i rounds as soc − c·i, so the same values as below
            blk = st[:, :, :m]
            blk *= fused[0]
            blk += fused[1] * i
            np.maximum(soc, 0.0, out=soc)
            if p_stop is not None:
                _bury(st, alive, p_stop)
                zombies = True
            continue
        v_rc[0] *= d_ts
        v_rc[0] += i * g_ts
        v_rc[1] *= d_tl
        v_rc[1] += i * g_tl
        soc -= i * dt_over_q
        if regen:
            np.minimum(soc, 1.0, out=soc)
        # The step that empties the battery may overdraw it by less than one step's charge;
        # the run stops on the next step (SOC_eff ≤ 0), so hold it at empty.
        np.maximum(soc, 0.0, out=soc)
        if kq:
            cu *= kq_decay
            cu += kq_gain * (np.maximum(i, 0.0) if regen else i)
        elif usable is not None:
            cu[...] = usable.lost_frac(i / pack.capacity_ah) * q_as
        if p_stop is not None:
            _bury(st, alive, p_stop)
            zombies = True

    if snapshots is not None:
        # the rest (the state is frozen once every run has ended)
        take_snapshots(snapped, t + 1)
    ends = np.where(hit[np.newaxis], saved, st)
    done = ~hit
    se_end[done] = ends[0][done] - ends[1][done] * inv_q
    inverse = np.empty_like(order)
    inverse[order] = np.arange(m_all)

    def back(a: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(a[:, inverse])

    return GridEnds(
        soc=back(ends[0]),
        c_unavail_as=back(ends[1]),
        v_ts_v=back(ends[2]),
        v_tl_v=back(ends[3]),
        soc_eff0=back(se0),
        soc_eff=back(se_end),
        voltage_v=back(volts),
        current_a=back(amps),
        hit_cutoff=back(hit),
        undeliverable=back(undeliv),
        cutoff_time_s=back(cutoff_t),
        snapshot=snap if snapshots is not None else None,
        snapshot_stopped=snap_stopped if snapshots is not None else None,
    )
