"""The link clock: wall seconds for a real vehicle, the vehicle's own clock for a simulator.

With ``clock_scale != 1`` (an accelerated ``sitl_mock``) the clock follows the vehicle's
``time_boot_ms`` and extrapolates between messages (and through silences) at the simulator's
measured rate, so staleness windows and ages are in vehicle seconds even when the simulator
runs slower than asked.

A silence is extrapolated only while the receive thread is looking: past
:data:`RX_HORIZON_S` after its last look the clock stands still. When this process itself was
stopped (a garbage collection, the machine's scheduler, a ``SIGSTOP``), the silence was ours,
not the vehicle's, and the messages waiting in the socket tell how far the vehicle got; an
accelerated ``sitl_mock`` in this process was stopped with it. Without the horizon, 0.6 wall
seconds of stall at 100× put the link clock about 60 vehicle seconds ahead of the vehicle,
and it then stood still for that long (it is monotonic): battery samples all carried one
time, and a heartbeat silence and a telemetry gap were reported that the vehicle never had.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

#: Wall seconds over which an accelerated simulator's rate is measured (assumption: long
#: enough to average scheduler jitter and telemetry bursts, short enough to follow load).
RATE_WINDOW_S = 1.0

#: Wall seconds after the receive thread's last look at the socket (or the last vehicle
#: timestamp) up to which a silence is extrapolated [s] (assumption: the receive thread's read
#: timeout, so that a genuine silence runs on from look to look; at 100× this is 5 vehicle
#: seconds, half the link's 0.1 wall s jitter floor, so a stall of this process never reads
#: as a stale heartbeat).
RX_HORIZON_S = 0.05


class LinkClock:
    """Link time [s] of one :class:`~api.link.connection.VehicleLink`.

    Parameters
    ----------
    clock_scale : float
        Link seconds per wall second (the simulator's speed-up; 1 for real vehicles).
    """

    def __init__(self, clock_scale: float) -> None:
        self.clock_scale = clock_scale
        self._t0 = time.monotonic()
        self._clock_lock = threading.Lock()
        self._vclock: tuple[float, float] | None = None
        # Measured simulator rate [vehicle s per wall s]: an accelerated simulator on a busy
        # machine runs slower than ``clock_scale``; silences are extrapolated at this rate.
        self._rate = clock_scale
        self._rate_anchor: tuple[float, float] | None = None
        self._last_now = 0.0
        self._rx_mono: float | None = None  # the receive thread's last look [wall s]

    def looked(self) -> None:
        """The receive thread found nothing waiting within its read's timeout: a silence up
        to now is the vehicle's (a vehicle timestamp, :meth:`sync`, says as much)."""
        self._rx_mono = time.monotonic()

    def now_s(self) -> float:
        """Link time [s].

        Real vehicles (``clock_scale == 1``): wall seconds since the link was created. With a
        simulator (``clock_scale != 1``) the clock follows the vehicle's ``time_boot_ms``
        and extrapolates between messages (and through silences) at the simulator's measured
        rate (vehicle seconds per wall second over the last :data:`RATE_WINDOW_S` wall
        seconds, at most ``clock_scale``), so ages stay in vehicle seconds even when the
        simulator runs slower than asked, and up to :data:`RX_HORIZON_S` after the receive
        thread's last look (module docstring).
        Monotonic.
        """
        mono = time.monotonic()
        with self._clock_lock:
            if self._vclock is None:
                t = (mono - self._t0) * self.clock_scale
            else:
                vt, vwall = self._vclock
                rx = self._rx_mono
                looked = vwall if rx is None else max(rx, vwall)
                t = vt + (min(mono, looked + RX_HORIZON_S) - vwall) * self._rate
            t = max(t, self._last_now)
            self._last_now = t
            return t

    def sync(self, time_boot_s: float, shift_times: Callable[[float], None]) -> None:
        """A vehicle timestamp ``time_boot_s`` [s] arrived. On the first one, times taken on
        the provisional wall clock are re-based through ``shift_times(offset_s)``."""
        mono = time.monotonic()
        first = False
        with self._clock_lock:
            if self._vclock is None:
                first = True
                old = max((mono - self._t0) * self.clock_scale, self._last_now)
            self._vclock = (time_boot_s, mono)
            anchor = self._rate_anchor
            if anchor is None or time_boot_s < anchor[0]:  # first sample, or a reboot
                self._rate_anchor = (time_boot_s, mono)
            elif mono - anchor[1] >= RATE_WINDOW_S:
                rate = (time_boot_s - anchor[0]) / (mono - anchor[1])
                self._rate = min(max(rate, 1e-3 * self.clock_scale), self.clock_scale)
                self._rate_anchor = (time_boot_s, mono)
        if first:
            # Re-base timestamps taken on the provisional wall clock (no ages jump).
            shift_times(time_boot_s - old)
            with self._clock_lock:
                self._last_now = max(time_boot_s, 0.0)
