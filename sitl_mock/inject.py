"""Faults injected into a running simulated vehicle (:meth:`FaultInjection.inject`): link
loss, duplication, delay and corruption, telemetry blackouts and link drops, battery ageing and
resistance, a power factor on the truth, a second ground station uploading a mission."""

from __future__ import annotations

import math


class FaultInjection:
    """A mixin of :class:`sitl_mock.vehicle.SimVehicle`."""

    def inject(
        self,
        *,
        loss_frac: float | None = None,
        loss_in_frac: float | None = None,
        loss_out_frac: float | None = None,
        duplicate_frac: float | None = None,
        delay_frac: float | None = None,
        delay_s: float | None = None,
        corrupt_frac: float | None = None,
        blackout_s: float | None = None,
        link_drop_s: float | None = None,
        capacity_fade_frac: float | None = None,
        resistance_growth_frac: float | None = None,
        resistance_factor: float | None = None,
        power_factor: float | None = None,
        second_uploader: bool = False,
    ) -> None:
        """Apply faults now (see the module docs); windows start at the current sim time.

        Battery: ``capacity_fade_frac`` / ``resistance_growth_frac`` set the truth pack's
        ageing, ``resistance_factor`` multiplies its present resistances (see
        :meth:`Physics.apply_fault`). ``power_factor``: truth power = factor × modelled
        power from now on.
        """

        def frac(name: str, v: float | None) -> float | None:
            if v is not None and not 0.0 <= v <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {v!r}")
            return v

        with self._lock:
            f = self._link_faults
            if frac("loss_frac", loss_frac) is not None:
                f.loss_in_frac = f.loss_out_frac = float(loss_frac)  # type: ignore[arg-type]
            if frac("loss_in_frac", loss_in_frac) is not None:
                f.loss_in_frac = float(loss_in_frac)  # type: ignore[arg-type]
            if frac("loss_out_frac", loss_out_frac) is not None:
                f.loss_out_frac = float(loss_out_frac)  # type: ignore[arg-type]
            if frac("duplicate_frac", duplicate_frac) is not None:
                f.duplicate_frac = float(duplicate_frac)  # type: ignore[arg-type]
            if frac("delay_frac", delay_frac) is not None:
                f.delay_frac = float(delay_frac)  # type: ignore[arg-type]
            if delay_s is not None:
                if delay_s < 0:
                    raise ValueError(f"delay_s must be >= 0, got {delay_s!r}")
                f.delay_s = float(delay_s)
            if frac("corrupt_frac", corrupt_frac) is not None:
                f.corrupt_frac = float(corrupt_frac)  # type: ignore[arg-type]
            t = self.sim_time_s
            if blackout_s is not None:
                f.blackouts_s.append((t, t + float(blackout_s)))
                self._event("fault", f"telemetry blackout {blackout_s} s")
            if link_drop_s is not None:
                f.link_drops_s.append((t, t + float(link_drop_s)))
                self._event("fault", f"link drop {link_drop_s} s")
            if resistance_factor is not None and not (
                math.isfinite(resistance_factor) and resistance_factor > 0
            ):
                raise ValueError(f"resistance_factor must be > 0, got {resistance_factor!r}")
            battery = (capacity_fade_frac, resistance_growth_frac, resistance_factor)
            if any(v is not None for v in battery):
                self._battery_fault(capacity_fade_frac, resistance_growth_frac, resistance_factor)
            if power_factor is not None:
                if not (math.isfinite(power_factor) and power_factor > 0):
                    raise ValueError(f"power_factor must be > 0, got {power_factor!r}")
                self.physics.power_factor = float(power_factor)
                self._event("fault", f"power factor {power_factor:g}")
            if second_uploader:
                self._foreign_upload()
