"""What ``GET /v1/vehicles/{id}`` shows: the stored vehicle, its live link (or, when another
instance commands it, that instance's view from the lease row) and its SOC estimate.

A mixin of :class:`api.live.fleet.Fleet`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from api.errors import NotFoundError
from api.live.vehicles import redact
from api.store import Store


class VehicleViewMixin:
    """Vehicle views of :class:`api.live.fleet.Fleet`."""

    store: Store
    _estimates: dict[str, dict[str, Any]]
    link: Any
    lease_view: Any
    executing: Any
    pack_of: Any

    def vehicle_view(self, vehicle_id: str, *, reveal: bool = True) -> dict[str, Any]:
        """``GET /vehicles/{id}``: the stored vehicle with its live link snapshot (SI).

        ``reveal=False`` (a reader without the token) shows the connection without host or
        device (``tcp:***:5760``). The signing key is never shown.

        Raises
        ------
        NotFoundError
            No vehicle with this id.
        """
        record = self.store.get_vehicle(vehicle_id)
        if record is None:
            raise NotFoundError("vehicle", vehicle_id)
        link = self.link(vehicle_id)
        lease = self.lease_view(vehicle_id)
        execution_id = self.executing(vehicle_id)
        if link is not None:
            snapshot: dict[str, Any] = link.snapshot().to_dict()
            snapshot["security"] = link.security_counters()
        elif lease is not None and not lease["this_instance"]:
            # Another instance commands it: its last view, from the lease row.
            status = dict(lease["status"])
            execution_id = status.pop("executing", None)
            snapshot = status | {"link_state": "remote"}
        else:
            snapshot = {"link_state": "connecting"}
        view: dict[str, Any] = {
            "vehicle_id": record.vehicle_id,
            "connection": record.connection if reveal else redact(record.connection),
            "signed": "signing_key" in record.options,
            "executing": execution_id,
            "link": snapshot,
            "lease": lease,
        }
        view["soc_estimate"] = self._soc_estimate(vehicle_id, snapshot, execution_id)
        return view

    #: Battery current below which the pack counts as resting [A] (assumption: about C/50 of
    #: the 5 Ah default pack), so its voltage may be read as open-circuit voltage.
    REST_CURRENT_A = 0.1

    def _soc_estimate(
        self, vehicle_id: str, snapshot: Mapping[str, Any], execution_id: str | None
    ) -> dict[str, Any] | None:
        """The running execution's estimate (EKF on voltage and current), else one from the
        rest voltage when the battery is at rest, else the last known (with its time)."""
        last = self._estimates.get(vehicle_id)
        if execution_id is not None and last is not None:
            return {**last, "source": "execution"}
        voltage_v = snapshot.get("battery_voltage_v")
        current_a = snapshot.get("battery_current_a")
        pack = self.pack_of(vehicle_id)
        if (
            pack is not None
            and voltage_v is not None
            and current_a is not None
            and abs(current_a) <= self.REST_CURRENT_A
        ):
            from planner.battery.estimator import SocEstimator

            try:
                est = SocEstimator.from_rest_voltage(pack, float(voltage_v)).estimate
            except ValueError:
                return None if last is None else {**last, "source": "execution"}
            return {
                "soc": float(est.soc_eff),
                "soc_std": float(est.sigma),
                "time_s": snapshot.get("time_s"),
                "source": "rest_voltage",
            }
        return None if last is None else {**last, "source": "execution"}
