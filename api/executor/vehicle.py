"""The executor's view of the vehicle: is it free to fly, what did the autopilot say, which
parameters were changed (and restoring them), commands whose rejection carries the reason.
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Callable
from typing import Any

from api.executor.events import LANDED_ON_GROUND
from api.link import CommandRejected, LinkError, LinkTimeout, ParamError, convert
from api.link.errors import MAV_RESULT_NAMES

#: MAV_LANDED_STATE names (common.xml).
LANDED_STATE_NAMES = {
    0: "undefined",
    1: "on the ground",
    2: "in air",
    3: "taking off",
    4: "landing",
}
#: Height above home above which a vehicle counts as airborne when it reports no landed state
#: [m]; assumption: PX4's rel_alt wanders about ±1 m on the ground (SIH), so 3x that.
AIRBORNE_ALT_M = 3.0
#: How long to wait after a rejected command for the STATUSTEXT that explains it [wall s];
#: ArduPilot and PX4 send it just before the COMMAND_ACK, so this only covers reordering.
REASON_WAIT_S = 0.5


def vehicle_busy(snap: Any) -> str | None:
    """Why an execution must not start on this vehicle now (armed, airborne, unknown), or None.

    Parameters
    ----------
    snap : TelemetrySnapshot
        ``armed``, ``landed_state``, ``rel_alt_m``, ``mode``.
    """
    if snap.armed is None:
        return "its armed state is unknown (no heartbeat yet)"
    alt = snap.rel_alt_m
    where = f"mode {snap.mode}" + ("" if alt is None else f", {alt:.1f} m above home")
    landed = snap.landed_state
    if snap.armed:
        state = LANDED_STATE_NAMES.get(landed, "landed state unknown") if landed else ""
        return f"it is armed ({where}{', ' + state if state else ''})"
    if landed is not None and landed not in (0, LANDED_ON_GROUND):
        return f"it is {LANDED_STATE_NAMES.get(landed, landed)} ({where})"
    if (landed is None or landed == 0) and alt is not None and alt > AIRBORNE_ALT_M:
        return f"it reports no landed state and is {alt:.1f} m above home ({where})"
    return None


class StatusTexts:
    """STATUSTEXT lines from the vehicle with their link time, recorded from a message
    listener (the snapshot keeps only the text)."""

    def __init__(self, link: Any, maxlen: int = 200) -> None:
        self._link = link
        self._lines: deque[tuple[float, int, str]] = deque(maxlen=maxlen)
        self._lock = threading.Lock()
        self.active = True
        try:
            link.add_message_listener(self._on_message)
        except AttributeError:  # a link without listeners: fall back to the snapshot
            self.active = False

    def _on_message(self, mtype: str, msg: Any) -> None:
        if mtype != "STATUSTEXT" or not self.active:
            return
        severity, text = convert.statustext_of(msg)
        with self._lock:
            self._lines.append((self._link.now_s(), severity, text))

    def since(self, t_s: float) -> list[str]:
        """Texts received at or after link time ``t_s`` [s]."""
        with self._lock:
            got = [text for t, _sev, text in self._lines if t >= t_s]
        if not got and not self.active:
            got = list(self._link.snapshot().statustext[-3:])
        return got

    def matching(self, *words: str, last: int = 5) -> list[str]:
        """The last ``last`` texts containing any of ``words`` (case-insensitive)."""
        with self._lock:
            lines = [text for _t, _sev, text in self._lines]
        if not self.active:
            lines = list(self._link.snapshot().statustext)
        low = [w.lower() for w in words]
        return [x for x in lines if any(w in x.lower() for w in low)][-last:]

    def close(self) -> None:
        self.active = False


class CommandFailed(LinkError):
    """A command the vehicle refused, with the autopilot's STATUSTEXT reason.

    Attributes
    ----------
    what : str
        What was asked ("arm and start the mission", "RTL", ...).
    result_name : str or None
        MAV_RESULT name of the COMMAND_ACK (None when the refusal was not an ACK).
    statustext : list of str
        The vehicle's STATUSTEXT lines from the command on.
    """

    def __init__(self, what: str, cause: Exception, statustext: list[str]) -> None:
        self.what = what
        self.result_name = getattr(cause, "result_name", None)
        self.statustext = statustext
        said = "; ".join(statustext) if statustext else "no STATUSTEXT from the vehicle"
        super().__init__(f"{what} refused: {cause} (autopilot: {said})")


#: Parameter reads/writes tried this many times before a parameter counts as absent; PX4 SIH
#: on a loaded machine answered some reads only on a later round (assumption: 4 rounds).
PARAM_ROUNDS = 4


#: Vehicle seconds between the last PARAM_SET and reading the values back [s] (assumption:
#: PX4's mc_pos_control runs its parameter update within 0.1 s of a change; 10x that).
PARAM_SETTLE_S = 1.0


class ParamNotHeld(ParamError):
    """A parameter read back after :data:`PARAM_SETTLE_S` is not the value set."""


def _retry(fn: Callable[[], Any]) -> Any:
    # ParamError too: PX4 streams PARAM_VALUE while it boots, and an old value of the same
    # name can arrive after our PARAM_SET and before its echo.
    for _ in range(PARAM_ROUNDS - 1):
        try:
            return fn()
        except (LinkTimeout, ParamError):
            continue
    return fn()


class VehicleMixin:
    """Commands with reasons, and parameters set for the delivery and restored after."""

    link: Any
    _texts: StatusTexts
    changed_params: dict[str, tuple[float, float]]
    _emit: Callable[..., Any]

    def _command(self, what: str, fn: Callable[[], Any], task_id: Any = None) -> Any:
        """Run a link command; a refusal becomes a ``rejected`` event with the STATUSTEXT that
        explains it, and :class:`CommandFailed`."""
        t0 = self.link.now_s()
        try:
            return fn()
        except (CommandRejected, LinkError) as exc:
            if isinstance(exc, CommandFailed):
                raise
            end = threading.Event()
            end.wait(REASON_WAIT_S)
            texts = self._texts.since(t0 - 1.0)
            err = CommandFailed(what, exc, texts)
            result = getattr(exc, "result", None)
            self._emit(
                "rejected",
                str(err),
                task_id=task_id,
                decision="NO-GO",
                command=getattr(exc, "command", None),
                result=result,
                result_name=MAV_RESULT_NAMES.get(result, None) if result is not None else None,
                statustext=texts,
            )
            raise err from exc

    def _apply_params(self, wanted: dict[str, float], task_id: Any = None) -> None:
        """Set each parameter in order, remembering the vehicle's value first (restored at the
        end), then read them back after :data:`PARAM_SETTLE_S` (:meth:`_verify_params`)."""
        for name, value in wanted.items():
            try:
                old = float(_retry(lambda n=name: self.link.get_param(n)))
            except LinkTimeout:
                # Not on this vehicle (other firmware, a simulator): nothing to set or restore.
                self._emit(
                    "params",
                    f"{name}: the vehicle has no such parameter (no PARAM_VALUE); left unset",
                    name=name,
                    value=None,
                )
                continue
            got = _retry(lambda n=name, v=value: self.link.set_param(n, v))
            if name not in self.changed_params:
                self.changed_params[name] = (old, float(got))
            else:
                self.changed_params[name] = (self.changed_params[name][0], float(got))
            self._emit("params", f"{name} = {got:g} (was {old:g})", task_id=task_id, name=name,
                       value=got, was=old)  # fmt: skip
        self._verify_params(wanted, task_id)

    def _verify_params(self, wanted: dict[str, float], task_id: Any = None) -> None:
        """Read back, :data:`PARAM_SETTLE_S` after the last set, every parameter this call set:
        an autopilot may lower one after echoing it (PX4's position controller caps its mission
        descent at ``MPC_Z_VEL_MAX_DN`` and saves that). A value not kept raises
        :class:`ParamNotHeld` (the execution fails on the ground: the plan's speeds are not
        what the vehicle would fly)."""
        names = [n for n in wanted if n in self.changed_params]
        if not names:
            return
        self._wait_link_s(PARAM_SETTLE_S)  # type: ignore[attr-defined]
        off = {}
        for name in names:
            got = float(_retry(lambda n=name: self.link.get_param(n)))
            if not convert.floats_close(got, float(wanted[name]), rel=1e-6, abs_=1e-6):
                off[name] = got
        if off:
            said = ", ".join(f"{n} = {off[n]:g} (set {wanted[n]:g})" for n in off)
            texts = self._texts.since(self.link.now_s() - 10.0 * PARAM_SETTLE_S)
            self._emit("params_not_kept", f"the vehicle did not keep {said}", task_id=task_id,
                       decision="NO-GO", not_kept=off, statustext=texts)  # fmt: skip
            raise ParamNotHeld(
                f"the vehicle did not keep {said}: the plan's speeds and its RTL forecast "
                "assume the values set; not flying"
            )

    def _restore_params(self) -> None:
        """Put back every parameter this execution changed (best effort, each reported)."""
        restored, failed = {}, {}
        for name, (old, new) in self.changed_params.items():
            if old == new:
                continue
            try:
                restored[name] = float(_retry(lambda n=name, v=old: self.link.set_param(n, v)))
            except (LinkError, OSError) as exc:
                failed[name] = str(exc)
        if restored or failed:
            self._emit(
                "params_restored",
                f"restored {restored}" + (f"; could not restore {failed}" if failed else ""),
                restored=restored,
                failed=failed,
            )
