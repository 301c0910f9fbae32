"""The fault matrix's in-flight rule (benchmarks/faults/inflight.py): the executor's own
projection (api.executor.projection) and RTL / stay decision (FlightMixin._decide_short)
followed sample by sample on a simulated flight, the truth battery then flying what the
vehicle would.

Set 242 of ``bench_faults.py --quick --explain`` (seed 1), fade50@75: the capacity halves at
75 % of the first flight; the second delivery still gets GO (the SOC estimate is right, the
learned multiplier misses the fade) and, flown as planned, reaches the truth's cut-off. The
executor's in-flight rule turns it back and the truth ends above the reserve.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import pytest

REPO = Path(__file__).resolve().parents[3]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from benchmarks.faults.loop import Ctx, Sensor, run_kind  # noqa: E402
from benchmarks.faults.scenario import RESERVE, UNSAFE_BELOW, fault_kinds, task_sets  # noqa: E402

SET = 242
KIND = "fade50@75"


@pytest.fixture(scope="module")
def ctx(default_table: Any) -> Ctx:
    return Ctx.of(default_table, Sensor())


def test_fade_after_the_first_flight_is_turned_back_above_the_reserve(ctx: Ctx) -> None:
    soc0, payload, distance = task_sets(300, 1)
    place, fault = next((i, f) for i, f in enumerate(fault_kinds()) if f.name == KIND)
    sl = slice(SET, SET + 1)
    log: list[dict[str, Any]] = []
    res = run_kind(fault, ctx, soc0[sl], payload[sl], distance[sl], 1 + 17 * place, log,
                   rules=("safe",))  # fmt: skip
    first, second = (r for r in log if r["task"] == 0), (r for r in log if r["task"] == 1)
    first_r, second_r = next(first), next(second)
    # the fade struck in a first flight that got GO and came home as planned
    assert first_r["go"] and first_r["ifr_action"] is None and not first_r["ifr_unsafe"]
    # premise: the second delivery got GO after the fade and, flown as planned, is unsafe
    assert second_r["go"] and second_r["observable"], second_r
    assert second_r["unsafe"] and (second_r["cut"] or second_r["end"] < UNSAFE_BELOW)
    # the in-flight rule turns it back, and the truth lands above the reserve
    assert second_r["ifr_action"] in ("rtl", "stay"), second_r
    assert "< reserve" in second_r["ifr_message"]
    assert not second_r["ifr_cut"]
    assert second_r["ifr_end"] >= RESERVE, second_r
    c = res["safe"]
    assert (c["unsafe"], c["ifr_unsafe"], c["rtl"] + c["stay"]) == (1, 0, 1)


def test_rtl_flights_flown_again_reproduce_the_first_pass_and_the_watch_acts(ctx: Ctx) -> None:
    # benchmarks/faults/watch.py: every RTL flight is flown again with its telemetry (the
    # first pass's samples up to the RTL, new readings of the changed truth after it) and the
    # executor's EKF from take-off. Up to the RTL the new trace must be the first pass's (the
    # same inputs into the same filter: equal, not close), and the rule must take the same RTL
    # at the same second; after it, the watch lands some of them (3× and 4× sags at 25 %: the
    # first flight turned back before the sag, which then strikes on the way back).
    soc0, payload, distance = task_sets(300, 1)
    log: list[dict[str, Any]] = []
    lands = differs = 0
    for name in ("sag3x@25", "sag4x@25"):
        place, fault = next((i, f) for i, f in enumerate(fault_kinds()) if f.name == name)
        c = run_kind(fault, ctx, soc0, payload, distance, 1 + 17 * place, log,
                     rules=("safe",))["safe"]  # fmt: skip
        lands += c["rtl_then_land"]
        differs += c["rtl_rewatch_differs"]
        assert c["rtl_land_needed"] + c["rtl_land_needless"] == c["rtl_then_land"]
    assert differs == 0
    assert lands >= 1
    watched = [r for r in log if (r.get("ifr_message") or "").startswith("on the way back (RTL)")]
    assert len(watched) == lands and all(r["ifr_action"] == "land" for r in watched)
