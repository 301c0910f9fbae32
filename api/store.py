"""Persistent storage of plans, vehicles, executions and their events (SQLAlchemy 2).

SQLite in the data directory by default, in WAL mode; any SQLAlchemy URL (PostgreSQL, ...) by
setting. Every write is one committed transaction that returns only after the commit, so a route
that answers after writing has the record on disk: a restarted or killed (SIGKILL) process finds
it again. With SQLite ``synchronous=NORMAL`` in WAL mode a committed transaction survives a
killed process; ``FULL`` makes it survive a power loss as well.

The store hands out plain frozen records, never ORM objects, so callers hold no session.

The schema is made by Alembic revisions (``api/migrations/versions``), run when the store opens,
on SQLite and PostgreSQL alike (``SOCPLAN_DATABASE_URL=postgresql+psycopg://…``, extra
``postgresql``). **A change to the tables below needs a new revision there**;
``tests/api/test_api_store.py::test_migrations_make_the_stores_tables`` fails until the
revisions produce exactly these tables.
"""

from __future__ import annotations

import json
import logging
import os
import threading
import time
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from sqlalchemy import Connection, Engine, create_engine, event, func, insert, select, update
from sqlalchemy.engine import make_url
from sqlalchemy.exc import SQLAlchemyError
from sqlalchemy.orm import Session, sessionmaker

from api.store_guard import (
    DataDirLock,
    StoreHealthMixin,
    StoreLocked,
    StoreUnavailable,
    is_operational,
)
from api.store_leases import LeaseMixin, LeaseRecord, LeaseResult
from api.store_retention import PlanLimits, PlanRetentionMixin
from api.store_rows import (
    EXECUTION_STATES,
    EventRecord,
    ExecutionRecord,
    PlanRecord,
    VehicleRecord,
    _event,
    _EventRow,
    _execution,
    _ExecutionRow,
    _plan,
    _PlanRow,
    _vehicle,
    _VehicleRow,
    _VehicleSafetyRow,
    metadata,
    utc_now,
)

logger = logging.getLogger(__name__)
logger.addHandler(logging.NullHandler())


class EncodedJSON:
    """A JSON column value encoded already (``text``): stored as is, not encoded again.

    The plan's answer is encoded once by orjson for the client; storing those bytes keeps
    ``GET /v1/plans/{id}`` byte for byte the POST's answer and saves a second encoding with
    ``json.dumps`` (a 10 kB plan document: 0.4 ms)."""

    __slots__ = ("text",)

    def __init__(self, text: str) -> None:
        self.text = text


def _json_serializer(value: Any) -> str:
    """The engine's JSON encoder: :class:`EncodedJSON` as is, anything else by ``json``."""
    if type(value) is EncodedJSON:
        return value.text
    return json.dumps(value)


def _sqlite_pragmas(synchronous: str) -> Any:
    def on_connect(dbapi_connection: Any, _record: Any) -> None:
        cursor = dbapi_connection.cursor()
        cursor.execute("PRAGMA journal_mode=WAL")
        cursor.execute(f"PRAGMA synchronous={synchronous}")
        cursor.execute("PRAGMA foreign_keys=ON")
        cursor.execute("PRAGMA busy_timeout=30000")
        # Checkpoints (the only fsyncs in WAL + NORMAL) run in the store's background thread,
        # never inside a request's commit.
        cursor.execute("PRAGMA wal_autocheckpoint=0")
        cursor.close()

    return on_connect


class Store(StoreHealthMixin, LeaseMixin, PlanRetentionMixin):
    """Plans, vehicles, executions and events behind one SQLAlchemy engine.

    Parameters
    ----------
    url
        A SQLAlchemy database URL, e.g. ``sqlite:////var/lib/socplan/socplan.db`` or
        ``postgresql+psycopg://user@host/socplan``. The parent directory of a SQLite file is
        created if needed.
    sqlite_synchronous
        ``"NORMAL"`` or ``"FULL"`` (SQLite only; see the module docstring).

    Raises
    ------
    ValueError
        If ``sqlite_synchronous`` is not one of the two values.
    """

    def __init__(
        self,
        url: str,
        *,
        sqlite_synchronous: str = "NORMAL",
        lock: bool = False,
        check_interval_s: float = 0.0,
    ) -> None:
        if sqlite_synchronous not in ("NORMAL", "FULL"):
            raise ValueError(
                f"sqlite_synchronous must be NORMAL or FULL, got {sqlite_synchronous!r}"
            )
        parsed = make_url(url)
        self.url = url
        self.is_sqlite = parsed.get_backend_name() == "sqlite"
        kwargs: dict[str, Any] = {"json_serializer": _json_serializer}
        if self.is_sqlite:
            kwargs["connect_args"] = {"check_same_thread": False, "timeout": 30}
            if parsed.database and parsed.database != ":memory:":
                Path(parsed.database).parent.mkdir(parents=True, exist_ok=True)
        #: The SQLite file (None for other databases and in-memory SQLite).
        self.path: Path | None = None
        if self.is_sqlite and parsed.database and parsed.database != ":memory:":
            self.path = Path(parsed.database)
        self._lock_file = DataDirLock(self.path) if lock and self.path is not None else None
        #: True when this process holds the data-directory lock: no other service can share
        #: the store, so a vehicle lease held by another instance id is a dead predecessor's.
        self.exclusive = self._lock_file is not None
        #: Why writes fail now (None: they work), and whether the disk is full.
        self.fault: str | None = None
        self.fault_full = False
        self._inode: tuple[int, int] | None = None
        self.engine: Engine = create_engine(url, **kwargs)
        if self.is_sqlite:
            event.listen(self.engine, "connect", _sqlite_pragmas(sqlite_synchronous))
        from api.migrations import upgrade

        try:
            with self.engine.begin() as conn:  # schema by Alembic revisions (api/migrations)
                upgrade(conn)
        except BaseException:
            if self._lock_file is not None:
                self._lock_file.release()
            raise
        if self.path is not None:
            st = os.stat(self.path)
            self._inode = (st.st_dev, st.st_ino)
        self._sessions = sessionmaker(self.engine, expire_on_commit=False)
        # One writer at a time in this process. SQLite allows one writer anyway; waiting here
        # is a queue, where waiting in SQLite's busy handler is a sleep of up to 100 ms per
        # retry. It also keeps each execution's event seq dense.
        self._write_lock = threading.Lock()
        self._writer: Connection | None = None  # the plan writes' connection (_write_core)
        self._probe: Any = None  # the health probe's DB-API connection (vehicle_count)
        self._probe_lock = threading.Lock()
        self._stop = threading.Event()
        self.check_interval_s = check_interval_s
        self._last_check = time.monotonic()
        self._checkpointer: threading.Thread | None = None
        if self.is_sqlite:
            self._checkpointer = threading.Thread(
                target=self._checkpoint_loop, name="sqlite-checkpoint", daemon=True
            )
            self._checkpointer.start()

    #: Seconds between background WAL checkpoints (SQLite only).
    CHECKPOINT_INTERVAL_S = 1.0

    def _checkpoint_loop(self) -> None:
        while not self._stop.wait(self.CHECKPOINT_INTERVAL_S):
            self.checkpoint("PASSIVE")
            if self.check_interval_s > 0:
                now = time.monotonic()
                if now - self._last_check >= self.check_interval_s:
                    self._last_check = now
                    self.check()

    def checkpoint(self, mode: str = "PASSIVE") -> None:
        """Copy the WAL into the database file (SQLite; ``PASSIVE`` never blocks writers)."""
        if not self.is_sqlite or mode not in ("PASSIVE", "FULL", "TRUNCATE"):
            return
        try:
            with self.engine.connect() as conn:
                conn.exec_driver_sql(f"PRAGMA wal_checkpoint({mode})")
        except Exception:  # a failed checkpoint is retried at the next interval
            logger.exception("WAL checkpoint failed")

    @contextmanager
    def _writing(self, clears_fault: bool) -> Iterator[None]:
        """The write lock and the fault bookkeeping around one write transaction."""
        with self._write_lock:
            self._guard()
            try:
                yield
            except (SQLAlchemyError, OSError) as exc:
                if isinstance(exc, SQLAlchemyError) and not is_operational(exc):
                    raise
                raise self._fail(exc) from exc
            if (
                clears_fault
                and self.fault is not None
                and self.fault.startswith("the store cannot record")
            ):
                logger.warning("store: writes work again")
                self.fault, self.fault_full = None, False

    @contextmanager
    def _write(self, *, clears_fault: bool = True) -> Iterator[Session]:
        """One committed write transaction; a failure raises :class:`StoreUnavailable` and
        marks the store faulty until a write that adds rows succeeds again (an update in
        place, ``clears_fault=False``, can succeed on a full disk)."""
        with self._writing(clears_fault), self._sessions.begin() as session:
            yield session

    @contextmanager
    def _write_core(self) -> Iterator[Connection]:
        """:meth:`_write` on a Core connection, without an ORM session (the plan insert: a
        session's set-up, flush and close cost more than the insert itself).

        The connection is kept between writes (under the write lock: one writer at a time),
        so a plan's write skips the pool's check-out and check-in; after any failure it is
        closed and the next write opens a fresh one."""
        with self._writing(True):
            conn = self._writer
            if conn is None or conn.closed or conn.invalidated:
                conn = self._writer = self.engine.connect()
            try:
                with conn.begin():
                    yield conn
            except BaseException:
                self._writer = None
                conn.close()
                raise

    def _close_writer(self) -> None:
        with self._write_lock:
            if self._writer is not None:
                self._writer.close()
                self._writer = None

    def close(self) -> None:
        """Stop the checkpointer, fold the WAL into the database file, release connections."""
        self._stop.set()
        self._close_writer()
        self._close_probe()
        if self._checkpointer is not None:
            self._checkpointer.join(timeout=5.0)
            if self.file_fault() is None:
                self.checkpoint("TRUNCATE")
        self.engine.dispose()
        if self._lock_file is not None:
            self._lock_file.release()

    def ping(self) -> bool:
        """True if the database answers a trivial query."""
        with self._sessions() as session:
            return session.execute(select(1)).scalar_one() == 1

    def vehicle_count(self) -> int:
        """The number of registered vehicles: ``GET /v1/health`` asks it as its database probe.

        One query on a database connection kept for it (the pool's check-out and SQLAlchemy's
        statement machinery cost more than the query); closed after a failure and opened again
        at the next call. Raises what the database raises."""
        with self._probe_lock:
            conn = self._probe
            if conn is None:
                conn = self._probe = self.engine.raw_connection()
            try:
                cursor = conn.cursor()
                try:
                    cursor.execute("SELECT count(*) FROM vehicles")
                    count = int(cursor.fetchone()[0])
                finally:
                    cursor.close()
                if not self.is_sqlite:
                    conn.rollback()  # no transaction left open (PostgreSQL began one)
            except BaseException:
                self._probe = None
                conn.invalidate()
                raise
            return count

    def _close_probe(self) -> None:
        with self._probe_lock:
            if self._probe is not None:
                self._probe.close()
                self._probe = None

    # -- plans ---------------------------------------------------------------------------------

    def add_plan(
        self,
        plan_id: str,
        request: Mapping[str, Any],
        document: Mapping[str, Any],
        *,
        client: str | None = None,
        size_bytes: int | None = None,
        limits: PlanLimits | None = None,
        request_json: str | None = None,
        document_json: str | None = None,
    ) -> PlanRecord:
        """Store a new plan; returns after the commit (a Core insert: the hot path).

        ``request_json`` and ``document_json``, when given, are the JSON text of ``request``
        and ``document`` (the caller has encoded them already): stored as they are.

        With ``limits``, older plans are removed first in the same transaction as the retention
        settings say (:mod:`api.store_retention`; ``client`` and ``size_bytes`` feed the
        per-client quota). Raises :class:`~api.store_retention.PlanQuotaExceeded` when the
        plan does not fit (nothing removed, nothing stored)."""
        record = PlanRecord(plan_id, utc_now(), dict(request), dict(document))
        values = {
            "plan_id": record.plan_id,
            "created_at": record.created_at,
            "request": record.request if request_json is None else EncodedJSON(request_json),
            "document": record.document if document_json is None else EncodedJSON(document_json),
            "client": client,
            "size_bytes": size_bytes,
        }
        made = None
        try:
            with self._write_core() as conn:
                if limits is not None:
                    made = self._make_room(conn, limits, client, size_bytes or 0)
                conn.execute(_PLAN_INSERT, values)
        except BaseException:
            self._room_reset()  # rolled back: count again at the next insert
            raise
        self._room_done(made, client, size_bytes or 0)
        return record

    def get_plan(self, plan_id: str) -> PlanRecord | None:
        """The plan with this id, or None."""
        with self._sessions() as session:
            row = session.get(_PlanRow, plan_id)
            return None if row is None else _plan(row)

    def delete_plan(self, plan_id: str) -> int | None:
        """Delete a plan that no execution refers to.

        Returns None when there was no such plan, 0 when it was deleted, else the number of
        executions that refer to it (then nothing is deleted: their record needs the plan).
        """
        with self._write() as session:
            row = session.get(_PlanRow, plan_id)
            if row is None:
                return None
            used = session.execute(
                select(func.count())
                .select_from(_ExecutionRow)
                .where(_ExecutionRow.plan_id == plan_id)
            ).scalar_one()
            if used:
                return int(used)
            client, size = row.client, row.size_bytes
            session.delete(row)
        self._room_forget(client, size)
        return 0

    def list_plans(self, *, limit: int = 100, offset: int = 0) -> tuple[list[PlanRecord], int]:
        """Plans, newest first, and the total count."""
        with self._sessions() as session:
            total = session.execute(select(func.count()).select_from(_PlanRow)).scalar_one()
            rows = session.scalars(
                select(_PlanRow)
                .order_by(_PlanRow.created_at.desc(), _PlanRow.plan_id)
                .limit(limit)
                .offset(offset)
            ).all()
            return [_plan(r) for r in rows], int(total)

    # -- vehicles ------------------------------------------------------------------------------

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

    # -- executions ----------------------------------------------------------------------------

    def add_execution(
        self, execution_id: str, plan_id: str, vehicle_id: str, state: str = "running"
    ) -> ExecutionRecord:
        """Store a new execution; returns after the commit."""
        _check_state(state)
        now = utc_now()
        row = _ExecutionRow(
            execution_id=execution_id,
            plan_id=plan_id,
            vehicle_id=vehicle_id,
            state=state,
            created_at=now,
            updated_at=now,
        )
        with self._write() as session:
            session.add(row)
        return _execution(row)

    def set_execution_state(self, execution_id: str, state: str) -> None:
        """Change an execution's state; returns after the commit."""
        _check_state(state)
        with self._write(clears_fault=False) as session:
            session.execute(
                update(_ExecutionRow)
                .where(_ExecutionRow.execution_id == execution_id)
                .values(state=state, updated_at=utc_now())
            )

    def get_execution(self, execution_id: str) -> ExecutionRecord | None:
        """The execution with this id, or None."""
        with self._sessions() as session:
            row = session.get(_ExecutionRow, execution_id)
            return None if row is None else _execution(row)

    def list_executions(
        self,
        *,
        state: str | None = None,
        vehicle_id: str | None = None,
        limit: int | None = None,
        offset: int = 0,
    ) -> list[ExecutionRecord]:
        """Executions, oldest first, optionally filtered by state and vehicle, and paged."""
        query = select(_ExecutionRow).order_by(_ExecutionRow.created_at)
        if limit is not None:
            query = query.limit(limit).offset(offset)
        if state is not None:
            query = query.where(_ExecutionRow.state == state)
        if vehicle_id is not None:
            query = query.where(_ExecutionRow.vehicle_id == vehicle_id)
        with self._sessions() as session:
            return [_execution(r) for r in session.scalars(query).all()]

    # -- events --------------------------------------------------------------------------------

    def next_seq(self, execution_id: str) -> int:
        """The ``seq`` after the highest stored one of this execution (0 for none)."""
        with self._sessions() as session:
            last = session.execute(
                select(func.max(_EventRow.seq)).where(_EventRow.execution_id == execution_id)
            ).scalar_one()
        return 0 if last is None else int(last) + 1

    def add_event(
        self, execution_id: str, data: Mapping[str, Any], *, seq: int | None = None
    ) -> EventRecord:
        """Append one event to an execution; returns after the commit.

        ``seq`` is the caller's event number: the service numbers every event it *tries* to
        store, so an event that could not be stored leaves a visible gap. Without it the next
        number after the stored ones is used (0, 1, 2, ...). ``data`` must be
        JSON-serialisable; its ``kind`` and ``task_id`` are also stored in their own columns.
        """
        doc = dict(data)
        kind = str(doc.get("kind", "event"))
        task_id = doc.get("task_id")
        with self._write() as session:
            if seq is None:
                last = session.execute(
                    select(func.max(_EventRow.seq)).where(_EventRow.execution_id == execution_id)
                ).scalar_one()
                seq = 0 if last is None else int(last) + 1
            row = _EventRow(
                execution_id=execution_id,
                seq=seq,
                recorded_at=utc_now(),
                kind=kind,
                task_id=None if task_id is None else str(task_id),
                data=doc,
            )
            session.add(row)
        return _event(row)

    def events(self, execution_id: str, *, after_seq: int = -1) -> list[EventRecord]:
        """An execution's events with ``seq > after_seq``, in order."""
        with self._sessions() as session:
            rows = session.scalars(
                select(_EventRow)
                .where(_EventRow.execution_id == execution_id, _EventRow.seq > after_seq)
                .order_by(_EventRow.seq)
            ).all()
            return [_event(r) for r in rows]


#: The plan row's insert, built once (a Core insert on the table skips the ORM's unit of work).
_PLAN_INSERT = insert(_PlanRow.__table__)


def _check_state(state: str) -> None:
    if state not in EXECUTION_STATES:
        raise ValueError(f"execution state must be one of {EXECUTION_STATES}, got {state!r}")


def store_from_settings(
    url: str, synchronous: str, *, lock: bool = False, check_interval_s: float = 0.0
) -> Store:
    """Open and check the store (:func:`api.store_guard.open_checked`)."""
    from api.store_guard import open_checked

    return open_checked(url, synchronous, lock=lock, check_interval_s=check_interval_s)


__all__: Sequence[str] = (
    "EXECUTION_STATES",
    "DataDirLock",
    "EncodedJSON",
    "EventRecord",
    "ExecutionRecord",
    "LeaseRecord",
    "LeaseResult",
    "PlanRecord",
    "Store",
    "StoreLocked",
    "StoreUnavailable",
    "VehicleRecord",
    "metadata",
    "store_from_settings",
    "utc_now",
)
