"""Registering and removing the fleet's vehicles: their links, one vehicle per connection,
and the background reconnection of a vehicle whose link could not be opened.

A mixin of :class:`api.live.fleet.Fleet` (it uses the fleet's store, leases and locks).
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Mapping
from typing import Any

from api.errors import ConflictError, FieldError, NotFoundError
from api.live.leases import holder_conflict
from api.store import Store
from api.vehicle_model import KEPT_ON_REREGISTER

logger = logging.getLogger(__name__)
logger.addHandler(logging.NullHandler())


def redact(connection: str) -> str:
    """A connection string without host or device (``api.link.address.redact``)."""
    from api.link.address import redact as _redact

    return _redact(connection)


class VehiclesMixin:
    """Vehicle registration and links of :class:`api.live.fleet.Fleet`."""

    store: Store
    connect_timeout_s: float
    instance_id: str
    exclusive_store: bool
    _lock: Any
    _links: dict[str, Any]
    _running: dict[str, str]
    _registering: set[str]
    _held: set[str]
    _closing: threading.Event
    _threads: list[threading.Thread]
    _estimates: dict[str, dict[str, Any]]
    take_lease: Any

    def _open_link(self, connection: str, options: Mapping[str, Any]) -> Any:
        from api.link import VehicleLink

        key = options.get("signing_key")
        link = VehicleLink(
            connection,
            clock_scale=float(options.get("clock_scale", 1.0)),
            baud=options.get("baud"),
            system_id=options.get("system_id"),
            signing_key=None if key is None else bytes.fromhex(str(key)),
            udp_peer=options.get("udp_peer"),
        )
        link.connect(timeout_s=self.connect_timeout_s)
        return link

    def _check_one_vehicle_per_id(
        self, vehicle_id: str, connection: str, options: Mapping[str, Any]
    ) -> None:
        """409 when another vehicle id already uses this physical endpoint (same address, and
        not two explicitly different system ids): one vehicle would run two executions."""
        from api.link.address import ConnectionStringError, parse_connection

        key = parse_connection(connection, baud=options.get("baud")).physical_key()
        sysid = options.get("system_id")
        for other in self.store.list_vehicles():
            if other.vehicle_id == vehicle_id:
                continue
            try:
                other_key = parse_connection(
                    other.connection, baud=other.options.get("baud"), check_device=False
                ).physical_key()
            except ConnectionStringError:
                continue
            other_sysid = other.options.get("system_id")
            if other_key == key and (sysid is None or other_sysid is None or sysid == other_sysid):
                raise ConflictError(
                    f"this connection is already vehicle {other.vehicle_id!r}; one vehicle "
                    "(connection and system id) may have one vehicle id"
                )

    def register(
        self, vehicle_id: str, connection: str, options: Mapping[str, Any] | None = None
    ) -> None:
        """Connect to a vehicle and store it; on failure nothing is stored.

        Raises
        ------
        FieldError
            The connection cannot be opened or no heartbeat arrives (names ``connection``).
        ConflictError
            The vehicle is executing a plan (its link cannot be replaced now), or another
            live service instance holds its lease (the message names it).
        """

        opts = {k: v for k, v in (options or {}).items() if v is not None}
        previous = self.store.get_vehicle(vehicle_id)
        if previous is not None:
            # Re-registering changes the link, not the vehicle: its airframe and pack (and so
            # its calibration) stay; its safety state lives apart (vehicle_safety) and stays.
            for key in KEPT_ON_REREGISTER:
                if key in previous.options and key not in opts:
                    opts[key] = previous.options[key]
        with self._lock:
            had_lease = vehicle_id in self._held
            self._registering.add(vehicle_id)  # the lease thread leaves it alone meanwhile
        try:
            taken = self.take_lease(vehicle_id)
        finally:
            with self._lock:
                self._registering.discard(vehicle_id)
        if not taken.acquired:
            raise holder_conflict(vehicle_id, taken.lease)
        try:
            self._register_held(vehicle_id, connection, opts)
        except BaseException:
            if not had_lease and self.store.get_vehicle(vehicle_id) is None:
                with self._lock:
                    self._held.discard(vehicle_id)
                self.store.release_lease(vehicle_id, self.instance_id)
            raise

    def _register_held(self, vehicle_id: str, connection: str, opts: dict[str, Any]) -> None:
        from api.link import LinkError
        from api.link.address import ConnectionStringError

        with self._lock:
            if vehicle_id in self._running:
                raise ConflictError(
                    f"vehicle {vehicle_id!r} is executing {self._running[vehicle_id]!r}; "
                    "abort it or wait before re-registering"
                )
            try:
                self._check_one_vehicle_per_id(vehicle_id, connection, opts)
            except ConnectionStringError as exc:
                raise FieldError(("body", exc.field), str(exc)) from exc
            # Close the old link first: a single-client port (SITL TCP, serial, a radio) would
            # refuse the new one while the old one holds it.
            old = self._links.pop(vehicle_id, None)
            self._registering.add(vehicle_id)
        try:
            if old is not None:
                try:
                    old.close()
                except Exception:
                    logger.exception("closing the previous link of %s failed", vehicle_id)
            try:
                link = self._open_link(connection, opts)
            except ConnectionStringError as exc:
                raise FieldError(("body", exc.field), str(exc)) from exc
            except (LinkError, ValueError, OSError) as exc:
                raise FieldError(("body", "connection"), f"cannot connect: {exc}") from exc
            with self._lock:
                self._links[vehicle_id] = link
                self.store.upsert_vehicle(vehicle_id, connection, opts)
        except BaseException:
            if old is not None:  # keep trying the registration that was there before
                self._start_reconnect(vehicle_id)
            raise
        finally:
            with self._lock:
                self._registering.discard(vehicle_id)
        logger.info("vehicle %s registered at %s", vehicle_id, redact(connection))

    def _start_reconnect(self, vehicle_id: str) -> None:
        record = self.store.get_vehicle(vehicle_id)
        if record is None:
            return
        t = threading.Thread(
            target=self._reconnect_loop,
            args=(record.vehicle_id, record.connection, record.options),
            name=f"reconnect-{record.vehicle_id}",
            daemon=True,
        )
        t.start()
        self._threads.append(t)

    def _reconnect_loop(self, vehicle_id: str, connection: str, options: dict[str, Any]) -> None:
        from api.link import LinkError
        from api.link.address import ConnectionStringError

        while not self._closing.is_set():
            with self._lock:
                if vehicle_id in self._links or vehicle_id in self._registering:
                    return  # registered again meanwhile
                if vehicle_id not in self._held:
                    return  # another instance commands it now
            try:
                link = self._open_link(connection, options)
            except ConnectionStringError as exc:
                logger.error("vehicle %s: stored connection refused: %s", vehicle_id, exc)
                return
            except (LinkError, ValueError, OSError) as exc:
                logger.warning("vehicle %s: %s; retrying", vehicle_id, exc)
                self._closing.wait(5.0)
                continue
            with self._lock:
                if (
                    self._closing.is_set()
                    or vehicle_id not in self._held
                    or vehicle_id in self._links
                    or (vehicle_id in self._registering)
                    or self.store.get_vehicle(vehicle_id) is None  # removed meanwhile
                ):
                    link.close()
                    return
                self._links[vehicle_id] = link
            logger.info("vehicle %s reconnected at %s", vehicle_id, redact(connection))
            return

    def remove(self, vehicle_id: str) -> None:
        """Close a vehicle's link and forget it (``DELETE /v1/vehicles/{id}``); its executions
        and their events stay in the store.

        Raises
        ------
        NotFoundError
            No vehicle with this id.
        ConflictError
            It is executing a plan (abort it first), being registered now, or commanded by
            another live service instance.
        """
        if self.store.get_vehicle(vehicle_id) is None:
            raise NotFoundError("vehicle", vehicle_id)
        lease = self.store.get_lease(vehicle_id)
        if (
            lease is not None
            and lease.holder != self.instance_id
            and not lease.expired()
            and not self.exclusive_store
        ):
            raise holder_conflict(vehicle_id, lease)
        with self._lock:
            if self.store.get_vehicle(vehicle_id) is None:
                raise NotFoundError("vehicle", vehicle_id)
            if vehicle_id in self._running:
                raise ConflictError(
                    f"vehicle {vehicle_id!r} is executing {self._running[vehicle_id]!r}; "
                    "abort it or wait before removing it"
                )
            if vehicle_id in self._registering:
                raise ConflictError(f"vehicle {vehicle_id!r} is being registered now")
            self.store.delete_vehicle(vehicle_id)
            link = self._links.pop(vehicle_id, None)
            self._estimates.pop(vehicle_id, None)
            held = vehicle_id in self._held
            self._held.discard(vehicle_id)
        if held:
            self.store.release_lease(vehicle_id, self.instance_id)
        if link is not None:
            try:
                link.close()
            except Exception:
                logger.exception("closing the link of %s failed", vehicle_id)
        logger.info("vehicle %s removed", vehicle_id)

    def link(self, vehicle_id: str) -> Any | None:
        """The live link of a registered vehicle (None while it is reconnecting)."""
        with self._lock:
            return self._links.get(vehicle_id)
