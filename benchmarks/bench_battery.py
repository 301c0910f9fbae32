"""Benchmark: 4400 drone-like profiles (≈ 10 min, 1 s steps) in one batch vs per-profile loops.

Target (issue 2): the batch in ≤ 0.2 s on the 2-core dev machine and ≥ 20× a per-profile Python
loop measured in the same run. Two baselines are measured:

* ``python loop``: a plain scalar Python stepper of the same model (math module, exact Chen
  fits, Kim & Qiao, quadratic current), one profile after the other — the "direct step-by-step
  solution" of the reference, section 10.3;
* ``library loop``: ``simulate_power`` called once per profile (N = 1), on a subset, scaled.

Usage: ``python benchmarks/bench_battery.py [--profiles 4400] [--loop-subset 4400]``
"""

from __future__ import annotations

import argparse
import bisect
import math
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a source checkout

from planner.battery import get_pack, simulate_power
from planner.battery.parameters import ChenExpFit, KimQiaoRateCapacity, PackParams, SocTable


def drone_like_profiles(n: int, t: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Delivery-shaped power profiles [W]: take-off 13 s, cruise out, land 13 s, dwell,
    take-off, cruise back, land (AR.Drone-like levels of reference section 8.4, 45–120 W),
    each ≈ 8–10 min long, zero-padded to ``t`` steps; plus start SOCs in 0.1–1."""
    rng = np.random.default_rng(seed)
    power = np.zeros((n, t))
    for k in range(n):
        up, hover, cruise_out, cruise_back = rng.uniform([90, 55, 60, 50], [120, 70, 110, 95])
        leg = int(rng.integers(200, 260))
        dwell = int(rng.integers(10, 40))
        segs = [
            (13, up),
            (leg, cruise_out),
            (13, 0.8 * hover),
            (dwell, hover),
            (13, up),
            (leg, cruise_back),
            (13, 0.8 * hover),
        ]
        pos = 0
        for length, p in segs:
            power[k, pos : pos + length] = p
            pos += length
    soc0 = rng.uniform(0.1, 1.0, n)
    return power, soc0


def _scalar_curve(curve: ChenExpFit | SocTable) -> Callable[[float], float]:
    """A plain-Python (math module) evaluation of a cell curve."""
    if isinstance(curve, ChenExpFit):
        a0, a1, a2, a3, a4, a5 = curve.a0, curve.a1, curve.a2, curve.a3, curve.a4, curve.a5
        return lambda s: a0 * math.exp(-a1 * s) + a2 + s * (a3 + s * (-a4 + s * a5))
    xs, ys = curve.soc, curve.values

    def table(s: float) -> float:
        if s <= xs[0]:
            return ys[0]
        if s >= xs[-1]:
            return ys[-1]
        j = bisect.bisect_right(xs, s)
        w = (s - xs[j - 1]) / (xs[j] - xs[j - 1])
        return ys[j - 1] + w * (ys[j] - ys[j - 1])

    return table


def python_loop(pack: PackParams, power: np.ndarray, dt: float, soc0: float) -> float:
    """Scalar reference stepper for one profile (exact curves, math module); returns ΔSOC_eff
    (stops at cut-off)."""
    cell = pack.cell
    ns, npar = pack.n_series, pack.n_parallel
    q_as = pack.capacity_as
    eta = pack.converter_efficiency
    rc = cell.rate_capacity
    assert isinstance(rc, KimQiaoRateCapacity)
    c, k = rc.c, rc.k_per_s
    kd = math.exp(-k * dt)
    kg = (1 - c) / c * (1 - kd) / k
    v_cut = pack.v_cutoff_v
    voc_f, r0_f = _scalar_curve(cell.voc_v), _scalar_curve(cell.r_series_ohm)
    f_rts, f_cts = _scalar_curve(cell.r_ts_ohm), _scalar_curve(cell.c_ts_f)
    f_rtl, f_ctl = _scalar_curve(cell.r_tl_ohm), _scalar_curve(cell.c_tl_f)
    floor = cell.rc_soc_floor
    scale_r = ns / npar
    soc, cu, v1, v2 = soc0, 0.0, 0.0, 0.0
    for p in power.tolist():
        s = min(max(soc - cu / q_as, 0.0), 1.0)
        sr = max(s, floor)
        voc = ns * voc_f(s)
        r0 = scale_r * r0_f(s)
        r1, tau1 = scale_r * f_rts(sr), f_rts(sr) * f_cts(sr)
        r2, tau2 = scale_r * f_rtl(sr), f_rtl(sr) * f_ctl(sr)
        pb = p / eta if p > 0 else p * eta
        e = voc - v1 - v2
        disc = e * e - 4 * r0 * pb
        if disc < 0:
            break
        i = 2 * pb / (e + math.sqrt(disc))
        if e - i * r0 < v_cut and i >= 0:
            break
        soc -= i * dt / q_as
        d1 = math.exp(-dt / tau1)
        d2 = math.exp(-dt / tau2)
        v1 = v1 * d1 + i * r1 * (1 - d1)
        v2 = v2 * d2 + i * r2 * (1 - d2)
        cu = cu * kd + kg * max(i, 0.0)
    return soc0 - (soc - cu / q_as)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profiles", type=int, default=4400)
    ap.add_argument("--steps", type=int, default=600)
    ap.add_argument("--loop-subset", type=int, default=4400, help="profiles for the python loop")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()

    pack = get_pack("lipo3s5000")
    power, soc0 = drone_like_profiles(args.profiles, args.steps)
    n, t = power.shape
    print(f"pack {pack.name}: {n} profiles × {t} steps of 1 s")

    simulate_power(pack, power[:50], 1.0, soc0[:50])  # warm-up (imports, page faults)
    times = {}
    for traces in (True, False):
        runs, cpu = [], []
        for _ in range(args.repeat):
            c0, t0 = time.process_time(), time.perf_counter()
            result = simulate_power(pack, power, 1.0, soc0, traces=traces)
            runs.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
        times[traces] = (min(runs), min(cpu))
        print(
            f"batch (traces={traces!s:5}): wall best {min(runs):.3f} s, "
            f"median {statistics.median(runs):.3f} s; CPU best {min(cpu):.3f} s "
            f"over {args.repeat} runs"
        )
    print(f"  cut-off reached by {int(result.hit_cutoff.sum())} of {n} profiles")

    m = min(args.loop_subset, n)
    c0, t0 = time.process_time(), time.perf_counter()
    ref = np.array([python_loop(pack, power[k], 1.0, float(soc0[k])) for k in range(m)])
    loop_s = (time.perf_counter() - t0) * n / m
    loop_cpu = (time.process_time() - c0) * n / m
    err = float(np.max(np.abs(ref - result.delta_soc[:m])))
    print(
        f"python loop: wall {loop_s:.2f} s, CPU {loop_cpu:.2f} s for {n} profiles "
        f"(measured on {m}); "
        f"max |ΔSOC batch − loop| = {err:.1e}"
    )

    m_lib = min(100, n)
    t0 = time.perf_counter()
    for k in range(m_lib):
        simulate_power(pack, power[k], 1.0, float(soc0[k]), traces=False)
    lib_s = (time.perf_counter() - t0) * n / m_lib
    print(f"library loop (simulate_power per profile): {lib_s:.2f} s for {n} (measured on {m_lib})")

    best, best_cpu = times[True]
    print(
        f"ratio python loop / batch: {loop_s / best:.0f}× wall, {loop_cpu / best_cpu:.0f}× CPU"
        "   (target ≥ 20×)"
    )
    print(f"ratio library loop / batch: {lib_s / best:.0f}× wall")
    verdict = "met" if best <= 0.2 else "NOT met"
    print(
        f"batch target ≤ 0.2 s: {verdict} on wall time (best {best:.3f} s; CPU {best_cpu:.3f} s —"
        " wall includes waiting for a CPU when the machine is shared)"
    )


if __name__ == "__main__":
    main()
