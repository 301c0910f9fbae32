"""The live side of the service: the vehicles' links and the executions running on them.

:class:`Fleet` holds one :class:`api.link.VehicleLink` per registered vehicle and at most one
running execution per vehicle; everything it learns is written through the store before any
answer is sent. Its halves: registration and links in :mod:`api.live.vehicles`, the vehicle
view in :mod:`api.live.views`, executions in :mod:`api.live.executions`, leases in
:mod:`api.live.leases`.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable, Mapping
from datetime import UTC, datetime
from typing import Any

from api.live.executions import ExecutionsMixin
from api.live.leases import LeasesMixin
from api.live.vehicles import VehiclesMixin, redact
from api.live.views import VehicleViewMixin
from api.store import Store
from api.vehicle_model import VehicleModelsMixin, VehicleTables

logger = logging.getLogger(__name__)
logger.addHandler(logging.NullHandler())


def now_iso() -> str:
    """The current UTC time, ISO 8601 with microseconds."""
    return datetime.now(UTC).isoformat()


class Fleet(ExecutionsMixin, VehiclesMixin, VehicleViewMixin, LeasesMixin, VehicleModelsMixin):
    """The live side of the service: one :class:`api.link.VehicleLink` per registered vehicle,
    at most one running execution per vehicle, events recorded through the store.

    Parameters
    ----------
    store
        Where vehicles, executions and events are written (before any answer is sent).
    table
        The ΔSOC table executions plan with.
    connect_timeout_s
        Wall seconds to wait for a vehicle's first heartbeat when it is registered.
    ground_crews
        ``vehicle_id → load(payload_kg)`` for simulated vehicles: before each GO task the
        parcel is loaded, and the mission releases it with the gripper at the destination,
        so the simulator flies out loaded and back empty as the table assumes.
    settings
        The service's settings: with them each vehicle plans and executes on its own airframe
        and pack (:class:`api.vehicle_model.VehicleTables`); without, on ``table``.
    instance_id
        This instance's name in the vehicle leases (default: host, pid and random digits).
    lease_ttl_s, lease_renew_s
        A lease lasts ``lease_ttl_s`` after its last renewal; the holder renews every
        ``lease_renew_s`` [s] (:mod:`api.live.leases`).
    exclusive_store
        True when no other service can share the store (the embedded SQLite file under its
        data-directory lock): another holder's lease is then a dead predecessor's, taken at once.
    closeout_timeout_s
        Longest watch of a taken-over vehicle before its interrupted execution is closed out
        as unknown [s] (:mod:`api.live.closeout`).
    """

    def __init__(
        self,
        store: Store,
        table: Any,
        *,
        connect_timeout_s: float = 10.0,
        ground_crews: Mapping[str, Callable[[float], None]] | None = None,
        settings: Any = None,
        instance_id: str | None = None,
        lease_ttl_s: float = 10.0,
        lease_renew_s: float = 2.0,
        exclusive_store: bool = False,
        closeout_timeout_s: float = 3600.0,
    ) -> None:
        self.store = store
        self.table = table
        self.settings = settings
        # each vehicle's ΔSOC table (its own airframe and pack); None: every vehicle flies table
        self.tables = None if settings is None else VehicleTables(settings, table)
        self.connect_timeout_s = connect_timeout_s
        # vehicle_id -> "load this parcel [kg]": the embedded simulator's stand-in for the
        # people who put the parcel on the drone. Such vehicles fly with a gripper release.
        self.ground_crews = dict(ground_crews or {})
        self._lock = threading.RLock()
        self._links: dict[str, Any] = {}
        self._running: dict[str, str] = {}  # vehicle_id -> execution_id
        #: execution_id -> parameters its executor sets (and restores at the end)
        self.planned_params: dict[str, dict[str, float]] = {}
        self._registering: set[str] = set()  # vehicle ids being (re-)registered now
        self._seq_lock = threading.Lock()
        self._seqs: dict[str, int] = {}  # execution_id -> next event number
        # execution_id -> what could not be recorded (reason, event numbers, final state)
        self._unrecorded: dict[str, dict[str, Any]] = {}
        self._executors: dict[str, Any] = {}  # execution_id -> executor
        self._closing = threading.Event()
        self._threads: list[threading.Thread] = []
        self._estimates: dict[str, dict[str, Any]] = {}  # vehicle_id -> last SOC estimate
        self._init_leases(
            instance_id, lease_ttl_s, lease_renew_s, exclusive_store, closeout_timeout_s
        )

    # -- vehicles ------------------------------------------------------------------------------

    def vehicle_ids(self) -> list[str]:
        return [v.vehicle_id for v in self.store.list_vehicles()]

    def executing(self, vehicle_id: str) -> str | None:
        with self._lock:
            return self._running.get(vehicle_id)

    def running_count(self) -> int:
        with self._lock:
            return len(self._running)

    # -- lifecycle -----------------------------------------------------------------------------

    def recover(self, skip: set[str] | frozenset[str] = frozenset()) -> None:
        """After a start: take the leases of the stored vehicles that no live instance holds
        (a dead holder's once it has expired), reconnect them in the background (but those in
        ``skip``, which the caller registers itself), close out the executions their previous
        holder left ``running`` (:mod:`api.live.closeout`), then keep renewing."""
        with self._lock:
            self._registering.update(skip)  # the lease round leaves them to register()
        try:
            self.start_leases()
        finally:
            with self._lock:
                self._registering.difference_update(skip)

    def close(self) -> None:
        """Stop following executions, close every link (nothing is commanded) and give the
        leases up, so another instance can take the vehicles over at once."""
        self._closing.set()
        with self._lock:
            executors = list(self._executors.values())
            links = list(self._links.values())
            self._links.clear()
        del executors  # left flying their current task; the next lease holder closes them out
        for link in links:
            try:
                link.close()
            except Exception:  # a link that fails to close must not stop the shutdown
                logger.exception("closing a vehicle link failed")
        if self._lease_thread is not None:
            self._lease_thread.join(timeout=5.0)
        self.release_leases()
        for t in self._threads:
            t.join(timeout=1.0)


__all__ = ("Fleet", "now_iso", "redact")
