"""One MAVLink connection to one vehicle: open, reopen, close, send, link clock.

``VehicleLink(url)`` opens a connection string checked by :mod:`api.link.address`
(``tcp:HOST:PORT``, ``tcpin:IP:PORT``, ``udpin:IP:PORT``, ``udpout:HOST:PORT``, a serial
device ``/dev/ttyUSB0`` with ``baud=``); pymavlink never guesses what a string means. A TCP or
serial link that drops is reopened by the receive thread (logged, never printed); a ``udpin``
link without signing answers only the first peer it heard (or ``udp_peer``); with a
``signing_key`` unsigned and wrongly signed packets are dropped and counted. The receive and
heartbeat threads, link events and subscriptions are :class:`~api.link.receive.LinkReceiver`;
the requests (commands, parameters, missions) are :class:`~api.link.requests.LinkRequests`.

Times are wall seconds multiplied by ``clock_scale``
(1 for real vehicles; the simulator's speed-up for an accelerated ``sitl_mock``), so staleness
windows and ages are in vehicle seconds either way.
"""

from __future__ import annotations

import logging
import os
import threading
from collections.abc import Callable
from typing import Any

os.environ.setdefault("MAVLINK20", "1")


from api.link.address import Address, parse_connection, parse_peer
from api.link.clock import LinkClock
from api.link.errors import LinkError, LinkTimeout
from api.link.receive import MAV_COMP_ID_AUTOPILOT1, LinkReceiver
from api.link.requests import LinkRequests
from api.link.subscription import LinkEvent, Subscription
from api.link.telemetry import BatterySample, TelemetrySnapshot, TelemetryState
from api.link.transport import open_transport

__all__ = ["DEFAULT_STREAMS_US", "LinkEvent", "Subscription", "VehicleLink"]

log = logging.getLogger(__name__)
log.addHandler(logging.NullHandler())

MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_REQUEST_MESSAGE = 512

#: Streams the service asks for on connect, the same for both autopilots: message id → interval
#: [µs]. (What a simulated autopilot streams by default is ``sitl_mock.streams``.)
DEFAULT_STREAMS_US = {
    1: 1_000_000,  # SYS_STATUS 1 Hz (assumption: as the battery)
    147: 1_000_000,  # BATTERY_STATUS 1 Hz (MAVLink: "around 0.5 Hz"; plan 0.5–1 Hz, mavlink.md 5.3)
    33: 500_000,  # GLOBAL_POSITION_INT 2 Hz (assumption: the live position and the executor)
    42: 1_000_000,  # MISSION_CURRENT 1 Hz (MAVLink: streamed "nominally at 1Hz")
    245: 1_000_000,  # EXTENDED_SYS_STATE 1 Hz (what MAVSDK asks for on connect)
}


class VehicleLink(LinkReceiver, LinkRequests):
    """A MAVLink 2 link to one vehicle (autopilot component 1).

    Parameters
    ----------
    url : str
        Connection string (:func:`api.link.address.parse_connection`): ``tcp:127.0.0.1:5760``
        (ArduPilot SITL), ``udpin:0.0.0.0:14550`` (listen), ``udpout:192.168.1.10:14550``,
        ``/dev/ttyUSB0``. Anything else raises ``ValueError`` (``ConnectionStringError``).
    system_id : int, optional
        Vehicle system id to talk to; default: the first autopilot heard.
    heartbeat_hz : float
        Our GCS heartbeat rate [Hz] (1 Hz, MAVLink heartbeat service).
    source_system, source_component : int
        Our identity (255 / 190, MAV_COMP_ID_MISSIONPLANNER, as ground stations use).
    baud : int, optional
        Serial baud rate [bit/s] (serial devices only; default 57600).
    signing_key : bytes, optional
        MAVLink 2 signing secret (32 bytes). Outgoing packets are signed; incoming unsigned or
        wrongly signed packets are dropped and counted (:meth:`security_counters`).
    udp_peer : str, optional
        ``IP:PORT`` the vehicle sends from (``udpin`` only): datagrams from any other address
        are ignored. Without it (and without signing) the first peer heard is pinned.
    reconnect_delay_s : float
        Wall seconds between attempts to reopen a dropped TCP or serial link.
    clock_scale : float
        Link seconds per wall second (the simulator's speed-up; 1 for real vehicles).
    stale_after_s, lost_after_s : float
        Heartbeat ages [link s] after which the link is "stale" / "lost" (MAVSDK: 3 s lost).
    retry_timeout_s : float
        Wall seconds to wait for an answer before resending (MAVSDK's 0.5 s).
    max_retries : int
        Resends per request before :class:`LinkTimeout` (mission protocol: 5).
    request_streams : bool
        Ask for the telemetry streams of :data:`DEFAULT_STREAMS_US` on connect.
    """

    def __init__(
        self,
        url: str,
        *,
        system_id: int | None = None,
        heartbeat_hz: float = 1.0,
        source_system: int = 255,
        source_component: int = 190,
        baud: int | None = None,
        signing_key: bytes | None = None,
        udp_peer: str | None = None,
        reconnect_delay_s: float = 1.0,
        clock_scale: float = 1.0,
        stale_after_s: float = 3.0,
        lost_after_s: float = 10.0,
        retry_timeout_s: float = 0.5,
        max_retries: int = 5,
        request_streams: bool = True,
    ) -> None:
        self.address: Address = parse_connection(url, baud=baud)
        self.udp_peer = parse_peer(udp_peer)
        if self.udp_peer is not None and self.address.scheme != "udpin":
            raise ValueError("udp_peer applies to udpin links only")
        if signing_key is not None and len(signing_key) != 32:
            raise ValueError("signing_key must be 32 bytes")
        self.signing_key = signing_key
        self.reconnect_delay_s = reconnect_delay_s
        self.reconnects = 0
        if heartbeat_hz <= 0 or clock_scale <= 0 or retry_timeout_s <= 0 or max_retries < 0:
            raise ValueError("heartbeat_hz, clock_scale, retry_timeout_s must be > 0")
        self.url = url
        self.target_system = system_id
        self.target_component = MAV_COMP_ID_AUTOPILOT1
        self.heartbeat_hz = heartbeat_hz
        self.source_system = source_system
        self.source_component = source_component
        self.baud = self.address.baud or None
        self.clock_scale = clock_scale
        self.retry_timeout_s = retry_timeout_s
        self.max_retries = max_retries
        self.request_streams = request_streams
        self.clock = LinkClock(clock_scale)
        # With an accelerated simulator a window shorter than a few scheduler ticks flaps;
        # floor the heartbeat windows at 0.1 wall seconds (0 for real vehicles).
        self.jitter_floor_s = 0.1 * clock_scale if clock_scale != 1.0 else 0.0
        self.telemetry = TelemetryState(
            self.now_s,
            stale_after_s=max(stale_after_s, self.jitter_floor_s),
            lost_after_s=max(lost_after_s, 2.0 * self.jitter_floor_s),
        )
        self._conn: Any = None
        self._send_lock = threading.Lock()
        self._subs_lock = threading.Lock()
        self._subs: list[Subscription] = []
        self._listeners: list[Callable[[str, Any], None]] = []
        self._event_cbs: list[Callable[[LinkEvent], None]] = []
        self._events: list[LinkEvent] = []
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._first_hb = threading.Event()
        self._alive = False
        self._param_types: dict[str, int] = {}
        self.closed = False

    # ----------------------------------------------------------------- lifecycle

    def now_s(self) -> float:
        """Link time [s] (:meth:`api.link.clock.LinkClock.now_s`): wall seconds for real
        vehicles, the vehicle's own clock for a simulator. Monotonic."""
        return self.clock.now_s()

    @property
    def autopilot(self) -> str | None:
        """ "ardupilot" or "px4" once a heartbeat was heard."""
        hb = self.telemetry.heartbeat()
        return None if hb is None else hb.autopilot

    def connect(self, timeout_s: float = 10.0) -> VehicleLink:
        """Open the connection, start the threads, wait for the vehicle's first heartbeat.

        Raises
        ------
        LinkError
            The connection string cannot be opened.
        LinkTimeout
            No autopilot heartbeat within ``timeout_s`` [wall s].
        """
        try:
            self._conn = self._open()
        except Exception as exc:  # pymavlink raises bare socket/serial errors
            raise LinkError(f"cannot open {self.url!r}: {exc}") from exc
        for target, name in ((self._rx_loop, "rx"), (self._hb_loop, "hb")):
            t = threading.Thread(target=target, name=f"mavlink-{name}-{self.url}", daemon=True)
            t.start()
            self._threads.append(t)
        self._send_heartbeat()
        if not self._first_hb.wait(timeout_s):
            self.close()
            raise LinkTimeout(f"no autopilot heartbeat on {self.url!r} within {timeout_s:.1f} s")
        if self.request_streams:
            for msg_id, interval in DEFAULT_STREAMS_US.items():
                self.send_command(MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval, wait=False)
        self.send_command(MAV_CMD_REQUEST_MESSAGE, 242, wait=False)  # HOME_POSITION
        return self

    def _open(self) -> Any:
        conn = open_transport(
            self.address,
            pin_udp_peer=self.signing_key is None,
            udp_peer=self.udp_peer,
            source_system=self.source_system,
            source_component=self.source_component,
        )
        conn.robust_parsing = True
        if self.signing_key is not None:
            # Unsigned packets are refused (the callback says no, so pymavlink counts them);
            # wrongly signed ones fail the check. Both become BAD_DATA and are dropped.
            conn.setup_signing(
                self.signing_key, sign_outgoing=True, allow_unsigned_callback=_refuse_unsigned
            )
        return conn

    def security_counters(self) -> dict[str, int]:
        """Packets dropped by the link's defences, and reconnections, since it was opened."""
        conn = self._conn
        out = {"reconnects": self.reconnects, "ignored_peer_datagrams": 0}
        if conn is not None and hasattr(conn, "ignored_count"):
            out["ignored_peer_datagrams"] = int(conn.ignored_count())
        if self.signing_key is not None and conn is not None:
            sig = conn.mav.signing
            out["signed_ok"] = int(sig.goodsig_count)
            out["dropped_bad_signature"] = int(sig.badsig_count)
            out["dropped_unsigned"] = max(int(sig.reject_count) - int(sig.badsig_count), 0)
        return out

    def _reopen(self, reason: Exception) -> None:
        """The TCP or serial connection dropped: close it and reopen it until it works or the
        link is closed. Sends fail with :class:`LinkError` meanwhile."""
        log.warning("link %s dropped (%s); reconnecting", self.address.redacted(), reason)
        with self._send_lock:
            old, self._conn = self._conn, None
        try:
            if old is not None:
                old.close()
        except OSError:
            pass
        while not self._stop.wait(self.reconnect_delay_s):
            try:
                conn = self._open()
            except OSError as exc:
                log.debug("reconnect to %s failed: %s", self.address.redacted(), exc)
                continue
            with self._send_lock:
                if self.closed:
                    conn.close()
                    return
                self._conn = conn
            self.reconnects += 1
            log.info("link %s reconnected", self.address.redacted())
            return

    def close(self) -> None:
        """Stop the threads and close the connection (idempotent)."""
        if self.closed:
            return
        self.closed = True
        self.telemetry.closed = True
        self._stop.set()
        for t in self._threads:
            if t is not threading.current_thread():
                t.join(timeout=2.0)
        if self._conn is not None:
            try:
                self._conn.close()
            except OSError:
                pass

    def __enter__(self) -> VehicleLink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def send(self, method: str, *args: Any, **kwargs: Any) -> None:
        """Call ``conn.mav.<method>(...)`` under the send lock (thread-safe)."""
        if self._conn is None or self.closed:
            raise LinkError("link is not connected")
        with self._send_lock:
            if self._conn is None:
                raise LinkError("link is reconnecting")
            try:
                getattr(self._conn.mav, method)(*args, **kwargs)
            except OSError as exc:
                raise LinkError(f"send failed on {self.url!r}: {exc}") from exc

    def _target(self) -> tuple[int, int]:
        if self.target_system is None:
            raise LinkError("no vehicle heard yet: call connect() first")
        return self.target_system, self.target_component

    def snapshot(self) -> TelemetrySnapshot:
        """Thread-safe SI snapshot of the vehicle's telemetry."""
        return self.telemetry.snapshot()

    def battery_samples(self, after_s: float = -1.0) -> list[BatterySample]:
        """Battery samples received after link time ``after_s`` [s]."""
        return self.telemetry.battery_samples(after_s)


def _refuse_unsigned(_mav: Any, _msg_id: int) -> bool:
    return False
