"""The one way the schedule's numba kernels are compiled (imported only when numba is
installed): ``nopython``, cached on disk, no ``fastmath`` (each kernel repeats the numpy path's
operations in the same order, so its answers are the same numbers), and the GIL released."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba  # type: ignore[import-untyped,unused-ignore]

__all__ = ["jit"]

_njit: Any = numba.njit(cache=True, fastmath=False, nogil=True)
F = TypeVar("F", bound=Callable[..., Any])


def jit(fn: F) -> F:
    """``fn`` compiled as above (its type kept for the checker)."""
    return cast(F, _njit(fn))
