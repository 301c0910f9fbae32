"""Imported by the service's work-pool forkserver (``api.workers.PRELOAD``): numba's kernels of
the exact orders (:mod:`planner.schedule.task_ends_compiled`) are compiled or loaded from their
disk cache once there, so every worker forked from it has them and its first ``optimal`` or
``worst`` plan does not pay the load (1–4 s measured on the loaded 2-CPU machine; a first
compile in a fresh checkout takes longer). Without numba, or with ``SOCPLAN_NO_NUMBA`` set,
importing it does nothing.
"""

from __future__ import annotations

from planner.schedule.task_ends_compiled import dp_kernels

__all__: list[str] = []

dp_kernels()
