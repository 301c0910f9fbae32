"""Shared prefixes of the table's flights: simulated once, then branched.

The profiles of one payload and speed start alike (take-off, then cruise out at the same
power); they differ from where the shorter one's cruise ends. Each group's longest profile (its
*trunk*) is simulated up to the last point where another profile of the group still has the
same power samples, in segments that end at those points (the *forks*); each profile then
continues from its fork with its own samples (its *branch*).

The samples are compared exactly (``==``), and the battery state at a fork is the whole state
of the end-state loop (SOC, unavailable charge, the two RC voltages; no load-frequency
history: such packs take the general build), so every run is the same computation as a run of
the whole profile, to the last bit (tested against the general build over the 4× grid). A run
that stops in the trunk before its fork is stopped in its branch.
"""

from __future__ import annotations

import numpy as np

from planner.battery.parameters import PackParams
from planner.battery.simulate import DEFAULT_GRID_POINTS
from planner.battery.simulate.grid import run_ends
from planner.types import BoolArray, FloatArray, IntArray

State = tuple[FloatArray, FloatArray, FloatArray, FloatArray]


def _rows_from(power: FloatArray, rows: IntArray, start: IntArray, n: int) -> FloatArray:
    """``power[rows[i], start[i] : start[i] + n]`` left-aligned, shape (len(rows), n); samples
    past the end of ``power`` read its last column (unused: beyond each run's length)."""
    cols = np.minimum(start[:, np.newaxis] + np.arange(max(n, 1)), power.shape[1] - 1)
    return np.asarray(power[rows[:, np.newaxis], cols])


def prefix_forks(
    power: FloatArray, lengths: IntArray, group: IntArray
) -> tuple[IntArray, IntArray, IntArray]:
    """Trunk of each group and the fork of each profile.

    Returns
    -------
    trunks : (G,) the trunk profile of each group (group g: the g-th distinct label)
    fork : (M,) steps the profile shares with its trunk (the trunk's own: the largest fork
        of the rest of its group, 0 if it is alone)
    group_index : (M,) the group number 0..G−1 of each profile
    """
    _, g_of = np.unique(group, return_inverse=True)
    g_of = g_of.ravel()
    order = np.lexsort((-lengths, g_of))  # by group, longest first
    first = np.unique(g_of[order], return_index=True)[1]
    trunks = order[first]
    trunk_of = trunks[g_of]
    same = power == power[trunk_of]
    fork = np.where(same.all(axis=1), power.shape[1], np.argmin(same, axis=1))
    fork = np.minimum(fork, lengths)
    others = fork.copy()
    others[trunks] = 0
    reach = np.zeros(trunks.shape[0], dtype=fork.dtype)
    np.maximum.at(reach, g_of, others)
    fork[trunks] = reach
    return trunks, fork, g_of


def shared_prefix_runs(
    pack: PackParams,
    power: FloatArray,
    lengths: IntArray,
    group: IntArray,
    soc: FloatArray,
    dt_s: float,
    *,
    rate_capacity: bool,
) -> tuple[FloatArray, BoolArray]:
    """ΔSOC and cut-off of S rested start SOCs × M profiles, shared prefixes simulated once.

    Parameters
    ----------
    pack : the pack (no load-frequency table)
    power : (M, T) motor-side power, each row zero after its own length [W]
    lengths : (M,) own length of each profile [steps]
    group : (M,) label: profiles with the same label may share a prefix (any labels are
        correct; the same payload and speed share the most)
    soc : (S,) start SOCs of rested batteries [-]
    dt_s : step length [s]
    rate_capacity : as in :func:`planner.battery.simulate_power`

    Returns
    -------
    delta_soc : (S, M) ``SOC_eff`` at the start minus at the end [-]
    hit_cutoff : (S, M)
    """
    soc = np.asarray(soc, dtype=np.float64)
    trunks, fork, g_of = prefix_forks(power, lengths, group)
    # Fork points of every group, sorted by (group, step): the snapshots of the trunk run.
    width = power.shape[1] + 1
    key = np.unique(g_of[fork > 0] * width + fork[fork > 0])
    key_g, key_step = key // width, key % width

    # The trunks, each to its last fork, in one run; the state at every fork kept.
    start = np.repeat(soc[:, np.newaxis], trunks.shape[0], axis=1)
    zero = np.zeros_like(start)
    reach = fork[trunks]
    trunk = run_ends(
        pack,
        power[trunks, : max(1, int(reach.max()))],
        dt_s,
        (start, zero, zero, zero),
        reach,
        by_power=True,
        rate_capacity=rate_capacity,
        grid_points=DEFAULT_GRID_POINTS,
        snapshots=(key_g, key_step),
    )
    assert trunk.snapshot is not None and trunk.snapshot_stopped is not None

    # Every profile from its fork (its trunk's state there) to its own end.
    m = power.shape[0]
    rested = fork == 0
    q = np.searchsorted(key, g_of * width + fork)  # the profile's fork among the snapshots
    q[rested] = 0
    state0 = trunk.snapshot[:, :, q]  # (4, S, M)
    stopped = trunk.snapshot_stopped[:, q]
    if rested.any():
        state0[0][:, rested] = soc[:, np.newaxis]
        state0[1:, :, rested] = 0.0
        stopped[:, rested] = False
    rest = lengths - fork
    branch = run_ends(
        pack,
        _rows_from(power, np.arange(m), fork, int(rest.max())),
        dt_s,
        (state0[0], state0[1], state0[2], state0[3]),
        rest,
        by_power=True,
        rate_capacity=rate_capacity,
        grid_points=DEFAULT_GRID_POINTS,
        stopped=stopped,
    )
    return soc[:, np.newaxis] - branch.soc_eff, branch.hit_cutoff
