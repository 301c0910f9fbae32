"""Land where it is (the in-flight rule's critical step) carried out by the executor, and how a
flight that the executor landed is classified when it is down.

The rule is called on a minimal host (as the fault matrix does): a sagged pack (R ×4) at SOC
0.60, 2 m up at base in the climb of a 0.2 kg / 500 m delivery at 8 m/s, where going on,
turning back and staying at the destination are all predicted to reach the cut-off under load
(tests/planner/safety/test_voltage.py, the same numbers). ``_finish`` is called with snapshots
of a vehicle down at base and down 430 m out.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

from api.executor.flight import FlightMixin
from api.executor.inflight import InFlightMixin, RouteModel, forecast_anchor
from planner.drone.profile import delivery_profile
from planner.safety.flight_meter import ForecastInputs
from planner.safety.voltage_anchor import rc_resistances
from planner.table import DroneModel


class _Host(FlightMixin):
    """What ``_in_flight_rule`` and ``_finish`` read; events and commands are kept."""

    def __init__(self) -> None:
        self.reserve_soc = 0.10
        self.base_radius_m = 10.0
        self.arrive_radius_m = 10.0
        self.events: list[tuple[str, str, dict[str, Any]]] = []
        self.commands: list[str] = []
        self.link = SimpleNamespace(
            rtl=lambda: self.commands.append("rtl"),
            land=lambda: self.commands.append("land"),
            snapshot=lambda: SimpleNamespace(armed=False),
        )

    def _emit(self, kind: str, message: str, **data: Any) -> None:
        self.events.append((kind, message, data))

    def _command(self, what: str, fn: Any, task_id: Any) -> None:
        self.commands.append(what)
        fn()

    def _soc(self) -> tuple[float, float]:
        return 0.55, 0.01


def _flight(model: Any) -> Any:
    w, d, v = 0.2, 500.0, 8.0
    segs = delivery_profile(model.airframe, w, d, v, model.mission).segments
    m = model.mission
    route = RouteModel(tuple(segs), v, m.cruise_height_m, m.vertical_speed_mps, model.pack, 1.0)
    return SimpleNamespace(
        row=SimpleNamespace(id="t1", soc_end=0.4), route=route, k_sigma=2.0,
        progress=SimpleNamespace(stage="outbound", max_reached=1), rtl_sent=False,
        stayed=False, landing=False, took_over=False, complete_seen=False, last_seq=8,
        home_wp_seq=7,
    )  # fmt: skip


def test_every_mission_option_at_the_cut_off_lands_where_it_is() -> None:
    model = DroneModel.default()
    host, fl = _Host(), _flight(model)
    InFlightMixin._in_flight_rule(
        host, fl, 100.0, (0, 2.0 / 40.0, False), (0.60, 0.0), (0.40, 0.01, 0.28),
        (0.0, 500.0, 2.0), 1.0, 4.0,
    )  # fmt: skip
    assert [e[0] for e in host.events] == ["land"], host.events
    _kind, message, data = host.events[0]
    assert data["decision"] == "LAND" and data["choice"] == "land"
    assert message.startswith(
        "every option reaches the cut-off under load: landing where it is, 0 m from base"
    )
    opts = {o["kind"]: o for o in data["options"]}
    assert list(opts) == ["continue", "rtl", "stay", "land"]
    assert all(opts[k]["hit_cutoff"] for k in ("continue", "rtl", "stay"))
    assert not opts["land"]["hit_cutoff"]
    assert data["voltage_based"] is True and data["resistance_factor"] == 4.0
    assert fl.landing and not fl.rtl_sent and not fl.stayed
    assert host.commands == ["LAND where it is", "land"]


def _down() -> SimpleNamespace:
    return SimpleNamespace(armed=False, rel_alt_m=0.0, mode="LAND", statustext=[])


def test_down_at_base_after_our_land_is_a_return_and_elsewhere_a_deliberate_stranding() -> None:
    model = DroneModel.default()
    host, fl = _Host(), _flight(model)
    fl.landing = True
    assert host._finish(fl, _down(), 2.0, 498.0) == "rtl"
    kind, message, data = host.events[-1]
    assert kind == "task_done" and message.endswith("after LAND where it was")
    assert data["landed_where_it_was"] is True
    host2, fl2 = _Host(), _flight(model)
    fl2.landing = True
    assert host2._finish(fl2, _down(), 430.0, 70.0) == "stranded"
    kind, message, data = host2.events[-1]
    assert kind == "stranded" and data["decision"] == "HOLD"
    assert "stranded away from base, 430 m from base" in message
    assert "after our LAND where it was" in message
    # without our LAND the same landing is the unexplained kind
    host3, fl3 = _Host(), _flight(model)
    assert host3._finish(fl3, _down(), 430.0, 70.0) == "stranded"
    assert "LAND where it was" not in host3.events[-1][1]


def test_on_the_way_to_a_stay_a_cut_off_ahead_lands_where_it_is() -> None:
    # A stay chosen outbound (go on to the destination and stay landed there) is watched on
    # the way: every VOLTAGE_CHECK_PERIOD_S the rest of that way is forecast again, and when
    # it now reaches the cut-off under load the vehicle lands where it is (the critical step,
    # as ArduPilot's critical battery action). Half-way along the 500 m cruise out, 40 m up,
    # at SOC 0.60: on the nominal pack the rest of the way is clear (nothing happens); on the
    # R ×4 pack of the test above it reaches the cut-off in the descent at the destination.
    from api.executor.inflight import VOLTAGE_CHECK_PERIOD_S

    model = DroneModel.default()
    where, soc, projection = (1, 0.5, False), (0.60, 0.0), (0.40, 0.01, 0.28)
    position = (250.0, 250.0, 40.0)
    host, fl = _Host(), _flight(model)
    fl.route.stay_at_destination = True
    InFlightMixin._in_flight_rule(host, fl, 100.0, where, soc, projection, position, 1.0, 1.0)
    assert host.events == [] and not fl.landing
    host, fl = _Host(), _flight(model)
    fl.route.stay_at_destination = True
    fl.route.last_check_s = 100.0 - VOLTAGE_CHECK_PERIOD_S / 2.0
    InFlightMixin._in_flight_rule(host, fl, 100.0, where, soc, projection, position, 1.0, 4.0)
    assert host.events == [] and not fl.landing  # not due yet
    InFlightMixin._in_flight_rule(
        host, fl, 100.0 + VOLTAGE_CHECK_PERIOD_S, where, soc, projection, position, 1.0, 4.0
    )
    assert [e[0] for e in host.events] == ["land"], host.events
    _kind, message, data = host.events[0]
    assert message.startswith(
        "on the way to stay at the destination the rest now reaches the cut-off under load: "
        "landing where it is, 250 m from base"
    )
    opts = {o["kind"]: o for o in data["options"]}
    assert opts["stay"]["hit_cutoff"] and data["decision"] == "LAND"
    assert fl.landing and not fl.route.stay_at_destination
    assert host.commands == ["LAND where it is", "land"]


def test_the_forecast_takes_no_credit_against_the_sag_bound() -> None:
    # A sample whose voltage is above the model's series drop at the forecast's resistance
    # factor: on the measured power that is a credit (the vehicle's pack is not its model's);
    # against the sag bound it says only that the bound is loose, and no credit is taken (the
    # credit forecast on the sample's multiple at the lowered SOC, below the sag's). A charge
    # (a voltage below every RC branch built) is kept in both.
    pack = DroneModel.default().pack
    s, i, rf = 0.5, 20.0, 4.0
    r_s = float(pack.r_series_ohm(s))
    high = float(pack.voc_v(s)) - 0.5 * i * r_s * rf  # above OCV − I·R_s·rf
    r_ts, r_tl = rc_resistances(pack, s)
    low = float(pack.voc_v(s)) - 1.2 * i * (r_s + r_ts + r_tl) * rf  # below every branch built
    power = ForecastInputs(1.0, pack, rf, "power")
    bounded = ForecastInputs(1.0, pack, rf, "sag bound")
    credit = forecast_anchor(power, s, (high, i))
    assert credit is not None and credit.delta_v > 0.0
    assert forecast_anchor(bounded, s, (high, i)) is None
    for fi in (power, bounded):
        charge = forecast_anchor(fi, s, (low, i))
        assert charge is not None and charge.delta_v < 0.0


def test_on_the_way_back_after_our_rtl_a_cut_off_ahead_lands_where_it_is() -> None:
    # After our RTL the rest of the return is forecast again every VOLTAGE_CHECK_PERIOD_S (the
    # turn still to go, the cruise back from where the vehicle is, the hold over home, the
    # descent, all with the parcel); when it now reaches the cut-off under load the vehicle
    # lands where it is. 250 m out, 40 m up, at SOC 0.60, 5 s after the RTL: on the nominal
    # pack the rest is clear; on the R ×4 pack of the first test it reaches the cut-off.
    from api.executor.inflight import VOLTAGE_CHECK_PERIOD_S

    model = DroneModel.default()
    where, soc, projection = (1, 0.5, False), (0.60, 0.0), (0.40, 0.01, 0.28)
    position = (250.0, 250.0, 40.0)

    def returning() -> tuple[_Host, Any]:
        host, fl = _Host(), _flight(model)
        fl.rtl_sent = True
        fl.route.rtl_at_s, fl.route.rtl_turn_s = 95.0, 13.3
        fl.route.last_check_s = 95.0
        return host, fl

    host, fl = returning()
    InFlightMixin._in_flight_rule(host, fl, 105.0, where, soc, projection, position, 1.0, 1.0)
    assert host.events == [] and host.commands == [] and not fl.landing
    host, fl = returning()
    InFlightMixin._in_flight_rule(host, fl, 100.0, where, soc, projection, position, 1.0, 4.0)
    assert host.events == [] and not fl.landing  # not due yet
    grounded = (where[0], where[1], True)
    InFlightMixin._in_flight_rule(host, fl, 105.0, grounded, soc, projection, position, 1.0, 4.0)
    assert host.events == [] and not fl.landing  # down: nothing to watch
    InFlightMixin._in_flight_rule(
        host, fl, 95.0 + VOLTAGE_CHECK_PERIOD_S, where, soc, projection, position, 1.0, 4.0
    )
    assert [e[0] for e in host.events] == ["land"], host.events
    _kind, message, data = host.events[0]
    assert message.startswith(
        "on the way back (RTL) the rest now reaches the cut-off under load: landing where it "
        "is, 250 m from base"
    )
    assert data["after_rtl"] is True and data["decision"] == "LAND"
    opts = {o["kind"]: o for o in data["options"]}
    assert opts["rtl"]["hit_cutoff"] and not opts["land"]["hit_cutoff"]
    assert fl.landing and host.commands == ["LAND where it is", "land"]
    # never an RTL again, whatever the projection says: the rule only watches it
    host, fl = returning()
    short = (0.05, 0.01, -0.5)
    InFlightMixin._in_flight_rule(host, fl, 96.0, where, soc, short, position, 1.0, 1.0)
    assert host.commands == []
