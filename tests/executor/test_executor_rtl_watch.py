"""The watch after our RTL, carried out by the executor on sitl_mock (session 14).

A 0.4 kg parcel declared as 0.1 kg (as ``test_heavier_parcel_in_flight_triggers_rtl``): the
executor turns back outbound. On its RTL event the mock's pack sags to 3× its resistances
(``inject(resistance_factor=3)``): the rest of the return, forecast again within
``VOLTAGE_CHECK_PERIOD_S``, now reaches the cut-off under load, and the executor lands where
the vehicle is (up to session 13 an RTL, once sent, was never assessed again); the truth
does not reach the cut-off. On the same flight without the sag the RTL is flown home. (A 4×
sag there cuts the truth off within seconds of striking, before any rule could act.)
"""

from __future__ import annotations

from typing import Any

import pytest
from support.sitl_flight import fine_soc_table, fly

from api.executor import ExecutionEvent
from api.executor.inflight import VOLTAGE_CHECK_PERIOD_S
from planner.schedule import Task

pytestmark = pytest.mark.sitl


@pytest.fixture(scope="module")
def table() -> Any:
    return fine_soc_table()


def _flight(table: Any, sag: bool) -> Any:
    def on_event(ev: ExecutionEvent, veh: Any) -> None:
        if ev.kind == "mission":
            veh.set_payload(0.4)
        if sag and ev.kind == "rtl":
            veh.inject(resistance_factor=3.0)

    return fly(table, [Task(1, 0.1, 900.0)], 0.34, reserve_soc=0.1, on_event=on_event,
               timeout_s=90.0)  # fmt: skip


def test_a_sag_on_the_way_back_lands_where_it_is(table: Any) -> None:
    f = _flight(table, sag=True)
    kinds = [e.kind for e in f.events]
    assert "rtl" in kinds, kinds[-10:]
    rtl = next(e for e in f.events if e.kind == "rtl")
    lands = [e for e in f.events if e.kind == "land"]
    assert lands, [(e.kind, e.reason) for e in f.events if e.kind not in ("estimate",)][-8:]
    land = lands[0]
    assert land.data["after_rtl"] is True and land.decision == "LAND"
    assert land.reason.startswith("on the way back (RTL) the rest now reaches the cut-off")
    # within one check period of the sag (plus the sample that shows it)
    assert land.time_s - rtl.time_s <= 2.0 * VOLTAGE_CHECK_PERIOD_S + 2.0
    opts = {o["kind"]: o for o in land.data["options"]}
    assert opts["rtl"]["hit_cutoff"]  # (the land may be forecast to reach it too: the least left)
    # the sag shows first as a fall of the live estimate (the EKF reads the drop as charge)
    assert land.data["soc"] < rtl.data["soc"] - 0.1
    assert not f.truth.hit_cutoff


def test_without_the_sag_the_rtl_is_flown_home(table: Any) -> None:
    f = _flight(table, sag=False)
    assert [e.kind for e in f.events if e.kind in ("rtl", "land")] == ["rtl"]
    assert f.executor.returned == [1] and not f.truth.hit_cutoff
