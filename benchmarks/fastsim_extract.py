"""Extract the coefficients of the car power model (seed eqs 1–3) from a FASTSim simulation.

The seed paper fitted α…ζ to ADVISOR simulations of a Tesla Model S and reports a normalised
RMS error of 4.27 % between the simulator's power profile and the model's. ADVISOR is not
available; NREL's FASTSim (``pip install fastsim``, v3, Python over Rust) is, with vehicles and
drive cycles bundled in the wheel, so it runs offline. It ships no Model S: the comparable car is
its **2022 Tesla Model 3 RWD** (1752 kg, C_d 0.23, A 2.22 m², C_rr 0.007, r_w 0.334 m).

What the script does
--------------------
1. Runs FASTSim on drive cycles: the bundled UDDS and HWFET, plus graded variants of both
   (grade ``g·sin(2π·d/λ)`` along the distance d; the bundled cycles are flat, and the slope
   term β and the regeneration need grades). Training cycles and held-out cycles differ in
   grade amplitude and wavelength.
2. Fits, by linear least squares on the training cycles (1 s samples):
   - eq (1) to FASTSim's tractive power: ``P_tr = (α + β sin θ + γ a + δ v²)·m·v``;
   - eq (2) to the battery's electrical output where ``P_dyna ≥ 0``:
     ``P_batt − P_dyna = C0 + C1 v + C2 v² + C3 T²`` with T the motor torque of
     :mod:`planner.car.power` (r_w from FASTSim, gear ratio 9.0: assumption, not in FASTSim);
   - eq (3) where ``P_dyna < 0``: ``P_batt = k·T·ω_m + ζ`` with ``T·ω_m = P_dyna``; k is
     ``ε·η_rec`` of :mod:`planner.car.power` (reported with ``η_rec = 1``, i.e. ε = k).
3. Predicts the battery power with :func:`planner.car.power.traction_power_w` and the fitted
   :class:`~planner.car.power.CarParams`, and reports the RMS error normalised by the range of
   FASTSim's power (max − min; the paper does not say which normalisation it used) and by its
   RMS, in-sample and on the held-out cycles.

Run (FASTSim needs numpy ≥ 2, pandas, polars; keep it out of the project environment)::

    python -m venv /tmp/fsvenv && /tmp/fsvenv/bin/pip install fastsim
    PYTHONPATH=. /tmp/fsvenv/bin/python benchmarks/fastsim_extract.py [--json]

It prints the fitted coefficients beside the paper's Table III (a different car: compare
orders of magnitude, not values) and the errors. Without fastsim it exits with code 2 and says
how to install it.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
import warnings
from dataclasses import replace
from typing import Any

import numpy as np

VEHICLE = "2022 Tesla Model 3 RWD thrml.yaml"
GEAR_RATIO = 9.0  # assumption: Model 3 RWD single-speed reduction (reported 9.0:1), unverified
PAPER_TABLE_III = {
    "alpha_m_s2": 0.098, "beta_m_s2": 9.8794, "gamma": 0.9911, "delta_per_m": 0.000166,
    "c0_w": 2300.0, "c1_w_s_m": 11.927, "c2_w_s2_m2": 4.4359, "c3_w_per_nm2": 0.000321,
    "epsilon": 0.7642, "zeta_w": 2832.9,
}  # fmt: skip
PAPER_NRMSE = 0.0427

# (name, bundled cycle, grade amplitude [-], wavelength [m], repeats): training then held out
TRAIN = (
    ("udds", "udds.csv", 0.0, 1.0, 1),
    ("hwfet", "hwfet.csv", 0.0, 1.0, 1),
    ("udds_graded", "udds.csv", 0.03, 3000.0, 1),
    ("hwfet_graded", "hwfet.csv", 0.05, 6000.0, 1),
)
HELD_OUT = (
    ("hwfet_hilly", "hwfet.csv", 0.04, 2500.0, 2),
    ("udds_hilly", "udds.csv", 0.05, 5000.0, 1),
)


def _run_cycle(
    fsim: Any, base: str, grade_amp: float, wavelength_m: float, repeats: int
) -> dict[str, np.ndarray]:
    cyc = fsim.Cycle.from_resource(base)
    d = cyc.to_dict()
    t = np.asarray(d["time_seconds"], dtype=float)
    v = np.asarray(d["speed_meters_per_second"], dtype=float)
    if repeats > 1:
        step = float(t[1] - t[0])
        t = np.concatenate([t + k * (t[-1] + step) for k in range(repeats)])
        v = np.tile(v, repeats)
    dist = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    grade = grade_amp * np.sin(2 * np.pi * dist / wavelength_m)
    n = t.size
    new = {
        "init_elev_meters": d.get("init_elev_meters", 0.0),
        "time_seconds": t.tolist(),
        "speed_meters_per_second": v.tolist(),
        "dist_meters": dist.tolist(),
        "grade": grade.tolist(),
        "elev_meters": (
            d.get("init_elev_meters", 0.0)
            + np.concatenate([[0.0], np.cumsum(np.diff(dist) * grade[1:])])
        ).tolist(),
        "pwr_max_chrg_watts": [0.0] * n,
        "temp_amb_air_kelvin": [float(d["temp_amb_air_kelvin"][0])] * n,
        "pwr_solar_load_watts": [0.0] * n,
        "grade_interp": d.get("grade_interp", 0.0),
        "elev_interp": d.get("elev_interp", 0.0),
    }
    veh = fsim.Vehicle.from_resource(VEHICLE)
    sd = fsim.SimDrive(veh, fsim.Cycle.from_dict(new))
    sd.run()
    df = sd.to_dataframe()

    def col(name: str) -> np.ndarray:
        return np.asarray(df[name], dtype=float)

    speed = col("veh.history.speed_ach_meters_per_second")
    time_s = col("veh.history.time_seconds")
    accel = np.concatenate([[0.0], np.diff(speed) / np.diff(time_s)])
    return {
        "time_s": time_s,
        "speed_mps": speed,
        "accel_mps2": accel,  # backward difference: FASTSim's speed is reached at step end
        "slope_rad": np.arctan(col("veh.history.grade_curr")),
        "tractive_w": col("veh.history.pwr_tractive_watts"),
        "battery_w": col("veh.pt_type.BEV.res.history.pwr_out_electrical_watts"),
        "mass_kg": col("veh.history.mass_kilograms"),
    }


def _stack(runs: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    keep = [np.isfinite(r["mass_kg"]) for r in runs]  # FASTSim's first row is NaN
    return {k: np.concatenate([r[k][m] for r, m in zip(runs, keep, strict=True)]) for k in runs[0]}


def _lstsq(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    coef, *_ = np.linalg.lstsq(x, y, rcond=None)
    return np.asarray(coef)


def fit(data: dict[str, np.ndarray], wheel_radius_m: float) -> Any:
    from planner.car.power import MODEL_S, dynamic_power_w, motor_torque_nm

    m = float(np.median(data["mass_kg"]))
    v, a, th = data["speed_mps"], data["accel_mps2"], data["slope_rad"]
    moving = v > 0.1
    x1 = np.column_stack([m * v, m * v * np.sin(th), m * v * a, m * v**3])[moving]
    alpha, beta, gamma, delta = _lstsq(x1, data["tractive_w"][moving])
    car = replace(
        MODEL_S, name="fastsim_model3", mass_kg=m, alpha_m_s2=float(alpha),
        beta_m_s2=float(beta), gamma=float(gamma), delta_per_m=float(delta),
        wheel_radius_m=wheel_radius_m, gear_ratio=GEAR_RATIO, max_power_w=math.inf,
        regen_recovery_frac=1.0, source=f"fit to FASTSim {VEHICLE}", assumptions=(),
    )  # fmt: skip
    p_dyna = np.asarray(dynamic_power_w(car, v, th, a))
    torque = np.asarray(motor_torque_nm(car, v, th, a))
    trac = moving & (p_dyna >= 0)
    x2 = np.column_stack([np.ones(trac.sum()), v[trac], v[trac] ** 2, torque[trac] ** 2])
    c0, c1, c2, c3 = _lstsq(x2, data["battery_w"][trac] - p_dyna[trac])
    brake = moving & (p_dyna < 0)
    x3 = np.column_stack([p_dyna[brake], np.ones(brake.sum())])
    k, zeta = _lstsq(x3, data["battery_w"][brake])
    return replace(
        car, c0_w=float(c0), c1_w_s_m=float(c1), c2_w_s2_m2=float(c2),
        c3_w_per_nm2=max(float(c3), 0.0), epsilon=min(max(float(k), 0.0), 1.0),
        zeta_w=float(zeta),
    )  # fmt: skip


def errors(car: Any, data: dict[str, np.ndarray]) -> dict[str, float]:
    from planner.car.power import traction_power_w

    p_model = np.asarray(
        traction_power_w(car, data["speed_mps"], data["slope_rad"], data["accel_mps2"])
    )
    moving = data["speed_mps"] > 0.1
    # stopped: the model's eq (2) gives C0 + C3·T²; FASTSim draws its aux load
    p_model = np.where(moving, p_model, car.c0_w)
    p_ref = data["battery_w"]
    rmse = float(np.sqrt(np.mean((p_model - p_ref) ** 2)))
    return {
        "rmse_w": rmse,
        "nrmse_range": rmse / float(np.max(p_ref) - np.min(p_ref)),
        "nrmse_rms": rmse / float(np.sqrt(np.mean(p_ref**2))),
        "energy_error_frac": float(np.sum(p_model - p_ref) / np.sum(p_ref)),
        "samples": int(p_ref.size),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print the result as JSON")
    args = ap.parse_args()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            import fastsim as fsim
    except ImportError as exc:
        print(
            f"fastsim is not importable here ({exc}). Install it in a separate environment:\n"
            "  python -m venv /tmp/fsvenv && /tmp/fsvenv/bin/pip install fastsim\n"
            "  PYTHONPATH=. /tmp/fsvenv/bin/python benchmarks/fastsim_extract.py",
            file=sys.stderr,
        )
        return 2
    t0 = time.perf_counter()
    wheel_r = float(fsim.Vehicle.from_resource(VEHICLE).to_dict()["chassis"]["wheel_radius_meters"])
    train = _stack([_run_cycle(fsim, *spec[1:]) for spec in TRAIN])
    held = _stack([_run_cycle(fsim, *spec[1:]) for spec in HELD_OUT])
    sim_s = time.perf_counter() - t0
    t1 = time.perf_counter()
    car = fit(train, wheel_r)
    fit_s = time.perf_counter() - t1
    # speed: the model on every training sample against FASTSim on the same cycles (the
    # paper's reason for the simple model: simulators are too slow on board)
    from planner.car.power import traction_power_w

    t_sim_train = time.perf_counter()
    _stack([_run_cycle(fsim, *spec[1:]) for spec in TRAIN])
    t_sim_train = time.perf_counter() - t_sim_train
    reps = 20
    t2 = time.perf_counter()
    for _ in range(reps):
        traction_power_w(car, train["speed_mps"], train["slope_rad"], train["accel_mps2"])
    t_model = (time.perf_counter() - t2) / reps
    result = {
        "fastsim_version": getattr(fsim, "__version__", "?"),
        "vehicle": VEHICLE,
        "train_cycles": [s[0] for s in TRAIN],
        "held_out_cycles": [s[0] for s in HELD_OUT],
        "coefficients": {k: getattr(car, k) for k in PAPER_TABLE_III},
        "mass_kg": car.mass_kg,
        "wheel_radius_m": car.wheel_radius_m,
        "gear_ratio": car.gear_ratio,
        "in_sample": errors(car, train),
        "held_out": errors(car, held),
        "paper_nrmse": PAPER_NRMSE,
        "fastsim_time_s": sim_s,
        "fit_time_s": fit_s,
        "speed": {
            "fastsim_train_cycles_s": t_sim_train,
            "model_train_samples_s": t_model,
            "ratio_fastsim_over_model": t_sim_train / t_model,
        },
    }
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(
        f"FASTSim {result['fastsim_version']}, {VEHICLE} ({car.mass_kg:.0f} kg), "
        f"{result['in_sample']['samples']} training + {result['held_out']['samples']} held-out "
        f"1 s samples; simulated in {sim_s:.2f} s, fitted in {fit_s * 1e3:.1f} ms"
    )
    print(f"{'coefficient':14}{'fitted (Model 3)':>18}{'Table III (Model S)':>22}")
    for k, paper in PAPER_TABLE_III.items():
        print(f"{k:14}{getattr(car, k):>18.6g}{paper:>22.6g}")
    print("  (epsilon is ε·η_rec with η_rec = 1: the fitted share of braking power returned)")
    for label in ("in_sample", "held_out"):
        e = result[label]
        print(
            f"{label:10} RMSE {e['rmse_w']:8.1f} W   NRMSE/range {100 * e['nrmse_range']:5.2f} %"
            f"   NRMSE/RMS {100 * e['nrmse_rms']:5.2f} %"
            f"   energy {100 * e['energy_error_frac']:+.2f} %"
        )
    print(f"paper (ADVISOR, Model S): NRMSE {100 * PAPER_NRMSE:.2f} % (normalisation not stated)")
    sp = result["speed"]
    print(
        f"speed: FASTSim {1e3 * sp['fastsim_train_cycles_s']:.1f} ms for the training cycles, "
        f"model {1e3 * sp['model_train_samples_s']:.3f} ms for the same samples "
        f"(ratio {sp['ratio_fastsim_over_model']:.0f}×, same run)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
