"""Persistent storage of plans, vehicles, executions and their events (SQLAlchemy 2).

SQLite in the data directory by default, in WAL mode; any SQLAlchemy URL (PostgreSQL, ...) by
setting. Every write is one committed transaction that returns only after the commit, so a route
that answers after writing has the record on disk: a restarted or killed (SIGKILL) process finds
it again. With SQLite ``synchronous=NORMAL`` in WAL mode a committed transaction survives a
killed process; ``FULL`` makes it survive a power loss as well.

The store hands out plain frozen records, never ORM objects, so callers hold no session.

This module is the engine set-up and the write transactions; the operations live in mixins,
one module per responsibility: plans (:mod:`api.store_plans`, retention in
:mod:`api.store_retention`), vehicles and their safety state (:mod:`api.store_vehicles`),
executions and events (:mod:`api.store_executions`), vehicle leases (:mod:`api.store_leases`),
health and faults (:mod:`api.store_guard`); the tables and records are in
:mod:`api.store_rows`, the engine's JSON encoder and SQLite pragmas in :mod:`api.store_engine`.

The schema is made by Alembic revisions (``api/migrations/versions``), run when the store opens,
on SQLite and PostgreSQL alike (``SOCPLAN_DATABASE_URL=postgresql+psycopg://…``, extra
``postgresql``). **A change to the tables below needs a new revision there**;
``tests/api/test_api_store.py::test_migrations_make_the_stores_tables`` fails until the
revisions produce exactly these tables.
"""

from __future__ import annotations

import logging
import os
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from sqlalchemy import Connection, Engine, create_engine, event, select
from sqlalchemy.engine import make_url
from sqlalchemy.exc import SQLAlchemyError
from sqlalchemy.orm import Session, sessionmaker

from api.store_engine import EncodedJSON, _json_serializer, _sqlite_pragmas
from api.store_executions import ExecutionMixin
from api.store_guard import (
    DataDirLock,
    StoreHealthMixin,
    StoreLocked,
    StoreUnavailable,
    is_operational,
)
from api.store_leases import LeaseMixin, LeaseRecord, LeaseResult
from api.store_plans import PlanMixin
from api.store_rows import (
    EXECUTION_STATES,
    EventRecord,
    ExecutionRecord,
    PlanRecord,
    VehicleRecord,
    metadata,
    utc_now,
)
from api.store_vehicles import VehicleMixin

logger = logging.getLogger(__name__)
logger.addHandler(logging.NullHandler())


class Store(StoreHealthMixin, LeaseMixin, PlanMixin, VehicleMixin, ExecutionMixin):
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
