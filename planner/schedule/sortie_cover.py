"""The fewest fresh batteries that cover each set of tasks: the table behind the exact sortie
partition (:func:`planner.schedule.sorties._exact_partition`).

``cover[s]`` is the fewest fresh batteries whose feasible subsets partition the set ``s``, and
``choice[s]`` the first of them: of the feasible subsets that hold the set's lowest task, the
one with the fewest batteries for the rest, of equal counts the largest mask (the first one the
walk over the set's submasks, from the largest down, meets with a strict improvement). Up to
:data:`_PYTHON_UP_TO` tasks the sets are walked one by one in Python; beyond, one vectorised
step per set size over every (set, subset) pair (about 3ⁿ/2 pairs, listed once per n), with the
same minimum and the same tie rule (``tests/planner/test_sorties_partition.py``).

The table is a pure function of ``n`` and the fresh battery's feasible subsets, which every
re-plan of the same tasks asks again (the fresh battery's walk is from SOC 1.0 whatever the
current SOC): the last :data:`_KEPT` tables are remembered by those exact inputs.
"""

from __future__ import annotations

import functools

import numpy as np

from planner.types import IntArray

__all__ = ["cover_table"]

#: Up to this many tasks the walk in Python is cheaper than the arrays' set-up (measured on a
#: loaded machine, 3-task batteries: 6 tasks 0.13 ms in Python, 0.42 ms vectorised; 8 tasks
#: 0.73 / 0.59 ms; 10 tasks 5.5 / 1.6 ms; listing the pairs costs about 30 ms once, at n = 10).
_PYTHON_UP_TO = 7


#: Cover tables remembered (at most 16 kB each, at 10 tasks), by ``(n, feasible subsets)``.
_KEPT = 64
_TABLES: dict[tuple[int, tuple[bool, ...]], tuple[list[int], list[int]]] = {}


def cover_table(n: int, feas_fresh: list[bool]) -> tuple[list[int], list[int]]:
    """(cover, choice) over the 2ⁿ sets (module docstring); a set no battery sequence covers
    has cover ``n + 1`` and choice 0. The lists may be remembered and shared: read them only."""
    key = (n, tuple(feas_fresh))
    found = _TABLES.get(key)
    if found is None:
        found = _cover_python(n, feas_fresh) if n <= _PYTHON_UP_TO else _cover_numpy(n, feas_fresh)
        if len(_TABLES) >= _KEPT:
            _TABLES.clear()
        if _KEPT > 0:  # 0: nothing remembered (the tests' reference)
            _TABLES[key] = found
    return found


def _cover_python(n: int, feas_fresh: list[bool]) -> tuple[list[int], list[int]]:
    full = (1 << n) - 1
    inf = n + 1
    cover = [inf] * (1 << n)
    choice = [0] * (1 << n)
    cover[0] = 0
    # the fresh battery's feasible subsets by their lowest task, in decreasing mask order (the
    # order in which the submask walk below meets them): a set's first battery takes its lowest
    # task, so only these can be it; when fewer than the set's submasks, they are the ones tried
    by_low: list[list[int]] = [[] for _ in range(n)]
    for t in range(full, 0, -1):
        if feas_fresh[t]:
            by_low[(t & -t).bit_length() - 1].append(t)
    for s in range(1, 1 << n):
        low = s & -s
        rest = s ^ low
        best, pick = inf, 0
        listed = by_low[low.bit_length() - 1]
        if len(listed) < 1 << rest.bit_count():
            for t in listed:  # feasible, containing low; those inside s, largest first
                if t & s == t and cover[s ^ t] + 1 < best:
                    best, pick = cover[s ^ t] + 1, t
        else:
            sub = rest
            while True:
                t = sub | low
                if feas_fresh[t] and cover[s ^ t] + 1 < best:
                    best, pick = cover[s ^ t] + 1, t
                if sub == 0:
                    break
                sub = (sub - 1) & rest
        cover[s], choice[s] = best, pick
    return cover, choice


@functools.cache
def _pairs(n: int) -> tuple[IntArray, IntArray, list[tuple[int, int, IntArray, IntArray]]]:
    """Every (set s ≥ 1, subset t ∋ lowest task of s), sorted by the size of s, then s; per set
    size: the pairs' range, where each set's run starts, and the sets (read-only)."""
    size = 1 << n
    masks = np.arange(size, dtype=np.int64)
    ss, tt = [], []
    for t0 in range(0, size, 256):  # blocks of subsets: at most 256 × 2ⁿ booleans at a time
        t = masks[t0 : t0 + 256, None]
        inside = ((t & masks[None, :]) == t) & ((t & (masks & -masks)[None, :]) != 0)
        ti, si = np.nonzero(inside)
        tt.append(ti + t0)
        ss.append(si)
    s_all, t_all = np.concatenate(ss), np.concatenate(tt)
    pc = np.zeros(size, dtype=np.int64)
    for b in range(n):
        pc += (masks >> b) & 1
    order = np.lexsort((s_all, pc[s_all]))
    s_all, t_all = s_all[order], t_all[order]
    layers = []
    cuts = np.searchsorted(pc[s_all], np.arange(1, n + 2))
    for k in range(n):
        a, b = int(cuts[k]), int(cuts[k + 1])
        sk = s_all[a:b]
        first = np.ones(sk.shape[0], dtype=bool)
        first[1:] = sk[1:] != sk[:-1]
        starts = np.flatnonzero(first)
        layers.append((a, b, starts, sk[starts]))
    for arr in (s_all, t_all):
        arr.flags.writeable = False
    return s_all, t_all, layers


def _cover_numpy(n: int, feas_fresh: list[bool]) -> tuple[list[int], list[int]]:
    size = 1 << n
    full, inf = size - 1, n + 1
    s_all, t_all, layers = _pairs(n)
    feas = np.asarray(feas_fresh, dtype=bool)
    cover = np.full(size, inf, dtype=np.int64)
    cover[0] = 0
    choice = np.zeros(size, dtype=np.int64)
    for a, b, starts, sets in layers:  # sets of one size; their rests are smaller, so final
        s, t = s_all[a:b], t_all[a:b]
        c = cover[s ^ t] + 1
        c = np.where(feas[t] & (c < inf), c, inf)
        key = np.minimum.reduceat(c * size + (full - t), starts)  # fewest, then largest t
        best = key // size
        cover[sets] = best
        choice[sets] = np.where(best < inf, full - key % size, 0)
    return cover.tolist(), choice.tolist()
