"""Vehicles and their safety state in the store (mixed into :class:`api.store.Store`)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from contextlib import AbstractContextManager
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from api.store_rows import VehicleRecord, _vehicle, _VehicleRow, _VehicleSafetyRow, utc_now


class VehicleMixin:
    """Vehicle operations of :class:`api.store.Store` (expects ``_write`` and ``_sessions``)."""

    _write: Callable[..., AbstractContextManager[Session]]
    _sessions: Callable[[], Any]

    def upsert_vehicle(
        self, vehicle_id: str, connection: str, options: Mapping[str, Any] | None = None
    ) -> VehicleRecord:
        """Register a vehicle, or update its connection; returns after the commit.

        ``options`` are the link options (e.g. ``clock_scale`` of an accelerated simulator).
        """
        now = utc_now()
        opts = dict(options or {})
        with self._write() as session:
            row = session.get(_VehicleRow, vehicle_id)
            if row is None:
                row = _VehicleRow(
                    vehicle_id=vehicle_id,
                    connection=connection,
                    options=opts,
                    created_at=now,
                    updated_at=now,
                )
                session.add(row)
            else:
                row.connection = connection
                row.options = opts
                row.updated_at = now
        return _vehicle(row)

    def get_vehicle(self, vehicle_id: str) -> VehicleRecord | None:
        """The vehicle with this id, or None."""
        with self._sessions() as session:
            row = session.get(_VehicleRow, vehicle_id)
            return None if row is None else _vehicle(row)

    def delete_vehicle(self, vehicle_id: str) -> bool:
        """Forget a vehicle (its executions and events stay); False when there was none."""
        with self._write() as session:
            row = session.get(_VehicleRow, vehicle_id)
            if row is None:
                return False
            session.delete(row)
        return True

    def list_vehicles(self) -> list[VehicleRecord]:
        """All registered vehicles, by id."""
        with self._sessions() as session:
            rows = session.scalars(select(_VehicleRow).order_by(_VehicleRow.vehicle_id)).all()
            return [_vehicle(r) for r in rows]

    # -- vehicle safety state ------------------------------------------------------------------

    def get_vehicle_safety(self, vehicle_id: str) -> dict[str, Any] | None:
        """The vehicle's safety document (``api.executor.safety.SafetyMemory``), or None."""
        with self._sessions() as session:
            row = session.get(_VehicleSafetyRow, vehicle_id)
            return None if row is None else dict(row.document)

    def put_vehicle_safety(self, vehicle_id: str, document: Mapping[str, Any]) -> None:
        """Replace the vehicle's safety document; returns after the commit."""
        now = utc_now()
        with self._write() as session:
            row = session.get(_VehicleSafetyRow, vehicle_id)
            if row is None:
                session.add(
                    _VehicleSafetyRow(
                        vehicle_id=vehicle_id, document=dict(document), updated_at=now
                    )
                )
            else:
                row.document = dict(document)
                row.updated_at = now
