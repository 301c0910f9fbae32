"""Optional numba kernels of the planner, loaded once per process (the ``fast`` extra).

:func:`compiled_once` wraps a builder (import numba or a kernel module, compile, warm up) so
that it runs at most once: its result is kept; None when ``SOCPLAN_NO_NUMBA`` is set or numba
is not installed (the numpy paths are used); a numba that is installed but cannot compile the
kernels says so in one ``RuntimeWarning`` and the numpy path is used as well.
"""

from __future__ import annotations

import os
import threading
import warnings
from collections.abc import Callable
from typing import TypeVar

import numpy as np

__all__ = ["compiled_once", "read_only"]

T = TypeVar("T")


def compiled_once(what: str, build: Callable[[], T]) -> Callable[[], T | None]:
    """A loader that calls ``build()`` on its first call only and returns its result (None:
    numba disabled, missing, or failing to compile ``what``, a name for the warning)."""
    lock = threading.Lock()
    state: list[T | None] = []

    def load() -> T | None:
        if state:
            return state[0]
        with lock:
            if not state:
                state.append(_build(what, build))
        return state[0]

    return load


def _build(what: str, build: Callable[[], T]) -> T | None:
    if os.environ.get("SOCPLAN_NO_NUMBA"):
        return None
    try:
        return build()
    except ImportError:  # numba is not installed
        return None
    except Exception as exc:  # a numba that cannot compile them: the numpy path, said once
        warnings.warn(
            f"{what}: numba kernels unavailable ({exc!r}); the numpy path is used",
            RuntimeWarning,
            stacklevel=3,
        )
        return None


def read_only(a: np.ndarray) -> np.ndarray:
    """A read-only copy of ``a``, for a kernel's warm-up call where the plans pass read-only
    arrays (numba types a read-only array apart from a writable one, and a kernel called with
    another type compiles again in the middle of a plan:
    ``tests/planner/test_table_kernels.py`` checks that a plan adds no signature)."""
    out = a.copy()
    out.flags.writeable = False
    return out
