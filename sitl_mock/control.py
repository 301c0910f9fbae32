"""Flight controllers and mission execution of the simulated vehicle."""

from __future__ import annotations

import math
from collections.abc import Generator, Iterator
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from sitl_mock import mission as mis
from sitl_mock.flight import Brake, Fall, GoTo, Primitive, Wait
from sitl_mock.mission import MissionItem
from sitl_mock.vehicle_state import (
    IN_AIR,
    LANDING,
    ON_GROUND,
    TAKEOFF,
    _nan_to,
)


class FlightControl:
    """A mixin of :class:`sitl_mock.vehicle.SimVehicle` (see the module doc)."""

    # ================================================================== controllers
    def _limits_auto(self) -> tuple[float, float, float, float, float]:
        return self.pers.limits_auto(self)

    def _limits_takeoff(self) -> tuple[float, float, float, float, float]:
        return self.pers.limits_takeoff(self, self._limits_auto())

    def _limits_rtl(self) -> tuple[float, float, float, float, float]:
        return self.pers.limits_rtl(self, self._limits_auto())

    def _ground_gen(self) -> Iterator[Primitive]:
        while True:
            yield Wait(math.inf)

    def _hold_gen(self) -> Iterator[Primitive]:
        self.body.groundspeed_mps = 0.0
        yield Wait(math.inf)

    def _default_gen(self) -> Iterator[Primitive]:
        return self._ground_gen() if self.landed_state == ON_GROUND else self._hold_gen()

    def _climb_to(self, alt_m: float, limits: Any) -> Iterator[Primitive]:
        b = self.body
        if self.landed_state == ON_GROUND and alt_m > 0:
            self.landed_state = TAKEOFF
            self._event("takeoff", f"to {alt_m:.1f} m")
        yield GoTo(b.lat_deg, b.lon_deg, alt_m, limits)
        if self.landed_state in (TAKEOFF, ON_GROUND) and self.body.alt_m > 0:
            self.landed_state = IN_AIR

    def _descend_land(self) -> Iterator[Primitive]:
        """Descend to the ground at the personality's landing speeds; returns on touchdown."""
        self.landed_state = LANDING
        high, low_alt, final = self.pers.landing_speeds(self)
        b = self.body
        vh, up, _dn, ah, az = self._limits_auto()
        if b.alt_m > low_alt:
            yield GoTo(b.lat_deg, b.lon_deg, low_alt, lambda: (vh, up, high, ah, az))
        yield GoTo(b.lat_deg, b.lon_deg, 0.0, lambda: (vh, up, final, ah, az))
        self.landed_state = ON_GROUND
        self.body.climb_mps = 0.0
        self._landed_since = self.sim_time_s
        self._event("landed", f"at {b.lat_deg:.7f}, {b.lon_deg:.7f}")

    def _land_gen(self) -> Iterator[Primitive]:
        if self.landed_state != ON_GROUND:
            yield from self._descend_land()
        self._disarm("landed")

    def _rtl_gen(self) -> Iterator[Primitive]:
        if self.landed_state == ON_GROUND:
            self._disarm("RTL on the ground")
            return
        # brake to a stop on the course flown (real ArduCopter and PX4 overshoot 12-15 m from
        # 8 m/s before they turn), climb to the return height, come home, hold, land
        yield Brake(self._limits_rtl)
        rtl_alt = self.pers.rtl_alt_m(self)
        if self.body.alt_m < rtl_alt:
            yield from self._climb_to(rtl_alt, self._limits_rtl)
        yield GoTo(
            self.home[0],
            self.home[1],
            max(self.body.alt_m, rtl_alt),
            self._limits_rtl,
        )
        hold_s, hold_alt = self.pers.rtl_over_home(self)
        if 0.0 <= hold_alt < self.body.alt_m:
            yield GoTo(self.home[0], self.home[1], hold_alt, self._limits_rtl)
        if hold_s > 0:
            yield Wait(hold_s)
        yield from self._descend_land()
        self._disarm("RTL complete")

    def _takeoff_mode_gen(self, alt_m: float) -> Iterator[Primitive]:
        yield from self._climb_to(alt_m, self._limits_takeoff)
        if self.pers.takeoff_mode_done(self):
            return
        yield Wait(math.inf)

    def _guided_goto_gen(self, lat: float, lon: float, alt: float) -> Iterator[Primitive]:
        yield GoTo(lat, lon, alt, self._limits_auto)
        yield Wait(math.inf)

    def _fall_gen(self) -> Iterator[Primitive]:
        self.landed_state = IN_AIR
        yield Fall()
        impact = -self.body.climb_mps
        self.body.climb_mps = 0.0
        self.landed_state = ON_GROUND
        self.crashed = True
        self._event(
            "crash", f"impact {impact:.1f} m/s at {self.body.lat_deg:.7f}, {self.body.lon_deg:.7f}"
        )
        self._send_statustext(mavlink.MAV_SEVERITY_EMERGENCY, f"Crash: impact {impact:.1f} m/s")
        self.armed = False
        self.auto_armed = False
        self._event("disarmed", "crash")
        self._set_ctrl(self._ground_gen())

    # ================================================================== mission execution
    def _first_seq(self) -> int:
        return self.pers.first_seq

    def _n_items(self) -> int:
        """Items in the stored mission, home included where the autopilot stores it."""
        return len(self.mission)

    def _mission_gen(self) -> Iterator[Primitive]:
        self.mission_state = mavlink.MISSION_STATE_ACTIVE
        self._mission_ran = True
        while True:
            if self.pers.waits_for_mission_start(self):
                if self.landed_state == ON_GROUND:
                    yield Wait(self.config.dt_s)  # armed in AUTO, waiting for MISSION_START
                    continue
                self.auto_armed = True
            idx = self.mission_seq
            if idx < self._first_seq():
                idx = self._first_seq()
                self._set_current(idx)
            if idx >= self._n_items():
                self._mission_complete()
                return
            item = self.mission[idx]
            result = yield from self._exec_item(item)
            if self._ctrl is not self._mission_running:  # mode changed inside the item
                return
            if result == "stop":
                return
            self._item_reached(idx)
            if result == "jump":
                continue
            if self.mission_seq == idx:
                self._set_current(idx + 1)

    @property
    def _mission_running(self) -> Iterator[Primitive] | None:
        return self._mission_ctrl

    def _start_mission_ctrl(self) -> None:
        gen = self._mission_gen()
        self._mission_ctrl = gen
        self._set_ctrl(gen)

    def _item_alt(self, item: MissionItem) -> float:
        if item.frame in (0, 5):  # AMSL
            return item.z - self.home[2]
        return item.z  # relative (3, 6) and terrain (10, 11: flat terrain at home)

    def _item_target(self, item: MissionItem) -> tuple[float, float]:
        if item.x == 0 and item.y == 0:
            return self.body.lat_deg, self.body.lon_deg
        return item.lat_deg, item.lon_deg

    def _exec_item(self, item: MissionItem) -> Generator[Primitive, None, str]:
        cmd = item.command
        if cmd == mis.NAV_TAKEOFF:
            alt = self.pers.takeoff_item_alt(self, self._item_alt(item))
            if self.body.alt_m < alt - 0.01:
                yield from self._climb_to(alt, self._limits_takeoff)
            self.landed_state = IN_AIR
        elif cmd in (mis.NAV_WAYPOINT, mis.NAV_LOITER_TIME):
            lat, lon = self._item_target(item)
            if self.landed_state == ON_GROUND:
                climb = self.pers.ground_waypoint_alt(self, self._item_alt(item))
                yield from self._climb_to(climb, self._limits_takeoff)
            yield GoTo(lat, lon, self._item_alt(item), self._limits_auto)
            hold = _nan_to(item.param1, 0.0)
            if hold > 0:
                yield Wait(hold)
        elif cmd == mis.NAV_LAND:
            if self.landed_state != ON_GROUND:
                if not (item.x == 0 and item.y == 0):
                    yield GoTo(item.lat_deg, item.lon_deg, self.body.alt_m, self._limits_auto)
                yield from self._descend_land()
            return (yield from self._after_land(item))
        elif cmd == mis.NAV_RETURN_TO_LAUNCH:
            rtl_alt = self.pers.rtl_alt_m(self)
            if self.landed_state != ON_GROUND:
                if self.body.alt_m < rtl_alt:
                    yield from self._climb_to(rtl_alt, self._limits_rtl)
                yield GoTo(
                    self.home[0], self.home[1], max(self.body.alt_m, rtl_alt), self._limits_rtl
                )
                yield from self._descend_land()
            return (yield from self._after_land(item))
        elif cmd == mis.NAV_DELAY:
            delay = self.pers.nav_delay_s(self, item)
            if delay > 0:
                yield Wait(delay)
        elif cmd == mis.NAV_PAYLOAD_PLACE and self.pers.payload_place:
            yield from self._payload_place(item)
        elif cmd == mis.DO_CHANGE_SPEED:
            self._do_change_speed(item.param1, item.param2)
        elif cmd == mis.DO_GRIPPER:
            self._do_gripper(item.param2)
        elif cmd == mis.DO_JUMP:
            target, repeat = int(_nan_to(item.param1, 0)), int(_nan_to(item.param2, 0))
            done = self._jump_counts.get(item.seq, 0)
            if (repeat < 0 or done < repeat) and 0 <= target < self._n_items():
                self._jump_counts[item.seq] = done + 1
                self._set_current(target)
                return "jump"
        else:
            self._event("item_skipped", f"seq {item.seq} command {cmd} not simulated")
        return "next"

    def _after_land(self, item: MissionItem) -> Generator[Primitive, None, str]:
        """What each stack does once a mission LAND/RTL item has touched down."""
        if False:  # pragma: no cover - makes this a generator
            yield Wait(0.0)
        return self.pers.after_land(self, item)

    def _takeoff_next(self, seq: int) -> bool:
        """AP_Mission::is_takeoff_next: the next nav command (skipping DO/DELAY) is a takeoff."""
        for it in self.mission[seq + 1 : seq + 17]:
            if it.command in (mis.NAV_DELAY, mis.DO_AUX_FUNCTION) or not mis.is_nav(it.command):
                continue
            return it.command in (mis.NAV_TAKEOFF, mavlink.MAV_CMD_NAV_VTOL_TAKEOFF)
        return False

    def _payload_place(self, item: MissionItem) -> Iterator[Primitive]:
        lat, lon = self._item_target(item)
        start_alt = self.body.alt_m if self._item_alt(item) <= 0 else self._item_alt(item)
        yield GoTo(lat, lon, start_alt, self._limits_auto)
        max_descent = _nan_to(item.param1, 0.0)
        dn = (self.params["PLDP_SPEED_DN"] or self.params["LAND_SPEED"]) / 100.0
        vh, up, _dn, ah, az = self._limits_auto()
        touch_alt = 0.0  # the parcel hangs just below the airframe (assumption: no line)
        floor = max(touch_alt, start_alt - max_descent) if max_descent > 0 else touch_alt
        yield GoTo(lat, lon, max(floor, 0.5), lambda: (vh, up, dn, ah, az))
        if floor <= touch_alt + 1e-6:
            self._do_gripper(0)
            delay = self.params["PLDP_DELAY"]
            if delay > 0:
                yield Wait(delay)
        else:
            self._event("payload_place_aborted", "no touchdown within max descent")
        yield GoTo(lat, lon, start_alt, self._limits_auto)

    def _do_change_speed(self, speed_type: float, speed: float) -> None:
        st, v = int(_nan_to(speed_type, 1)), _nan_to(speed, -1.0)
        if v == -2.0:  # back to the parameter default
            v_set: float | None = None
        elif v > 0:
            v_set = v
        else:
            return  # ArduCopter ignores the item unless speed > 0 (mode_auto.cpp)
        if st in (0, 1):
            self._speed_override_h = v_set
        elif st == 2:
            self._speed_override_up = v_set
        elif st == 3:
            self._speed_override_dn = v_set
        self._event("speed", f"type {st} -> {v_set}")

    def _do_gripper(self, action: float) -> None:
        a = int(_nan_to(action, 0))
        if a == mavlink.GRIPPER_ACTION_RELEASE:
            if self.payload_kg > 0:
                self._event(
                    "payload_released",
                    f"{self.payload_kg:.3f} kg at "
                    f"{self.body.lat_deg:.7f}, {self.body.lon_deg:.7f}, "
                    f"alt {self.body.alt_m:.1f} m",
                )
            self._set_payload(0.0, "gripper release")
        elif a == mavlink.GRIPPER_ACTION_GRAB:
            mass = self._load_queue.pop(0) if self._load_queue else self.payload_kg
            self._set_payload(mass, "gripper grab")

    def _set_payload(self, kg: float, why: str) -> None:
        self.payload_kg = float(kg)
        self.params.set("SIM_PLD_KG", kg)
        self._event("payload", f"{kg:.3f} kg ({why})")

    def _item_reached(self, idx: int) -> None:
        assert self.endpoint is not None
        self._event("item_reached", str(idx))  # logged before the message goes out
        for _ in range(self.pers.item_reached_copies):
            self.endpoint.codec.mission_item_reached_send(idx)

    def _set_current(self, seq: int) -> None:
        changed = seq != self.mission_seq
        self.mission_seq = seq
        if changed:
            self._send_mission_current()

    def _mission_complete(self) -> None:
        self.mission_state = mavlink.MISSION_STATE_COMPLETE
        self._event("mission_complete", "")
        self._send_mission_current()
        self._mission_ctrl = None
        self.pers.mission_complete(self)

    def _auto_disarm_check(self) -> None:
        """Armed on the ground: the autopilot's auto-disarm (``Personality.auto_disarm_check``)."""
        if not self.armed or self.landed_state != ON_GROUND:
            return
        self.pers.auto_disarm_check(self)
