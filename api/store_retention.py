"""Retention and quotas of stored plans (issue 14): make room before a plan is stored.

:meth:`PlanRetentionMixin._make_room` runs in the insert's write transaction:

1. plans older than ``max_age_s`` are removed (looked for at most every
   :data:`AGE_CHECK_FRACTION` of ``max_age_s``, and at least every :data:`AGE_CHECK_MAX_S`:
   a plan outlives its age by at most that);
2. beyond ``max_kept`` plans, the oldest are removed until the new one fits;
3. a client over ``client_max_bytes`` (its plans' request + document JSON, plus the new one)
   has its own oldest plans removed until the new one fits.

Never a plan an execution refers to (its record needs it). When that is not enough room,
nothing is removed and :class:`PlanQuotaExceeded` names the limit (the route answers 507 for
the store-wide count, 429 for a client's bytes).

**Cost per plan** (issue 17). The store's plan count and each client's bytes are kept in
memory (:class:`RoomState`): read once by a query, then counted on every insert and removal
(and on :meth:`api.store.Store.delete_plan`), so a plan's insert needs no ``COUNT`` or ``SUM``.
The oldest free plans are fetched :data:`OLDEST_BATCH` at a time; a store at its
``max_kept`` removes one of them per insert by primary key. A removal that finds its plan gone
or executed meanwhile removes nothing and takes the next one. Inserts by other instances on
the same database are not counted: every :data:`RELOAD_EVERY` inserts (and after any failed
write) the counts are read again, so the overshoot is bounded.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from datetime import datetime, timedelta
from typing import Any

from sqlalchemy import Connection, bindparam, delete, func, select

from api.store_rows import _ExecutionRow, _PlanRow, utc_now

#: Oldest free plans fetched per query for the ``max_kept`` removals (assumption: one query
#: per 256 inserts at the limit is negligible; a batch is a few kB of memory).
OLDEST_BATCH = 256
#: Inserts between two re-readings of the count and the client bytes (assumption: bounds the
#: drift from other instances' inserts to this many plans per instance).
RELOAD_EVERY = 1000
#: The age check runs at most every this fraction of ``max_age_s`` (assumption: 1 %) ...
AGE_CHECK_FRACTION = 0.01
#: ... and at least every this many seconds [s] (assumption: a 90-day age by a minute).
AGE_CHECK_MAX_S = 60.0
#: Clients whose bytes are remembered; beyond, the memory is cleared and read again.
MAX_CLIENTS = 10_000


class PlanQuotaExceeded(Exception):
    """No room for a new plan without removing one an execution refers to.

    Attributes
    ----------
    setting
        The limit's setting name (``plans_max_kept``, ``plans_max_bytes_per_client``).
    status
        507 (the store is full) or 429 (this client's share is).
    """

    def __init__(self, setting: str, message: str, status: int) -> None:
        super().__init__(message)
        self.setting = setting
        self.status = status


@dataclass(frozen=True, slots=True)
class PlanLimits:
    """The retention settings (0: no limit)."""

    max_kept: int = 0
    max_age_s: float = 0.0
    client_max_bytes: int = 0


#: A removed plan: (plan id, client, size [bytes]).
Removed = tuple[str, str | None, int]


@dataclass(frozen=True, slots=True)
class RoomMade:
    """What :meth:`PlanRetentionMixin._make_room` removed, oldest first."""

    expired: tuple[Removed, ...] = ()
    over_count: tuple[Removed, ...] = ()
    over_client_bytes: tuple[Removed, ...] = ()

    @property
    def removed(self) -> tuple[Removed, ...]:
        return self.expired + self.over_count + self.over_client_bytes


@dataclass(slots=True)
class RoomState:
    """This instance's view of the plans: count, client bytes, the oldest free ones."""

    limits: PlanLimits
    count: int | None = None
    client_bytes: dict[str, int] = field(default_factory=dict)
    oldest: deque[str] = field(default_factory=deque)
    age_next: datetime = field(default_factory=utc_now)
    inserts: int = 0


def _free() -> Any:
    """Plans no execution refers to."""
    return _PlanRow.plan_id.not_in(select(_ExecutionRow.plan_id))


_RETURNING = (_PlanRow.plan_id, _PlanRow.client, _PlanRow.size_bytes)


def _remove(conn: Connection, *where: Any) -> list[Removed]:
    """Delete the free plans matching ``where``; what was deleted."""
    rows = conn.execute(delete(_PlanRow).where(_free(), *where).returning(*_RETURNING))
    return [(str(p), c, int(s or 0)) for p, c, s in rows]


#: One free plan's removal by id, built once (the store at its ``max_kept``: once per insert).
_REMOVE_ONE = (
    delete(_PlanRow).where(_PlanRow.plan_id == bindparam("plan_id"), _free()).returning(*_RETURNING)
)


def _remove_ids(conn: Connection, ids: list[str]) -> list[Removed]:
    """Delete these plans where free; what was deleted."""
    if len(ids) <= 4:
        rows = [r for i in ids for r in conn.execute(_REMOVE_ONE, {"plan_id": i})]
        return [(str(p), c, int(s or 0)) for p, c, s in rows]
    out: list[Removed] = []
    for start in range(0, len(ids), 500):
        out += _remove(conn, _PlanRow.plan_id.in_(ids[start : start + 500]))
    return out


class PlanRetentionMixin:
    """The store's plan retention (mixed into :class:`api.store.Store`): :meth:`_make_room`
    inside :meth:`api.store.Store.add_plan`'s transaction, :meth:`_room_done` after its
    commit, :meth:`_room_reset` after a failure."""

    _room_state: RoomState | None = None

    def _room(self, limits: PlanLimits) -> RoomState:
        room = self._room_state
        if room is None or room.limits != limits or room.inserts >= RELOAD_EVERY:
            room = RoomState(limits)
            self._room_state = room
        return room

    def _room_reset(self) -> None:
        """Forget the counts (a write failed: read them again at the next insert)."""
        self._room_state = None

    def _make_room(
        self, conn: Connection, limits: PlanLimits, client: str | None, size_bytes: int
    ) -> RoomMade:
        """Remove what the limits say so that one more plan of ``size_bytes`` fits; oldest
        first, never a plan an execution refers to. The counts change in :meth:`_room_done`.

        Raises
        ------
        PlanQuotaExceeded
            It cannot fit without removing an executed plan (the caller rolls back: nothing
            is removed, nothing stored).
        """
        room = self._room(limits)
        now = utc_now()
        expired: list[Removed] = []
        if limits.max_age_s > 0 and now >= room.age_next:
            expired = _remove(conn, _PlanRow.created_at < now - timedelta(seconds=limits.max_age_s))
            every = min(AGE_CHECK_MAX_S, AGE_CHECK_FRACTION * limits.max_age_s)
            room.age_next = now + timedelta(seconds=every)
        over_count: list[Removed] = []
        if limits.max_kept > 0:
            if room.count is None:
                room.count = _count(conn) + len(expired)  # as before this insert's removals
            total = room.count - len(expired)
            excess = total + 1 - limits.max_kept
            if excess > 0:
                over_count = _remove_oldest(conn, room, excess)
                if len(over_count) < excess:
                    raise PlanQuotaExceeded(
                        "plans_max_kept",
                        f"the store keeps at most {limits.max_kept} plans (plans_max_kept) and "
                        f"{total - len(over_count)} of them are referred to by executions; "
                        "delete some or raise the limit",
                        507,
                    )
        over_client: list[Removed] = []
        if client is not None and limits.client_max_bytes > 0:
            if client not in room.client_bytes:
                if len(room.client_bytes) >= MAX_CLIENTS:  # bounded memory: read again
                    room.client_bytes.clear()
                # read after this insert's removals: add them back, _room_done takes them off
                gone = sum(s for _, c, s in expired + over_count if c == client)
                room.client_bytes[client] = _client_bytes(conn, client) + gone
            held = room.client_bytes[client]
            held -= sum(s for _, c, s in expired + over_count if c == client)
            if held + size_bytes > limits.client_max_bytes:
                over_client = _client_room(conn, client, limits.client_max_bytes, size_bytes, held)
        return RoomMade(tuple(expired), tuple(over_count), tuple(over_client))

    def _room_done(self, made: RoomMade | None, client: str | None, size_bytes: int) -> None:
        """Count the committed insert of one plan and the removals made for it."""
        room = self._room_state
        if room is None:
            return
        room.inserts += 1
        removed = () if made is None else made.removed
        if room.count is not None:
            room.count += 1 - len(removed)
        for _, c, s in removed:
            if c is not None and c in room.client_bytes:
                room.client_bytes[c] -= s
        if client is not None and client in room.client_bytes:
            room.client_bytes[client] += size_bytes

    def _room_forget(self, client: str | None, size_bytes: int | None) -> None:
        """A plan was deleted (``DELETE /v1/plans/{id}``): one fewer, its bytes freed."""
        room = self._room_state
        if room is None:
            return
        if room.count is not None:
            room.count -= 1
        if client is not None and client in room.client_bytes:
            room.client_bytes[client] -= int(size_bytes or 0)


def _count(conn: Connection) -> int:
    return int(conn.execute(select(func.count()).select_from(_PlanRow)).scalar_one())


def _client_bytes(conn: Connection, client: str) -> int:
    """The client's stored bytes, from the covering (client, size_bytes) index."""
    query = select(func.coalesce(func.sum(_PlanRow.size_bytes), 0)).where(_PlanRow.client == client)
    return int(conn.execute(query).scalar_one())


def _remove_oldest(conn: Connection, room: RoomState, n: int) -> list[Removed]:
    """Remove the ``n`` oldest free plans (fewer if there are not so many)."""
    out: list[Removed] = []
    refills = 0
    while len(out) < n:
        if not room.oldest:
            if refills == 2:  # what is left after two fresh batches is executed or absent
                break
            refills += 1
            query = (
                select(_PlanRow.plan_id)
                .where(_free())
                .order_by(_PlanRow.created_at, _PlanRow.plan_id)
                .limit(max(OLDEST_BATCH, n - len(out)))
            )
            room.oldest.extend(conn.scalars(query).all())
            if not room.oldest:
                break
        take = [room.oldest.popleft() for _ in range(min(n - len(out), len(room.oldest)))]
        out += _remove_ids(conn, take)
    return out


def _client_room(
    conn: Connection, client: str, max_bytes: int, size_bytes: int, held: int
) -> list[Removed]:
    """Remove the client's oldest free plans so that ``size_bytes`` more fit beside the
    ``held`` bytes [bytes]."""
    over = held + size_bytes - max_bytes
    take: list[str] = []
    rows = conn.execute(
        select(_PlanRow.plan_id, _PlanRow.size_bytes)
        .where(_PlanRow.client == client, _free())
        .order_by(_PlanRow.created_at, _PlanRow.plan_id)
    )
    for plan_id, size in rows:
        if over <= 0:
            break
        take.append(plan_id)
        over -= int(size or 0)
    if over > 0:
        raise PlanQuotaExceeded(
            "plans_max_bytes_per_client",
            f"client {client!r} may keep {max_bytes} bytes of plans "
            f"(plans_max_bytes_per_client); this plan needs {size_bytes} and the rest are "
            "referred to by executions or too few; delete some or raise the limit",
            429,
        )
    return _remove_ids(conn, take)
