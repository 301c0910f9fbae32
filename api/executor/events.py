"""The executor's event record, abort flag and link-time waiting."""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any

log = logging.getLogger("api.executor")
log.addHandler(logging.NullHandler())

STATES = ("idle", "running", "done", "held", "aborted", "failed")
#: MAV_LANDED_STATE_ON_GROUND (EXTENDED_SYS_STATE).
LANDED_ON_GROUND = 1
#: MISSION_CURRENT.mission_state COMPLETE (mavlink.md 1.1).
MISSION_STATE_COMPLETE = 5
#: MAV_BATTERY_CHARGE_STATE_CRITICAL; at or above it no task starts (mavlink.md 5.5).
CHARGE_CRITICAL = 3


@dataclass(frozen=True, slots=True)
class ExecutionEvent:
    """One thing the executor decided or saw.

    Attributes
    ----------
    time_s : float
        Link time [s] (vehicle seconds; scaled wall clock for simulators).
    iso_time : str
        Wall-clock UTC time, ISO 8601.
    kind : str
        ``start``, ``hold``, ``estimate``, ``replan``, ``decision``, ``mission``, ``upload``,
        ``verify``, ``takeoff``, ``progress``, ``prediction``, ``rtl``, ``link_lost``,
        ``link_restored``, ``stay``, ``land`` (LAND where it is: every option reaches the
        cut-off under load), ``continue``, ``autopilot``, ``task_done``, ``stranded``,
        ``params``, ``params_restored``, ``arm_check``, ``rejected``, ``abort``, ``done``,
        ``failed``.
    task_id : str, int or None
        The task concerned.
    decision : str or None
        ``GO``, ``NO-GO``, ``HOLD``, ``RTL``, ``LAND``, ``CONTINUE``, ``FORCED`` where a decision
        was made.
    reason : str
        Human-readable, with the numbers.
    data : dict
        Inputs and predictions (SI; SOC as fractions).
    """

    time_s: float
    iso_time: str
    kind: str
    task_id: Any
    decision: str | None
    reason: str
    data: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {
            "time_s": self.time_s,
            "iso_time": self.iso_time,
            "kind": self.kind,
            "task_id": self.task_id,
            "decision": self.decision,
            "reason": self.reason,
            "data": self.data,
        }


class ExecutorAborted(Exception):
    """Raised inside the run loop when :meth:`Executor.abort` was called."""


class RecordingFailed(Exception):
    """Raised on the ground when an event could not be recorded: no further GO."""


class EventsMixin:
    """Event emission, abort checks and waits, shared by the executor's parts.

    Expects ``link``, ``sink``, ``events``, ``poll_s``, ``_lock``, ``_abort`` and
    ``_abort_reason`` on the instance (set by :class:`api.executor.Executor`).
    """

    link: Any
    sink: Callable[[ExecutionEvent], None] | None
    #: Why an event could not be recorded (the first failure), None while all were stored.
    recording_error: str | None = None
    events: list[ExecutionEvent]
    poll_s: float
    _lock: threading.Lock
    _abort: threading.Event

    def _emit(
        self,
        kind: str,
        reason: str,
        *,
        task_id: Any = None,
        decision: str | None = None,
        **data: Any,
    ) -> ExecutionEvent:
        ev = ExecutionEvent(
            time_s=self.link.now_s(),
            iso_time=datetime.now(UTC).isoformat(timespec="milliseconds"),
            kind=kind,
            task_id=task_id,
            decision=decision,
            reason=reason,
            data=data,
        )
        with self._lock:
            self.events.append(ev)
        log.info("%s %s %s: %s", kind, task_id, decision or "", reason)
        if self.sink is not None:
            try:
                self.sink(ev)
            except Exception as exc:
                # Recording is part of safety: from now on no new task starts (see
                # _check_recording); the flight under way follows its mission home.
                log.exception("event sink failed")
                if self.recording_error is None:
                    self.recording_error = f"event {kind!r} could not be recorded: {exc}"
        return ev

    def events_of(self, kind: str) -> list[ExecutionEvent]:
        with self._lock:
            return [e for e in self.events if e.kind == kind]

    # ------------------------------------------------------------------ helpers

    def _check_recording(self) -> None:
        """No new task (no GO acted on) once an event could not be recorded."""
        if self.recording_error is not None:
            raise RecordingFailed(self.recording_error)

    def _check_abort(self) -> None:
        if self._abort.is_set():
            raise ExecutorAborted(getattr(self, "_abort_reason", "abort"))

    def _sleep(self, wall_s: float) -> None:
        if self._abort.wait(wall_s):
            raise ExecutorAborted(getattr(self, "_abort_reason", "abort"))

    def _wait_link_s(self, link_s: float) -> None:
        end = self.link.now_s() + link_s
        while self.link.now_s() < end:
            self._sleep(self.poll_s)


def wait_until(pred: Callable[[], bool], timeout_s: float, poll_s: float = 0.01) -> bool:
    """Poll ``pred`` until true or ``timeout_s`` [wall s]; returns the last value."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(poll_s)
    return pred()
