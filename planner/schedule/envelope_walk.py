"""The scan envelope's walk compiled with numba (optional extra ``fast``).

:func:`planner.schedule.table_envelope.lower_envelope` walks from line to line along t: each
step compares the current line with every steeper one (some 800 per SOC interval of a task
never seen) in a handful of numpy calls, and a task's envelopes take some 10–30 steps. This
is the same walk in scalar loops — the same subtraction, division and comparisons per line,
in IEEE arithmetic (numba without ``fastmath``) — so it gives the same breakpoints and
lines to the last bit (tested against the numpy walk). Without numba (or with
``SOCPLAN_NO_NUMBA=1``), or for lines that are not all finite, the numpy walk runs. The
compiled code is cached on disk (numba's ``cache=True``); the first call in a process
compiles or loads it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from planner.schedule.numba_once import compiled_once
from planner.types import FloatArray, IntArray

__all__ = ["available", "walk"]


def _walk(a: FloatArray, b: FloatArray, ts: FloatArray, js: IntArray) -> int:
    """The walk over the lines ``a + b·t`` (all finite, at least one): writes the breakpoints
    into ``ts`` and the lines into ``js`` (positions in ``a``), returns how many."""
    n = a.shape[0]
    a_min = a[0]
    for i in range(1, n):
        if a[i] < a_min:
            a_min = a[i]
    cur = -1  # lowest at t = 0; of equals, the one falling fastest (the first of those)
    for i in range(n):
        if a[i] == a_min and (cur < 0 or b[i] < b[cur]):
            cur = i
    t_cur = 0.0
    ts[0] = 0.0
    m = 0
    while True:
        js[m] = cur
        m += 1
        a_c, b_c = a[cur], b[cur]
        best = math.inf
        steeper = False
        for i in range(n):
            if b[i] < b_c:  # only lines falling faster can overtake
                steeper = True
                c = (a[i] - a_c) / (b_c - b[i])
                if c > t_cur and c < best:
                    best = c
        if not steeper or not best < 1.0:
            break
        nxt = -1  # among lines crossing there, the one that stays lowest: smallest slope
        for i in range(n):
            if b[i] < b_c:
                c = (a[i] - a_c) / (b_c - b[i])
                if c > t_cur and c == best and (nxt < 0 or b[i] < b[nxt]):
                    nxt = i
        cur = nxt
        ts[m] = best
        t_cur = best
    return m


def _build() -> Callable[..., int]:
    import numba  # type: ignore[import-untyped,unused-ignore]

    jit: Any = numba.njit(cache=True, fastmath=False, nogil=True)
    fn: Callable[..., int] = jit(_walk)
    fn(np.zeros(1), np.zeros(1), np.zeros(2), np.zeros(2, dtype=np.int64))
    return fn


_load = compiled_once("planner.schedule.envelope_walk", _build)


def available() -> bool:
    """Whether numba is installed (the compiled walk is used)."""
    return _load() is not None


def walk(a: FloatArray, b: FloatArray) -> tuple[FloatArray, IntArray] | None:
    """``(breakpoints, line positions)`` of the walk over ``a + b·t``, compiled; None when
    numba is missing or a line is not finite (the numpy walk then runs)."""
    fn = _load()
    if fn is None or a.shape[0] == 0 or not (np.isfinite(a).all() and np.isfinite(b).all()):
        return None
    n = a.shape[0]
    ts = np.empty(n + 1)
    js = np.empty(n + 1, dtype=np.int64)
    m = int(fn(np.ascontiguousarray(a), np.ascontiguousarray(b), ts, js))
    return ts[:m], js[:m]
