"""Sockets for the simulated vehicle, opened from a pymavlink-style URL.

``tcpin:HOST:PORT``  listen for TCP clients (ArduPilot SITL style; several clients allowed)
``tcp:HOST:PORT``    connect to a TCP server (a GCS listening), reconnecting when it drops
``udpin:HOST:PORT``  bind a UDP port and answer every peer that has sent something
``udpout:HOST:PORT`` send to a UDP port (PX4 SITL style, e.g. 14540) and read the replies

Each transport is non-blocking and yields ``(peer, bytes)`` chunks, so that every TCP client
gets its own MAVLink parser. Port 0 binds a free port; :attr:`Transport.port` tells which.
"""

from __future__ import annotations

import errno
import socket
import time
from abc import ABC, abstractmethod

from planner.errors import ParameterError

Peer = object


def parse_url(url: str) -> tuple[str, str, int]:
    """Split ``scheme:host:port``; raises ``ParameterError`` for anything else."""
    parts = url.split(":")
    if len(parts) != 3 or parts[0] not in ("tcpin", "tcp", "udpin", "udpout", "udp"):
        raise ParameterError(
            f"connect must be tcpin:HOST:PORT, tcp:HOST:PORT, udpin:HOST:PORT or "
            f"udpout:HOST:PORT, got {url!r}"
        )
    scheme, host, port_s = parts
    try:
        port = int(port_s)
    except ValueError:
        raise ParameterError(f"connect: port must be an integer, got {port_s!r}") from None
    if not 0 <= port <= 65535:
        raise ParameterError(f"connect: port must be 0..65535, got {port}")
    if scheme == "udp":  # pymavlink treats udp: as udpin:
        scheme = "udpin"
    return scheme, host, port


class Transport(ABC):
    """Base class: non-blocking byte transport with a list of selectable sockets."""

    scheme = ""

    def __init__(self, host: str, port: int) -> None:
        self.host = host
        self.port = port

    @abstractmethod
    def sockets(self) -> list[socket.socket]: ...

    @abstractmethod
    def recv(self) -> list[tuple[Peer, bytes]]: ...

    @abstractmethod
    def send(self, buf: bytes) -> None: ...

    @abstractmethod
    def close(self) -> None: ...

    @property
    @abstractmethod
    def client_url(self) -> str:
        """The pymavlink URL a client uses to reach this vehicle."""

    @property
    @abstractmethod
    def mavsdk_url(self) -> str:
        """The MAVSDK (4.x) URL a client uses to reach this vehicle."""


class TcpInTransport(Transport):
    scheme = "tcpin"

    def __init__(self, host: str, port: int) -> None:
        super().__init__(host, port)
        self._listen = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._listen.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._listen.bind((host, port))
        self._listen.listen(4)
        self._listen.setblocking(False)
        self.port = self._listen.getsockname()[1]
        self._clients: list[socket.socket] = []

    def sockets(self) -> list[socket.socket]:
        return [self._listen, *self._clients]

    def _accept(self) -> None:
        while True:
            try:
                conn, _addr = self._listen.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            conn.setblocking(False)
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._clients.append(conn)

    def recv(self) -> list[tuple[Peer, bytes]]:
        self._accept()
        out: list[tuple[Peer, bytes]] = []
        for conn in list(self._clients):
            while True:
                try:
                    data = conn.recv(65536)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:
                    data = b""
                if not data:
                    self._drop(conn)
                    break
                out.append((conn, data))
        return out

    def _drop(self, conn: socket.socket) -> None:
        if conn in self._clients:
            self._clients.remove(conn)
        try:
            conn.close()
        except OSError:
            pass

    def send(self, buf: bytes) -> None:
        for conn in list(self._clients):
            try:
                conn.sendall(buf)
            except (BlockingIOError, InterruptedError):
                pass  # client not reading: drop this packet for it, like a full radio buffer
            except OSError:
                self._drop(conn)

    def close(self) -> None:
        for conn in list(self._clients):
            self._drop(conn)
        self._listen.close()

    @property
    def n_clients(self) -> int:
        return len(self._clients)

    @property
    def client_url(self) -> str:
        return f"tcp:{self.host}:{self.port}"

    @property
    def mavsdk_url(self) -> str:
        return f"tcpout://{self.host}:{self.port}"


class TcpOutTransport(Transport):
    scheme = "tcp"
    _RETRY_S = 0.5

    def __init__(self, host: str, port: int) -> None:
        super().__init__(host, port)
        self._sock: socket.socket | None = None
        self._next_try = 0.0
        self._connect()

    def _connect(self) -> None:
        now = time.monotonic()
        if self._sock is not None or now < self._next_try:
            return
        self._next_try = now + self._RETRY_S
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        sock.settimeout(0.2)
        try:
            sock.connect((self.host, self.port))
        except OSError:
            sock.close()
            return
        sock.setblocking(False)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._sock = sock

    def sockets(self) -> list[socket.socket]:
        return [self._sock] if self._sock is not None else []

    def recv(self) -> list[tuple[Peer, bytes]]:
        self._connect()
        if self._sock is None:
            return []
        out: list[tuple[Peer, bytes]] = []
        while True:
            try:
                data = self._sock.recv(65536)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                data = b""
            if not data:
                self._sock.close()
                self._sock = None
                break
            out.append((self, data))
        return out

    def send(self, buf: bytes) -> None:
        if self._sock is None:
            return
        try:
            self._sock.sendall(buf)
        except (BlockingIOError, InterruptedError):
            pass
        except OSError:
            self._sock.close()
            self._sock = None

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    @property
    def client_url(self) -> str:
        return f"tcpin:{self.host}:{self.port}"

    @property
    def mavsdk_url(self) -> str:
        return f"tcpin://{self.host}:{self.port}"


class UdpTransport(Transport):
    """``udpin`` (bind, answer peers) or ``udpout`` (send to a fixed destination)."""

    def __init__(self, host: str, port: int, *, listen: bool) -> None:
        super().__init__(host, port)
        self.scheme = "udpin" if listen else "udpout"
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._listen = listen
        self._peers: list[tuple[str, int]] = []
        if listen:
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self._sock.bind((host, port))
            self.port = self._sock.getsockname()[1]
        else:
            self._sock.bind(("127.0.0.1" if host in ("127.0.0.1", "localhost") else "", 0))
            self._peers.append((host, port))
        self._sock.setblocking(False)

    def sockets(self) -> list[socket.socket]:
        return [self._sock]

    def recv(self) -> list[tuple[Peer, bytes]]:
        out: list[tuple[Peer, bytes]] = []
        while True:
            try:
                data, addr = self._sock.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as exc:
                if exc.errno in (errno.ECONNREFUSED, errno.ECONNRESET):
                    continue  # ICMP from a closed peer port: keep reading
                break
            if self._listen and addr not in self._peers:
                self._peers.append(addr)
            out.append((addr, data))
        return out

    def send(self, buf: bytes) -> None:
        for addr in self._peers:
            try:
                self._sock.sendto(buf, addr)
            except OSError:
                pass

    def close(self) -> None:
        self._sock.close()

    @property
    def client_url(self) -> str:
        return (
            f"udpout:{self.host}:{self.port}" if self._listen else f"udpin:{self.host}:{self.port}"
        )

    @property
    def mavsdk_url(self) -> str:
        if self._listen:
            return f"udpout://{self.host}:{self.port}"
        return f"udpin://{self.host}:{self.port}"


def open_transport(url: str) -> Transport:
    """Open the vehicle side of ``url`` (see the module docstring)."""
    scheme, host, port = parse_url(url)
    try:
        if scheme == "tcpin":
            return TcpInTransport(host, port)
        if scheme == "tcp":
            return TcpOutTransport(host, port)
        return UdpTransport(host, port, listen=(scheme == "udpin"))
    except OSError as exc:
        raise ParameterError(f"connect {url!r}: cannot open the socket: {exc}") from exc
