"""Reading a group's answers from a :class:`planner.schedule.subset_dp.SubsetDP`.

For a group of the DP's tasks, listed in the group's own order, :class:`GroupReads` gives what
the DP over that group alone would: the DP mask of each of its subsets, each subset's
predecessor and path (ties resolved in the group's order), and the ``optimal`` (best) and
``worst`` answers, remembered per group. The values of a group's subsets are the DP's own (a
subset's value depends only on its own subsets).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence

import numpy as np

from planner.errors import ParameterError
from planner.types import FloatArray, IntArray

__all__ = ["GroupReads", "popcount"]

Key = tuple[int, float]
#: Group answers remembered per DP (assumption: a plan reads a few dozen groups; a DP
#: remembered across requests meets the groups of every re-plan of its tasks).
_ANSWERS_MAX = 1024


@functools.cache
def _all_masks(n: int) -> IntArray:
    """Every mask below 2ⁿ in order (read-only)."""
    out = np.arange(1 << n, dtype=np.int64)
    out.flags.writeable = False
    return out


@functools.cache
def _popcount(n: int) -> IntArray:
    idx = np.arange(1 << n, dtype=np.int64)
    pc = np.zeros(1 << n, dtype=np.int64)
    for b in range(n):
        pc += (idx >> b) & 1
    pc.flags.writeable = False
    return pc


def popcount(n: int) -> IntArray:
    """Number of set bits of every mask below 2ⁿ (read-only, made once per n)."""
    return _popcount(n)


class GroupReads:
    """The group reads of :class:`~planner.schedule.subset_dp.SubsetDP` (mixed into it: it
    sets ``n``, ``value``, ``last``, ``ends_table`` and ``_answers``)."""

    n: int
    value: FloatArray
    last: IntArray
    ends_table: FloatArray
    _answers: dict[tuple[str, tuple[int, ...]], tuple[tuple[int, ...], Key]]

    def group_masks(self, members: Sequence[int]) -> IntArray:
        """The DP's mask of every subset of ``members`` (tasks listed in the group's order),
        indexed by the group's own mask (bit b = ``members[b]``)."""
        m = len(members)
        if m == self.n and all(j == b for b, j in enumerate(members)):
            return _all_masks(m)  # every task in list order: each mask is itself
        pos = np.arange(1 << m, dtype=np.int64)
        out = np.zeros(1 << m, dtype=np.int64)
        for b, j in enumerate(members):
            out |= ((pos >> b) & 1) << j
        return out

    def group_last(self, members: Sequence[int], mask: int) -> int:
        """The group DP's predecessor of the subset ``mask`` (a DP mask): the first member, in
        the group's order, whose transition reaches the subset's value; −1 if none."""
        target = self.value[mask]
        if not np.isfinite(target):
            return -1
        table = self.ends_table
        # ``last`` is the lowest task index whose transition reaches the value (both
        # reductions keep the first of equal ones in increasing task index), so only a member
        # listed before it with a higher task index can be the group's first.
        low = int(self.last[mask])
        pos = list(members).index(low) if low >= 0 and mask >> low & 1 else -1
        if pos < 0:  # not reached by a transition recorded here: scan the whole group
            pos = len(members)
        for b in range(pos):
            j = members[b]
            bit = 1 << j
            if j > low and mask & bit and table[j, mask ^ bit] == target:
                return b
        if pos < len(members):
            return pos
        return -1

    def group_path(self, members: Sequence[int], mask: int) -> list[int]:
        """Group positions, first to last, on the group DP's path to ``mask`` (a DP mask)."""
        order: list[int] = []
        while mask:
            b = self.group_last(members, mask)
            if b < 0:
                raise ParameterError("subset DP: no path to that subset")
            order.append(b)
            mask ^= 1 << members[b]
        order.reverse()
        return order

    def best_of(self, members: Sequence[int]) -> tuple[list[int], Key]:
        """:meth:`_best_of`, remembered per group (the group's subsets must be filled)."""
        return self._answer("max", members, self._best_of)

    def worst_of(self, members: Sequence[int]) -> tuple[list[int], Key]:
        """:meth:`_worst_of`, remembered per group."""
        return self._answer("min", members, self._worst_of)

    def _answer(
        self,
        kind: str,
        members: Sequence[int],
        compute: Callable[[Sequence[int]], tuple[list[int], Key]],
    ) -> tuple[list[int], Key]:
        key = (kind, tuple(members))
        hit = self._answers.get(key)
        if hit is None:
            path, k = compute(key[1])
            if len(self._answers) >= _ANSWERS_MAX:
                self._answers.clear()
            hit = self._answers[key] = (tuple(path), k)
        return list(hit[0]), hit[1]

    def _best_of(self, members: Sequence[int]) -> tuple[list[int], Key]:
        """``optimal``'s answer for the group: the path (group positions) to its best
        completable subset of the most tasks, and the key ``(k, s_k)``."""
        full = 0
        for j in members:
            full |= 1 << j
        if np.isfinite(self.value[full]):
            return self.group_path(members, full), (len(members), float(self.value[full]))
        gm = self.group_masks(members)
        val = self.value[gm]
        pc = popcount(len(members))
        reach = np.isfinite(val)
        best_k = int(pc[reach].max())
        cand = np.flatnonzero(reach & (pc == best_k))
        g = int(cand[np.argmax(val[cand])])
        return self.group_path(members, int(gm[g])), (best_k, float(val[g]))

    def _worst_of(self, members: Sequence[int]) -> tuple[list[int], Key]:
        """``worst``'s answer for the group (a ``"min"`` DP): the tasks up to and including the
        earliest failure that can be forced (group positions), else the path to the lowest
        final SOC; and the key ``(k, s_k)``."""
        m = len(members)
        gm = self.group_masks(members)
        val = self.value[gm]
        pc = popcount(m)
        pos = np.arange(1 << m, dtype=np.int64)
        table = self.ends_table
        for k in range(m):
            layer = pos[(pc == k) & np.isfinite(val)]
            best: tuple[float, int, int] | None = None
            for b, j in enumerate(members):
                src = layer[((layer >> b) & 1) == 0]
                if src.size == 0:
                    continue
                fails = table[j, gm[src]] == -np.inf
                if fails.any():
                    cand = src[fails]
                    g = int(cand[np.argmin(val[cand])])
                    if best is None or val[g] < best[0]:
                        best = (float(val[g]), g, b)
            if best is not None:
                soc_k, g, b = best
                return [*self.group_path(members, int(gm[g])), b], (k, soc_k)
        full = int(gm[-1])
        return self.group_path(members, full), (m, float(self.value[full]))
