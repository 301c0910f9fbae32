"""The executor's in-flight rule on each simulated GO flight (second line of defence).

Per telemetry sample of a GO flight, as ``api.executor.flight.FlightMixin._fly`` does it:

* where the vehicle is: :class:`api.executor.projection.Progress` on the position and height
  the eq 11 profile gives at that time (straight legs, constant speeds; no mission items),
  every second, also in a battery-telemetry blackout (position and heartbeat keep coming);
* the live estimate (the batch EKF's SOC_eff and σ after the last sample) with the charge-count cap
  of the executor's safety hooks (``SafetyMixin._charge_offset`` on the flight's charge so far);
* the projection: :func:`~api.executor.projection.consumption_scale` over the flight and the
  executor's recent window, :func:`~api.executor.projection.projection_sigma` with the GO's
  ``k``, ``σ_m/m`` and ``σ_abs`` (:func:`~api.executor.projection.in_flight_rule`);
* the executor's in-flight rule itself (``api.executor.inflight.InFlightMixin._in_flight_rule``
  through a minimal host, with the live resistance factor): the SOC projection every second,
  the voltage under load every ``VOLTAGE_CHECK_PERIOD_S``, and when either is short the
  options (go on, RTL with the parcel, stay at the destination, land where it is) compared by
  :func:`planner.safety.options.choose`.

The truth then flies what the vehicle would: after an RTL the rest is the planner's RTL route
from where it was (:func:`planner.safety.options.rtl_pieces`: a climb back to cruise height,
the cruise back and the descent, all with the parcel); after a stay it ends landed at the
destination (a stay chosen outbound flies on to the destination; a climb already begun is
flown back down); after a land it descends where it was
(:func:`planner.safety.options.land_pieces`) and is held there unless that is at base (a
landing away from the mission's spots: unsafe only if the truth reaches the cut-off on the way
down). Only the pre-task decisions of the rest of the matrix are unchanged: the second task
after a first-flight RTL is decided on the estimator and truth of the full first flight (see
``docs/safety.md``).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

import numpy as np

from api.executor.flight import _Flight
from api.executor.inflight import InFlightMixin, flight_meter, route_model
from api.executor.projection import (
    Progress,
    consumption_scale,
    in_flight_rule,
    projection_sigma,
    route_plan,
)
from benchmarks.faults.rtl_route import rtl_route, rtl_where
from benchmarks.faults.scenario import UNSAFE_BELOW, fly
from planner import mission as pm
from planner.drone.profile import delivery_profile
from planner.safety import resistance_from_state
from planner.safety.options import land_pieces, stay_pieces

#: The executor's default arrival radius (``api.executor.runner.BASE_RADIUS_M``) [m].
ARRIVE_RADIUS_M = 10.0


@dataclass
class Trace:
    """The estimator after each sample of a flight, (N, T): SOC_eff and σ (what ``_soc``
    reads), the charge state ``soc`` (what ``_charge_offset`` compares), the charge ∫I dt
    counted so far [A·s] and the resistance factor; ``sampled`` marks the columns that carried
    a sample."""

    soc_eff: np.ndarray
    sigma: np.ndarray
    soc: np.ndarray
    charge_as: np.ndarray
    sampled: np.ndarray
    r_factor: np.ndarray
    voltage_v: np.ndarray
    current_a: np.ndarray

    @classmethod
    def empty(cls, n: int, t: int) -> Trace:
        z = np.zeros((n, t))
        return cls(z.copy(), z.copy(), z.copy(), z.copy(), np.zeros((n, t), dtype=bool),
                   np.ones((n, t)), z.copy(), z.copy())  # fmt: skip

    def record(
        self, c: int, est: Any, charge: np.ndarray, active: np.ndarray,
        sample: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:  # fmt: skip
        """The estimate after column ``c``'s sample; ``sample``: its measured voltage [V] and
        current [A] (what the executor's loop passes the in-flight rule as ``measured``)."""
        if c >= self.soc.shape[1]:
            return
        self.soc_eff[:, c], self.sigma[:, c], self.soc[:, c] = est.soc_eff, est.sigma, est.soc
        self.charge_as[:, c] = charge
        self.sampled[:, c] = active
        self.r_factor[:, c] = est.resistance_factor
        if sample is not None:
            self.voltage_v[:, c], self.current_a[:, c] = sample


class _Host(InFlightMixin):
    """The attributes ``InFlightMixin._in_flight_rule`` reads; commands and events are kept."""

    def __init__(self, reserve_soc: float) -> None:
        self.reserve_soc = reserve_soc
        self.events: list[tuple[str, str, dict[str, Any]]] = []
        self.link = SimpleNamespace(rtl=lambda: None, land=lambda: None)

    def _emit(self, kind: str, message: str, **data: Any) -> None:
        self.events.append((kind, message, data))

    def _command(self, what: str, fn: Any, task_id: Any) -> None:
        fn()


def _where(bounds: list[float], t: float, d: float, h: float) -> tuple[float, float, bool]:
    """(distance from base [m], height [m], on the ground) ``t`` seconds into the profile
    whose segments end at ``bounds`` [s]."""
    j, start = 0, 0.0
    while j < 6 and t >= bounds[j]:
        start = bounds[j]
        j += 1
    dur = bounds[j] - start
    w = min(max((t - start) / dur, 0.0), 1.0) if dur > 0 else 1.0
    if j == 0:
        pos = (0.0, h * w)
    elif j == 1:
        pos = (d * w, h)
    elif j == 2:
        pos = (d, h * (1 - w))
    elif j == 3:
        pos = (d, 0.0)
    elif j == 4:
        pos = (d, h * w)
    elif j == 5:
        pos = (d * (1 - w), h)
    else:
        pos = (0.0, h * (1 - w))
    return pos[0], pos[1], j == 3 or pos[1] < 0.01 * h


@dataclass
class Action:
    """What the rule did on one flight: ``kind`` "rtl" / "stay" / "land", at trace column ``col``,
    in segment ``seg`` (``within`` of it) at ``from_base_m`` and height ``alt_m``; ``message``
    the event's."""

    kind: str
    col: int
    seg: int
    from_base_m: float
    alt_m: float
    message: str
    within: float = 0.0
    after_rtl: bool = False  # a land by the watch after our RTL (benchmarks.faults.watch)


def holds(a: Action | None) -> bool:
    """The vehicle is left away from base after ``a`` (the rest of the set is not flown): a
    stay, or a land more than the base radius (as ``ARRIVE_RADIUS_M``) from base (a land at
    base is a return, as in the executor's ``_finish``)."""
    if a is None:
        return False
    return a.kind == "stay" or (a.kind == "land" and a.from_base_m > ARRIVE_RADIUS_M)


def follow(
    table: Any, ex: Any, dec: Any, w: float, d: float, speed: float, trace: Trace, k: int,
    length: int, count_soc: float, reserve: float, rtl_route: list[Any] | None = None,
) -> Action | None:  # fmt: skip
    """The executor's in-flight loop over set ``k``'s flight, one pass per second of its first
    ``length`` (the flight, or up to the truth's cut-off): progress from the position every
    second, the estimate as last fed (a battery-telemetry gap leaves it stale, as in the
    executor, whose loop goes on reading position and heartbeat).

    ``rtl_route``: the flight is the one an RTL changed (``trace`` its telemetry,
    :mod:`benchmarks.faults.watch`): after the RTL the positions are along these pieces and
    the loop goes on into the rule's watch; its land is returned (``after_rtl``), else the
    RTL."""
    mission = table.model.mission
    config = pm.DeliveryConfig(
        cruise_height_m=mission.cruise_height_m, vertical_speed_mps=mission.vertical_speed_mps
    )
    row = SimpleNamespace(id=f"set{k}", distance_m=d, payload_kg=w, dwell_s=0.0,
                          soc_end=getattr(dec, "soc_end", None), decision_detail=dec)  # fmt: skip
    plan = route_plan(table, row, speed, config)
    segs = delivery_profile(table.model.airframe, w, d, speed, mission).segments
    bounds = list(np.cumsum([float(s.duration_s) for s in segs]))
    fl = _Flight(row=row, dest=(0.0, 0.0), last_seq=8, home_wp_seq=7,
                 progress=Progress(plan, 3, 4, ARRIVE_RADIUS_M), soc0=math.nan,
                 planned_delta=float(dec.delta_soc), **in_flight_rule(dec))  # fmt: skip
    fl.route = route_model(table, row, speed, table.model.pack)
    window_s = max(60.0, plan.duration_s / 4.0)
    fl.meter = flight_meter(fl.route, window_s)
    host = _Host(reserve)
    r_stored = resistance_from_state(ex.safety_memory.load())
    r_live = trace.r_factor[k].tolist()
    v_meas, i_meas = trace.voltage_v[k].tolist(), trace.current_a[k].tolist()
    sampled = trace.sampled[k, :length].tolist()
    history: deque[tuple[float, float, float]] = deque()
    soc_eff, sig = trace.soc_eff[k].tolist(), trace.sigma[k].tolist()
    soc_c, charge = trace.soc[k].tolist(), trace.charge_as[k].tolist()
    saved = (ex._estimator, getattr(ex, "_flight", None), getattr(ex, "_count_soc", None))
    ex._count_soc = count_soc
    turned: Action | None = None  # our RTL, when the loop goes on past it
    try:
        last = -1  # the last column with a battery sample
        for c in range(length):
            now = float(c + 1)
            from_base, alt, grounded = _where(bounds, now, d, plan.height_m)
            if turned is not None and rtl_route is not None:  # along the RTL route
                from_base, alt, grounded = rtl_where(
                    rtl_route, float(c - turned.col), turned.from_base_m, turned.alt_m, speed,
                    mission.vertical_speed_mps, plan.height_m,
                )  # fmt: skip
            to_dest = abs(d - from_base)
            # position and height keep coming in a battery-telemetry gap
            seg, within = fl.progress.update(now, None, from_base, to_dest, alt, grounded)
            frac = plan.used_frac(seg, within)
            if sampled[c]:
                last = c
            if last < 0:
                continue
            soc_now, soc_std = soc_eff[last], sig[last]  # the estimate as last fed
            if math.isnan(fl.soc0):
                fl.soc0 = soc_now  # the executor's soc0: the estimate at take-off
            history.append((now, soc_now, frac))
            while len(history) > 2 and history[0][0] < now - window_s:
                history.popleft()
            _t, soc_old, f_old = history[0]
            scale = consumption_scale(fl.soc0, soc_now, fl.planned_delta, frac, (soc_old, f_old))
            ex._estimator = SimpleNamespace(estimate=SimpleNamespace(soc=soc_c[c], sigma=soc_std))
            ex._flight = SimpleNamespace(charge_as=charge[c])
            soc_now += ex._charge_offset()
            if fl.meter is not None:  # the executor's meter: the newest sample, each second
                fl.meter.add(now, v_meas[last], i_meas[last], frac, r_live[last], soc_now)
            left = fl.planned_delta * (1.0 - frac) * scale
            predicted_end = soc_now - left
            sigma = projection_sigma(
                soc_std, left, fl.relative_sigma, 1.0 - frac, fl.model_error_abs_soc
            )
            margin = predicted_end - fl.k_sigma * sigma - reserve
            unavail = max(soc_c[last] - soc_eff[last], 0.0)
            rf = max(r_live[last], r_stored, 1.0)
            InFlightMixin._in_flight_rule(
                host, fl, now, (seg, within, grounded), (soc_now, unavail),
                (predicted_end, sigma, margin), (from_base, to_dest, alt), scale, rf,
                (v_meas[last], i_meas[last]),
            )  # fmt: skip
            if turned is not None and fl.landing:  # the watch after our RTL landed it
                return Action("land", c, seg, from_base, alt, host.events[-1][1], within, True)
            if rtl_route is not None and fl.rtl_sent and not fl.landing:
                if turned is None:
                    turned = Action("rtl", c, seg, from_base, alt, host.events[-1][1], within)
                continue
            if fl.rtl_sent or fl.stayed or fl.landing:
                kind = "rtl" if fl.rtl_sent else ("land" if fl.landing else "stay")
                return Action(kind, c, seg, from_base, alt, host.events[-1][1], within)
    finally:
        ex._estimator, ex._flight, ex._count_soc = saved
    return turned


def _steps(power_w: float, duration_s: float) -> np.ndarray:
    return np.full(math.ceil(max(duration_s, 0.0) - 1e-9), float(power_w))


def changed_profile(
    table: Any, power: np.ndarray, w: float, d: float, speed: float, act: Action
) -> np.ndarray:
    """The flight the vehicle flies after ``act`` (1 s steps, the truth's power profile)."""
    m = table.model
    segs = delivery_profile(m.airframe, w, d, speed, m.mission).segments
    vv = m.mission.vertical_speed_mps
    flown = power[: act.col + 1]
    if act.kind == "rtl":  # back with the parcel: turn, climb if below cruise, cruise, hold,
        # descend (as the autopilot flies it with planner.mission.rtl_params)
        pieces = rtl_route(table, w, d, speed, act)
    elif act.kind == "land":  # down where it is, from the height reached
        pieces = land_pieces(segs, act.seg, act.alt_m, vv)
    else:  # stay: landed at the destination, or land back on it from the height reached
        pieces = stay_pieces(segs, act.seg, act.within, act.alt_m, vv)
    return np.concatenate([flown] + [_steps(p.power_w, p.duration_s) for p in pieces])


@dataclass
class Judged:
    """The rule on the flights ``idx``: ``actions`` (None: flown as planned) and, for those
    changed, the truth's cut-off and SOC_eff at landing on the changed flight; ``profiles``
    their power profiles (by position in ``idx``, in the order flown), ``flown`` the truth on
    them, ``refly(sel, rows)`` the truth (a ``Flight``) of flights ``sel`` on profiles
    ``rows``."""

    idx: np.ndarray
    actions: list[Action | None]
    cut: np.ndarray
    end: np.ndarray
    profiles: dict[int, np.ndarray] = field(default_factory=dict)
    flown: Any = None
    refly: Any = None


def judge(
    table: Any, ex: list[Any], decs: list[Any], flights: tuple[np.ndarray, ...],
    power: np.ndarray, trace: Trace, idx: np.ndarray, count_soc: list[float | None],
    truth: Any, packs: tuple[Any, Any], fault_step: np.ndarray, power_factor: float,
    reserve: float,
) -> Judged:  # fmt: skip
    """:func:`follow` on each flight of ``idx``, then the truth on the changed ones (from
    ``truth``, the state at take-off, on ``packs`` split at ``fault_step`` as the flight)."""

    w, d, v, lengths = flights
    actions: list[Action | None] = []
    for k in idx:
        actions.append(
            follow(
                table,
                ex[k],
                decs[k],
                float(w[k]),
                float(d[k]),
                float(v[k]),
                trace,
                int(k),
                int(lengths[k]),
                count_soc[k],
                reserve,
            )
        )

    def refly(sel: np.ndarray, profiles: list[np.ndarray]) -> Any:
        """The truth on power ``profiles`` of flights ``sel`` (from take-off, 1 s steps)."""
        n = np.array([r.size for r in profiles])
        q = np.zeros((len(profiles), int(n.max())))
        for j, r in enumerate(profiles):
            q[j, : r.size] = r
        return fly(truth.take(sel), packs, q, n, fault_step[sel], power_factor, 0)

    cut, end = np.zeros(idx.size, dtype=bool), np.zeros(idx.size)
    changed = [j for j, a in enumerate(actions) if a is not None]
    if changed:
        rows = [
            changed_profile(table, power[idx[j]], float(w[idx[j]]), float(d[idx[j]]),
                            float(v[idx[j]]), actions[j])  # type: ignore[arg-type]
            for j in changed
        ]  # fmt: skip
        f = refly(idx[changed], rows)
        cut[changed], end[changed] = f.cut, f.end

    jd = Judged(idx, actions, cut, end, refly=refly)
    if changed:
        jd.profiles, jd.flown = dict(zip(changed, rows, strict=True)), f
    return jd


def count_rule(
    c: dict[str, Any], jd: Judged, cut: np.ndarray, end: np.ndarray, obs: Any,
    rows: dict[int, dict[str, Any]],
) -> None:  # fmt: skip
    """Unsafe outcomes with the in-flight rule, RTLs, stays and lands, into counts and log
    rows."""
    obs_a = np.broadcast_to(np.asarray(obs), cut.shape)
    for j, k in enumerate(jd.idx):
        a = jd.actions[j]
        if a is None:
            unsafe = bool(cut[k] or end[k] < UNSAFE_BELOW)
            end_k = float(end[k])
        else:  # a stay ends landed at the destination, a land where it was: unsafe only if
            # it reached the cut-off
            unsafe = bool(jd.cut[j] or (a.kind == "rtl" and jd.end[j] < UNSAFE_BELOW))
            end_k = float(jd.end[j])
            c[a.kind] += 1
            c["obs_" + a.kind] += int(obs_a[k])
            c["rtl_then_land"] += int(a.after_rtl)
        c["ifr_unsafe"] += int(unsafe)
        c["ifr_obs_unsafe"] += int(unsafe and obs_a[k])
        row = rows.get(int(k))
        if row is not None:
            row.update(ifr_action=None if a is None else a.kind, ifr_unsafe=unsafe,
                       ifr_end=end_k, ifr_cut=bool(a and jd.cut[j]),
                       ifr_message=None if a is None else a.message,
                       ifr_seg=None if a is None else a.seg,
                       ifr_from_base_m=None if a is None else a.from_base_m)  # fmt: skip
