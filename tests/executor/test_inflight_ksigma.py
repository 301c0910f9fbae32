"""k·σ in the in-flight rule (issue 13, item 5) against sitl_mock.

The RTL / stay decisions in flight use the pre-task rule on the rest of the route:
``predicted_end − k·σ < reserve`` with σ from the live estimator, the learned multiplier's σ and
the remaining share of the task (:func:`api.executor.projection.projection_sigma`). On the mock
the airframe starts drawing 1.11× the modelled power once the mission is uploaded (a heavier
airframe than declared); the task was a GO with a small margin. The executor must send it home
while the plain projection still ends above the reserve (it would have flown on), and the event
must give k, σ and the margin.
"""

from __future__ import annotations

import math
from typing import Any

import pytest
from support.sitl_flight import fine_soc_table, fly_task

from api.executor.projection import in_flight_rule, projection_sigma
from planner.safety import SafetyInputs, SafetyPolicy
from planner.schedule import Task, plan

pytestmark = pytest.mark.sitl

RESERVE = 0.10
TASK = Task(1, 0.1, 900.0)
#: The pre-task margin the start SOC is placed at [1]: positive (a GO) and smaller than what a
#: 1.3× airframe costs over the task (about 0.3 × its ΔSOC ≈ 0.08).
TARGET_MARGIN = 0.03
#: Truth power over modelled from the upload on [1]: the projection then ends about
#: 0.15 × ΔSOC ≈ 0.04 lower than planned, inside the 2σ band (≈ 0.05) but above the reserve.
POWER_FACTOR = 1.11
#: σ of the start SOC the placement assumes (the EKF's at rest after its first samples) [1].
ASSUMED_SIGMA_EST = 0.01


@pytest.fixture(scope="module")
def table() -> Any:
    return fine_soc_table()


def _margin(table: Any, soc: float) -> float:
    row = plan(
        [TASK], table, policy="given", initial_soc=soc, reserve_soc=RESERVE,
        safety=SafetyInputs(sigma_soc=ASSUMED_SIGMA_EST),
    ).tasks[0]  # fmt: skip
    m = row.decision_detail.margin_soc
    return -1.0 if m is None else float(m)


def _start_soc(table: Any) -> float:
    """Start SOC whose pre-task margin is :data:`TARGET_MARGIN` (bisection)."""
    a, b = 0.2, 1.0
    for _ in range(30):
        mid = 0.5 * (a + b)
        a, b = (a, mid) if _margin(table, mid) > TARGET_MARGIN else (mid, b)
    return 0.5 * (a + b)


def test_projection_sigma_is_the_pre_task_sigma_at_take_off() -> None:
    # at f = 0 the in-flight σ is the decision's σ of the same task (position 0); at the end
    # of the route only the estimator's σ is left
    detail = type("D", (), {"k_sigma": 2.0, "multiplier": 2.0, "multiplier_sigma": 0.2})()
    rule = in_flight_rule(detail)
    assert rule["k_sigma"] == 2.0 and rule["relative_sigma"] == pytest.approx(0.1)
    inputs = SafetyInputs(sigma_soc=0.012, correction=_corr(2.0, 0.2))
    delta = 0.25
    s0 = projection_sigma(0.012, delta, rule["relative_sigma"], 1.0, rule["model_error_abs_soc"])
    assert s0 == pytest.approx(inputs.sigma_at(0, delta), rel=1e-12)
    s_end = projection_sigma(0.012, 0.0, rule["relative_sigma"], 0.0, rule["model_error_abs_soc"])
    assert s_end == pytest.approx(0.012, rel=1e-12)
    half = projection_sigma(0.012, delta / 2, 0.1, 0.5, SafetyPolicy().model_error_abs_soc)
    assert half == pytest.approx(math.sqrt(0.012**2 + 0.0125**2 + 0.5 * 0.01**2), rel=1e-12)
    assert in_flight_rule(type("D", (), {"k_sigma": None})()) == {}  # no rule: plain projection


def _corr(m: float, s: float) -> Any:
    from planner.safety import ConsumptionCorrection

    return ConsumptionCorrection(m, s, 1)


def test_heavier_airframe_rtl_by_k_sigma_while_plain_projection_would_continue(
    table: Any,
) -> None:
    soc0 = _start_soc(table)
    flight = fly_task(
        table, TASK, soc0, reserve_soc=RESERVE,
        on_mission=lambda veh: veh.inject(power_factor=POWER_FACTOR),  # heavier than declared
    )  # fmt: skip
    events, finished, truth, ex = flight.events, flight.finished, flight.truth, flight.executor
    assert finished, [e.kind for e in events[-5:]]
    decision = next(e for e in events if e.kind == "decision")
    d = decision.data
    print(f"start SOC {soc0:.3f}; decision: {decision.reason}")
    assert decision.decision == "GO", decision.reason
    assert 0.0 <= d["margin_soc"] < 2 * TARGET_MARGIN
    rtl = [e for e in events if e.kind == "rtl"]
    assert rtl, [e.reason for e in events if e.kind in ("prediction", "task_done")]
    r = rtl[0].data
    print(f"RTL: {rtl[0].reason}")
    # the k·σ rule fired: the margin below zero, with k and σ in the event and the reason
    assert r["k_sigma"] == d["k_sigma"] == 2.0
    assert r["margin_soc"] < 0.0
    assert r["margin_soc"] == pytest.approx(
        r["predicted_end_soc"] - r["k_sigma"] * r["sigma_soc"] - RESERVE, abs=1e-12
    )
    assert f"2·σ {r['sigma_soc']:.3f}" in rtl[0].reason and "margin" in rtl[0].reason
    # the plain projection (the rule before) would have flown on at that moment
    assert r["predicted_end_soc"] >= RESERVE and r["plain_projection_short"] is False
    # no prediction before the RTL had the k·σ margin below zero (the first crossing acted)
    before = [e for e in events[: events.index(rtl[0])] if e.kind == "prediction"]
    assert all(e.data["margin_soc"] >= 0.0 for e in before[:-1])
    # σ in flight is at most the GO's σ (the route left shrinks) plus the estimator's growth
    assert r["sigma_soc"] <= d["sigma_soc"] + 0.02
    assert ex.returned == [1] and ex.flown == []
    landings = [e for e in truth.events if e.kind == "landed"]
    assert len(landings) == 1  # at home, without landing at the destination
    assert not truth.hit_cutoff
