"""The general batch loop: N profiles × T steps, traces, uneven steps and the load-frequency
estimate (see :mod:`planner.battery.simulate`); the reference for the end-state loop."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from planner.battery.ecm import current_from_power
from planner.battery.parameters import (
    FrequencyLossTable,
    KimQiaoRateCapacity,
    PackParams,
    UsableCapacityTable,
)
from planner.battery.simulate.exact import (
    Evaluator,
    Params,
    exact_params,
    parameter_table,
    table_evaluator,
    uneven_evaluator,
)
from planner.battery.simulate.state import BatteryState, SimResult
from planner.types import BoolArray, FloatArray, IntArray


def run_general(
    pack: PackParams,
    drive: FloatArray,
    dts: FloatArray,
    state0: BatteryState,
    *,
    by_power: bool,
    rate_capacity: bool,
    frequency_loss: bool,
    lengths: IntArray,
    traces: bool,
    grid_points: int | None,
) -> SimResult:
    """The batch loop. Profiles that stop (cut-off, or the end of their own length) leave the
    working set, so later steps cost less and their state stays frozen exactly.

    ``dts`` (T,) holds each step's length; with uneven steps every step uses its own exact
    RC and rate-capacity coefficients (``e^(−dt_k/τ)``), so no resampling is needed."""
    n, t = drive.shape
    cell = pack.cell
    q_as = pack.capacity_as
    inv_q = 1.0 / q_as
    v_cut = pack.v_cutoff_v
    uniform = bool(np.all(dts == dts[0]))
    dt = float(dts[0])
    times = np.concatenate(([0.0], np.cumsum(dts)))
    if uniform:
        times = np.arange(t + 1) * dt
    dt_over_q = dt * inv_q

    params_at: Callable[[FloatArray, int], Params]
    if uniform:
        evaluate: Evaluator
        if grid_points is None:

            def evaluate(se: FloatArray) -> Params:
                return exact_params(pack, se, dt)

        else:
            evaluate = table_evaluator(parameter_table(pack, dt, int(grid_points)))

        def params_at(se: FloatArray, _k: int) -> Params:
            return evaluate(se)

    else:
        params_at = uneven_evaluator(pack, dts, grid_points)

    rc_model = cell.rate_capacity if rate_capacity else None
    kq = isinstance(rc_model, KimQiaoRateCapacity)
    kq_decay = kq_gain = 0.0
    kq_d_all = kq_g_all = np.zeros(0)
    if isinstance(rc_model, KimQiaoRateCapacity):
        d, g = rc_model.step_coefficients(dt)
        kq_decay, kq_gain = float(d), float(g)
        if not uniform:
            d_all, g_all = rc_model.step_coefficients(dts)
            kq_d_all = np.asarray(d_all, dtype=np.float64)
            kq_g_all = np.asarray(g_all, dtype=np.float64)
    usable = rc_model if isinstance(rc_model, UsableCapacityTable) else None
    ftable: FrequencyLossTable | None = cell.frequency_loss if frequency_loss else None

    # Inputs in step-major order (rows contiguous); battery-side power computed once.
    drive_t = np.ascontiguousarray(drive.T)
    eta = pack.converter_efficiency
    inv_eta = 1.0 / eta

    # Full-size results, written when a profile leaves the working set.
    soc_end = state0.soc.copy()
    cu_end = state0.c_unavail_as.copy()
    vts_end = state0.v_ts_v.copy()
    vtl_end = state0.v_tl_v.copy()
    se0 = state0.soc - state0.c_unavail_as * inv_q
    se_end = se0.copy()
    hit = np.zeros(n, dtype=bool)
    undeliv = np.zeros(n, dtype=bool)
    cutoff_t = np.full(n, np.nan)
    # Voltage before the first step: the open-circuit value of the initial state (held for
    # profiles that never run).
    v_end = np.asarray(pack.voc_v(se0)) - state0.v_ts_v - state0.v_tl_v
    i_end = np.zeros(n)

    # Working set.
    idx = np.flatnonzero(lengths > 0)
    soc = soc_end[idx]
    cu = cu_end[idx]
    vts = vts_end[idx]
    vtl = vtl_end[idx]
    v_w = v_end[idx]  # voltage and current of the last step of the working set
    i_w = i_end[idx]
    floss = np.zeros(idx.size)
    # Where each profile sits in the working set (−1: not there), and the profiles whose own
    # length ends before step k: order[ends[k]:ends[k + 1]] end at step k.
    pos_of = np.full(n, -1, dtype=np.intp)
    pos_of[idx] = np.arange(idx.size)
    order = np.argsort(lengths, kind="stable")
    ends = np.searchsorted(lengths[order], np.arange(t + 2), side="left")

    if ftable is not None:
        w_steps = max(1, round(ftable.window_s / dt))
        # first step inside the window that ends at step k (uneven steps: by time)
        win_start = (
            np.maximum(np.arange(t) - w_steps, 0)
            if uniform
            else np.searchsorted(times, times[:t] - ftable.window_s, side="left")
        )
        thr_a = ftable.threshold_c_rate * pack.capacity_ah
        inv_2w = 1.0 / (2.0 * ftable.window_s)
        hist = np.zeros((t + 1, n), dtype=np.int64)  # cumulative level-change counts
        cum = np.zeros(idx.size, dtype=np.int64)
        prev_i = np.zeros(idx.size)
        freq_tr = np.zeros((t, n))
        floss_end = np.zeros(n)

    if traces:
        soc_tr = np.empty((t + 1, n))
        se_tr = np.empty((t + 1, n))
        v_tr = np.empty((t, n))
        i_tr = np.zeros((t, n))
        soc_tr[0] = state0.soc
        se_tr[0] = se0

    def leave(pos: IntArray | BoolArray) -> None:
        """Move the profiles at working-set positions ``pos`` to the full-size results."""
        gone = idx[pos]
        soc_end[gone] = soc[pos]
        cu_end[gone] = cu[pos]
        vts_end[gone] = vts[pos]
        vtl_end[gone] = vtl[pos]
        se_end[gone] = soc[pos] - cu[pos] * inv_q - floss[pos]
        v_end[gone] = v_w[pos]
        i_end[gone] = i_w[pos]
        if ftable is not None:
            floss_end[gone] = floss[pos]

    # Profiles that stop are first kept in the working set as frozen "zombies" (no current,
    # final state already saved, trace columns held); the set is compacted only when zombies
    # are a sizeable part of it, which keeps the number of compactions small.
    zmask = np.zeros(idx.size, dtype=bool)
    n_z = 0
    zidx = np.zeros(0, dtype=np.intp)  # full indices of the zombies (for the traces)
    z_v = np.zeros(0)  # their frozen voltage and SOC_eff (trace values)
    z_se = np.zeros(0)
    compact_at = max(32, n // 16)

    def retire(pos: IntArray) -> None:
        """Freeze the profiles at working-set positions ``pos``: save them, mark zombies."""
        nonlocal n_z, zidx, z_v, z_se
        leave(pos)
        zmask[pos] = True
        n_z += pos.size
        if traces:
            gone = idx[pos]
            zidx = np.concatenate([zidx, gone])
            z_v = np.concatenate([z_v, v_end[gone]])
            z_se = np.concatenate([z_se, se_end[gone]])

    k_done = t
    for k in range(t):
        if k > 0 and ends[k + 1] > ends[k]:
            # Profiles whose own length ends here: their state is final.
            p_end = pos_of[order[ends[k] : ends[k + 1]]]
            p_end = p_end[p_end >= 0]
            p_end = p_end[~zmask[p_end]]
            if p_end.size:
                retire(p_end)
        if n_z and n_z >= min(compact_at, idx.size):
            keep = ~zmask
            pos_of[idx] = -1
            idx = idx[keep]
            pos_of[idx] = np.arange(idx.size)
            soc, cu, vts, vtl, floss = soc[keep], cu[keep], vts[keep], vtl[keep], floss[keep]
            v_w, i_w = v_w[keep], i_w[keep]
            if ftable is not None:
                cum, prev_i = cum[keep], prev_i[keep]
            zmask = np.zeros(idx.size, dtype=bool)
            n_z, zidx, z_v, z_se = 0, zidx[:0], z_v[:0], z_se[:0]
        if idx.size == 0:
            k_done = k
            break
        full = idx.size == n
        drive_k = drive_t[k] if full else drive_t[k].take(idx)
        regen = bool(drive_k.min() < 0.0)
        if by_power:
            # Battery-side power: P/η discharging, P·η regenerating.
            if regen:
                drive_k = np.where(drive_k > 0.0, drive_k * inv_eta, drive_k * eta)
            else:
                drive_k = drive_k * inv_eta
            if n_z:
                drive_k[zmask] = 0.0
        elif n_z:
            drive_k = np.where(zmask, 0.0, drive_k)

        se = soc - cu * inv_q
        if ftable is not None:
            f_now = (cum - hist[win_start[k]].take(idx)) * inv_2w
            if traces:
                freq_tr[k, idx] = f_now
            floss = ftable.loss(f_now)
            se -= floss
        voc, r0, d_ts, g_ts, d_tl, g_tl = params_at(se, k)
        if not uniform:
            dt_over_q = dts[k] * inv_q
            if kq:
                kq_decay, kq_gain = float(kq_d_all[k]), float(kq_g_all[k])
        e = voc - vts
        e -= vtl
        ok: BoolArray | None = None
        if by_power:
            disc = e * e
            tmp = r0 * drive_k
            tmp *= 4.0
            disc -= tmp
            if disc.min() >= 0.0 and e.min() > 0.0:
                np.sqrt(disc, out=disc)
                disc += e
                i = 2.0 * drive_k
                i /= disc
            else:
                i, ok = current_from_power(drive_k, e, r0)
        else:
            i = drive_k
        v = e - i * r0
        # Stop: below cut-off or empty while discharging, or undeliverable power.
        stop = v < v_cut
        if se.min() <= 0.0:
            stop |= se <= 0.0
        if regen:
            stop &= i >= 0.0
        if ok is not None:
            stop |= ~ok
        if n_z:
            stop &= ~zmask
        any_stop = bool(stop.any())
        if any_stop:
            i = np.where(stop, 0.0, i)
        if traces:
            if full:
                v_tr[k] = v
                i_tr[k] = i
            else:
                v_tr[k] = v_tr[k - 1] if k > 0 else v_end
                v_tr[k, idx] = v
                i_tr[k, idx] = i
            if n_z:
                v_tr[k, zidx] = z_v
        if any_stop:
            p_stop = np.flatnonzero(stop)
            gone = idx[p_stop]
            hit[gone] = True
            cutoff_t[gone] = times[k]
            if ok is not None:
                undeliv[gone] = ~ok[p_stop]
            v_w, i_w = v, i  # the stopping voltage, zero current
            retire(p_stop)
        v_w, i_w = v, i
        # State update of the working set (zombies draw no current; their values are unused).
        vts = vts * d_ts
        vts += i * g_ts
        vtl = vtl * d_tl
        vtl += i * g_tl
        soc = soc - i * dt_over_q
        if regen:
            np.minimum(soc, 1.0, out=soc)
        # The step that empties the battery may overdraw it by less than one step's charge;
        # the profile stops on the next step (SOC_eff ≤ 0), so hold it at empty.
        np.maximum(soc, 0.0, out=soc)
        if kq:
            cu = cu * kq_decay
            cu += kq_gain * (np.maximum(i, 0.0) if regen else i)
        elif usable is not None:
            cu = usable.lost_frac(i / pack.capacity_ah) * q_as
        if ftable is not None:
            cum = cum + (np.abs(i - prev_i) > thr_a)
            prev_i = i
            hist[k + 1] = hist[k]
            hist[k + 1, idx] = cum
        if traces:
            if full:
                soc_tr[k + 1] = soc
                se_tr[k + 1] = soc - cu * inv_q - floss
            else:
                soc_tr[k + 1] = soc_tr[k]
                se_tr[k + 1] = se_tr[k]
                soc_tr[k + 1, idx] = soc
                se_tr[k + 1, idx] = soc - cu * inv_q - floss
            if n_z:
                se_tr[k + 1, zidx] = z_se
    leave(~zmask)
    if traces and k_done < t:
        # Nothing left to simulate: the rest of the traces is frozen.
        soc_tr[k_done + 1 :] = soc_tr[k_done]
        se_tr[k_done + 1 :] = se_tr[k_done]
        v_tr[k_done:] = v_tr[k_done - 1] if k_done > 0 else v_end
        i_tr[k_done:] = 0.0

    final_state = BatteryState(soc=soc_end, c_unavail_as=cu_end, v_ts_v=vts_end, v_tl_v=vtl_end)
    delta = se0 - se_end
    if traces:
        time_s = times
        soc_out, se_out = soc_tr.T, se_tr.T
        v_out, i_out = v_tr.T, i_tr.T
        end_index = lengths.copy()
        freq_out = freq_tr.T if ftable is not None else None
    else:
        time_s = np.array([0.0, float(times[-1])])
        soc_out = np.stack([state0.soc, soc_end], axis=1)
        se_out = np.stack([se0, se_end], axis=1)
        v_out = v_end[:, np.newaxis]
        i_out = i_end[:, np.newaxis]
        end_index = np.ones(n, dtype=np.int64)
        freq_out = None
    return SimResult(
        time_s=time_s,
        soc=soc_out,
        soc_eff=se_out,
        voltage_v=v_out,
        current_a=i_out,
        hit_cutoff=hit,
        cutoff_time_s=cutoff_t,
        undeliverable=undeliv,
        final_state=final_state,
        delta_soc=delta,
        end_index=end_index,
        load_frequency_hz=freq_out,
    )
