"""Modes, arming, incoming messages and commands of the simulated vehicle."""

from __future__ import annotations

import math
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.streams import ALWAYS_STREAMED, DEFAULT_RATES_S, MIN_INTERVAL_S, ONE_SHOT
from sitl_mock.vehicle_state import (
    FORCE_MAGIC,
    ON_GROUND,
    _nan_to,
)


class CommandHandling:
    """A mixin of :class:`sitl_mock.vehicle.SimVehicle` (see the module doc)."""

    # ================================================================== modes and arming
    def _mode_info(self) -> tuple[str, str]:
        return self.pers.mode_info(self.custom_mode)

    def _set_mode_raw(self, custom_mode: int, reason: str = "GCS") -> tuple[bool, str]:
        """Switch mode; returns (accepted, refusal text)."""
        selected, refusal = self.pers.normalise_mode(custom_mode)
        if selected is None:
            return False, refusal
        custom_mode = selected
        old_mode = self.custom_mode
        old_name, old_kind = self._mode_info()
        self.custom_mode = custom_mode
        name, kind = self._mode_info()
        if kind == "auto" and (refusal := self.pers.auto_refusal(self)) is not None:
            self.custom_mode = old_mode
            return False, refusal
        if (
            old_kind == "auto"
            and kind != "auto"
            and self.mission_state == mavlink.MISSION_STATE_ACTIVE
        ):
            self.mission_state = mavlink.MISSION_STATE_PAUSED
        if custom_mode != old_mode or kind == "auto":
            self._event("mode", f"{old_name} -> {name} ({reason})")
        self._apply_mode(kind, changed=custom_mode != old_mode)
        return True, ""

    def _apply_mode(self, kind: str, changed: bool) -> None:
        if kind == "auto":
            if changed or self._mission_running is None or self._ctrl is not self._mission_running:
                if self.mission_state == mavlink.MISSION_STATE_COMPLETE or (
                    self.pers.restart_on_auto(self)
                ):
                    self.mission_seq = self._first_seq()
                if not self.armed:
                    self.pers.auto_while_disarmed(self)
                    return
                self._start_mission_ctrl()
            return
        self._mission_ctrl = None
        if not self.armed or self.dead:
            self._set_ctrl(self._ground_gen())
            return
        if kind == "land":
            self._set_ctrl(self._land_gen())
        elif kind == "rtl":
            self._set_ctrl(self._rtl_gen())
        elif kind == "takeoff":
            alt = self.params["MIS_TAKEOFF_ALT"]
            self._set_ctrl(self._takeoff_mode_gen(alt))
        elif kind in ("hold", "guided"):
            self._set_ctrl(
                self._default_gen() if self.landed_state == ON_GROUND else self._hold_gen()
            )

    def _arm(self, force: bool) -> tuple[int, str]:
        if self.armed:
            return mavlink.MAV_RESULT_ACCEPTED, ""
        if self.dead or (self.crashed and not force):
            return (
                mavlink.MAV_RESULT_FAILED,
                "Arm: Battery cut-off" if self.dead else "Arm: crashed",
            )
        name, kind = self._mode_info()
        if (refused := self.pers.arm_refusal(self, kind, force)) is not None:
            return refused
        self.armed = True
        if (self.body.lat_deg, self.body.lon_deg) != self.home[:2]:  # home moves to here
            self.home = (self.body.lat_deg, self.body.lon_deg, self.home[2])
            self._event("home", f"{self.home[0]:.7f}, {self.home[1]:.7f}")
            self._send_message(mavlink.MAVLINK_MSG_ID_HOME_POSITION)
        self.auto_armed = self.pers.auto_armed_on_arm(self)
        self._landed_since = self.sim_time_s
        self._event("armed", name)
        if kind == "auto":
            self._apply_mode("auto", changed=True)
        elif self.landed_state == ON_GROUND:
            self._set_ctrl(self._ground_gen())
        return mavlink.MAV_RESULT_ACCEPTED, ""

    def _disarm(self, why: str, force: bool = False) -> tuple[int, str]:
        if not self.armed:
            return mavlink.MAV_RESULT_ACCEPTED, ""
        if self.landed_state != ON_GROUND and not force:
            return mavlink.MAV_RESULT_FAILED, "Disarm: vehicle is flying"
        self.armed = False
        self.auto_armed = False
        self._event("disarmed", why)
        self.pers.on_disarm(self)
        if self.landed_state != ON_GROUND:  # forced disarm in flight: it falls
            self._mission_ctrl = None
            self._set_ctrl(self._fall_gen())
        elif self._mission_running is not None and self._ctrl is self._mission_running:
            self._mission_ctrl = None
            self._set_ctrl(self._ground_gen())
        return mavlink.MAV_RESULT_ACCEPTED, ""

    # ================================================================== message handling
    def _for_me(self, msg: Any) -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        return ts in (0, self.config.system_id) and tc in (0, 1)

    def _handle(self, msg: Any) -> None:
        mtype = msg.get_type()
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if mtype == "HEARTBEAT":
            self.gcs_seen.add(src)
            return
        if not self._for_me(msg):
            return
        proto = self._protocol
        assert proto is not None
        if mtype in ("COMMAND_LONG", "COMMAND_INT"):
            self._handle_command(msg, src)
        elif mtype == "MISSION_COUNT":
            proto.handle_count(src, msg.count, getattr(msg, "mission_type", 0))
        elif mtype in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            proto.handle_item(src, msg)
        elif mtype == "MISSION_REQUEST_LIST":
            proto.handle_request_list(src, getattr(msg, "mission_type", 0))
        elif mtype == "MISSION_REQUEST_INT":
            proto.handle_request(src, msg.seq, getattr(msg, "mission_type", 0), as_int=True)
        elif mtype == "MISSION_REQUEST":
            proto.handle_request(src, msg.seq, getattr(msg, "mission_type", 0), as_int=False)
        elif mtype == "MISSION_CLEAR_ALL":
            proto.handle_clear_all(src, getattr(msg, "mission_type", 0))
        elif mtype == "MISSION_SET_CURRENT":
            if not self._do_set_current(msg.seq):
                self._send_statustext(mavlink.MAV_SEVERITY_WARNING, "Mission seq out of range")
        elif mtype == "MISSION_ACK":
            pass  # end of a download
        elif mtype == "PARAM_REQUEST_LIST":
            self._param_stream = self.params.names()
        elif mtype == "PARAM_REQUEST_READ":
            name = msg.param_id if msg.param_index < 0 else self.params.by_index(msg.param_index)
            if isinstance(name, bytes):
                name = name.decode(errors="ignore")
            name = (name or "").rstrip("\x00")
            if name in self.params:
                self._send_param(name)
        elif mtype == "PARAM_SET":
            self._handle_param_set(msg)
        elif mtype == "REQUEST_DATA_STREAM":
            # every default stream at the requested rate (stream groups are not modelled)
            rate = float(msg.req_message_rate)
            for mid, iv in DEFAULT_RATES_S[self.autopilot].items():
                if msg.start_stop and rate > 0:
                    self._intervals[mid] = min(iv, max(1.0 / rate, MIN_INTERVAL_S))
                    self._next_due[mid] = self.sim_time_s
                elif not msg.start_stop and mid not in ALWAYS_STREAMED:
                    self._intervals.pop(mid, None)
        elif mtype == "SET_POSITION_TARGET_GLOBAL_INT":
            if self._mode_info()[1] == "guided" and self.armed and self.landed_state != ON_GROUND:
                alt = float(msg.alt)
                if int(msg.coordinate_frame) in (0, 5):  # AMSL frames
                    alt -= self.home[2]
                self._set_ctrl(self._guided_goto_gen(msg.lat_int * 1e-7, msg.lon_int * 1e-7, alt))

    def _handle_param_set(self, msg: Any) -> None:
        name = msg.param_id
        if isinstance(name, bytes):
            name = name.decode(errors="ignore")
        name = name.rstrip("\x00")
        if name not in self.params:
            return  # both stacks ignore unknown names (no PARAM_VALUE)
        value = self.params.decode(name, msg.param_value, msg.param_type)
        if math.isfinite(value) and name not in {"SIM_SPEEDUP", "SYSID_THISMAV", "MAV_SYS_ID"}:
            if name == "SIM_PLD_KG":
                self._set_payload(max(value, 0.0), "parameter")
            else:
                self.params.set(name, value)
                self._event("param", f"{name} = {self.params[name]}")
        self._send_param(name)
        for changed, text in self.pers.after_param_set(self, name):
            self._event("param", f"{changed} = {self.params[changed]} ({text})")
            self._send_statustext(mavlink.MAV_SEVERITY_CRITICAL, text)
            self._send_param(changed)

    def _send_param(self, name: str) -> None:
        assert self.endpoint is not None
        names = self.params.names()
        self.endpoint.codec.param_value_send(
            name.encode(),
            self.params.encode(name),
            self.params.ptype(name),
            len(names),
            self.params.index(name),
        )

    def _do_set_current(self, seq: int) -> bool:
        lo = self._first_seq()
        seq = self.pers.set_current_seq(seq)
        if not lo <= seq < self._n_items():
            return False
        self._jump_counts.clear()
        self.mission_seq = -1  # force a MISSION_CURRENT
        self._set_current(seq)
        if self.mission_state == mavlink.MISSION_STATE_COMPLETE:
            self.mission_state = mavlink.MISSION_STATE_PAUSED
        if self._mission_running is not None and self._ctrl is self._mission_running:
            self._start_mission_ctrl()
        return True

    def _handle_command(self, msg: Any, src: tuple[int, int]) -> None:
        assert self.endpoint is not None
        cmd = int(msg.command)
        p = [msg.param1, msg.param2, msg.param3, msg.param4]
        if msg.get_type() == "COMMAND_INT":
            p += [msg.x, msg.y, msg.z]
        else:
            p += [msg.param5, msg.param6, msg.param7]
        is_int = msg.get_type() == "COMMAND_INT"
        self._cmd_frame = int(msg.frame) if is_int else 0
        result, text = self._command(cmd, p, src, is_int=is_int)
        self._event("command", f"{cmd} -> {result}{' ' + text if text else ''}")
        self.endpoint.codec.command_ack_send(cmd, result, 0, 0, src[0], src[1])
        if text:
            self._send_statustext(
                mavlink.MAV_SEVERITY_WARNING if result else mavlink.MAV_SEVERITY_INFO, text
            )

    def _command(
        self, cmd: int, p: list[float], src: tuple[int, int], is_int: bool
    ) -> tuple[int, str]:
        ok = mavlink.MAV_RESULT_ACCEPTED
        failed = mavlink.MAV_RESULT_FAILED
        if cmd == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            force = _nan_to(p[1], 0.0) == FORCE_MAGIC
            if _nan_to(p[0], 0.0) >= 0.5:
                return self._arm(force)
            return self._disarm("GCS command", force=force)
        if cmd == mavlink.MAV_CMD_DO_SET_MODE:
            base = int(_nan_to(p[0], 0))
            if not base & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return mavlink.MAV_RESULT_DENIED, "Only custom modes are supported"
            accepted, text = self._set_mode_raw(self.pers.custom_mode_from_command(p))
            return (ok, "") if accepted else (failed, text)
        if cmd == mavlink.MAV_CMD_MISSION_START:
            return self.pers.mission_start(self, p)
        if cmd == mavlink.MAV_CMD_DO_SET_MISSION_CURRENT:
            seq = int(_nan_to(p[0], -1))
            if seq == -1:
                seq = self.mission_seq
            return (ok, "") if self._do_set_current(seq) else (failed, "Mission seq out of range")
        if cmd == mavlink.MAV_CMD_NAV_TAKEOFF:
            if not self.armed:
                return failed, "Takeoff: not armed"
            return self.pers.takeoff_command(self, _nan_to(p[6], 0.0))
        if cmd == mavlink.MAV_CMD_NAV_LAND:
            accepted, text = self._set_mode_raw(self.pers.mode_land)
            return (ok, "") if accepted else (failed, text)
        if cmd == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            accepted, text = self._set_mode_raw(self.pers.mode_rtl)
            return (ok, "") if accepted else (failed, text)
        if cmd == mavlink.MAV_CMD_DO_CHANGE_SPEED:
            self._do_change_speed(p[0], p[1])
            return ok, ""
        if cmd == mavlink.MAV_CMD_DO_GRIPPER:
            self._do_gripper(p[1])
            return ok, ""
        if cmd == mavlink.MAV_CMD_DO_REPOSITION:
            if not self.armed or self.landed_state == ON_GROUND:
                return failed, "Reposition: not flying"
            if is_int:
                lat, lon = p[4] * 1e-7, p[5] * 1e-7
            else:
                lat, lon = _nan_to(p[4], math.nan), _nan_to(p[5], math.nan)
            if not (math.isfinite(lat) and math.isfinite(lon)):
                lat, lon = self.body.lat_deg, self.body.lon_deg
            alt = _nan_to(p[6], math.nan)
            if not math.isfinite(alt):
                alt = self.body.alt_m
            elif self._cmd_frame in (0, 5):  # COMMAND_LONG and GLOBAL(_INT): AMSL
                alt -= self.home[2]
            speed = _nan_to(p[0], -1.0)
            if speed > 0:
                self._speed_override_h = speed
            self.custom_mode = self.pers.mode_reposition
            self._mission_ctrl = None
            self._set_ctrl(self._guided_goto_gen(lat, lon, alt))
            return ok, ""
        if cmd == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            mid, interval_us = int(_nan_to(p[0], -1)), _nan_to(p[1], 0.0)
            if mid not in self._streamable():
                return failed, ""
            if interval_us < 0:
                self._intervals.pop(mid, None)
            elif interval_us == 0:
                default = DEFAULT_RATES_S[self.autopilot].get(mid)
                if default is None:
                    self._intervals.pop(mid, None)
                else:
                    self._intervals[mid] = default
            else:
                self._intervals[mid] = max(interval_us * 1e-6, MIN_INTERVAL_S)
            self._next_due[mid] = self.sim_time_s
            return ok, ""
        if cmd == mavlink.MAV_CMD_GET_MESSAGE_INTERVAL:
            mid = int(_nan_to(p[0], -1))
            iv = self._intervals.get(mid)
            self.endpoint.codec.message_interval_send(mid, int(iv * 1e6) if iv else -1)  # type: ignore[union-attr]
            return ok, ""
        if cmd == mavlink.MAV_CMD_REQUEST_MESSAGE:
            mid = int(_nan_to(p[0], -1))
            if mid in self._streamable() or mid in ONE_SHOT:
                if self._send_message(mid):
                    return ok, ""
            return mavlink.MAV_RESULT_UNSUPPORTED, ""
        if cmd == mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self._send_message(mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
            return ok, ""
        if cmd == 42651:  # MAV_CMD_BATTERY_RESET (ardupilotmega.xml): p2 = remaining %
            pct = _nan_to(p[1], 100.0)
            if not 0 <= pct <= 100:
                return failed, "Battery reset: percentage out of range"
            self._counter_start_frac = pct / 100.0
            self.consumed_mah = 0.0
            self.consumed_wh = 0.0
            return ok, ""
        return mavlink.MAV_RESULT_UNSUPPORTED, ""
