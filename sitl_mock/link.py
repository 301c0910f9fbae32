"""The vehicle's MAVLink 2 endpoint: pymavlink codec on a transport, with injectable faults.

Outgoing messages are packed by one ``pymavlink`` MAVLink 2 codec (one sequence counter, as on
a real link: a dropped packet still uses up its sequence number). Incoming bytes are parsed
per peer, so two TCP clients never corrupt each other's frames; frames with a bad CRC are
discarded by the parser, as an autopilot does.
"""

from __future__ import annotations

import random
import select
import threading
import time
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.config import FaultConfig
from sitl_mock.transport import Peer, Transport


@dataclass
class LinkFaults:
    """Mutable fault state (the run-time copy of :class:`FaultConfig`)."""

    loss_in_frac: float = 0.0
    loss_out_frac: float = 0.0
    duplicate_frac: float = 0.0
    delay_frac: float = 0.0
    delay_s: float = 0.0
    corrupt_frac: float = 0.0
    blackouts_s: list[tuple[float, float]] = field(default_factory=list)
    link_drops_s: list[tuple[float, float]] = field(default_factory=list)

    @classmethod
    def from_config(cls, cfg: FaultConfig) -> LinkFaults:
        return cls(
            loss_in_frac=cfg.loss_in_frac,
            loss_out_frac=cfg.loss_out_frac,
            duplicate_frac=cfg.duplicate_frac,
            delay_frac=cfg.delay_frac,
            delay_s=cfg.delay_s,
            corrupt_frac=cfg.corrupt_frac,
            blackouts_s=[tuple(w) for w in cfg.blackouts_s],  # type: ignore[misc]
            link_drops_s=[tuple(w) for w in cfg.link_drops_s],  # type: ignore[misc]
        )

    @staticmethod
    def _inside(windows: list[tuple[float, float]], t: float) -> bool:
        return any(a <= t < b for a, b in windows)

    def link_down(self, t: float) -> bool:
        return self._inside(self.link_drops_s, t)

    def blackout(self, t: float) -> bool:
        return self._inside(self.blackouts_s, t)


class _Writer:
    """File-like object handed to the codec; applies the outgoing faults."""

    def __init__(self, endpoint: Endpoint) -> None:
        self._ep = endpoint

    def write(self, buf: bytes) -> None:
        self._ep._write(bytes(buf))


class Endpoint:
    """MAVLink endpoint of the vehicle (system id ``system_id``, component 1).

    Parameters
    ----------
    transport
        An opened :class:`~sitl_mock.transport.Transport`.
    system_id
        MAVLink system id of the vehicle.
    faults
        Fault state shared with the vehicle (mutated by ``SimVehicle.inject``).
    seed
        Seed of the fault random generator.
    """

    def __init__(
        self, transport: Transport, system_id: int, faults: LinkFaults, seed: int = 0
    ) -> None:
        self.transport = transport
        self.faults = faults
        self.codec = mavlink.MAVLink(_Writer(self), srcSystem=system_id, srcComponent=1)
        self._parsers: dict[Any, mavlink.MAVLink] = {}
        self._rng = random.Random(seed)
        self._delayed: list[tuple[float, bytes]] = []
        self._lock = threading.Lock()
        self.sim_time_s = 0.0
        self.stats = {"sent": 0, "dropped_out": 0, "received": 0, "dropped_in": 0, "bad_crc": 0}

    # ------------------------------------------------------------------ outgoing
    def _write(self, buf: bytes) -> None:
        f = self.faults
        t = self.sim_time_s
        if f.link_down(t) or f.blackout(t) or self._rng.random() < f.loss_out_frac:
            self.stats["dropped_out"] += 1
            return
        if f.corrupt_frac and self._rng.random() < f.corrupt_frac and len(buf) > 10:
            i = self._rng.randrange(10, len(buf))
            buf = buf[:i] + bytes([buf[i] ^ 0x5A]) + buf[i + 1 :]
        copies = 2 if (f.duplicate_frac and self._rng.random() < f.duplicate_frac) else 1
        if f.delay_frac and f.delay_s > 0 and self._rng.random() < f.delay_frac:
            due = time.monotonic() + f.delay_s
            self._delayed.extend((due, buf) for _ in range(copies))
            return
        for _ in range(copies):
            self.transport.send(buf)
            self.stats["sent"] += 1

    def flush_delayed(self) -> None:
        if not self._delayed:
            return
        now = time.monotonic()
        due = [b for t, b in self._delayed if t <= now]
        self._delayed = [(t, b) for t, b in self._delayed if t > now]
        for buf in due:
            self.transport.send(buf)
            self.stats["sent"] += 1

    # ------------------------------------------------------------------ incoming
    def wait_readable(self, timeout_s: float) -> None:
        socks = self.transport.sockets()
        if not socks:
            time.sleep(max(0.0, min(timeout_s, 0.05)))
            return
        try:
            select.select(socks, [], [], max(0.0, timeout_s))
        except (OSError, ValueError):
            time.sleep(0.001)

    def receive(self) -> list[Any]:
        """All complete messages that have arrived (after the incoming faults)."""
        out: list[Any] = []
        for peer, data in self.transport.recv():
            parser = self._parser(peer)
            try:
                msgs = parser.parse_buffer(data) or []
            except mavlink.MAVError:
                self.stats["bad_crc"] += 1
                continue
            for msg in msgs:
                if msg.get_type() == "BAD_DATA":
                    self.stats["bad_crc"] += 1
                    continue
                self.stats["received"] += 1
                f = self.faults
                if f.link_down(self.sim_time_s) or self._rng.random() < f.loss_in_frac:
                    self.stats["dropped_in"] += 1
                    continue
                out.append(msg)
                if f.duplicate_frac and self._rng.random() < f.duplicate_frac:
                    out.append(msg)
        return out

    def _parser(self, peer: Peer) -> mavlink.MAVLink:
        parser = self._parsers.get(peer)
        if parser is None:
            parser = mavlink.MAVLink(None)
            parser.robust_parsing = True
            if len(self._parsers) > 64:  # forget peers of closed connections
                self._parsers.clear()
            self._parsers[peer] = parser
        return parser

    def close(self) -> None:
        self.transport.close()
