"""The SOC filter: an extended Kalman filter (EKF) on the ECM, with its uncertainty.

States ``x = [SOC, V_TS, V_TL]`` (optionally a fourth, the inverse capacity ``1/Q``, when
``estimate_capacity=True``); measurement: the terminal voltage under the measured current.
The rate-capacity term (unavailable charge) is propagated deterministically from the measured
current, as in the simulator, so that ``SOC_eff = SOC − C_unavail/Q`` drives Voc, R and the RC
elements in the filter exactly as in :mod:`planner.battery.simulate`.

Per ``update(voltage_v, current_a, dt_s)`` (the current is taken as constant over the ``dt_s``
seconds that end at the sample):

* predict: ``SOC ← SOC − I·dt/Q``, ``V_RC ← V_RC·e^(−dt/τ) + I·R·(1 − e^(−dt/τ))``,
  ``P ← F·P·Fᵀ + Q_k`` with ``Q_k`` from the current-sensor noise and a SOC random walk;
* correct: ``y = V_meas − (Voc(SOC_eff) − I·R_series(SOC_eff) − V_TS − V_TL)``,
  ``H = [dVoc/dSOC − I·dR/dSOC, −1, −1 (, ∂V/∂(1/Q))]``, Joseph-form covariance update.

The autopilot's ``battery_remaining`` is a coulomb count against the *nominal* capacity; it
cannot see a faded battery. The EKF reads the fade through the voltage (tests quantify it).

References
----------
.. [1] G. L. Plett, "Extended Kalman filtering for battery management systems of LiPB-based HEV
   battery packs, Part 3", J. Power Sources 134(2), 2004, doi:10.1016/j.jpowsour.2004.02.033.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner.battery.estimator import defaults as dflt
from planner.battery.estimator.initial import DSOC, soc_from_rest_voltage
from planner.battery.parameters import KimQiaoRateCapacity, PackParams, UsableCapacityTable
from planner.battery.parameters.checks import finite
from planner.errors import ParameterError
from planner.types import FloatArray


@dataclass(frozen=True, slots=True)
class SocEstimate:
    """An SOC estimate with its uncertainty.

    Attributes
    ----------
    soc : estimated SOC (the charge state, 0–1) [-]
    sigma : its standard deviation [-]
    soc_eff : ``soc − C_unavail/Q`` (what drives the voltage; ≤ soc; equal to soc at rest once
        the unavailable charge has recovered) — the conservative start SOC for a re-plan [-]
    capacity_ah : the capacity the filter uses (estimated when ``estimate_capacity``) [A·h]
    voltage_residual_v : last measurement minus prediction (NaN before the first update) [V]
    resistance_factor : factor on the pack's resistances (estimated when
        ``estimate_resistance``, else 1) [-]
    resistance_sigma : its standard deviation (0 when not estimated) [-]
    capacity_sigma_ah : standard deviation of ``capacity_ah`` (0 when not estimated) [A·h]
    """

    soc: float
    sigma: float
    soc_eff: float
    capacity_ah: float
    voltage_residual_v: float = math.nan
    resistance_factor: float = 1.0
    resistance_sigma: float = 0.0
    capacity_sigma_ah: float = 0.0


class SocEstimator:
    """Extended Kalman filter for the SOC of one pack from voltage and current samples.

    Parameters
    ----------
    pack : the pack model (nominal; the truth may differ, e.g. by capacity fade)
    initial_soc : starting SOC; None means unknown (0.5 with ``initial_sigma`` ≥ 0.3) [-]
    initial_sigma : standard deviation of the starting SOC [-]
    capacity_ah : capacity to use instead of ``pack.capacity_ah`` (a known fade) [A·h]
    estimate_capacity : also estimate the capacity (a state ``1/Q``, slow random walk)
    capacity_sigma_frac : prior standard deviation of the capacity, as a fraction [-]
    estimate_resistance : also estimate a factor on every resistance of the pack (a state
        ``g``, prior 1 ± ``resistance_sigma_frac``): ageing raises the resistance, and an
        unmodelled sag would otherwise read as a lower SOC
    resistance_sigma_frac : prior standard deviation of that factor [-]
    voltage_sigma_v : measurement noise of the pack voltage [V]; default 10 mV per cell
    current_sigma_frac, current_sigma_offset_a : current-sensor noise [-], [A]
    soc_random_walk_per_sqrt_s : SOC process noise [1/√s]
    rate_capacity : propagate the cell's rate-capacity term (as the simulator does)

    Examples
    --------
    >>> from planner.battery.presets import get_pack
    >>> pack = get_pack("lipo3s5000")
    >>> ekf = SocEstimator.from_rest_voltage(pack, float(pack.voc_v(0.8)))
    >>> round(ekf.estimate.soc, 3)
    0.8
    >>> est = ekf.update(voltage_v=11.4, current_a=6.0, dt_s=1.0)
    >>> 0.0 < est.sigma < 0.2
    True
    """

    def __init__(
        self,
        pack: PackParams,
        *,
        initial_soc: float | None = None,
        initial_sigma: float = 0.1,
        capacity_ah: float | None = None,
        estimate_capacity: bool = False,
        capacity_sigma_frac: float = dflt.CAPACITY_SIGMA_FRAC,
        estimate_resistance: bool = False,
        resistance_sigma_frac: float = dflt.RESISTANCE_SIGMA_FRAC,
        voltage_sigma_v: float | None = None,
        current_sigma_frac: float = dflt.CURRENT_SIGMA_FRAC,
        current_sigma_offset_a: float = dflt.CURRENT_SIGMA_OFFSET_A,
        soc_random_walk_per_sqrt_s: float = dflt.SOC_RANDOM_WALK_PER_SQRT_S,
        rate_capacity: bool = True,
    ) -> None:
        if not isinstance(pack, PackParams):
            raise ParameterError(f"pack must be a PackParams, got {type(pack).__name__}")
        self.pack = pack
        sigma0 = finite("initial_sigma", initial_sigma)
        if sigma0 <= 0.0:
            raise ParameterError(f"initial_sigma must be > 0, got {sigma0}")
        if initial_soc is None:
            soc0, sigma0 = 0.5, max(sigma0, 0.3)
        else:
            soc0 = finite("initial_soc", initial_soc)
            if not 0.0 <= soc0 <= 1.0:
                raise ParameterError(f"initial_soc must be in [0, 1], got {soc0}")
        q_ah = pack.capacity_ah if capacity_ah is None else finite("capacity_ah", capacity_ah)
        if q_ah <= 0.0:
            raise ParameterError(f"capacity_ah must be > 0, got {q_ah}")
        cap_sigma = finite("capacity_sigma_frac", capacity_sigma_frac)
        if estimate_capacity and not 0.0 < cap_sigma < 1.0:
            raise ParameterError(f"capacity_sigma_frac must be in (0, 1), got {cap_sigma}")
        res_sigma = finite("resistance_sigma_frac", resistance_sigma_frac)
        if estimate_resistance and not 0.0 < res_sigma < 1.0:
            raise ParameterError(f"resistance_sigma_frac must be in (0, 1), got {res_sigma}")
        vs = (
            dflt.VOLTAGE_SIGMA_PER_CELL_V * pack.n_series
            if voltage_sigma_v is None
            else finite("voltage_sigma_v", voltage_sigma_v)
        )
        if vs <= 0.0:
            raise ParameterError(f"voltage_sigma_v must be > 0, got {vs}")
        self._cs_frac = finite("current_sigma_frac", current_sigma_frac)
        self._cs_off = finite("current_sigma_offset_a", current_sigma_offset_a)
        self._rw = finite("soc_random_walk_per_sqrt_s", soc_random_walk_per_sqrt_s)
        if self._cs_frac < 0.0 or self._cs_off < 0.0 or self._rw < 0.0:
            raise ParameterError("current_sigma_* and soc_random_walk_per_sqrt_s must be ≥ 0")
        self._r_meas = vs * vs
        # State layout: 0 SOC, 1 V_TS, 2 V_TL, then 1/Q and the resistance factor if estimated.
        n = 3
        self._ic = self._ir = -1
        if estimate_capacity:
            self._ic, n = n, n + 1
        if estimate_resistance:
            self._ir, n = n, n + 1
        self._x: FloatArray = np.zeros(n)
        self._x[0] = soc0
        self._p: FloatArray = np.zeros((n, n))
        self._p[0, 0] = sigma0**2
        self._p[1, 1] = self._p[2, 2] = 1e-8
        self._q_as_fixed = q_ah * 3600.0
        if self._ic >= 0:
            self._x[self._ic] = 1.0 / self._q_as_fixed
            self._p[self._ic, self._ic] = (cap_sigma * self._x[self._ic]) ** 2
        if self._ir >= 0:
            self._x[self._ir] = 1.0
            self._p[self._ir, self._ir] = res_sigma**2
        self._cu = 0.0  # unavailable charge [A·s], propagated from the measured current
        self._rate_capacity = pack.cell.rate_capacity if rate_capacity else None
        self._residual = math.nan
        self._voc = self._r0 = self._dvoc = self._dr = 0.0
        self._rc: tuple[float, ...] = ()
        self._evaluate(soc0)

    @classmethod
    def from_rest_voltage(
        cls, pack: PackParams, voltage_v: float, **kwargs: object
    ) -> SocEstimator:
        """Start from the voltage of a rested pack (OCV inverted; sigma from the OCV slope).

        The starting sigma is the voltage noise divided by dVoc/dSOC there, but at least
        :data:`~planner.battery.estimator.defaults.REST_SIGMA_FLOOR`, unless ``initial_sigma`` is
        given. Other keyword arguments go to the constructor.
        """
        if "initial_soc" in kwargs:
            raise ParameterError("initial_soc: give either a rest voltage or an initial SOC")
        soc = soc_from_rest_voltage(pack, voltage_v)
        if "initial_sigma" not in kwargs:
            vs = kwargs.get("voltage_sigma_v")
            vs_f = dflt.VOLTAGE_SIGMA_PER_CELL_V * pack.n_series if vs is None else float(vs)  # type: ignore[arg-type]
            lo, hi = max(soc - 0.01, 0.0), min(soc + 0.01, 1.0)
            slope = (float(pack.voc_v(hi)) - float(pack.voc_v(lo))) / (hi - lo)
            kwargs["initial_sigma"] = max(vs_f / max(slope, 1e-6), dflt.REST_SIGMA_FLOOR)
        return cls(pack, initial_soc=soc, **kwargs)  # type: ignore[arg-type]

    # --- the filter ------------------------------------------------------------------------
    @property
    def capacity_as(self) -> float:
        """Capacity in use [A·s]."""
        return 1.0 / float(self._x[self._ic]) if self._ic >= 0 else self._q_as_fixed

    @property
    def resistance_factor(self) -> float:
        """Factor on the pack's resistances (1 unless estimated) [-]."""
        return float(self._x[self._ir]) if self._ir >= 0 else 1.0

    @property
    def estimate(self) -> SocEstimate:
        """The current estimate."""
        q_as = self.capacity_as
        soc = float(self._x[0])
        r_sigma = q_sigma_ah = 0.0
        if self._ir >= 0:
            r_sigma = math.sqrt(max(float(self._p[self._ir, self._ir]), 0.0))
        if self._ic >= 0:
            # σ(Q) = σ(1/Q)·Q² (first order)
            inv_sigma = math.sqrt(max(float(self._p[self._ic, self._ic]), 0.0))
            q_sigma_ah = inv_sigma * q_as * q_as / 3600.0
        return SocEstimate(
            soc=soc,
            sigma=math.sqrt(max(float(self._p[0, 0]), 0.0)),
            soc_eff=soc - self._cu / q_as,
            capacity_ah=q_as / 3600.0,
            voltage_residual_v=self._residual,
            resistance_factor=self.resistance_factor,
            resistance_sigma=r_sigma,
            capacity_sigma_ah=q_sigma_ah,
        )

    def _evaluate(self, soc_eff: float) -> None:
        """Evaluate the pack at SOC_eff once: Voc, R and their slopes (central differences),
        and the RC elements (kept for the next predict step, i.e. at the interval's start)."""
        pack = self.pack
        s = min(max(soc_eff, 0.0), 1.0)
        lo, hi = max(s - DSOC, 0.0), min(s + DSOC, 1.0)
        pts = np.array([lo, s, hi])
        voc = np.asarray(pack.voc_v(pts))
        r0 = np.asarray(pack.r_series_ohm(pts))
        self._voc, self._r0 = float(voc[1]), float(r0[1])
        self._dvoc = float(voc[2] - voc[0]) / (hi - lo)
        self._dr = float(r0[2] - r0[0]) / (hi - lo)
        self._rc = tuple(float(a) for a in pack.rc(s))

    def _predict(
        self,
        x: FloatArray,
        p: FloatArray,
        i: float,
        dt: float,
        q_as: float,
        g: float,
        current_sigma_a: float | None,
    ) -> tuple[FloatArray, FloatArray]:
        """The predict step over ``dt`` [s] at the constant current ``i`` [A] (the unavailable
        charge moves with it); returns the predicted state and covariance."""
        n = x.shape[0]
        ic, ir = self._ic, self._ir
        r_ts, c_ts, r_tl, c_tl = self._rc  # at the start of the interval
        d_ts = math.exp(-dt / (r_ts * c_ts))
        d_tl = math.exp(-dt / (r_tl * c_tl))
        g_ts = r_ts * (1.0 - d_ts)
        g_tl = r_tl * (1.0 - d_tl)
        f = np.eye(n)
        f[1, 1] = d_ts
        f[2, 2] = d_tl
        if ic >= 0:
            f[0, ic] = -i * dt  # ∂SOC'/∂(1/Q)
        if ir >= 0:
            f[1, ir] = i * g_ts  # ∂V_TS'/∂g
            f[2, ir] = i * g_tl
        x_new = x.copy()
        x_new[0] = x[0] - i * dt / q_as
        x_new[1] = x[1] * d_ts + i * g * g_ts
        x_new[2] = x[2] * d_tl + i * g * g_tl
        sigma_i = self._cs_frac * abs(i) + self._cs_off
        if current_sigma_a is not None:
            sigma_i = max(finite("current_sigma_a", current_sigma_a), sigma_i)
        qk = np.zeros((n, n))
        qk[0, 0] = (sigma_i * dt / q_as) ** 2 + self._rw**2 * dt
        qk[1, 1] = (sigma_i * g * g_ts) ** 2
        qk[2, 2] = (sigma_i * g * g_tl) ** 2
        if ic >= 0:
            qk[ic, ic] = (dflt.INV_CAPACITY_WALK_FRAC_PER_SQRT_S * x[ic]) ** 2 * dt
        if ir >= 0:
            qk[ir, ir] = dflt.RESISTANCE_WALK_PER_SQRT_S**2 * dt
        p = f @ p @ f.T + qk
        # unavailable charge, deterministic from the measured current
        rc = self._rate_capacity
        if isinstance(rc, KimQiaoRateCapacity):
            decay, gain = rc.step_coefficients(dt)
            self._cu = self._cu * float(decay) + float(gain) * max(i, 0.0)
        elif isinstance(rc, UsableCapacityTable):
            self._cu = float(rc.lost_frac(i / (q_as / 3600.0))) * q_as
        x_new[0] = min(max(x_new[0], 0.0), 1.0)
        return x_new, p

    def update(
        self,
        voltage_v: float,
        current_a: float,
        dt_s: float,
        *,
        current_sigma_a: float | None = None,
        mean_current_a: float | None = None,
        tail_s: float | None = None,
    ) -> SocEstimate:
        """Take one telemetry sample and return the new estimate.

        Parameters
        ----------
        voltage_v : measured pack voltage [V]
        current_a : measured battery current, > 0 discharging (its mean over ``dt_s`` unless
            ``mean_current_a`` is given) [A]
        dt_s : time since the previous sample, > 0 [s]
        current_sigma_a : σ of this sample's current instead of the sensor's [A] (a current
            that was not measured but inferred, e.g. from the planned power)
        mean_current_a : the mean current over the ``dt_s`` before the sample, when it is
            known apart from the sample's own (over a telemetry gap: the charge the autopilot
            counted over the gap / ``dt_s``) [A]; the predict step takes it, the correction
            the sample's ``current_a``
        tail_s : with ``mean_current_a``: the last ``tail_s`` seconds of the interval were at
            the sample's ``current_a`` (a gap across a landing: the vehicle has been on the
            ground since) [s]; the rest of the counted charge is spread over the time before

        Raises
        ------
        ParameterError
            On a non-finite or non-positive voltage, a non-finite current, or dt_s ≤ 0 (the
            filter is left unchanged).
        """
        v_meas = finite("voltage_v", voltage_v)
        if v_meas <= 0.0:
            raise ParameterError(f"voltage_v must be > 0, got {v_meas}")
        i_meas = finite("current_a", current_a)
        i = i_meas if mean_current_a is None else finite("mean_current_a", mean_current_a)
        dt = finite("dt_s", dt_s)
        if dt <= 0.0:
            raise ParameterError(f"dt_s must be > 0, got {dt}")
        x, p = self._x, self._p
        n = x.shape[0]
        ic, ir = self._ic, self._ir
        q_as = self.capacity_as
        g = self.resistance_factor

        # --- predict --------------------------------------------------------------------
        segments = [(dt, i)]
        if mean_current_a is not None and tail_s is not None and 0.0 < float(tail_s) < dt:
            # the interval's last tail_s at the sample's current, the rest at what is left of
            # the counted charge (a gap that ends after a landing: the rest is the flight)
            tail = float(tail_s)
            head_a = max((i * dt - i_meas * tail) / (dt - tail), 0.0)
            segments = [(dt - tail, head_a), (tail, i_meas)]
        x_new = x
        for dt_k, i_k in segments:
            x_new, p = self._predict(x_new, p, i_k, dt_k, q_as, g, current_sigma_a)

        # --- correct --------------------------------------------------------------------
        soc_eff = float(x_new[0]) - self._cu / q_as
        self._evaluate(soc_eff)
        voc, r0, dvoc, dr = self._voc, self._r0, self._dvoc, self._dr
        i = i_meas  # the measurement is the voltage under the sample's current
        v_pred = voc - i * g * r0 - float(x_new[1]) - float(x_new[2])
        h = np.zeros(n)
        h[0] = dvoc - i * g * dr
        h[1] = -1.0
        h[2] = -1.0
        if ic >= 0:
            h[ic] = -h[0] * self._cu  # via SOC_eff = SOC − C_unavail·(1/Q)
        if ir >= 0:
            h[ir] = -i * r0
        y = v_meas - v_pred
        ph = p @ h
        s = float(h @ ph) + self._r_meas
        k = ph / s
        x_new = x_new + k * y
        ikh = np.eye(n) - np.outer(k, h)
        p = ikh @ p @ ikh.T + self._r_meas * np.outer(k, k)
        x_new[0] = min(max(x_new[0], 0.0), 1.0)
        if ic >= 0:
            x_new[ic] = max(x_new[ic], 1e-12)
        if ir >= 0:
            x_new[ir] = max(x_new[ir], 0.05)
        self._x = x_new
        self._p = 0.5 * (p + p.T)
        self._residual = y
        return self.estimate
