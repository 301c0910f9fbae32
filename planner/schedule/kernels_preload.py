"""Imported by the service's work-pool forkserver (``api.workers.PRELOAD``).

numba's kernels of the exact orders (:mod:`planner.schedule.task_ends_compiled`), of the
scan envelope's walk (:mod:`planner.schedule.envelope_walk`), of a new task's preparation
and first queries (:mod:`planner.schedule.table_kernels`) and of the rested voltage bound on
SOC tables (:mod:`planner.safety.voltage_bound_compiled`) are compiled, or loaded from their
disk cache, once there. Every worker forked from it has them, so its first plan does not pay
the load (1–4 s measured on the loaded 2-CPU machine; a first compile in a fresh checkout takes
longer). Without numba, or with ``SOCPLAN_NO_NUMBA`` set, importing it does nothing. It never
raises: the forkserver would not start.
"""

from __future__ import annotations

import warnings

__all__: list[str] = []

try:
    from planner.safety import voltage_bound_compiled
    from planner.schedule import envelope_walk, table_kernels
    from planner.schedule.task_ends_compiled import dp_kernels

    dp_kernels()
    envelope_walk.available()
    table_kernels.kernels()
    table_kernels.task_kernels()
    voltage_bound_compiled.kernels()
except Exception as exc:  # the workers then load them on first use, or use numpy
    warnings.warn(
        f"planner.schedule: kernels not preloaded ({exc!r})", RuntimeWarning, stacklevel=1
    )
