"""The vehicle under test of the conformance suite: sitl_mock or the real autopilot, one API.

Each test talks to the vehicle over one MAVLink link only (the one socplan would use), through
:class:`Link`: a threaded recorder (:class:`real_autopilot.observer.Observer` without its stream
requests) plus commands, parameters and the mission protocol. So the same test function runs
unchanged on ``mock-ardupilot`` / ``real-ardupilot`` and ``mock-px4`` / ``real-px4``; times are
the vehicle's own (``time_boot_ms``, simulated seconds), never wall time.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

from pymavlink.dialects.v20 import common as mavlink
from real_autopilot.observer import Observer
from support.mission_items import Item

#: Messages a real PX4 streams at tens of Hz on its API link that no test needs (turned off
#: so that a loaded 2-core machine keeps up; sitl_mock refuses them, harmlessly).
PX4_FIREHOSE = (30, 31, 32, 36, 65, 83, 85, 105, 331, 106)

AP_MODES = {"STABILIZE": 0, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6, "LAND": 9}
PX4_MODES = {
    "HOLD": (4, 3),
    "AUTO": (4, 4),
    "MISSION": (4, 4),
    "RTL": (4, 5),
    "LAND": (4, 6),
    "TAKEOFF": (4, 2),
    "POSCTL": (3, 0),
}


class Link:
    """One MAVLink link to the vehicle under test (see the module doc)."""

    def __init__(self, url: str, kind: str, sysid: int, speedup: float) -> None:
        self.kind = kind
        self.sysid = sysid
        self.speedup = speedup
        self.obs = Observer(url, target=(sysid, 1), sysid=246, request_streams=False)
        self.obs.wait_heartbeat(30.0)
        if kind == "px4":
            for mid in PX4_FIREHOSE:
                self.send_command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mid, -1)

    def close(self) -> None:
        self.obs.close()

    # -- time ------------------------------------------------------------------------------
    def boot_s(self) -> float:
        """The vehicle's clock [simulated s] from the last time_boot_ms it sent."""
        return self.obs._boot_ms / 1000.0

    def wall_for(self, sim_s: float, margin_s: float = 15.0) -> float:
        """A wall-clock budget [s] for ``sim_s`` simulated seconds: 5x the nominal wall time
        plus a margin, because on a loaded machine the simulators (PX4's lockstep SIH above
        all) fall behind their nominal speed-up. Only an upper bound: no test waits it out."""
        return sim_s / self.speedup * 5.0 + margin_s

    # -- commands ---------------------------------------------------------------------------
    def send_command(self, cmd: int, *params: float) -> None:
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        self.obs.send(lambda mav: mav.command_long_send(self.sysid, 1, cmd, 0, *p))

    def command(self, cmd: int, *params: float, timeout_s: float = 5.0) -> int:
        """COMMAND_LONG and its COMMAND_ACK result (retried once per second)."""
        t0 = time.monotonic()
        deadline = t0 + timeout_s
        while True:
            self.send_command(cmd, *params)
            try:
                ack = self.obs.wait_message(
                    "COMMAND_ACK",
                    min(1.0, max(deadline - time.monotonic(), 0.05)),
                    since=t0,
                    cond=lambda m: m.command == cmd,
                )
                return int(ack.result)
            except TimeoutError:
                if time.monotonic() >= deadline:
                    raise

    def set_mode(self, name: str) -> int:
        if self.kind == "ardupilot":
            return self.command(mavlink.MAV_CMD_DO_SET_MODE, 1, AP_MODES[name])
        main, sub = PX4_MODES[name]
        return self.command(mavlink.MAV_CMD_DO_SET_MODE, 1, main, sub)

    def arm(self, timeout_s: float = 30.0) -> int:
        """Arm, retrying while the vehicle is not ready yet; the last result."""
        deadline = time.monotonic() + timeout_s
        while True:
            result = self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            if result == mavlink.MAV_RESULT_ACCEPTED or time.monotonic() >= deadline:
                return result
            time.sleep(0.5)

    def arm_once(self) -> int:
        return self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)

    def set_param(self, name: str, value: float, timeout_s: float = 10.0) -> float:
        """PARAM_SET (REAL32): the value the vehicle answers with."""
        ptype = mavlink.MAV_PARAM_TYPE_REAL32
        return self._param_exchange(
            lambda mav: mav.param_set_send(self.sysid, 1, name.encode(), float(value), ptype),
            name,
            timeout_s,
        )

    def get_param(self, name: str, timeout_s: float = 10.0) -> float:
        """PARAM_REQUEST_READ: the vehicle's value of ``name``."""
        return self._param_exchange(
            lambda mav: mav.param_request_read_send(self.sysid, 1, name.encode(), -1),
            name,
            timeout_s,
        )

    def _param_exchange(self, send: Callable[[Any], None], name: str, timeout_s: float) -> float:
        """``send`` once a second until a PARAM_VALUE for ``name`` arrives (or ``timeout_s``)."""
        t0 = time.monotonic()
        deadline = t0 + timeout_s
        while True:
            self.obs.send(send)
            try:
                msg = self.obs.wait_message(
                    "PARAM_VALUE", 1.0, since=t0, cond=lambda m: m.param_id == name
                )
                return float(msg.param_value)
            except TimeoutError:
                if time.monotonic() >= deadline:
                    raise

    def request(self, msg_id: int, interval_s: float) -> int:
        """SET_MESSAGE_INTERVAL [vehicle s]; the command result."""
        return self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval_s * 1e6)

    def request_flight_streams(self) -> None:
        for mid, iv in (
            (mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 0.2),
            (mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 0.5),
            (mavlink.MAVLINK_MSG_ID_MISSION_CURRENT, 0.5),
            (mavlink.MAVLINK_MSG_ID_SYS_STATUS, 0.5),
            (mavlink.MAVLINK_MSG_ID_BATTERY_STATUS, 0.5),
            (mavlink.MAVLINK_MSG_ID_SYSTEM_TIME, 1.0),
            (mavlink.MAVLINK_MSG_ID_HOME_POSITION, 1.0),
        ):
            self.request(mid, iv)

    def start_mission(self) -> None:
        """Arm and start the uploaded mission the way a ground station does on each stack."""
        if self.kind == "ardupilot":
            assert self.set_mode("GUIDED") == 0
            assert self.arm() == 0
            assert self.set_mode("AUTO") == 0
            assert self.command(mavlink.MAV_CMD_MISSION_START, 0, 0) == 0
        else:
            assert self.set_mode("MISSION") == 0
            assert self.arm() == 0

    def wait_disarmed(self, sim_s: float, since: float) -> Any:
        """The first disarm at or after wall time ``since`` within ``sim_s`` vehicle seconds."""
        return self.obs.wait_disarmed(self.wall_for(sim_s), since=since)

    # -- mission protocol --------------------------------------------------------------------
    def upload(self, items: list[Item], timeout_s: float = 30.0) -> int:
        """Upload as MISSION_ITEM_INT (ArduPilot: item 0 must be home); the MISSION_ACK type."""
        t0 = time.monotonic()
        ts = self.sysid
        self.obs.send(lambda mav: mav.mission_count_send(ts, 1, len(items), 0))
        deadline = t0 + timeout_s
        answered: set[int] = set()
        since = t0
        while time.monotonic() < deadline:
            msg = self.obs.wait_message(
                ("MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"),
                max(deadline - time.monotonic(), 0.05),
                since=since,
                cond=lambda m: getattr(m, "target_system", 246) == 246,
            )
            since = time.monotonic()
            if msg.get_type() == "MISSION_ACK":
                if msg.type == mavlink.MAV_MISSION_INVALID_SEQUENCE:
                    continue  # ArduPilot NACKs a resent item and goes on
                return int(msg.type)
            it, seq = items[msg.seq], msg.seq
            answered.add(seq)
            self.obs.send(
                lambda mav, it=it, seq=seq: mav.mission_item_int_send(
                    ts,
                    1,
                    seq,
                    it.frame,
                    it.command,
                    int(seq == 0),
                    1,
                    it.p1,
                    it.p2,
                    it.p3,
                    it.p4,
                    round(it.lat * 1e7),
                    round(it.lon * 1e7),
                    it.z,
                    0,
                )
            )
        raise TimeoutError("mission upload did not finish")

    def download(self, timeout_s: float = 20.0) -> list[Any]:
        t0 = time.monotonic()
        ts = self.sysid
        self.obs.send(lambda mav: mav.mission_request_list_send(ts, 1, 0))
        n = self.obs.wait_message("MISSION_COUNT", timeout_s, since=t0).count
        out = []
        for seq in range(n):
            t1 = time.monotonic()
            for _ in range(5):
                self.obs.send(lambda mav, seq=seq: mav.mission_request_int_send(ts, 1, seq, 0))
                try:
                    out.append(
                        self.obs.wait_message(
                            "MISSION_ITEM_INT", 1.0, since=t1, cond=lambda m, s=seq: m.seq == s
                        )
                    )
                    break
                except TimeoutError:
                    continue
            else:
                raise TimeoutError(f"no MISSION_ITEM_INT {seq}")
        self.obs.send(lambda mav: mav.mission_ack_send(ts, 1, 0, 0))
        return out

    # -- state -----------------------------------------------------------------------------------
    def home(self, timeout_s: float = 10.0) -> tuple[float, float, float]:
        t0 = time.monotonic()
        self.send_command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_HOME_POSITION)
        self.obs.wait_for(
            lambda s: any(e.kind == "home" and e.t >= t0 for e in s.events) or s.home,
            timeout_s,
            "HOME_POSITION",
        )
        home = self.obs.home()
        assert home is not None
        return home

    def utc_s(self, timeout_s: float = 10.0) -> float:
        """The vehicle's UTC [s] (SYSTEM_TIME.time_unix_usec), fresh."""
        t0 = time.monotonic()
        self.send_command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_SYSTEM_TIME)
        msg = self.obs.wait_message("SYSTEM_TIME", timeout_s, since=t0)
        return float(msg.time_unix_usec) / 1e6


@contextmanager
def opened(url: str, kind: str, sysid: int, speedup: float) -> Iterator[Link]:
    link = Link(url, kind, sysid, speedup)
    try:
        yield link
    finally:
        link.close()
