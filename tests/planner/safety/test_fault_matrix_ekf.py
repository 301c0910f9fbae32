"""The fault matrix's batched estimator (benchmarks/faults/ekf_batch.py) is the executor's EKF
(planner.battery.estimator.ExecutorSocEstimator): the same samples give the same estimate.

Independent computation: the scalar filter, one object per flight, fed sample by sample as the
executor feeds it. Tolerance 1e-9: the two differ only in floating-point order of operations
(a 5×5 matrix product per step), ≈ 1e-15 per step over a few hundred steps."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[3]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from benchmarks.faults.ekf_batch import BatchExecutorEkf  # noqa: E402
from planner.battery import simulate_power  # noqa: E402
from planner.battery.estimator import for_executor  # noqa: E402
from planner.battery.presets import get_pack  # noqa: E402


def test_batch_filter_equals_the_executor_filter() -> None:
    pack = get_pack("ecker3s1p")
    rng = np.random.default_rng(5)
    n, t = 4, 240
    power = rng.uniform(80.0, 260.0, (n, t))
    power[:, 200:] = 0.0  # landed: the pack rests
    truth = simulate_power(pack, power, 1.0, np.array([0.95, 0.7, 0.5, 0.35]))
    v = truth.voltage_v + rng.normal(0.0, 0.015, (n, t))
    i = truth.current_a + rng.normal(0.0, 0.05, (n, t))
    # filter 1 starts under load (the loaded-voltage start), filter 2 has a 40 s blackout,
    # filter 3 samples every 2 s (uneven gaps where a sample is lost)
    i0 = np.array([0.0, 12.0, 0.0, 0.0])
    v0 = np.asarray(pack.voc_v(np.array([0.95, 0.7, 0.5, 0.35]))) - i0 * 0.05
    active = np.ones((n, t), dtype=bool)
    active[2, 60:100] = False
    active[3, 1::2] = False
    active[3, 150] = False
    batch = BatchExecutorEkf(pack, v0, i0)
    scalars = [for_executor(pack, float(v0[k]), float(i0[k])) for k in range(n)]
    last = np.full(n, -1.0)
    for col in range(t):
        now = float(col)
        batch.update(now - last, v[:, col], i[:, col], active[:, col])
        for k in range(n):
            if active[k, col]:
                scalars[k].update(now - last[k], float(v[k, col]), float(i[k, col]))
        last = np.where(active[:, col], now, last)
    est = batch.estimate
    for k, s in enumerate(scalars):
        e = s.estimate
        assert abs(est.soc_eff[k] - e.soc_eff) < 1e-9, k
        assert abs(est.sigma[k] - e.sigma) < 1e-9, k
        assert abs(est.capacity_ah[k] - e.capacity_ah) < 1e-9, k
        assert abs(est.resistance_factor[k] - e.resistance_factor) < 1e-9, k
        assert abs(est.resistance_sigma[k] - e.resistance_sigma) < 1e-9, k
        assert abs(est.capacity_sigma_ah[k] - e.capacity_sigma_ah) < 1e-9, k
    # and the filters did move: the estimates are not their starting values
    assert np.all(np.abs(est.soc_eff - np.array([0.95, 0.7, 0.5, 0.35])) > 0.02)


def test_cloned_soc_gives_the_drop_with_the_sigma_of_the_difference() -> None:
    """The what-if ``--what-if-clone``: a frozen copy of the SOC state leaves the filter's
    estimates unchanged, and the SOC_eff drop it gives is within 2σ of the truth's drop, where
    σ is the σ of the difference (independent computation: the truth battery's own SOC_eff)."""
    pack = get_pack("ecker3s1p")
    rng = np.random.default_rng(9)
    n, t = 6, 260
    power = rng.uniform(80.0, 220.0, (n, t))
    power[:, 200:] = 0.0
    soc0 = np.array([0.95, 0.85, 0.75, 0.65, 0.55, 0.45])
    truth = simulate_power(pack, power, 1.0, soc0)
    v = truth.voltage_v + rng.normal(0.0, 0.015, (n, t))
    i = truth.current_a + rng.normal(0.0, 0.05, (n, t))
    v0 = np.asarray(pack.voc_v(soc0))
    plain = BatchExecutorEkf(pack, v0, np.zeros(n))
    cloned = BatchExecutorEkf(pack, v0, np.zeros(n), clone=True)
    cloned.clone_soc()
    start_sigma = np.sqrt(cloned.p[:, 0, 0])  # what the executor takes as σ before the flight
    on = np.ones(n, dtype=bool)
    for col in range(t):
        plain.update(np.ones(n), v[:, col], i[:, col], on)
        cloned.update(np.ones(n), v[:, col], i[:, col], on)
    a, b = plain.estimate, cloned.estimate
    assert np.allclose(a.soc_eff, b.soc_eff, atol=1e-12)
    assert np.allclose(a.sigma, b.sigma, atol=1e-12)
    drop, sigma = cloned.delta_since_clone()
    true_drop = truth.soc_eff[:, 0] - truth.soc_eff[:, t]
    assert np.all(np.abs(drop - true_drop) <= 2.0 * sigma), (drop - true_drop, sigma)
    # the difference is known better than two independent estimates would say
    assert np.all(sigma < np.hypot(start_sigma, b.sigma))


def test_batch_filter_equals_the_executor_filter_over_a_counted_gap() -> None:
    """The same over a 60 s gap stepped with the counted mean current (``mean_current_a``),
    once with the gap ending 20 s after a landing (``tail_s``): the scalar filter's two-segment
    predict and the batch's agree to 1e-9 (a filter without a count is stepped as before)."""
    pack = get_pack("ecker3s1p")
    rng = np.random.default_rng(7)
    n, t = 3, 200
    power = rng.uniform(120.0, 240.0, (n, t))
    power[:, 130:] = 0.0  # landed at 130 s; the gap 90-150 s ends 20 s after it
    soc0 = np.array([0.9, 0.7, 0.6])
    truth = simulate_power(pack, power, 1.0, soc0)
    v = truth.voltage_v + rng.normal(0.0, 0.015, (n, t))
    i = truth.current_a + rng.normal(0.0, 0.05, (n, t))
    v0 = np.asarray(pack.voc_v(soc0))
    batch = BatchExecutorEkf(pack, v0, np.zeros(n))
    held = BatchExecutorEkf(pack, v0, np.zeros(n))  # the sample's current over the gap
    scalars = [for_executor(pack, float(v0[k]), 0.0) for k in range(n)]
    last = -1.0
    for col in range(t):
        if 90 <= col < 150:
            continue
        dt = col - last
        active = np.ones(n, dtype=bool)
        mean = tail = None
        if col == 150:  # the autopilot's count over the gap (filters 0 and 1; 1 and 2 with a
            # tail: filter 2 has the tail but no count, so neither is used, as in the executor)
            counted = np.array([True, True, False])
            mean = np.where(counted, truth.current_a[:, 90:151].mean(axis=1), np.nan)
            tail = np.array([np.nan, 21.0, 21.0])
        batch.update(np.full(n, dt), v[:, col], i[:, col], active, mean, tail)
        held.update(np.full(n, dt), v[:, col], i[:, col], active)
        for k in range(n):
            kw: dict[str, float] = {}
            if mean is not None and np.isfinite(mean[k]):
                kw["mean_current_a"] = float(mean[k])
                if np.isfinite(tail[k]):
                    kw["tail_s"] = float(tail[k])
            scalars[k].update(dt, float(v[k, col]), float(i[k, col]), **kw)
        last = float(col)
    est = batch.estimate
    for k, s in enumerate(scalars):
        e = s.estimate
        assert abs(est.soc_eff[k] - e.soc_eff) < 1e-9, k
        assert abs(est.sigma[k] - e.sigma) < 1e-9, k
        assert abs(est.capacity_ah[k] - e.capacity_ah) < 1e-9, k
        assert abs(est.resistance_factor[k] - e.resistance_factor) < 1e-9, k
    # filter 2 had no count: the same as holding the sample's current
    assert abs(est.soc_eff[2] - held.estimate.soc_eff[2]) < 1e-12
