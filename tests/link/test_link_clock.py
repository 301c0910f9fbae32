"""The link clock through a stall of this process (api/link/clock.py).

An accelerated sitl_mock runs in the executor's process: a garbage collection, the machine's
scheduler or any pause of the process stops the vehicle with it. The link clock, which
extrapolates a silence at the simulator's rate, must not count such a pause as vehicle time.
On CI a pause of about 0.6 wall s put it ~60 vehicle s ahead of the vehicle; the executor then
reported a heartbeat silence and a battery telemetry gap that the vehicle never had, its
estimator took the next ~40 s of samples as one instant, and the rested SOC read a 21 % fade
of a healthy pack (NO-GO for the rest of Table IX).
"""

from __future__ import annotations

import time

import pytest
from support.stall import hold_the_interpreter

from api.link import VehicleLink
from api.link import clock as clock_mod
from api.link.clock import RX_HORIZON_S, LinkClock

SCALE = 100.0


class Wall:
    """A settable ``time.monotonic`` [s]."""

    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


@pytest.fixture
def wall(monkeypatch: pytest.MonkeyPatch) -> Wall:
    w = Wall()
    monkeypatch.setattr(clock_mod.time, "monotonic", w)
    return w


def _synced(wall: Wall, vehicle_s: float) -> LinkClock:
    c = LinkClock(SCALE)
    c.sync(vehicle_s, lambda _offset: None)
    return c


def test_without_a_look_a_silence_runs_on_for_the_horizon_only(wall: Wall) -> None:
    c = _synced(wall, 10.0)
    wall.t += 0.6  # this process was stopped: nobody read the socket
    # closed form: 10 s + RX_HORIZON_S wall s at the rate (clock_scale before a measured rate)
    assert c.now_s() == pytest.approx(10.0 + RX_HORIZON_S * SCALE, abs=1e-9)
    wall.t += 5.0
    assert c.now_s() == pytest.approx(10.0 + RX_HORIZON_S * SCALE, abs=1e-9)


def test_a_silence_seen_by_the_receive_thread_is_the_vehicles(wall: Wall) -> None:
    c = _synced(wall, 10.0)
    for _ in range(40):  # 2 wall s of reads that found nothing (a link drop)
        wall.t += 0.05
        c.looked()
    assert c.now_s() == pytest.approx(10.0 + 2.0 * SCALE, abs=1e-6)
    wall.t += 0.05  # between two looks: still within the horizon
    assert c.now_s() == pytest.approx(10.0 + 2.05 * SCALE, abs=1e-6)


def test_after_the_stall_the_clock_holds_until_the_vehicle_passes_it(wall: Wall) -> None:
    c = _synced(wall, 10.0)
    wall.t += 0.6
    held = c.now_s()
    wall.t += 0.01
    c.sync(10.5, lambda _offset: None)  # what the socket held: the vehicle barely moved
    assert c.now_s() == pytest.approx(held)  # monotonic: it does not step back
    wall.t += 0.2
    c.sync(10.5 + 0.2 * SCALE, lambda _offset: None)
    assert c.now_s() == pytest.approx(10.5 + 0.2 * SCALE, abs=1e-9) and c.now_s() > held


def test_a_real_vehicle_clock_is_the_wall(wall: Wall) -> None:
    c = LinkClock(1.0)
    wall.t += 7.25
    assert c.now_s() == pytest.approx(7.25, abs=1e-12)


@pytest.mark.sitl
def test_a_stall_of_this_process_is_not_vehicle_time() -> None:
    sitl_mock = pytest.importorskip("sitl_mock")
    cfg = sitl_mock.SimConfig(connect="tcpin:127.0.0.1:0", speedup=SCALE)
    with sitl_mock.SimVehicle(cfg) as veh:
        link = VehicleLink(veh.client_url, clock_scale=SCALE, retry_timeout_s=0.2)
        with link.connect(10.0):
            link.wait_for(lambda s: s.battery_voltage_v is not None, 10.0, "battery telemetry")
            time.sleep(1.5)  # the rate is measured over 1 wall s
            ahead: list[float] = []
            hold_the_interpreter(1.0)
            end = time.monotonic() + 1.0
            while time.monotonic() < end:
                ahead.append(link.now_s() - float(veh.sim_time_s))
                time.sleep(0.01)
            lost = [e for e in link.events() if e.kind == "heartbeat_lost"]
    # Before the fix: ~1 wall s × the rate (60-100 vehicle s) ahead, and a lost heartbeat.
    # Bound: the horizon at the clock's top rate, plus 5 vehicle s for the mock's 0.1 s steps
    # and scheduling while it catches up (0.05 wall s at 100×).
    assert max(ahead) <= RX_HORIZON_S * SCALE + 5.0, max(ahead)
    assert not lost, lost
