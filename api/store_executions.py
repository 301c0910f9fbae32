"""Executions and their events in the store (mixed into :class:`api.store.Store`)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from contextlib import AbstractContextManager
from typing import Any

from sqlalchemy import func, select, update
from sqlalchemy.orm import Session

from api.store_rows import (
    EXECUTION_STATES,
    EventRecord,
    ExecutionRecord,
    _event,
    _EventRow,
    _execution,
    _ExecutionRow,
    utc_now,
)


class ExecutionMixin:
    """Execution and event operations of :class:`api.store.Store` (expects ``_write`` and
    ``_sessions``)."""

    _write: Callable[..., AbstractContextManager[Session]]
    _sessions: Callable[[], Any]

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


def _check_state(state: str) -> None:
    if state not in EXECUTION_STATES:
        raise ValueError(f"execution state must be one of {EXECUTION_STATES}, got {state!r}")
