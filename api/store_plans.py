"""Plans in the store (mixed into :class:`api.store.Store`): insert, read, delete, list.

The insert is the hot path: one statement on a kept connection (``_write_core``), with the
retention of :mod:`api.store_retention` in the same transaction. The statement is compiled
once per store (:class:`DriverInsert`): the text and parameters the driver receives are those
of a Core ``insert`` of the table, without SQLAlchemy's per-execution statement handling.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from contextlib import AbstractContextManager
from typing import Any

from sqlalchemy import Connection, Dialect, Table, func, insert, select
from sqlalchemy.orm import Session

from api.store_engine import EncodedJSON
from api.store_retention import PlanLimits, PlanRetentionMixin
from api.store_rows import PlanRecord, _ExecutionRow, _plan, _PlanRow, utc_now


class PlanMixin(PlanRetentionMixin):
    """Plan operations of :class:`api.store.Store` (expects ``_write``, ``_write_core`` and
    ``_sessions``)."""

    _write: Callable[..., AbstractContextManager[Session]]
    _write_core: Callable[[], AbstractContextManager[Connection]]
    _sessions: Callable[[], Any]
    #: The plan insert compiled for this store's dialect (made at the first insert).
    _plan_insert: DriverInsert | None = None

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
        """Store a new plan; returns after the commit (the hot path: one compiled insert,
        :class:`DriverInsert`).

        ``request_json`` and ``document_json``, when given, are the JSON text of ``request``
        and ``document`` (the caller has encoded them already): stored as they are.

        With ``limits``, older plans are removed first in the same transaction as the retention
        settings say (:mod:`api.store_retention`; ``client`` and ``size_bytes`` feed the
        per-client quota). Raises :class:`~api.store_retention.PlanQuotaExceeded` when the
        plan does not fit (nothing removed, nothing stored)."""
        record = PlanRecord(plan_id, utc_now(), dict(request), dict(document))
        self._insert_plan(
            plan_id,
            record.created_at,
            record.request if request_json is None else EncodedJSON(request_json),
            record.document if document_json is None else EncodedJSON(document_json),
            client,
            size_bytes,
            limits,
        )
        return record

    def add_plan_json(
        self,
        plan_id: str,
        request_json: str,
        document_json: str,
        *,
        client: str | None = None,
        size_bytes: int | None = None,
        limits: PlanLimits | None = None,
    ) -> None:
        """:meth:`add_plan` of a request and plan document given only as their JSON text (the
        service's hot path: the plan is answered as encoded, and never held as objects)."""
        self._insert_plan(
            plan_id,
            utc_now(),
            EncodedJSON(request_json),
            EncodedJSON(document_json),
            client,
            size_bytes,
            limits,
        )

    def _insert_plan(
        self,
        plan_id: str,
        created_at: Any,
        request: Any,
        document: Any,
        client: str | None,
        size_bytes: int | None,
        limits: PlanLimits | None,
    ) -> None:
        values = {
            "plan_id": plan_id,
            "created_at": created_at,
            "request": request,
            "document": document,
            "client": client,
            "size_bytes": size_bytes,
        }
        made = None
        try:
            with self._write_core() as conn:
                if limits is not None:
                    made = self._make_room(conn, limits, client, size_bytes or 0)
                plan_insert = self._plan_insert
                if plan_insert is None or plan_insert.dialect is not conn.dialect:
                    plan_insert = self._plan_insert = DriverInsert(_PLAN_TABLE, conn.dialect)
                conn.exec_driver_sql(plan_insert.sql, plan_insert.parameters(values))
        except BaseException:
            self._room_reset()  # rolled back: count again at the next insert
            raise
        self._room_done(made, client, size_bytes or 0)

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


_PLAN_TABLE: Table = _PlanRow.__table__  # type: ignore[assignment]


class DriverInsert:
    """A Core ``insert`` of every column of ``table``, compiled once for ``dialect``: ``sql``
    and :meth:`parameters` are what SQLAlchemy's ``Connection.execute(insert(table), values)``
    hands the driver (the dialect's placeholders and bind casts; each column type's bind
    processor, e.g. SQLite's datetime text and the JSON serializer). Executed with
    ``Connection.exec_driver_sql``, so the engine's events fire and driver errors are wrapped
    as always; what is skipped is the per-execution work of a compiled statement (cache key,
    parameter processing through the execution context): 0.06–0.13 ms of a plan's insert in
    process, 0.01–0.07 ms inside the service,
    measured in docs/scaling.md ("The request path (session 6)").
    """

    def __init__(self, table: Table, dialect: Dialect) -> None:
        self.dialect = dialect
        compiled = insert(table).compile(dialect=dialect)
        self.sql = str(compiled)
        procs = {c.key: c.type.dialect_impl(dialect).bind_processor(dialect) for c in table.c}
        self._procs = procs
        self._order: tuple[str, ...] | None = None
        if compiled.positional:
            self._order = tuple(compiled.positiontup or ())
        if set(self._order or compiled.binds) != set(procs):
            raise ValueError(f"{table.name}: the compiled insert does not bind every column")

    def parameters(self, values: Mapping[str, Any]) -> Any:
        """``values`` (one per column) as the driver takes them: a tuple in the placeholders'
        order for a positional paramstyle, else a dict."""
        procs = self._procs
        if self._order is not None:
            return tuple(
                values[k] if (p := procs[k]) is None else p(values[k]) for k in self._order
            )
        return {k: values[k] if (p := procs[k]) is None else p(values[k]) for k in procs}
