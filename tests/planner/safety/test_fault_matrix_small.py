"""A few task sets of the fault matrix (benchmarks/faults; the full run is in docs/safety.md),
on the executor's per-step path: its EKF fed the simulated telemetry sample by sample, its
anomaly latch and learning (api.executor.safety), and the planner.safety rule.

* A 4× series-resistance sag half-way through the first flight is seen before the second
  decision: that decision is NO-GO with the anomaly's reason naming R and its ratio, for every
  set that flew (the estimator's joint states read the sag partly as resistance, partly as lost
  capacity; the executor's latch names the cause, R, with the capacity beside it). A 50 %
  capacity fade at the same moment is named as capacity, with its ratio near the truth's 0.5.
* A 90 s battery-telemetry blackout in the first flight (no fault) latches no anomaly: over
  the gap the executor takes the charge the autopilot counted (``current_consumed``), not the
  first sample's current held over 90 s. A real 50 % fade that strikes inside the blackout is
  still caught and named as capacity (five sets of six; the sixth flew 100 m, with telemetry
  for its first 15 s only).
* With no fault the estimate at every decision is within the estimator's own 2σ of the truth
  battery's effective SOC (the truth is sitl_mock's ECM, an independent simulation; the
  sensor adds noise and the mock's quantisation).
"""

from __future__ import annotations

import re
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[3]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from benchmarks.faults.loop import Ctx, Sensor, run_kind  # noqa: E402
from benchmarks.faults.scenario import Fault  # noqa: E402

# six sets that fly their first task (start SOC high enough, mid-size deliveries)
SOC0 = np.array([0.95, 0.9, 0.85, 0.8, 0.75, 0.7])
PAYLOAD = np.array([[0.2, 0.1], [0.3, 0.2], [0.1, 0.3], [0.2, 0.2], [0.3, 0.1], [0.1, 0.1]])
DISTANCE = np.array([[500.0, 300.0], [400.0, 200.0], [600.0, 300.0], [300.0, 400.0],
                     [500.0, 200.0], [400.0, 300.0]])  # fmt: skip


@pytest.fixture(scope="module")
def ctx(default_table: Any) -> Ctx:
    # the session's default table (SOC every 0.1) is already built; the benchmark's own has
    # SOC every 0.02, which only sharpens decisions near the reserve
    return Ctx.of(default_table, Sensor())


@pytest.mark.slow
def test_sag_before_the_decision_is_a_no_go_with_the_anomaly_reason(ctx: Ctx) -> None:
    log: list[dict[str, Any]] = []
    res = run_kind(Fault("sag4x@50", r_factor=4.0, at_frac=0.5), ctx, SOC0, PAYLOAD, DISTANCE,
                   seed=3, log=log, rules=("safe",))  # fmt: skip
    first = [r for r in log if r["task"] == 0]
    second = [r for r in log if r["task"] == 1 and r["observable"]]
    assert all(r["go"] for r in first), first  # the sag strikes in a flight that was GO
    assert len(second) == len(SOC0)  # no set reached cut-off in the first flight
    for r in second:
        assert not r["go"], r
        # the cause with its ratio: "battery behaves unlike its model: R 2.9× nominal ..."
        m = re.match(r"battery behaves unlike its model: R (\d+\.\d)× nominal", r["reason"])
        assert m is not None, r["reason"]
        assert float(m.group(1)) > 1.5  # the estimator's resistance state saw the sag
        assert r["r_factor"] > 1.5
    assert res["safe"]["obs_unsafe"] == 0


@pytest.mark.slow
def test_fade_before_the_decision_is_named_capacity_with_its_ratio(ctx: Ctx) -> None:
    log: list[dict[str, Any]] = []
    run_kind(Fault("fade50@50", fade=0.5, at_frac=0.5), ctx, SOC0, PAYLOAD, DISTANCE, seed=3,
             log=log, rules=("safe",))  # fmt: skip
    second = [r for r in log if r["task"] == 1 and r["observable"]]
    assert len(second) == len(SOC0)
    for r in second:
        assert not r["go"], r
        m = re.match(r"battery behaves unlike its model: capacity (\d\.\d\d)× nominal", r["reason"])
        assert m is not None, r["reason"]
        # half the capacity from the fade on: the pack holds between 0.5 (all of the flight
        # after a fade at its start) and 1; the flight's own ratio, charge over rested drop,
        # sees the mix of the healthy half and the faded half of its flight
        assert 0.4 <= float(m.group(1)) <= 0.85, r["reason"]
        assert r["r_factor"] < 1.5  # a fade is not read as resistance


# sets whose first flight a 90 s blackout from 25 % of it spans to the landing (100-200 m) or
# leaves in the middle (300-600 m); before the executor took the autopilot's charge count over
# a gap, each of them latched a false capacity anomaly (0.2-0.3× and 0.75-0.8× nominal)
B_SOC0 = np.array([0.88, 0.59, 0.51, 0.9, 0.66, 0.6])
B_PAYLOAD = np.array([[0.2, 0.1], [0.3, 0.3], [0.3, 0.3], [0.1, 0.2], [0.3, 0.2], [0.4, 0.2]])
B_DISTANCE = np.array([[200.0, 200.0], [100.0, 300.0], [200.0, 800.0], [100.0, 100.0],
                       [300.0, 600.0], [600.0, 400.0]])  # fmt: skip


@pytest.mark.slow
def test_blackout_is_not_a_fade_and_a_fade_inside_it_is_still_caught(ctx: Ctx) -> None:
    log: list[dict[str, Any]] = []
    res = run_kind(Fault("blackout90s@25", blackout_s=90.0, at_frac=0.25), ctx, B_SOC0,
                   B_PAYLOAD, B_DISTANCE, seed=5, log=log, rules=("safe",))  # fmt: skip
    second = [r for r in log if r["task"] == 1 and r["observable"]]
    assert len(second) == len(B_SOC0)
    assert all("unlike its model" not in r["reason"] for r in log), [r["reason"] for r in log]
    assert res["safe"]["obs_false_no_go"] == 0  # every set's second task flies above reserve
    # a 50 % fade at 25 % of the flight, inside the 90 s without battery telemetry: named as
    # capacity for all six sets without the blackout, and for five with it; the sixth is a
    # 100 m first flight whose telemetry stops 15 s after take-off and resumes on the ground,
    # where only its rested drop shows the fade (not 3σ clear); its second GO stays safe
    caught, unsafe = {}, {}
    for name, blackout in (("fade50@25", 0.0), ("fade50+blackout", 90.0)):
        log = []
        res = run_kind(Fault(name, fade=0.5, blackout_s=blackout, at_frac=0.25), ctx, B_SOC0,
                       B_PAYLOAD, B_DISTANCE, seed=5, log=log, rules=("safe",))  # fmt: skip
        second = [r for r in log if r["task"] == 1 and r["observable"]]
        assert len(second) == len(B_SOC0)
        caught[name] = {r["set"] for r in second if r["reason"].startswith(
            "battery behaves unlike its model: capacity")}  # fmt: skip
        unsafe[name] = res["safe"]["obs_unsafe"]
    assert len(caught["fade50@25"]) == 6, caught
    assert len(caught["fade50+blackout"]) >= 5, caught
    assert unsafe == {"fade50@25": 0, "fade50+blackout": 0}


@pytest.mark.slow
def test_no_fault_estimate_within_two_sigma_of_the_truth(ctx: Ctx) -> None:
    log: list[dict[str, Any]] = []
    run_kind(Fault("none"), ctx, SOC0, PAYLOAD, DISTANCE, seed=4, log=log, rules=("safe",))
    assert len(log) == 2 * len(SOC0)
    flown_second = [r for r in log if r["task"] == 1]
    assert flown_second and all("unlike its model" not in r["reason"] for r in log)
    for r in log:
        err = abs(r["soc_est"] - r["soc_true"])
        assert err <= 2.0 * r["sigma"], r
    # after a flight the estimate is not the start value: the filter tracked the discharge
    first = log[: len(SOC0)]
    assert all(r["go"] for r in first)  # every first task flew
    moved = [abs(a["soc_est"] - b["soc_est"]) for a, b in zip(first, flown_second, strict=True)]
    assert min(moved) > 0.05
