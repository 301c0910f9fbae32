"""The per-step decision loop: what the executor sees, estimates, learns and decides.

Per task set (two deliveries from a rested battery) and rule, as ``api.executor`` runs it:

1. the estimator (:class:`~benchmarks.faults.ekf_batch.BatchExecutorEkf`, the executor's EKF)
   starts from the first battery sample and takes ``REST_S`` more at rest;
2. decision on task 1 from its SOC_eff and σ; ``safe`` goes through the executor's own safety
   hooks (:class:`api.executor.safety.SafetyMixin`: the anomaly latch on the estimator's
   resistance and capacity states, ``SafetyInputs``) and :func:`planner.schedule.go_no_go`;
3. the truth flies task 1 (a NO-GO is flown on a copy only, to learn whether it would have been
   safe); a GO's telemetry — voltage and current every ``sample_s`` with the sensor's noise and
   the mock's quantisation, nothing during a blackout or after a cut-off — goes sample by
   sample into the estimator, then ``GROUND_S`` of rest samples; a NO-GO leaves the vehicle on
   the ground for another ``REST_S``;
4. ``safe`` learns as the executor does after the rest (``SafetyMixin._learn_from_flight``: the
   consumption multiplier from rested ΔSOC, the capacity the flight showed), then decides task 2.

Counted per rule: **unsafe GO** (the truth reached cut-off or ended below reserve − 0.01) and
**false NO-GO** (the truth would have ended at or above the reserve); ``obs_*`` are the second
decisions after a flown first task (the fault struck in that flight or was there from the
start: observable before the decision).

For ``safe`` each GO flight is also followed with the executor's in-flight rule
(:mod:`benchmarks.faults.inflight`, on the estimator after every sample of that flight):
``ifr_unsafe`` / ``ifr_obs_unsafe`` count the unsafe outcomes when the truth flies what the
rule commands, ``rtl`` / ``stay`` / ``land`` the flights it turned back, kept at the destination
or landed where they were (deliveries lost) and ``held`` the second tasks not flown after a stay
or a land away from base. The pre-task decisions and the old counts do not change:
the second decision is still taken after the full first flight (also after a first-flight RTL,
which in reality would leave more charge and a shorter flight to learn from).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import numpy as np

from api.executor.safety import SafetyMemory, SafetyMixin
from benchmarks.faults.ekf_batch import BatchEstimate, BatchExecutorEkf
from benchmarks.faults.feed import feed_flight, feed_second
from benchmarks.faults.inflight import Trace, count_rule, holds, judge
from benchmarks.faults.scenario import (
    GROUND_S,
    RESERVE,
    REST_S,
    UNSAFE_BELOW,
    Fault,
    Profiles,
    fly,
    truth_packs,
)
from benchmarks.faults.watch import RtlWatch, rewatch
from planner.battery import BatteryState
from planner.schedule import as_cost_model, go_no_go

RULES = ("safe", "aware", "classic")


@dataclass(frozen=True)
class Sensor:
    """What the autopilot reports: every ``sample_s`` (ArduPilot's BATTERY_STATUS: 1 s), with
    noise (assumption: 5 mV per cell, 1 % + 0.05 A; the mock itself adds none) and the mock's
    quantisation (BATTERY_STATUS: one cell value in whole mV times the cells, current in cA)."""

    sample_s: int = 1
    v_noise_per_cell: float = 0.005
    i_noise_frac: float = 0.01
    i_noise_a: float = 0.05

    def read(
        self, v: np.ndarray, i: np.ndarray, n_series: int, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray]:
        vn = v + rng.normal(0.0, self.v_noise_per_cell * n_series, v.shape)
        i_n = i * (1.0 + rng.normal(0.0, self.i_noise_frac, i.shape))
        i_n = i_n + rng.normal(0.0, self.i_noise_a, i.shape)
        cell_mv = np.round(np.nan_to_num(vn) * 1000.0 / n_series)
        return cell_mv * n_series / 1000.0, np.round(i_n * 100.0) / 100.0

    @staticmethod
    def count(i: np.ndarray) -> np.ndarray:
        """BATTERY_STATUS ``current_consumed`` at the end of each 1 s step [A·h]: the
        autopilot's own integral of its current from take-off, also through a telemetry
        blackout (it integrates at its loop rate, so the sensor noise averages out;
        assumption: no gain error), in whole mAh as the mock sends it."""
        return np.round(np.cumsum(np.nan_to_num(i), axis=1) / 3.6) / 1000.0


class ExecutorSafety(SafetyMixin):
    """The executor's safety hooks on one simulated vehicle (events kept in a list)."""

    def __init__(self, pack: Any, table: Any = None) -> None:
        self.pack = pack
        self.table = table  # the vehicle's own range (its learned flights) needs the model
        self.reserve_soc = RESERVE
        self.safety_memory = SafetyMemory()
        self.events: list[tuple[str, str, dict[str, Any]]] = []
        self._estimator: Any = None

    def _emit(self, kind: str, message: str, **data: Any) -> None:
        self.events.append((kind, message, data))

    def see(self, est: BatchEstimate, k: int) -> None:
        self._estimator = SimpleNamespace(
            estimate=SimpleNamespace(
                soc=float(est.soc[k]),
                sigma=float(est.sigma[k]),
                resistance_factor=float(est.resistance_factor[k]),
                resistance_sigma=float(est.resistance_sigma[k]),
                capacity_ah=float(est.capacity_ah[k]),
                capacity_sigma_ah=float(est.capacity_sigma_ah[k]),
            )
        )


@dataclass
class Ctx:
    table: Any
    cost: Any
    profiles: Profiles
    sensor: Sensor
    #: what-if: the flight's ΔSOC and its σ from a cloned SOC state (not the executor's way)
    clone: bool = False

    @classmethod
    def of(cls, table: Any, sensor: Sensor, clone: bool = False) -> Ctx:
        return cls(table, as_cost_model(table), Profiles(table.model), sensor, clone)


def decide(
    rule: str, ctx: Ctx, w: float, d: float, soc: float, sigma: float, ex: ExecutorSafety | None
) -> tuple[bool, float, float, str, Any]:
    """(GO, speed to fly, the table's ΔSOC without the multiplier, reason, the decision: a
    :class:`planner.schedule.Decision`, None for the classic rule)."""
    soc = min(max(soc, 0.0), 1.0)
    classic = ctx.cost.best_speed(w, d, ctx.cost.soc_range[1], classic=True)
    if rule == "classic":
        go = bool(soc - classic.delta_soc >= RESERVE)
        return go, float(classic.speed_mps), math.nan, "classic", None
    safety = None
    if rule == "safe" and ex is not None:
        safety = ex._safety_inputs(sigma, "task")
        # the estimate capped by the charge count, as the executor re-plans
        soc = min(max(soc + ex._charge_offset(), 0.0), 1.0)
    dec = go_no_go(ctx.table, w, d, soc, RESERVE, safety=safety)
    speed = float(dec.speed_mps) if dec.speed_mps is not None else float(classic.speed_mps)
    mult = float(getattr(dec, "multiplier", 1.0) or 1.0)
    delta = math.nan if dec.delta_soc is None else float(dec.delta_soc) / mult
    return bool(dec.go), speed, delta, str(dec.reason), dec


def _rewatch(
    ctx: Ctx, ex: list[Any], decs: list[Any], flights: tuple[np.ndarray, ...], trace: Any,
    jd: Any, count_soc: list[float | None] | None, watch: RtlWatch, c: dict[str, Any],
) -> None:  # fmt: skip
    """The watch after each RTL of ``jd`` (:mod:`benchmarks.faults.watch`); ``count_soc``:
    the charge count at take-off per flight (None: each executor's own)."""
    counts = count_soc if count_soc is not None else [getattr(e, "_count_soc", None) for e in ex]
    rewatch(ctx.table, ex, decs, flights, trace, jd, counts, RESERVE, watch)
    c["rtl_rewatch_differs"] += watch.mismatched
    c["rtl_land_needed"] += watch.needed
    c["rtl_land_needless"] += watch.needless


def _new_counts() -> dict[str, int]:
    keys = ("decisions", "go", "unsafe", "false_no_go", "obs_decisions", "obs_unsafe",
            "obs_false_no_go", "est_n", "est_in_2sigma", "ifr_unsafe", "ifr_obs_unsafe",
            "rtl", "stay", "land", "obs_rtl", "obs_stay", "obs_land", "held", "rtl_then_land",
            "rtl_rewatch_differs", "rtl_land_needed", "rtl_land_needless")  # fmt: skip
    return dict.fromkeys(keys, 0)


def run_kind(
    fault: Fault, ctx: Ctx, soc0: np.ndarray, payload: np.ndarray, distance: np.ndarray,
    seed: int, log: list[Any] | None = None, rules: tuple[str, ...] = RULES,
) -> dict[str, dict[str, Any]]:  # fmt: skip
    """Every rule on all task sets of one fault kind; ``log`` gets one dict per decision."""
    model = ctx.table.model
    pack = model.pack
    packs = truth_packs(pack, fault)
    ns = pack.n_series
    n = soc0.size
    out: dict[str, dict[str, Any]] = {}
    for rule in rules:
        rng = np.random.default_rng(seed)  # the same sensor noise for every rule
        c = _new_counts()
        err: list[float] = []
        truth = BatteryState.rested(soc0.copy())
        v_rest = np.asarray(packs[0].voc_v(soc0))
        zero = np.zeros(n)
        ekf = BatchExecutorEkf(pack, *ctx.sensor.read(v_rest, zero, ns, rng), clone=ctx.clone)
        for _ in range(REST_S):
            ekf.update(np.ones(n), *ctx.sensor.read(v_rest, zero, ns, rng), np.ones(n, bool))
        ex = [ExecutorSafety(pack, ctx.table) if rule == "safe" else None for _ in range(n)]
        crashed = np.zeros(n, dtype=bool)
        held = np.zeros(n, dtype=bool)  # stayed or landed away from base: the rest is not flown
        rng2 = np.random.default_rng(seed + 1)  # the second flight's telemetry noise
        flown1 = np.zeros(n, dtype=bool)
        pack_of = np.zeros(n, dtype=int)  # 0: before the fault, 1: after it
        for task in (0, 1):
            est = ekf.estimate
            w, d = payload[:, task], distance[:, task]
            go = np.zeros(n, dtype=bool)
            speed, delta = np.zeros(n), np.full(n, math.nan)
            reason = [""] * n
            decs: list[Any] = [None] * n
            for k in np.flatnonzero(crashed):  # not decided; a speed for the shadow flight
                speed[k] = ctx.cost.best_speed(
                    float(w[k]), float(d[k]), 1.0, classic=True
                ).speed_mps
            for k in np.flatnonzero(~crashed):
                e = ex[k]
                if e is not None:
                    e.see(est, k)
                    if task == 1 and flown1[k]:
                        e._learn_from_flight(float(est.soc_eff[k]), float(est.sigma[k]))
                go[k], speed[k], delta[k], reason[k], decs[k] = decide(
                    rule, ctx, float(w[k]), float(d[k]), float(est.soc_eff[k]),
                    float(est.sigma[k]), e,
                )  # fmt: skip
            power, lengths = ctx.profiles.batch(w, d, speed)
            fault_step = np.full(n, 10**9)
            if task == 0 and fault.sudden:
                fault_step = np.round(fault.at_frac * lengths).astype(int)
            true_eff = truth.soc - truth.c_unavail_as / np.where(
                pack_of == 1, packs[1].capacity_as, packs[0].capacity_as
            )
            # the truth flies (a shadow copy: NO-GOs are judged, not flown)
            if task == 0:
                fl = fly(truth, packs, power, lengths, fault_step, fault.power_factor, GROUND_S)
                cut, end = fl.cut, fl.end
            else:
                cut, end = np.zeros(n, bool), np.zeros(n)
                second = [np.zeros((n, int(lengths.max()))), np.zeros((n, int(lengths.max())))]
                stop2 = lengths.copy()
                for j in (0, 1):
                    idx = np.flatnonzero(pack_of == j)
                    if idx.size:
                        fj = fly(truth.take(idx), (packs[j], packs[j]), power[idx],
                                 lengths[idx], fault_step[idx], fault.power_factor, 0)  # fmt: skip
                        cut[idx], end[idx] = fj.cut, fj.end
                        m = fj.v.shape[1]
                        second[0][idx, :m], second[1][idx, :m] = fj.v, fj.i
                        stop2[idx] = fj.stop
            safe_outcome = ~cut & (end >= RESERVE)
            obs_mask = (task == 1) & flown1 & (fault.name != "none")
            rows: dict[int, dict[str, Any]] = {}
            for k in np.flatnonzero(~crashed):
                unsafe = bool(go[k] and (cut[k] or end[k] < UNSAFE_BELOW))
                false_ng = bool(not go[k] and safe_outcome[k])
                c["decisions"] += 1
                c["go"] += int(go[k])
                c["unsafe"] += int(unsafe)
                c["false_no_go"] += int(false_ng)
                if rule == "safe":
                    e_k = float(est.soc_eff[k] - true_eff[k])
                    err.append(e_k)
                    c["est_n"] += 1
                    c["est_in_2sigma"] += int(abs(e_k) <= 2.0 * float(est.sigma[k]))
                if obs_mask[k]:
                    c["obs_decisions"] += 1
                    c["obs_unsafe"] += int(unsafe)
                    c["obs_false_no_go"] += int(false_ng)
                if log is not None:
                    log.append(
                        {"fault": fault.name, "rule": rule, "task": task, "set": int(k),
                         "go": bool(go[k]), "reason": reason[k], "observable": bool(obs_mask[k]),
                         "soc_est": float(est.soc_eff[k]), "sigma": float(est.sigma[k]),
                         "soc_true": float(true_eff[k]), "end": float(end[k]),
                         "cut": bool(cut[k]), "unsafe": unsafe, "false_no_go": false_ng,
                         "r_factor": float(est.resistance_factor[k]),
                         "capacity_ah": float(est.capacity_ah[k])}
                    )  # fmt: skip
                    rows[int(k)] = log[-1]
            if rule == "safe" and task == 1:  # the second flight, and the rule on it
                flown2 = go & ~crashed & ~held
                ekf_off = ekf.take(np.arange(n))  # at take-off (the watch after an RTL)
                trace = feed_second(ekf, ctx.sensor, second, lengths, stop2, flown2, ns, rng2)
                for j in (0, 1):
                    idx = np.flatnonzero(flown2 & (pack_of == j))
                    jd = judge(
                        ctx.table,
                        ex,
                        decs,
                        (w, d, speed, np.minimum(lengths, stop2)),
                        power,
                        trace,
                        idx,
                        [getattr(e, "_count_soc", None) for e in ex],
                        truth,
                        (packs[j], packs[j]),
                        fault_step,
                        fault.power_factor,
                        RESERVE,
                    )
                    watch = RtlWatch(ekf_off, ctx.sensor, ns, np.random.default_rng(seed + 3))
                    _rewatch(ctx, ex, decs, (w, d, speed, lengths), trace, jd, None, watch, c)
                    count_rule(c, jd, cut, end, obs_mask, rows)
                c["held"] += int(np.sum(go & ~crashed & held))
            if task == 1:
                break
            # the flown ones: telemetry into the estimator, the truth moves on
            flown = go & ~crashed
            flown1 = flown.copy()
            if ctx.clone:
                ekf.clone_soc()
            flights = (w, d, speed)
            trace = Trace.empty(n, int(lengths.max())) if rule == "safe" else None
            count1 = [float(x) for x in est.soc]  # the charge count starts at take-off
            ekf_off = ekf.take(np.arange(n))  # at take-off (the watch after an RTL)
            feed_flight(
                ekf,
                ctx.sensor,
                fl,
                flown,
                fault,
                v_rest,
                ns,
                rng,
                ex,
                est,
                delta,
                flights,
                trace,
            )
            if trace is not None:  # the executor's in-flight rule on the first flight
                idx = np.flatnonzero(flown)
                jd = judge(
                    ctx.table,
                    ex,
                    decs,
                    (w, d, speed, np.minimum(lengths, fl.stop)),
                    power,
                    trace,
                    idx,
                    count1,
                    truth,
                    packs,
                    fault_step,
                    fault.power_factor,
                    RESERVE,
                )
                blackout = None
                if fault.blackout_s > 0:
                    blackout = (np.round(fault.at_frac * fl.lengths), float(fault.blackout_s))
                watch = RtlWatch(ekf_off, ctx.sensor, ns, np.random.default_rng(seed + 2),
                                 blackout)  # fmt: skip
                _rewatch(ctx, ex, decs, (w, d, speed, lengths), trace, jd, count1, watch, c)
                count_rule(c, jd, cut, end, obs_mask, rows)
                held[idx] = [holds(a) for a in jd.actions]
            new = fl.final
            truth = BatteryState(
                np.where(flown, new.soc, truth.soc),
                np.where(flown, new.c_unavail_as, truth.c_unavail_as),
                np.where(flown, new.v_ts_v, truth.v_ts_v),
                np.where(flown, new.v_tl_v, truth.v_tl_v),
            )
            pack_of = np.where(flown & (fault_step < lengths), 1, 0)
            crashed |= flown & fl.cut
        c["est_rms"] = float(np.sqrt(np.mean(np.square(err)))) if err else math.nan
        out[rule] = c
    return out
