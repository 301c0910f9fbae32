"""N copies of the executor's SOC estimator, advanced together (numpy over the copies).

:class:`BatchExecutorEkf` is :class:`planner.battery.estimator.ExecutorSocEstimator` — the EKF
on the ECM with states ``[SOC, V_TS, V_TL, 1/Q, g]`` (capacity and resistance factor estimated,
the unavailable charge propagated from the measured current) — written once more with every
scalar replaced by an array over N filters, because one scalar update costs ≈ 0.5 ms and the
fault matrix needs millions of them. The equations, constants and clamps are the scalar
filter's, in the same order (see its module docstring). ``tests/planner/safety/
test_fault_matrix_ekf.py`` feeds the same samples (uneven steps, a blackout gap, a loaded
start) to both and requires the same SOC, σ, capacity and resistance factor to 1e-9: any change
to the scalar filter that is not made here fails that test.

A filter with no sample at a step (``active`` False: a blackout, or its timeline has ended) is
left unchanged, as the executor does when no sample arrives; the next sample's ``dt_s`` covers
the gap, and its ``mean_current_a`` (the charge the autopilot counted over the gap, see
:func:`api.executor.battery.interval_current`) drives the predict step over it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.battery import PackParams
from planner.battery.estimator import (
    CAPACITY_SIGMA_FRAC,
    CURRENT_SIGMA_FRAC,
    CURRENT_SIGMA_OFFSET_A,
    INV_CAPACITY_WALK_FRAC_PER_SQRT_S,
    LOADED_START_SIGMA,
    RESISTANCE_SIGMA_FRAC,
    RESISTANCE_WALK_PER_SQRT_S,
    REST_C_RATE,
    REST_SIGMA_FLOOR,
    SOC_RANDOM_WALK_PER_SQRT_S,
    VOLTAGE_SIGMA_PER_CELL_V,
)
from planner.battery.estimator.initial import DSOC as _DSOC
from planner.battery.parameters import KimQiaoRateCapacity

IC, IR = 3, 4  # state indices of 1/Q and g


@dataclass(frozen=True)
class BatchEstimate:
    """The fields of :class:`planner.battery.estimator.SocEstimate` the executor reads, (N,)."""

    soc: np.ndarray
    sigma: np.ndarray
    soc_eff: np.ndarray
    capacity_ah: np.ndarray
    resistance_factor: np.ndarray
    resistance_sigma: np.ndarray
    capacity_sigma_ah: np.ndarray


def _soc_from_rest_voltage(pack: PackParams, v: np.ndarray) -> np.ndarray:
    s = np.linspace(0.0, 1.0, 10001)
    voc_u, first = np.unique(np.asarray(pack.voc_v(s)), return_index=True)
    x = np.interp(v, voc_u, s[first])
    for _ in range(2):
        f = np.asarray(pack.voc_v(x)) - v
        hi, lo = np.minimum(x + _DSOC, 1.0), np.maximum(x - _DSOC, 0.0)
        df = (np.asarray(pack.voc_v(hi)) - np.asarray(pack.voc_v(lo))) / (hi - lo)
        ok = (x > 0.0) & (x < 1.0) & (df > 0.0)
        x = np.where(ok, np.clip(x - f / np.where(ok, df, 1.0), 0.0, 1.0), x)
    return x


def _soc_from_loaded_voltage(pack: PackParams, v: np.ndarray, i: np.ndarray) -> np.ndarray:
    lo, hi = np.zeros_like(v), np.ones_like(v)
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        below = np.asarray(pack.voc_v(mid)) < v + i * np.asarray(pack.r_series_ohm(mid))
        lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
    return 0.5 * (lo + hi)


class BatchExecutorEkf:
    """N executor EKFs started from their first samples (``voltage_v``, ``current_a``: (N,))."""

    def __init__(
        self, pack: PackParams, voltage_v: np.ndarray, current_a: np.ndarray, clone: bool = False
    ) -> None:
        rc = pack.cell.rate_capacity
        if rc is not None and not isinstance(rc, KimQiaoRateCapacity):
            raise ValueError("BatchExecutorEkf: only the Kim & Qiao rate-capacity term")
        self.pack, self._rc_model = pack, rc
        v = np.asarray(voltage_v, dtype=float)
        i = np.asarray(current_a, dtype=float)
        n = v.size
        vs = VOLTAGE_SIGMA_PER_CELL_V * pack.n_series
        self._r_meas = vs * vs
        rest = np.abs(i) <= REST_C_RATE * pack.capacity_ah
        soc_r = _soc_from_rest_voltage(pack, v)
        lo, hi = np.maximum(soc_r - 0.01, 0.0), np.minimum(soc_r + 0.01, 1.0)
        slope = (np.asarray(pack.voc_v(hi)) - np.asarray(pack.voc_v(lo))) / (hi - lo)
        sigma_r = np.maximum(vs / np.maximum(slope, 1e-6), REST_SIGMA_FLOOR)
        soc0 = np.where(rest, soc_r, _soc_from_loaded_voltage(pack, v, i))
        sigma0 = np.where(rest, sigma_r, LOADED_START_SIGMA)
        q_as = pack.capacity_ah * 3600.0
        m = 6 if clone else 5  # what-if: a 6th state, a frozen copy of the SOC (clone_soc)
        self.x = np.zeros((n, m))
        self.x[:, 0], self.x[:, IC], self.x[:, IR] = soc0, 1.0 / q_as, 1.0
        self.p = np.zeros((n, m, m))
        self.p[:, 0, 0] = sigma0**2
        self.p[:, 1, 1] = self.p[:, 2, 2] = 1e-8
        self.p[:, IC, IC] = (CAPACITY_SIGMA_FRAC * self.x[:, IC]) ** 2
        self.p[:, IR, IR] = RESISTANCE_SIGMA_FRAC**2
        self.cu = np.zeros(n)
        self._eye = np.broadcast_to(np.eye(m), (n, m, m))
        self._cu_clone = np.zeros(n)
        self._evaluate(soc0)

    def _evaluate(self, soc_eff: np.ndarray) -> None:
        pack = self.pack
        s = np.clip(soc_eff, 0.0, 1.0)
        lo, hi = np.maximum(s - _DSOC, 0.0), np.minimum(s + _DSOC, 1.0)
        pts = np.concatenate([lo, s, hi])
        voc = np.asarray(pack.voc_v(pts)).reshape(3, -1)
        r0 = np.asarray(pack.r_series_ohm(pts)).reshape(3, -1)
        self._voc, self._r0 = voc[1], r0[1]
        self._dvoc = (voc[2] - voc[0]) / (hi - lo)
        self._dr = (r0[2] - r0[0]) / (hi - lo)
        self._rc = tuple(np.asarray(a, dtype=float) * np.ones_like(s) for a in pack.rc(s))

    def _predict(
        self, x: np.ndarray, p: np.ndarray, cu: np.ndarray, dt: np.ndarray, i: np.ndarray,
        q_as: np.ndarray, g: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
        """The scalar filter's ``_predict`` over (N,) intervals ``dt`` [s] at currents ``i`` [A]
        (``dt`` = 0: unchanged)."""
        r_ts, c_ts, r_tl, c_tl = self._rc
        d_ts, d_tl = np.exp(-dt / (r_ts * c_ts)), np.exp(-dt / (r_tl * c_tl))
        g_ts, g_tl = r_ts * (1.0 - d_ts), r_tl * (1.0 - d_tl)
        f = self._eye.copy()
        f[:, 1, 1], f[:, 2, 2] = d_ts, d_tl
        f[:, 0, IC] = -i * dt
        f[:, 1, IR], f[:, 2, IR] = i * g_ts, i * g_tl
        xn = x.copy()
        xn[:, 0] = x[:, 0] - i * dt / q_as
        xn[:, 1] = x[:, 1] * d_ts + i * g * g_ts
        xn[:, 2] = x[:, 2] * d_tl + i * g * g_tl
        sigma_i = CURRENT_SIGMA_FRAC * np.abs(i) + CURRENT_SIGMA_OFFSET_A
        qk = np.zeros_like(p)
        qk[:, 0, 0] = (sigma_i * dt / q_as) ** 2 + SOC_RANDOM_WALK_PER_SQRT_S**2 * dt
        qk[:, 1, 1] = (sigma_i * g * g_ts) ** 2
        qk[:, 2, 2] = (sigma_i * g * g_tl) ** 2
        qk[:, IC, IC] = (INV_CAPACITY_WALK_FRAC_PER_SQRT_S * x[:, IC]) ** 2 * dt
        qk[:, IR, IR] = RESISTANCE_WALK_PER_SQRT_S**2 * dt
        pn = f @ p @ f.transpose(0, 2, 1) + qk
        if self._rc_model is not None:
            decay, gain = self._rc_model.step_coefficients(dt)
            cu = cu * decay + gain * np.maximum(i, 0.0)
        xn[:, 0] = np.clip(xn[:, 0], 0.0, 1.0)
        return xn, pn, cu

    def update(
        self,
        dt_s: np.ndarray,
        voltage_v: np.ndarray,
        current_a: np.ndarray,
        active: np.ndarray,
        mean_current_a: np.ndarray | None = None,
        tail_s: np.ndarray | None = None,
    ) -> None:
        """One sample for each ``active`` filter: (N,) interval [s], voltage [V], current [A];
        ``mean_current_a``: the mean current over the interval where it is known apart from
        the sample's (a counted telemetry gap; the scalar filter's ``mean_current_a``), NaN
        elsewhere [A]; ``tail_s``: the scalar filter's ``tail_s`` (NaN: none) [s]."""
        if not active.any():
            return
        x, p = self.x, self.p
        dt = np.where(active, dt_s, 1.0)
        i_meas = np.where(active, current_a, 0.0)
        gap = None if mean_current_a is None else active & np.isfinite(mean_current_a)
        i = i_meas if gap is None else np.where(gap, np.nan_to_num(mean_current_a), i_meas)
        v_meas = np.where(active, voltage_v, self._voc)
        q_as = 1.0 / x[:, IC]
        g = x[:, IR]
        # --- predict (two segments where a gap ends after a landing: the scalar's tail_s)
        segs = [(dt, i)]
        if tail_s is not None and gap is not None:
            tail = np.where(gap & np.isfinite(tail_s) & (np.nan_to_num(tail_s) > 0.0)
                            & (np.nan_to_num(tail_s) < dt), np.nan_to_num(tail_s), 0.0)  # fmt: skip
            split = tail > 0.0
            head_a = np.maximum((i * dt - i_meas * tail) / np.where(split, dt - tail, 1.0), 0.0)
            segs = [(np.where(split, dt - tail, dt), np.where(split, head_a, i)),
                    (tail, np.where(split, i_meas, 0.0))]  # fmt: skip
        xn, pn, cu = x, p, self.cu
        for dt_k, i_k in segs:
            xn, pn, cu = self._predict(xn, pn, cu, dt_k, i_k, q_as, g)
        # --- correct
        old = (self._voc, self._r0, self._dvoc, self._dr, self._rc)
        self._evaluate(xn[:, 0] - cu / q_as)
        voc, r0, dvoc, dr = self._voc, self._r0, self._dvoc, self._dr
        i = i_meas  # the measurement is the voltage under the sample's current
        v_pred = voc - i * g * r0 - xn[:, 1] - xn[:, 2]
        h = np.zeros_like(x)
        h[:, 0] = dvoc - i * g * dr
        h[:, 1] = h[:, 2] = -1.0
        h[:, IC] = -h[:, 0] * cu
        h[:, IR] = -i * r0
        y = v_meas - v_pred
        ph = np.einsum("nij,nj->ni", pn, h)
        s = np.einsum("ni,ni->n", h, ph) + self._r_meas
        k = ph / s[:, None]
        xn = xn + k * y[:, None]
        ikh = self._eye - k[:, :, None] * h[:, None, :]
        pn = ikh @ pn @ ikh.transpose(0, 2, 1) + self._r_meas * (k[:, :, None] * k[:, None, :])
        xn[:, 0] = np.clip(xn[:, 0], 0.0, 1.0)
        xn[:, IC] = np.maximum(xn[:, IC], 1e-12)
        xn[:, IR] = np.maximum(xn[:, IR], 0.05)
        pn = 0.5 * (pn + pn.transpose(0, 2, 1))
        a = active
        self.x = np.where(a[:, None], xn, x)
        self.p = np.where(a[:, None, None], pn, p)
        self.cu = np.where(a, cu, self.cu)
        self._voc = np.where(a, self._voc, old[0])
        self._r0 = np.where(a, self._r0, old[1])
        self._dvoc = np.where(a, self._dvoc, old[2])
        self._dr = np.where(a, self._dr, old[3])
        self._rc = tuple(np.where(a, new, prev) for new, prev in zip(self._rc, old[4], strict=True))

    def take(self, idx: np.ndarray) -> BatchExecutorEkf:
        """A copy of the filters ``idx`` as they are now (every per-filter array sliced; the
        update is element by element, so each runs on as it would in the whole batch)."""
        out = object.__new__(type(self))
        n = self.x.shape[0]
        for name, val in self.__dict__.items():
            if isinstance(val, np.ndarray) and val.ndim and val.shape[0] == n:
                val = val[idx].copy()
            elif (
                isinstance(val, tuple)
                and val
                and all(isinstance(a, np.ndarray) and a.ndim and a.shape[0] == n for a in val)
            ):
                val = tuple(a[idx].copy() for a in val)
            setattr(out, name, val)
        return out

    def clone_soc(self) -> None:
        """What-if (stochastic cloning): freeze a copy of the SOC with its covariance, so that
        :meth:`delta_since_clone` gives the SOC_eff drop since now with the σ of the difference
        (the two estimates' errors are correlated; the executor takes them as independent)."""
        if self.x.shape[1] != 6:
            raise ValueError("BatchExecutorEkf(clone=True) needed")
        self.x[:, 5] = self.x[:, 0]
        self.p[:, 5, :] = self.p[:, 0, :]
        self.p[:, :, 5] = self.p[:, :, 0]
        self.p[:, 5, 5] = self.p[:, 0, 0]
        self._cu_clone = self.cu.copy()
        self._q_clone = 1.0 / self.x[:, IC]

    def delta_since_clone(self) -> tuple[np.ndarray, np.ndarray]:
        """(SOC_eff at the clone − SOC_eff now, its σ) (the unavailable charge as propagated)."""
        x, p = self.x, self.p
        before = x[:, 5] - self._cu_clone / self._q_clone
        now = x[:, 0] - self.cu * x[:, IC]
        var = p[:, 0, 0] + p[:, 5, 5] - 2.0 * p[:, 0, 5]
        return before - now, np.sqrt(np.maximum(var, 1e-12))

    @property
    def estimate(self) -> BatchEstimate:
        x, p = self.x, self.p
        q_as = 1.0 / x[:, IC]
        return BatchEstimate(
            soc=x[:, 0].copy(),
            sigma=np.sqrt(np.maximum(p[:, 0, 0], 0.0)),
            soc_eff=x[:, 0] - self.cu / q_as,
            capacity_ah=q_as / 3600.0,
            resistance_factor=x[:, IR].copy(),
            resistance_sigma=np.sqrt(np.maximum(p[:, IR, IR], 0.0)),
            capacity_sigma_ah=np.sqrt(np.maximum(p[:, IC, IC], 0.0)) * q_as * q_as / 3600.0,
        )
