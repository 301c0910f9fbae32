"""Load frequency of a current waveform: the level-change rate over a sliding window.

Definition (assumption; the seed's ref [32] does not publish one): a step ``k`` is a *level
change* when ``|I[k] − I[k−1]| > threshold_a`` (with ``I[−1] = 0``: the battery was at rest
before the record). The load frequency at step ``k`` counts the level changes among the last
``w = round(window_s/dt)`` steps up to and including ``k`` and divides by ``2·window_s``::

    f[k] = #changes(k−w < j ≤ k) / (2·window_s)            [Hz]

A square wave of period P has two level changes per period, so ``f = 1/P`` once the window is
full; a constant load has ``f = 0``. Changes before the record count as none, so the estimate
builds up over the first window (conservative: the loss starts at zero).

The batch simulator uses the same definition online, on the current it computes: the loss of
step ``k`` uses ``f[k−1]`` (the changes up to the previous step), so the model stays causal.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from planner.errors import ParameterError
from planner.types import FloatArray


def level_changes(current_a: FloatArray | object, threshold_a: float) -> FloatArray:
    """Boolean-as-float mask of level changes, same shape as ``current_a`` ((T,) or (N, T))."""
    i = np.asarray(current_a, dtype=np.float64)
    if i.ndim not in (1, 2) or i.shape[-1] < 1:
        raise ParameterError(f"current_a must have shape (T,) or (N, T), got {i.shape}")
    if not np.all(np.isfinite(i)):
        raise ParameterError("current_a must be finite")
    if not np.isfinite(threshold_a) or threshold_a <= 0.0:
        raise ParameterError(f"threshold_a must be > 0, got {threshold_a}")
    prev = np.concatenate([np.zeros((*i.shape[:-1], 1)), i[..., :-1]], axis=-1)
    return np.asarray((np.abs(i - prev) > threshold_a).astype(np.float64))


def load_frequency_hz(
    current_a: FloatArray | object, dt_s: float, *, window_s: float = 600.0, threshold_a: float
) -> FloatArray:
    """Load frequency at each step of a current waveform, (T,) or (N, T) [Hz].

    Parameters
    ----------
    current_a : battery current [A]
    dt_s : step length [s]
    window_s : sliding window [s]
    threshold_a : smallest current step that counts as a level change [A]

    Examples
    --------
    >>> i = np.tile([1.0] * 10 + [3.0] * 10, 60)          # square wave, period 20 s
    >>> float(load_frequency_hz(i, 1.0, window_s=600.0, threshold_a=0.5)[-1])
    0.05
    """
    if not np.isfinite(dt_s) or dt_s <= 0.0:
        raise ParameterError(f"dt_s must be > 0, got {dt_s}")
    if not np.isfinite(window_s) or window_s <= 0.0:
        raise ParameterError(f"window_s must be > 0, got {window_s}")
    changes = level_changes(current_a, threshold_a)
    w = max(1, round(window_s / dt_s))
    cs = np.cumsum(changes, axis=-1)
    lagged = np.zeros_like(cs)
    if cs.shape[-1] > w:
        lagged[..., w:] = cs[..., :-w]
    return np.asarray((cs - lagged) / (2.0 * window_s))


class LoadFrequencyEstimator:
    """The same estimate, live, for samples at a variable interval (sitl_mock, executor).

    ``update(current_a, dt_s)`` records one sample held for ``dt_s`` seconds and returns the
    level-change rate over the last ``window_s`` seconds [Hz]: a change counts while the
    sample at which it happened starts in ``[t − window_s, t)``, ``t`` being the time after
    the update. At a constant ``dt`` this is exactly :func:`load_frequency_hz`.
    """

    def __init__(self, *, window_s: float = 600.0, threshold_a: float) -> None:
        if not np.isfinite(window_s) or window_s <= 0.0:
            raise ParameterError(f"window_s must be > 0, got {window_s}")
        if not np.isfinite(threshold_a) or threshold_a <= 0.0:
            raise ParameterError(f"threshold_a must be > 0, got {threshold_a}")
        self.window_s = float(window_s)
        self.threshold_a = float(threshold_a)
        self._time_s = 0.0
        self._prev_a = 0.0
        self._changes: deque[float] = deque()

    def update(self, current_a: float, dt_s: float) -> float:
        if not np.isfinite(current_a):
            raise ParameterError(f"current_a must be finite, got {current_a}")
        if not np.isfinite(dt_s) or dt_s <= 0.0:
            raise ParameterError(f"dt_s must be > 0, got {dt_s}")
        if abs(current_a - self._prev_a) > self.threshold_a:
            self._changes.append(self._time_s)
        self._prev_a = float(current_a)
        self._time_s += float(dt_s)
        while self._changes and self._changes[0] <= self._time_s - self.window_s - 1e-9:
            self._changes.popleft()
        return self.frequency_hz

    @property
    def frequency_hz(self) -> float:
        """The current estimate [Hz]."""
        return len(self._changes) / (2.0 * self.window_s)
