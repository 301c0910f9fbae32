"""The receive side of a :class:`~api.link.connection.VehicleLink`: its two threads and what
they hand out.

One receive thread reads every message and hands it to (1) the telemetry state, (2) every
active :class:`~api.link.subscription.Subscription` whose filter matches, (3) message listeners
— nothing is dropped by a ``recv_match`` filter (mavlink.md section 7) — and turns heartbeat
changes (lost, restored, mode, armed), reached items and status texts into
:class:`~api.link.subscription.LinkEvent`. A second thread sends our GCS HEARTBEAT at
``heartbeat_hz`` so a vehicle listening on ``udpin`` learns where to send.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Iterable
from typing import TYPE_CHECKING, Any, cast

from api.link import convert
from api.link.address import Address
from api.link.clock import RX_HORIZON_S, LinkClock
from api.link.errors import LinkError
from api.link.subscription import LinkEvent, Subscription
from api.link.telemetry import TelemetryState
from api.link.transport import LinkDropped

if TYPE_CHECKING:
    from api.link.connection import VehicleLink

log = logging.getLogger(__name__)
log.addHandler(logging.NullHandler())

MAV_TYPE_GCS = 6
MAV_STATE_ACTIVE = 4
MAV_COMP_ID_AUTOPILOT1 = 1
#: The receive thread's read timeout [wall s] (assumption: short enough for a stop to be
#: seen promptly, long enough not to spin; :data:`api.link.clock.RX_HORIZON_S` is the same).
RX_TIMEOUT_S = RX_HORIZON_S


class LinkReceiver:
    """The receive and heartbeat threads, link events and subscriptions of
    :class:`~api.link.connection.VehicleLink` (a mixin over its connection, clock, telemetry
    state and ``send``)."""

    if TYPE_CHECKING:  # provided by VehicleLink
        address: Address
        heartbeat_hz: float
        clock_scale: float
        clock: LinkClock
        telemetry: TelemetryState
        target_system: int | None
        _conn: Any
        _stop: threading.Event
        _first_hb: threading.Event
        _alive: bool
        _subs_lock: threading.Lock
        _subs: list[Subscription]
        _listeners: list[Callable[[str, Any], None]]
        _event_cbs: list[Callable[[LinkEvent], None]]
        _events: list[LinkEvent]

        def now_s(self) -> float: ...

        def send(self, method: str, *args: Any, **kwargs: Any) -> None: ...

        def _reopen(self, reason: Exception) -> None: ...

    # ----------------------------------------------------------------- threads

    def _send_heartbeat(self) -> None:
        self.send(
            "heartbeat_send", MAV_TYPE_GCS, convert.MAV_AUTOPILOT_INVALID, 0, 0, MAV_STATE_ACTIVE
        )

    def _hb_loop(self) -> None:
        period = 1.0 / self.heartbeat_hz
        while not self._stop.wait(period):
            try:
                self._send_heartbeat()
            except (LinkError, OSError) as exc:
                log.debug("heartbeat send failed: %s", exc)
            self._check_alive()

    def _check_alive(self) -> None:
        state = self.telemetry.link_state()
        if self._alive and state in ("stale", "lost"):
            self._alive = False
            self._emit("heartbeat_lost", {"heartbeat_age_s": self.telemetry.age_s("HEARTBEAT")})

    def _rx_loop(self) -> None:
        while not self._stop.is_set():
            conn = self._conn
            if conn is None:
                return
            t_read = time.monotonic()
            try:
                msg = conn.recv_match(blocking=True, timeout=RX_TIMEOUT_S)
            except (LinkDropped, OSError) as exc:  # the vehicle side went away
                if self._stop.is_set():
                    return
                if self.address.scheme in ("tcp", "serial"):
                    self._reopen(exc)
                else:
                    log.debug("receive error on %s: %s", self.address.redacted(), exc)
                    time.sleep(0.01)
                continue
            except ValueError as exc:  # a frame pymavlink could not take apart
                log.debug("receive error: %s", exc)
                continue
            if msg is None:
                if time.monotonic() - t_read <= 2.0 * RX_TIMEOUT_S:
                    # nothing waiting just now: a silence is the vehicle's (a read that took
                    # longer saw the socket while this process was stopped: not a look)
                    self.clock.looked()
                self._check_alive()
                continue
            try:
                self._dispatch(msg)
            except Exception:  # a faulty listener must not kill the receive loop
                log.exception("dispatch failed for %s", msg.get_type())

    def _dispatch(self, msg: Any) -> None:
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            return
        src_sys, src_comp = msg.get_srcSystem(), msg.get_srcComponent()
        if mtype == "HEARTBEAT":
            if src_comp != MAV_COMP_ID_AUTOPILOT1 or convert.autopilot_name(msg.autopilot) is None:
                return  # another GCS, a camera, ...
            if self.target_system is None:
                self.target_system = src_sys
                self.telemetry.system_id = src_sys
        if self.target_system is None or src_sys != self.target_system:
            return
        if self.clock_scale != 1.0:
            boot_ms = getattr(msg, "time_boot_ms", None)
            if isinstance(boot_ms, int) and boot_ms > 0:
                self.clock.sync(boot_ms * 1e-3, self.telemetry.shift_times)
        prev = self.telemetry.heartbeat()
        self.telemetry.update(mtype, msg)
        if mtype == "HEARTBEAT":
            self.telemetry.system_id = src_sys
            self._first_hb.set()
            hb = self.telemetry.heartbeat()
            if not self._alive:
                self._alive = True
                if prev is not None:
                    self._emit("heartbeat_restored", {})
            if hb is not None and prev is not None:
                if hb.mode != prev.mode:
                    self._emit("mode", {"mode": hb.mode, "previous": prev.mode})
                if hb.armed != prev.armed:
                    self._emit("armed", {"armed": hb.armed})
        elif mtype == "MISSION_ITEM_REACHED":
            self._emit("item_reached", {"seq": int(msg.seq)})
        elif mtype == "STATUSTEXT":
            sev, text = convert.statustext_of(msg)
            self._emit("statustext", {"severity": sev, "text": text})
        with self._subs_lock:
            subs = list(self._subs)
            listeners = list(self._listeners)
        for s in subs:
            s.offer(mtype, msg)
        for cb in listeners:
            cb(mtype, msg)

    def _emit(self, kind: str, data: dict[str, Any]) -> None:
        ev = LinkEvent(self.now_s(), kind, data)
        with self._subs_lock:
            self._events.append(ev)
            del self._events[:-1000]
            cbs = list(self._event_cbs)
        for cb in cbs:
            try:
                cb(ev)
            except Exception:
                log.exception("event callback failed")

    # ----------------------------------------------------------------- plumbing

    def subscribe(
        self, types: Iterable[str], pred: Callable[[Any], bool] | None = None
    ) -> Subscription:
        """A :class:`Subscription` to the vehicle's messages of these types (and predicate)."""
        sub = Subscription(cast("VehicleLink", self), types, pred or (lambda _m: True))
        with self._subs_lock:
            self._subs.append(sub)
        return sub

    def _unsubscribe(self, sub: Subscription) -> None:
        with self._subs_lock:
            if sub in self._subs:
                self._subs.remove(sub)

    def add_message_listener(self, cb: Callable[[str, Any], None]) -> None:
        """Call ``cb(msg_type, msg)`` on the receive thread for every message from the vehicle."""
        with self._subs_lock:
            self._listeners.append(cb)

    def on_event(self, cb: Callable[[LinkEvent], None]) -> None:
        """Call ``cb(LinkEvent)`` for link events (heartbeat lost/restored, mode, armed, ...)."""
        with self._subs_lock:
            self._event_cbs.append(cb)

    def events(self) -> list[LinkEvent]:
        """The last link events (at most 1000), oldest first."""
        with self._subs_lock:
            return list(self._events)
