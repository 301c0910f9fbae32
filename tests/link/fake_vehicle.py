"""A minimal scripted MAVLink vehicle for link protocol tests (not a simulator).

It answers the mission, command and parameter protocols over UDP loopback with either
personality's framing, and can drop packets or reject uploads, so the link's retry and error
paths are exercised deterministically. Flight and battery physics live in ``sitl_mock``.
"""

from __future__ import annotations

import abc
import os
import random
import threading
import time
from typing import Any, Self

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil


class PeerThread(abc.ABC):
    """A MAVLink peer (``conn``) run by one daemon thread (``_loop``, until ``_stop`` is set),
    as a context manager: the thread starts on entry; on exit it is stopped, joined (2 s at
    most) and the connection closed."""

    conn: Any

    def __init__(self) -> None:
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._loop, daemon=True)

    @abc.abstractmethod
    def _loop(self) -> None:
        """The peer's work, run on its thread until stopped."""

    def __enter__(self) -> Self:
        self._t.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._t.join(2.0)
        self.conn.close()


class FakeVehicle(PeerThread):
    def __init__(
        self,
        autopilot: str = "ardupilot",
        *,
        loss_frac: float = 0.0,
        reject_upload: int | None = None,
        battery: bool = True,
        seed: int = 1,
    ) -> None:
        self.autopilot = autopilot
        self.loss_frac = loss_frac
        self.reject_upload = reject_upload
        self.stale_nack = False  # NACK (INVALID_SEQUENCE) once before answering a list request
        self.battery = battery
        self.rng = random.Random(seed)
        self.conn = mavutil.mavlink_connection(
            "udpin:127.0.0.1:0", source_system=1, source_component=1
        )
        self.port = self.conn.port.getsockname()[1]
        self.mission: list[Any] = []
        self._incoming: list[Any] = []
        self._expect = 0
        self.armed = False
        self.custom_mode = 0
        self.params: dict[str, tuple[float, int]] = {
            "MIS_OPTIONS": (0.0, 4),
            "WPNAV_SPEED_UP": (250.0, 9),
        }
        self.received: list[str] = []
        super().__init__()

    @property
    def url(self) -> str:
        return f"udpout:127.0.0.1:{self.port}"

    def _send(self, method: str, *args: Any, **kw: Any) -> None:
        if self.conn.address_ready() if hasattr(self.conn, "address_ready") else True:
            if self.rng.random() < self.loss_frac:
                return
            try:
                getattr(self.conn.mav, method)(*args, **kw)
            except OSError:
                pass

    def _loop(self) -> None:
        ap = mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA if self.autopilot == "ardupilot" else 12
        next_tel = 0.0
        peer = False
        while not self._stop.is_set():
            now = time.monotonic()
            if peer and now >= next_tel:
                next_tel = now + 0.1
                base = 1 | (128 if self.armed else 0)
                self._send("heartbeat_send", 2, ap, base, self.custom_mode, 4)
                if self.battery:
                    self._send(
                        "battery_status_send",
                        0,
                        0,
                        1,
                        2500,
                        [4100, 4100, 4100] + [65535] * 7,
                        120,
                        50,
                        -1,
                        99,
                    )
            msg = self.conn.recv_match(blocking=True, timeout=0.02)
            if msg is None:
                continue
            peer = True
            if self.rng.random() < self.loss_frac:
                continue
            t = msg.get_type()
            self.received.append(t)
            if t == "MISSION_COUNT":
                if self.reject_upload is not None:
                    self._send("mission_ack_send", 255, 190, self.reject_upload, 0)
                    continue
                self._incoming = [None] * msg.count
                self._expect = 0
                self._request(0)
            elif t in ("MISSION_ITEM_INT", "MISSION_ITEM"):
                if msg.seq != self._expect:
                    if self.autopilot == "ardupilot":
                        self._send("mission_ack_send", 255, 190, 13, 0)  # INVALID_SEQUENCE
                    self._request(self._expect)
                    continue
                self._incoming[msg.seq] = msg
                self._expect += 1
                if self._expect < len(self._incoming):
                    self._request(self._expect)
                else:
                    self.mission = list(self._incoming)
                    if self.autopilot == "ardupilot" and self.mission:
                        self.mission[0].x, self.mission[0].y = 451234567, 76543210  # home rewritten
                    self._send("mission_ack_send", 255, 190, 0, 0)
            elif t == "MISSION_REQUEST_LIST":
                if self.stale_nack:  # a late NACK of an upload's duplicate item, then the count
                    self.stale_nack = False
                    self._send("mission_ack_send", 255, 190, 13, 0)
                self._send("mission_count_send", 255, 190, len(self.mission), 0)
            elif t in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
                if msg.seq < len(self.mission):
                    m = self.mission[msg.seq]
                    self._send(
                        "mission_item_int_send",
                        255,
                        190,
                        m.seq,
                        m.frame,
                        m.command,
                        m.current,
                        m.autocontinue,
                        m.param1,
                        m.param2,
                        m.param3,
                        m.param4,
                        m.x,
                        m.y,
                        m.z,
                        0,
                    )
            elif t == "COMMAND_LONG":
                result = 0
                if msg.command == 400:
                    self.armed = msg.param1 == 1
                elif msg.command == 176:
                    if self.autopilot == "ardupilot":
                        self.custom_mode = int(msg.param2)
                    else:
                        self.custom_mode = int(msg.param2) << 16 | int(msg.param3) << 24
                elif msg.command == 300 and not self.armed:
                    result = 4  # FAILED: ArduCopter accepts MISSION_START only armed
                elif msg.command not in (224, 511, 512):
                    result = 3
                self._send("command_ack_send", msg.command, result, 0, 0, 255, 190)
            elif t in ("PARAM_REQUEST_READ", "PARAM_SET"):
                name = msg.param_id
                if name not in self.params:
                    continue
                if t == "PARAM_SET":
                    self.params[name] = (float(msg.param_value), self.params[name][1])
                value, ptype = self.params[name]
                self._send("param_value_send", name.encode(), value, ptype, len(self.params), 0)

    def _request(self, seq: int) -> None:
        if self.autopilot == "ardupilot":
            self._send("mission_request_send", 255, 190, seq, 0)
        else:
            self._send("mission_request_int_send", 255, 190, seq, 0)
