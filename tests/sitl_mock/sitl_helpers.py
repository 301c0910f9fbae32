"""Mission builders and a small pymavlink client for the sitl_mock tests."""

from __future__ import annotations

import os
import select
import time
from collections import deque
from typing import Any

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink
from support.mission_items import Item, offset

from sitl_mock.streams import requested_by_a_gcs

__all__ = ["HOME", "Client", "Item", "delivery_items", "encode", "offset"]

HOME = (45.0, 7.6, 250.0)


def delivery_items(
    stops: list[tuple[float, float]],
    home: tuple[float, float],
    alt_m: float,
    speed_mps: float,
    autopilot: str,
    delay_s: float = 1.0,
) -> list[Item]:
    """Land-and-release at each stop, then back home: len(stops) + 1 legs (pattern A).

    ArduPilot: a NAV_TAKEOFF starts every leg. PX4 (which rejects a mission with a second
    take-off): later legs start with a NAV_WAYPOINT over the stop at cruise height.
    """
    rel = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    mf = mavlink.MAV_FRAME_MISSION
    items: list[Item] = []
    if autopilot == "ardupilot":
        items.append(Item(0, mavlink.MAV_CMD_NAV_WAYPOINT, lat=home[0], lon=home[1]))
    for leg, (lat, lon) in enumerate([*stops, home]):
        if leg == 0 or autopilot == "ardupilot":
            items.append(Item(rel, mavlink.MAV_CMD_NAV_TAKEOFF, z=alt_m))
        else:  # PX4 refuses a second take-off: climb over the stop at cruise height instead
            prev = stops[leg - 1]
            items.append(Item(rel, mavlink.MAV_CMD_NAV_WAYPOINT, lat=prev[0], lon=prev[1], z=alt_m))
        items.append(Item(mf, mavlink.MAV_CMD_DO_CHANGE_SPEED, 1, speed_mps, -1))
        items.append(Item(rel, mavlink.MAV_CMD_NAV_WAYPOINT, lat=lat, lon=lon, z=alt_m))
        items.append(Item(rel, mavlink.MAV_CMD_NAV_LAND, lat=lat, lon=lon))
        if (lat, lon) != home:
            items.append(Item(mf, mavlink.MAV_CMD_DO_GRIPPER, 1, 0))
            items.append(Item(mf, mavlink.MAV_CMD_NAV_DELAY, delay_s, -1, -1, -1))
    return items


#: MISSION_ITEM_INT's fields after target_system and target_component, in wire order.
ITEM_INT_FIELDS = ("seq", "frame", "command", "current", "autocontinue", "param1", "param2",
                   "param3", "param4", "x", "y", "z", "mission_type")  # fmt: skip


def item_int_args(
    fields: dict[str, Any], target: tuple[int, int] = (1, 1), **changes: Any
) -> tuple[Any, ...]:
    """Positional arguments of ``mission_item_int_send`` (or the message class) for one item's
    fields (:func:`encode`) sent to ``target``, with ``changes`` (e.g. ``z=...``) applied."""
    f = {**fields, **changes}
    return (*target, *(f[k] for k in ITEM_INT_FIELDS))


def encode(items: list[Item]) -> list[dict[str, Any]]:
    """MISSION_ITEM_INT fields per item; exactly one current=1 (seq 0)."""
    out = []
    for seq, it in enumerate(items):
        out.append(
            {
                "seq": seq,
                "frame": it.frame,
                "command": it.command,
                "current": int(seq == 0),
                "autocontinue": 1,
                "param1": float(it.p1),
                "param2": float(it.p2),
                "param3": float(it.p3),
                "param4": float(it.p4),
                "x": round(it.lat * 1e7),
                "y": round(it.lon * 1e7),
                "z": float(it.z),
                "mission_type": 0,
            }
        )
    return out


class Client:
    """A pymavlink GCS with one receive loop feeding per-type queues (see reference §7)."""

    def __init__(self, url: str, sysid: int = 245, compid: int = 190) -> None:
        self.conn = mavutil.mavlink_connection(
            url, source_system=sysid, source_component=compid, autoreconnect=False
        )
        self.queues: dict[str, deque[Any]] = {}
        self.target = (1, 1)

    def close(self) -> None:
        self.conn.close()

    def pump(self, timeout_s: float = 0.0, until_any: bool = False) -> None:
        """Read messages for ``timeout_s`` (or until one arrives, with ``until_any``)."""
        deadline = time.monotonic() + timeout_s
        got = False
        n = 0
        while True:
            msg = self.conn.recv_msg()
            if msg is not None:
                if msg.get_type() != "BAD_DATA":
                    self.queues.setdefault(msg.get_type(), deque()).append(msg)
                got = True
                n += 1
                # a real PX4 streams without pause: stop after a batch (until_any) or, past the
                # deadline, after 1000 messages; otherwise read what is buffered
                if until_any and n >= 50:
                    return
                if n >= 1000 and time.monotonic() >= deadline:
                    return
                continue
            if time.monotonic() >= deadline or (until_any and got):
                return
            self._select(deadline - time.monotonic())

    def _select(self, timeout_s: float) -> None:
        fd = getattr(self.conn, "fd", None)
        if fd is None:
            time.sleep(min(max(timeout_s, 0.0), 0.002))
            return
        try:
            select.select([fd], [], [], min(max(timeout_s, 0.0), 0.05))
        except (OSError, ValueError):
            time.sleep(0.001)

    def wait(self, mtype: str | tuple[str, ...], timeout_s: float = 5.0, cond: Any = None) -> Any:
        types = (mtype,) if isinstance(mtype, str) else mtype
        deadline = time.monotonic() + timeout_s
        while True:
            for t in types:
                q = self.queues.get(t)
                while q:
                    m = q.popleft()
                    if cond is None or cond(m):
                        return m
            if time.monotonic() > deadline:
                raise TimeoutError(f"no {types} within {timeout_s} s")
            self.pump(min(0.05, max(deadline - time.monotonic(), 0.0)), until_any=True)

    def drain(self, mtype: str) -> list[Any]:
        self.pump(0.0)
        q = self.queues.pop(mtype, deque())
        return list(q)

    def heartbeat(self, timeout_s: float = 5.0) -> Any:
        self.conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        hb = self.wait("HEARTBEAT", timeout_s)
        self.target = (hb.get_srcSystem(), hb.get_srcComponent())
        if hb.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA:
            self.request_streams()  # ArduPilot streams nothing until asked, as a GCS does
        return hb

    def request_streams(self) -> None:
        """Ask for the telemetry a ground station asks for (SET_MESSAGE_INTERVAL, no ACK wait):
        the ArduPilot column of :data:`sitl_mock.streams.DEFAULT_RATES_S`."""
        for mid, interval_s in requested_by_a_gcs("ardupilot").items():
            self.conn.mav.command_long_send(
                self.target[0],
                self.target[1],
                mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                0,
                mid,
                interval_s * 1e6,
                0,
                0,
                0,
                0,
                0,
            )

    def command(self, cmd: int, *params: float, timeout_s: float = 3.0) -> Any:
        p = [*params, *([0.0] * (7 - len(params)))]
        self.conn.mav.command_long_send(self.target[0], self.target[1], cmd, 0, *p)
        return self.wait("COMMAND_ACK", timeout_s, cond=lambda m: m.command == cmd)

    def set_param(self, name: str, value: float, ptype: int = mavlink.MAV_PARAM_TYPE_REAL32) -> Any:
        self.conn.mav.param_set_send(self.target[0], self.target[1], name.encode(), value, ptype)
        return self.wait("PARAM_VALUE", 3.0, cond=lambda m: m.param_id == name)

    def upload(
        self,
        fields: list[dict[str, Any]],
        timeout_s: float = 10.0,
        tolerate: tuple[int, ...] = (),
    ) -> tuple[int, list[str]]:
        """Upload; answer MISSION_REQUEST and MISSION_REQUEST_INT with MISSION_ITEM_INT.

        Returns (final MISSION_ACK type, list of request message types seen).
        """
        self.drain("MISSION_ACK")
        seen: list[str] = []
        self.conn.mav.mission_count_send(self.target[0], self.target[1], len(fields), 0)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            m = self.wait(
                ("MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"),
                deadline - time.monotonic(),
            )
            if m.get_type() == "MISSION_ACK":
                if m.type in tolerate:  # e.g. ArduPilot NACKs a duplicate and goes on
                    continue
                return m.type, seen
            if m.target_system != self.conn.mav.srcSystem:
                continue  # a request for another GCS (e.g. a second uploader)
            seen.append(m.get_type())
            f = fields[m.seq]
            self.conn.mav.mission_item_int_send(*item_int_args(f, self.target))
        raise TimeoutError("upload did not finish")

    def download(self, timeout_s: float = 5.0) -> list[Any]:
        self.drain("MISSION_COUNT")
        self.conn.mav.mission_request_list_send(self.target[0], self.target[1], 0)
        n = self.wait("MISSION_COUNT", timeout_s).count
        items = []
        for seq in range(n):
            self.conn.mav.mission_request_int_send(self.target[0], self.target[1], seq, 0)
            items.append(self.wait("MISSION_ITEM_INT", timeout_s, cond=lambda m, s=seq: m.seq == s))
        self.conn.mav.mission_ack_send(self.target[0], self.target[1], 0, 0)
        return items
