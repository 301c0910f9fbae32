"""The executor's watch after an RTL in the fault matrix (session 14).

After an RTL the truth flies the RTL route (:func:`planner.safety.options.rtl_pieces`). The
executor keeps watching it (``api.executor.inflight_watch.WatchMixin._watch_rtl``): every
``VOLTAGE_CHECK_PERIOD_S`` the rest of the RTL is forecast again, and when it now reaches the
cut-off under load the vehicle lands where it is. To follow that here, each flight the rule
turned back is flown again with its telemetry:

1. the truth's voltage and current on the changed profile (already flown by ``judge``);
2. the samples the vehicle sends: up to the RTL the ones the first pass fed (kept in its
   :class:`~benchmarks.faults.inflight.Trace`), after it new sensor readings of the changed
   truth, at the same interval (a blackout window as the first pass);
3. the executor's EKF from its state at take-off (:meth:`BatchExecutorEkf.take`) on those
   samples, as ``feed_flight`` feeds it, into a new trace. Up to the RTL it equals the first
   pass's (the same inputs; checked, a flight that differs keeps its RTL and is counted);
4. :func:`~benchmarks.faults.inflight.follow` on the new trace, the positions after the RTL
   along its route (:func:`benchmarks.faults.rtl_route.rtl_where`), the rule going on past
   the RTL into its watch;
5. a flight the watch landed: the truth flies the RTL up to that second, then the loaded
   descent from the height reached (:func:`planner.safety.options.land_pieces`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from benchmarks.faults.ekf_batch import BatchExecutorEkf
from benchmarks.faults.feed import _advance_split
from benchmarks.faults.inflight import Judged, Trace, changed_profile, follow
from benchmarks.faults.rtl_route import rtl_route
from benchmarks.faults.scenario import UNSAFE_BELOW


@dataclass
class RtlWatch:
    """What flying an RTL again needs of the run: the executor's EKF at take-off, the
    sensor, the cells in series, the telemetry noise of the new samples, and the first
    pass's blackout (start column per flight (N,), its length [s]) or None."""

    ekf0: BatchExecutorEkf
    sensor: Any
    n_series: int
    rng: np.random.Generator
    blackout: tuple[np.ndarray, float] | None = None
    mismatched: int = 0  # flights whose new trace differed before the RTL (kept as they were)
    needed: int = 0  # watch lands of RTLs that flown to their end were unsafe
    needless: int = 0  # and of RTLs that were safe


def rewatch(
    table: Any, ex: list[Any], decs: list[Any], flights: tuple[np.ndarray, ...],
    trace: Trace, jd: Judged, count_soc: list[float | None], reserve: float, watch: RtlWatch,
) -> None:  # fmt: skip
    """The module's steps on the RTL flights of ``jd`` (changed in place: a flight the watch
    landed gets that land as its action, and the truth's cut-off and end of the flight it
    then flies)."""
    w, d, v, _lengths = flights
    idx, profiles, flown = jd.idx, jd.profiles, jd.flown
    order = list(profiles)
    rtl = [j for j in order if jd.actions[j] is not None and jd.actions[j].kind == "rtl"]
    if not rtl:
        return
    rows = [order.index(j) for j in rtl]
    ks = idx[rtl]
    t2 = max(profiles[j].size for j in rtl)
    v_true, i_true = flown.v[rows, :t2], flown.i[rows, :t2]
    v_meas, i_meas = watch.sensor.read(v_true, i_true, watch.n_series, watch.rng)
    cols = np.arange(t2)
    act = np.zeros((len(rtl), t2), dtype=bool)
    length = np.zeros(len(rtl), dtype=int)
    for r, (j, q) in enumerate(zip(rtl, rows, strict=True)):
        k, col = int(ks[r]), jd.actions[j].col
        length[r] = min(profiles[j].size, int(flown.stop[q]))
        act[r] = ((cols + 1) % watch.sensor.sample_s == 0) & (cols < length[r])
        if watch.blackout is not None:
            start, span = watch.blackout
            act[r] &= ~((cols >= start[k]) & (cols < start[k] + span))
        n0 = min(col + 1, trace.sampled.shape[1])
        act[r, :n0] = trace.sampled[k, :n0]
        v_meas[r, :n0], i_meas[r, :n0] = trace.voltage_v[k, :n0], trace.current_a[k, :n0]
    new = Trace.empty(len(rtl), t2)
    in_flight = act & (cols[None, :] < length[:, None])
    consumed = watch.sensor.count(i_true)
    _advance_split(watch.ekf0.take(ks), v_meas, i_meas, act, in_flight, new, consumed,
                   length.astype(float))  # fmt: skip
    landed: list[tuple[int, Any]] = []
    for r, j in enumerate(rtl):
        k, a = int(ks[r]), jd.actions[j]
        n0 = a.col + 1
        same = np.array_equal(new.soc_eff[r, :n0], trace.soc_eff[k, :n0]) and np.array_equal(
            new.r_factor[r, :n0], trace.r_factor[k, :n0]
        )
        if not same:
            watch.mismatched += 1
            continue
        route = rtl_route(table, float(w[k]), float(d[k]), float(v[k]), a)
        b = follow(table, ex[k], decs[k], float(w[k]), float(d[k]), float(v[k]), new, r,
                   int(length[r]), count_soc[k], reserve, rtl_route=route)  # fmt: skip
        if b is None or b.col < a.col or (b.kind == "rtl" and b.col != a.col):
            watch.mismatched += 1
            continue
        if b.kind == "land" and b.after_rtl:
            landed.append((j, b))
    if not landed:
        return
    # the RTL up to the watch's land, then the loaded descent from there (segment 0: the
    # parcel is on board)
    new_rows = [
        changed_profile(table, profiles[j], float(w[idx[j]]), float(d[idx[j]]),
                        float(v[idx[j]]), dataclasses.replace(b, seg=0))
        for j, b in landed
    ]  # fmt: skip
    g = jd.refly(idx[[j for j, _ in landed]], new_rows)
    cut, end = g.cut, g.end
    for n, (j, b) in enumerate(landed):
        if jd.cut[j] or jd.end[j] < UNSAFE_BELOW:  # the RTL flown to its end
            watch.needed += 1
        else:
            watch.needless += 1
        jd.actions[j] = b
        jd.cut[j], jd.end[j] = bool(cut[n]), float(end[n])
