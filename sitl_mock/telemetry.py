"""Outgoing telemetry of the simulated vehicle."""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.streams import streamable
from sitl_mock.vehicle_state import (
    ON_GROUND,
    SENSORS,
    UINT16_MAX,
)


class Telemetry:
    """A mixin of :class:`sitl_mock.vehicle.SimVehicle` (see the module doc)."""

    # ================================================================== telemetry
    def _streamable(self) -> set[int]:
        return streamable()

    def _telemetry(self) -> None:
        t = self.sim_time_s
        for mid, interval in list(self._intervals.items()):
            due = self._next_due.get(mid, 0.0)
            if t + 1e-9 >= due:
                self._send_message(mid)
                self._next_due[mid] = due + interval if due + interval > t else t + interval
        if self._param_stream:
            for name in self._param_stream[:20]:
                self._send_param(name)
            self._param_stream = self._param_stream[20:]

    def _base_mode(self) -> int:
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        kind = self._mode_info()[1]
        base |= self.pers.base_mode_flags(kind)
        if self.armed:
            base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        return int(base)

    def _system_status(self) -> int:
        if self.dead or self.crashed:
            return int(mavlink.MAV_STATE_EMERGENCY)
        if self._fs_level >= 2:
            return int(mavlink.MAV_STATE_CRITICAL)
        return int(mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY)

    def _charge_state(self) -> int:
        if self.dead:
            return int(mavlink.MAV_BATTERY_CHARGE_STATE_FAILED)
        levels: dict[int, int] = {
            0: mavlink.MAV_BATTERY_CHARGE_STATE_OK,
            1: mavlink.MAV_BATTERY_CHARGE_STATE_LOW,
            2: mavlink.MAV_BATTERY_CHARGE_STATE_CRITICAL,
            3: mavlink.MAV_BATTERY_CHARGE_STATE_EMERGENCY,
        }
        return int(levels[self._fs_level])

    def _send_message(self, mid: int) -> bool:
        assert self.endpoint is not None
        c = self.endpoint.codec
        b = self.body
        t_ms = int(self.sim_time_s * 1000) & 0xFFFFFFFF
        batt = self.physics.last
        lat_e7, lon_e7 = round(b.lat_deg * 1e7), round(b.lon_deg * 1e7)
        if mid == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
            c.heartbeat_send(
                mavlink.MAV_TYPE_QUADROTOR,
                self.pers.mav_autopilot,
                self._base_mode(),
                self.custom_mode,
                self._system_status(),
                3,
            )
        elif mid == mavlink.MAVLINK_MSG_ID_SYS_STATUS:
            c.sys_status_send(
                SENSORS,
                SENSORS,
                SENSORS if not self.dead else SENSORS & ~mavlink.MAV_SYS_STATUS_SENSOR_BATTERY,
                200,
                int(batt.voltage_v * 1000),
                round(batt.current_a * 100),
                self.remaining_pct(),
                0,
                0,
                0,
                0,
                0,
                0,
            )
        elif mid == mavlink.MAVLINK_MSG_ID_BATTERY_STATUS:
            n = self.physics.n_series
            cell_mv = min(round(batt.voltage_v * 1000 / n), UINT16_MAX - 1)
            cells = [cell_mv] * min(n, 10) + [UINT16_MAX] * (10 - min(n, 10))
            remaining = self.remaining_pct()
            time_rem = self.pers.battery_time_remaining_s(self, remaining)
            c.battery_status_send(
                0,
                mavlink.MAV_BATTERY_FUNCTION_ALL,
                mavlink.MAV_BATTERY_TYPE_LIPO,
                32767,
                cells,
                round(batt.current_a * 100),
                round(self.consumed_mah),
                round(self.consumed_wh * 36),
                remaining,
                time_rem,
                self._charge_state(),
            )
        elif mid == mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            ve = b.groundspeed_mps * math.sin(math.radians(b.course_deg))
            vn = b.groundspeed_mps * math.cos(math.radians(b.course_deg))
            c.global_position_int_send(
                t_ms,
                lat_e7,
                lon_e7,
                round((b.alt_m + self.home[2]) * 1000),
                round(b.alt_m * 1000),
                round(vn * 100),
                round(ve * 100),
                round(-b.climb_mps * 100),
                round((b.course_deg % 360) * 100),
            )
        elif mid == mavlink.MAVLINK_MSG_ID_GPS_RAW_INT:
            c.gps_raw_int_send(
                int(self.sim_time_s * 1e6),
                3,
                lat_e7,
                lon_e7,
                round((b.alt_m + self.home[2]) * 1000),
                80,
                120,
                round(b.groundspeed_mps * 100),
                round((b.course_deg % 360) * 100),
                12,
            )
        elif mid == mavlink.MAVLINK_MSG_ID_VFR_HUD:
            c.vfr_hud_send(
                b.groundspeed_mps,
                b.groundspeed_mps,
                int(b.course_deg % 360),
                50 if self.armed and self.landed_state != ON_GROUND else 0,
                b.alt_m + self.home[2],
                b.climb_mps,
            )
        elif mid == mavlink.MAVLINK_MSG_ID_MISSION_CURRENT:
            self._send_mission_current()
        elif mid == mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            c.extended_sys_state_send(mavlink.MAV_VTOL_STATE_UNDEFINED, self.landed_state)
        elif mid == mavlink.MAVLINK_MSG_ID_SYSTEM_TIME:
            c.system_time_send(int(self.utc_s * 1e6), t_ms)
        elif mid == mavlink.MAVLINK_MSG_ID_HOME_POSITION:
            lat, lon, alt = self.home
            c.home_position_send(
                round(lat * 1e7),
                round(lon * 1e7),
                round(alt * 1000),
                0.0,
                0.0,
                0.0,
                [1.0, 0.0, 0.0, 0.0],
                0.0,
                0.0,
                0.0,
                int(self.sim_time_s * 1e6),
            )
        elif mid == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            caps = (
                mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
                | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | self.pers.param_encoding_capability
            )
            # flight_sw_version: major<<24 | minor<<16 | patch<<8 | FIRMWARE_VERSION_TYPE_OFFICIAL
            version = self.pers.flight_sw_version
            c.autopilot_version_send(
                caps,
                version,
                0,
                0,
                0,
                [0] * 8,
                [0] * 8,
                [0] * 8,
                self.pers.vendor_id,
                self.pers.product_id,
                0x534D000000000000 | self.config.system_id,
            )
        else:
            return False
        return True

    def _send_mission_current(self) -> None:
        if self.endpoint is None:
            return
        n = self._n_items()
        total = max(n - self.pers.first_seq, 0)  # ArduPilot's seq 0 (home) is not counted
        state = self.mission_state if total > 0 else mavlink.MISSION_STATE_NO_MISSION
        mode = 1 if self._mode_info()[1] == "auto" else (2 if total > 0 else 0)
        seq = max(self.mission_seq, 0)
        self.endpoint.codec.mission_current_send(seq, total, state, mode)

    def _send_statustext(self, severity: int, text: str) -> None:
        self._statustexts.append((severity, text))
        self._event("statustext", text)

    def _flush_statustext(self) -> None:
        if self.endpoint is None:
            return
        for severity, text in self._statustexts:
            self.endpoint.codec.statustext_send(severity, text.encode()[:50])
        self._statustexts = []

    def _event(self, kind: str, detail: str) -> None:
        self.truth.add_event(self.sim_time_s, kind, detail)
