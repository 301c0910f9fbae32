"""What a network neighbour can do to a link (issue 14, item 2; issue 12, item 5).

A scripted vehicle and a spoofer, both plain pymavlink sockets on loopback: the spoofer claims
system 1 / component 1 (the vehicle's identity) and sends a full-battery 12.6 V. The link
must keep the vehicle's 11.1 V, count what it dropped, and never send to the spoofer.
"""

from __future__ import annotations

import logging
import os
import socket
import threading
import time
from collections.abc import Iterator
from typing import Any

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil

from api.link import VehicleLink

from .fake_vehicle import PeerThread

KEY = bytes(range(32))
#: 3S pack at rest: the vehicle reports 3 x 3.700 V, the spoofer 3 x 4.200 V (full).
TRUE_CELL_MV, SPOOF_CELL_MV = 3700, 4200


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Sender(PeerThread):
    """A vehicle (or a spoofer) sending HEARTBEAT and BATTERY_STATUS at 20 Hz to a port."""

    def __init__(self, port: int, cell_mv: int, key: bytes | None = None) -> None:
        self.conn = mavutil.mavudp(
            f"127.0.0.1:{port}", input=False, source_system=1, source_component=1
        )
        self.conn.port.bind(("127.0.0.1", 0))  # a known source port before the first send
        if key is not None:
            self.conn.setup_signing(key, sign_outgoing=True)
        self.cell_mv = cell_mv
        self.received = 0
        super().__init__()

    def _loop(self) -> None:
        while not self._stop.is_set():
            mav = self.conn.mav
            mav.heartbeat_send(2, 3, 1, 0, 3)  # quadrotor, ArduPilot, standby
            cells = [self.cell_mv] * 3 + [65535] * 7
            mav.battery_status_send(0, 0, 1, 2500, cells, 0, 0, -1, 50)
            try:
                while self.conn.port.recvfrom(4096):
                    self.received += 1
            except BlockingIOError:
                pass
            time.sleep(0.05)


@pytest.fixture
def port() -> Iterator[int]:
    yield _free_udp_port()


def _voltage(link: VehicleLink, timeout_s: float = 5.0) -> float:
    snap = link.wait_for(lambda s: s.battery_voltage_v is not None, timeout_s, "battery")
    assert snap.battery_voltage_v is not None
    return float(snap.battery_voltage_v)


def test_udpin_pins_the_first_peer_and_ignores_a_spoofer(port: int) -> None:
    with Sender(port, TRUE_CELL_MV) as vehicle:
        with VehicleLink(f"udpin:127.0.0.1:{port}").connect(5.0) as link:
            assert _voltage(link) == pytest.approx(3 * TRUE_CELL_MV / 1000, abs=1e-3)
            with Sender(port, SPOOF_CELL_MV) as spoofer:
                time.sleep(1.0)  # 20 spoofed batteries and heartbeats
                assert _voltage(link) == pytest.approx(3 * TRUE_CELL_MV / 1000, abs=1e-3)
                counters = link.security_counters()
                assert counters["ignored_peer_datagrams"] >= 10
                assert spoofer.received == 0  # the GCS stream is not redirected to it
            assert vehicle.received > 0  # our heartbeats and stream requests reach the vehicle


def test_udpin_with_a_configured_peer_ignores_the_first_sender(port: int) -> None:
    with Sender(port, SPOOF_CELL_MV) as spoofer, Sender(port, TRUE_CELL_MV) as vehicle:
        peer = f"127.0.0.1:{vehicle.conn.port.getsockname()[1]}"
        with VehicleLink(f"udpin:127.0.0.1:{port}", udp_peer=peer).connect(5.0) as link:
            time.sleep(0.5)
            assert _voltage(link) == pytest.approx(3 * TRUE_CELL_MV / 1000, abs=1e-3)
        assert spoofer.received == 0


def test_signing_drops_unsigned_and_wrongly_signed_packets(port: int) -> None:
    """With a key, only packets signed with it count: an unsigned spoofer and one signing
    with another key are dropped and counted, the signed vehicle is heard."""
    with Sender(port, TRUE_CELL_MV, key=KEY):
        with VehicleLink(f"udpin:127.0.0.1:{port}", signing_key=KEY).connect(5.0) as link:
            assert _voltage(link) == pytest.approx(3 * TRUE_CELL_MV / 1000, abs=1e-3)
            with Sender(port, SPOOF_CELL_MV), Sender(port, SPOOF_CELL_MV, key=bytes(32)):
                time.sleep(1.0)
                assert _voltage(link) == pytest.approx(3 * TRUE_CELL_MV / 1000, abs=1e-3)
                c = link.security_counters()
            assert c["signed_ok"] > 0
            assert c["dropped_unsigned"] >= 10
            assert c["dropped_bad_signature"] >= 10


def test_a_signed_link_hears_nothing_from_an_unsigned_vehicle(port: int) -> None:
    from api.link import LinkTimeout

    with Sender(port, TRUE_CELL_MV):
        link = VehicleLink(f"udpin:127.0.0.1:{port}", signing_key=KEY)
        with pytest.raises(LinkTimeout):
            link.connect(1.0)
        link.close()


class TcpVehicle:
    """A TCP server that accepts one client, sends heartbeats, and can drop it."""

    def __init__(self) -> None:
        self.listen = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.listen.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.listen.bind(("127.0.0.1", 0))
        self.listen.listen(4)
        self.port = int(self.listen.getsockname()[1])
        self.accepted = 0
        self.client: socket.socket | None = None
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._loop, daemon=True)
        self.mav: Any = mavutil.mavlink.MAVLink(None, srcSystem=1, srcComponent=1)

    def _loop(self) -> None:
        self.listen.settimeout(0.05)
        while not self._stop.is_set():
            if self.client is None:
                try:
                    self.client, _ = self.listen.accept()
                    self.accepted += 1
                except TimeoutError:
                    continue
            try:
                self.client.sendall(self.mav.heartbeat_encode(2, 3, 1, 0, 3).pack(self.mav))
            except OSError:
                self.client = None
            time.sleep(0.05)

    def drop(self) -> None:
        c, self.client = self.client, None
        if c is not None:
            c.close()

    def __enter__(self) -> TcpVehicle:
        self._t.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._t.join(2.0)
        self.drop()
        self.listen.close()


def test_tcp_link_reconnects_after_the_vehicle_side_drops(
    capfd: pytest.CaptureFixture[str], caplog: pytest.LogCaptureFixture
) -> None:
    caplog.set_level(logging.INFO, logger="api.link.connection")
    with TcpVehicle() as veh:
        with VehicleLink(f"tcp:127.0.0.1:{veh.port}", reconnect_delay_s=0.1).connect(5) as link:
            veh.drop()
            deadline = time.monotonic() + 5
            while (
                link.security_counters()["reconnects"] < 1 or veh.accepted < 2
            ) and time.monotonic() < deadline:
                time.sleep(0.05)
            assert link.security_counters()["reconnects"] == 1
            assert veh.accepted == 2  # the server saw a second connection
            t = link.now_s()
            # Heartbeats flow again on the new connection (the receive thread is alive).
            link.wait_for(
                lambda s: (s.heartbeat_age_s or 99) < 0.5 and link.now_s() > t + 0.3,
                3.0,
                "heartbeat after reconnect",
            )
            assert all(th.is_alive() for th in link._threads)
    out, err = capfd.readouterr()
    assert "EOF on TCP" not in out + err and "Attempting reconnect" not in out + err
    assert any("reconnected" in r.getMessage() for r in caplog.records)
