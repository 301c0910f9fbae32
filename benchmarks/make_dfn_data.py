"""Generate the physics-based (DFN) reference data under ``tests/data/dfn/``.

PyBaMM's Doyle–Fuller–Newman model with a published parameter set plays the part of a real cell
that socplan did not write. From it this script makes, per cell:

* ``<cell>_curves.csv`` — "datasheet" constant-current discharge curves at several C-rates
  (columns ``c_rate, capacity_ah, voltage_v``), from full and rested down to the set's lower
  voltage limit;
* ``<cell>_curves_holdout.csv`` — the same at 3C and 4C, never used for fitting: how the fit
  extrapolates to drone currents;
* ``<cell>_pulse.csv`` — a pulse test (current steps with rests: ``time_s, current_a,
  voltage_v``), discharge pulses at each tenth of SOC;
* ``<cell>_profiles.json`` — held-out drone delivery power profiles (seed eq 11 segments:
  several payloads, speeds, distances, start SOCs, and the 6-task sets of Tables VIII–IX) with
  the DFN's answer for each: charge drawn, ΔSOC, end and minimum voltage, cut-off and its time.

Only the curves and the pulse test may be used to fit socplan's ECM
(``benchmarks/validate_pybamm.py``); the profiles are held out for the comparison.

PyBaMM is the optional extra ``validate`` (``pip install -e .[validate]``); the committed outputs
let CI run without it. Run from the repository root::

    python benchmarks/make_dfn_data.py            # both cells, ~5 min on 2 cores
    python benchmarks/make_dfn_data.py --cell ecker2015_5ah

Assumptions (also in ``docs/validation.md``): isothermal DFN at 25 °C; ideal pack scaling (every
cell of an Ns×Np pack carries ``P/(η·Ns·Np)``); converter efficiency 0.9 (seed VI-D1); drone
cut-off 3.0 V per cell (seed: 9.0 V for the 3S pack); 60 s on the ground with motors off between
the tasks of a 6-task set (parcel loading; the seed prints none); a task's speed is its
classic-energy-optimal speed on the seed's 1–11 m/s grid.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

os.environ.setdefault("PYBAMM_DISABLE_TELEMETRY", "true")

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from planner.drone import get_airframe, is_feasible_horizontal  # noqa: E402
from planner.drone.profile import DeliveryMission, delivery_profile  # noqa: E402

OUT_DIR = REPO / "tests" / "data" / "dfn"

#: Converter efficiency between battery and motors (seed section VI-D1: "constant 90 %").
EFFICIENCY = 0.9
#: Drone discharge cut-off per cell [V]: seed VI-D1 gives 9.0 V for the 3S PX-04 pack.
DRONE_CUTOFF_V = 3.0
#: Ground time between the tasks of a set, motors off [s] (assumption: parcel loading).
GROUND_TIME_S = 60.0
#: Cruise height and vertical speed (seed VI-B: 40 m, 3 m/s).
CRUISE_HEIGHT_M = 40.0
VERTICAL_SPEED_MPS = 3.0
#: "Datasheet" C-rates: what a cell datasheet typically plots (drone flights reach 2–4C).
DATASHEET_C_RATES = (0.2, 0.5, 1.0, 2.0)
#: Held-out constant-current rates, beyond the datasheet's: how the fit extrapolates.
HOLDOUT_C_RATES = (3.0, 4.0)
#: Points kept per datasheet curve (uniform in delivered capacity).
CURVE_POINTS = 60

#: Tables VIII (sets A, B) and IX of the seed: task -> (payload g, distance m).
SET_A = {1: (100, 100), 2: (200, 100), 3: (100, 200), 4: (100, 300), 5: (200, 500), 6: (400, 900)}
SET_B = {1: (300, 100), 2: (400, 100), 3: (400, 200), 4: (400, 300), 5: (200, 500), 6: (100, 900)}
TABLE_IX = {
    1: (300, 100),
    2: (100, 200),
    3: (400, 300),
    4: (300, 400),
    5: (400, 600),
    6: (200, 900),
}
#: Orders: set A best and worst (seed VI-D3), set B heaviest-longest-first, Table IX as printed.
SEQUENCES = (
    ("setA_best", SET_A, (6, 5, 2, 4, 3, 1)),
    ("setA_worst", SET_A, (1, 3, 4, 2, 5, 6)),
    ("setB_hlf", SET_B, (4, 3, 2, 1, 5, 6)),
    ("tableIX", TABLE_IX, (5, 3, 4, 1, 6, 2)),
)


@dataclass(frozen=True)
class CellConfig:
    """One DFN cell and the drone pack built from it."""

    name: str
    parameter_set: str
    electrodes_in_parallel: int  # scales the PyBaMM set's single electrode pair
    nominal_capacity_ah: float
    n_series: int
    n_parallel: int
    note: str


CELLS = {
    "ecker2015_5ah": CellConfig(
        name="ecker2015_5ah",
        parameter_set="Ecker2015",
        electrodes_in_parallel=32,
        nominal_capacity_ah=5.0,
        n_series=3,
        n_parallel=1,
        note=(
            "Kokam SLPB 75106100 high-power NMC/graphite pouch chemistry (PyBaMM Ecker2015); "
            "the set's single 0.156 Ah electrode pair ×32 in parallel = 5.0 Ah nominal "
            "(assumption), so a 3S1P pack is the seed's 5000 mAh 11.1 V drone battery"
        ),
    ),
    "chen2020_lgm50": CellConfig(
        name="chen2020_lgm50",
        parameter_set="Chen2020",
        electrodes_in_parallel=1,
        nominal_capacity_ah=5.0,
        n_series=3,
        n_parallel=2,
        note=(
            "LG M50 21700 energy cell (PyBaMM Chen2020), 5 Ah; 3S2P keeps drone currents "
            "below ~2C per cell"
        ),
    ),
}


# ---------------------------------------------------------------------------------------------
# drone power profiles (seed eq 11)
# ---------------------------------------------------------------------------------------------


def sampled_profile(
    af: Any, payload_kg: float, distance_m: float, speed_mps: float, dt_s: float = 1.0
) -> np.ndarray:
    """Motor power of one delivery sampled every ``dt_s`` (planner.drone's eq 11 profile)."""
    mission = DeliveryMission(
        cruise_height_m=CRUISE_HEIGHT_M, vertical_speed_mps=VERTICAL_SPEED_MPS
    )
    prof = delivery_profile(af, payload_kg, distance_m, speed_mps, mission, dt_s=dt_s)
    return np.asarray(prof.power_w, dtype=float)


def run_length(power_w: np.ndarray, dt_s: float) -> list[list[float]]:
    """Compress a sampled piecewise-constant profile into [duration_s, power_w] steps.

    Samples within 1 µW of the current step's power join it (the sampled profile carries
    rounding noise from its energy-preserving cell averages)."""
    steps: list[list[float]] = []
    for p in power_w:
        if steps and abs(steps[-1][1] - float(p)) <= 1e-6:
            steps[-1][0] += dt_s
        else:
            steps.append([dt_s, float(p)])
    return [[round(d, 6), p] for d, p in steps]


def best_speed_mps(af: Any, payload_kg: float, distance_m: float) -> float:
    """Speed of least eq-11 energy on the seed's 1–11 m/s grid (classic, battery-free)."""
    best, best_e = math.nan, math.inf
    for v in range(1, 12):
        if not (is_feasible_horizontal(af, payload_kg, v) and is_feasible_horizontal(af, 0.0, v)):
            continue
        e = sampled_profile(af, payload_kg, distance_m, float(v)).sum()
        if e < best_e:
            best, best_e = float(v), e
    return best


def profile_specs(af: Any) -> list[dict[str, Any]]:
    """The held-out profiles: single deliveries and the 6-task sets."""
    specs: list[dict[str, Any]] = []
    for soc0 in (1.0, 0.7, 0.4, 0.2):
        for payload in (0.1, 0.2, 0.3, 0.4):
            for distance in (200.0, 500.0, 1000.0):
                for speed in (2.0, 5.0, 9.0):
                    if not is_feasible_horizontal(af, payload, speed):
                        continue
                    power = sampled_profile(af, payload, distance, speed)
                    specs.append(
                        {
                            "name": f"w{int(payload * 1000)}_d{int(distance)}_v{speed:g}_s{soc0:g}",
                            "kind": "delivery",
                            "payload_kg": payload,
                            "distance_m": distance,
                            "speed_mps": speed,
                            "soc0": soc0,
                            "steps": run_length(power, 1.0),
                            "task_end_s": [float(len(power))],
                        }
                    )
    for label, tasks, order in SEQUENCES:
        for soc0 in (1.0, 0.6):
            parts: list[np.ndarray] = []
            ends: list[float] = []
            detail = []
            for k, tid in enumerate(order):
                w_g, d_m = tasks[tid]
                w, d = w_g / 1000.0, float(d_m)
                v = best_speed_mps(af, w, d)
                if k:
                    parts.append(np.zeros(int(GROUND_TIME_S)))
                parts.append(sampled_profile(af, w, d, v))
                ends.append(float(sum(len(p) for p in parts)))
                detail.append({"task": tid, "payload_kg": w, "distance_m": d, "speed_mps": v})
            power = np.concatenate(parts)
            specs.append(
                {
                    "name": f"{label}_s{soc0:g}",
                    "kind": "sequence",
                    "tasks": detail,
                    "soc0": soc0,
                    "steps": run_length(power, 1.0),
                    "task_end_s": ends,
                }
            )
    return specs


# ---------------------------------------------------------------------------------------------
# PyBaMM
# ---------------------------------------------------------------------------------------------


def parameter_values(cfg: CellConfig) -> Any:
    import pybamm

    pv = pybamm.ParameterValues(cfg.parameter_set)
    pv["Number of electrodes connected in parallel to make a cell"] = cfg.electrodes_in_parallel
    pv["Nominal cell capacity [A.h]"] = cfg.nominal_capacity_ah
    return pv


def window_capacity_ah(pv: Any) -> float:
    """Charge between the OCV limits, the capacity PyBaMM's ``initial_soc`` refers to [A·h]."""
    import pybamm

    param = pybamm.LithiumIonParameters()
    x0, x100, _, _ = pybamm.lithium_ion.get_min_max_stoichiometries(pv, param)
    q_n = float(pv.evaluate(param.n.Q_init))
    return (x100 - x0) * q_n


def datasheet_curves(
    cfg: CellConfig, rates: tuple[float, ...] = DATASHEET_C_RATES
) -> tuple[list[tuple[float, float, float]], dict[str, Any]]:
    import pybamm

    pv = parameter_values(cfg)
    v_min = float(pv["Lower voltage cut-off [V]"])
    rows: list[tuple[float, float, float]] = []
    summary = {}
    for rate in rates:
        exp = pybamm.Experiment(
            [f"Discharge at {rate}C until {v_min} V"], period=f"{max(1, int(20 / rate))} seconds"
        )
        sim = pybamm.Simulation(pybamm.lithium_ion.DFN(), parameter_values=pv, experiment=exp)
        sol = sim.solve(initial_soc=1.0)
        q = np.asarray(sol["Discharge capacity [A.h]"].entries)
        v = np.asarray(sol["Voltage [V]"].entries)
        grid = np.linspace(0.0, q[-1], CURVE_POINTS)
        vg = np.interp(grid, q, v)
        rows += [(rate, float(a), float(b)) for a, b in zip(grid, vg, strict=True)]
        summary[f"{rate:g}C"] = {
            "capacity_ah": float(q[-1]),
            "energy_wh": float(np.trapezoid(v, q)),
        }
    return rows, summary


def pulse_test(cfg: CellConfig) -> list[tuple[float, float, float]]:
    """From full and rested: at each tenth of SOC a 2C 20 s pulse, 60 s rest, a 1C step of 10 %
    SOC and a 20 min rest (an HPPC-like test, discharge only)."""
    import pybamm

    pv = parameter_values(cfg)
    i1 = cfg.nominal_capacity_ah
    steps = []
    for _ in range(9):
        steps += [
            pybamm.step.current(2 * i1, duration=20, period=1),
            pybamm.step.rest(duration=60, period=5),
            pybamm.step.current(i1, duration=360, period=20, termination="2.6 V"),
            pybamm.step.rest(duration=1200, period=60),
        ]
    sim = pybamm.Simulation(
        pybamm.lithium_ion.DFN(), parameter_values=pv, experiment=pybamm.Experiment(steps)
    )
    sol = sim.solve(initial_soc=1.0)
    t = np.asarray(sol["Time [s]"].entries)
    i = np.asarray(sol["Current [A]"].entries)
    v = np.asarray(sol["Voltage [V]"].entries)
    # PyBaMM repeats the boundary instant of consecutive steps; keep the later one.
    keep = np.append(np.diff(t) > 1e-9, True)
    return [
        (float(a), float(b), float(c)) for a, b, c in zip(t[keep], i[keep], v[keep], strict=True)
    ]


class PowerRunner:
    """DFN in power mode with the power as an input: one built model per start SOC, then each
    piecewise-constant step is one ``Simulation.step`` (no model rebuild per power level)."""

    def __init__(self, pv: Any) -> None:
        import pybamm

        self._pv = pv.copy()
        self._pv["Lower voltage cut-off [V]"] = DRONE_CUTOFF_V
        self._pv["Power function [W]"] = pybamm.InputParameter("Power [W]")
        self._sims: dict[float, Any] = {}

    def simulation(self, soc0: float) -> Any:
        import pybamm

        sim = self._sims.get(soc0)
        if sim is None:
            pv = self._pv.copy()
            pv.set_initial_state(soc0)
            model = pybamm.lithium_ion.DFN(options={"operating mode": "power"})
            sim = pybamm.Simulation(model, parameter_values=pv)
            sim.build()
            self._sims[soc0] = sim
        return sim


def run_profile(
    cfg: CellConfig, runner: PowerRunner, q_window_ah: float, spec: dict[str, Any]
) -> dict[str, Any]:
    """DFN answer for one motor-power profile on one cell of the pack."""
    import pybamm

    share = 1.0 / (EFFICIENCY * cfg.n_series * cfg.n_parallel)
    sim = runner.simulation(float(spec["soc0"]))
    sim._solution = None  # start from the rested initial state
    t_end = 0.0
    ends = iter(spec["task_end_s"])
    next_end = next(ends)
    task_q: list[float] = []
    v_min = math.inf
    hit = False
    sol = None
    for duration, power in spec["steps"]:
        try:
            sol = sim.step(
                duration, inputs={"Power [W]": power * share}, t_eval=np.array([0.0, duration])
            )
        except pybamm.SolverError as exc:
            # The step's higher power pulls the voltage below cut-off at once: cut-off at the
            # start of the step (the previous solution holds the state there).
            if "non-positive at initial conditions" not in str(exc):
                raise
            hit = True
            v_min = DRONE_CUTOFF_V
            break
        v = np.asarray(sol["Voltage [V]"].entries)
        v_min = min(v_min, float(v.min()))
        if sol.termination != "final time":
            hit = True
            break
        t_end += duration
        if abs(t_end - next_end) < 1e-6:
            task_q.append(float(sol["Discharge capacity [A.h]"].entries[-1]))
            next_end = next(ends, math.inf)
    if sol is None:  # below cut-off at the very start
        t, q_end = 0.0, 0.0
    else:
        t = float(sol["Time [s]"].entries[-1])
        q_end = float(sol["Discharge capacity [A.h]"].entries[-1])
    v_end = DRONE_CUTOFF_V if hit or sol is None else float(sol["Voltage [V]"].entries[-1])
    if hit:
        task_q += [q_end] * (len(spec["task_end_s"]) - len(task_q))
    return {
        "charge_ah": q_end,
        "delta_soc": q_end / q_window_ah,
        "task_delta_soc": [x / q_window_ah for x in task_q],
        "v_end_cell_v": v_end,
        "v_min_cell_v": v_min,
        "hit_cutoff": bool(hit),
        "cutoff_time_s": t if hit else None,
    }


def write_csv(path: Path, header: tuple[str, ...], rows: list[tuple[float, ...]]) -> None:
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for r in rows:
            w.writerow([f"{x:.6g}" if isinstance(x, float) else x for x in r])


def generate(cfg: CellConfig, *, only_curves: bool = False) -> None:
    import pybamm

    t0 = time.perf_counter()
    OUT_DIR.mkdir(parents=True, exist_ok=True)
    header = ("c_rate", "capacity_ah", "voltage_v")
    rows, summary = datasheet_curves(cfg)
    write_csv(OUT_DIR / f"{cfg.name}_curves.csv", header, rows)
    print(f"{cfg.name}: curves {summary}  ({time.perf_counter() - t0:.1f} s)")
    rows, holdout = datasheet_curves(cfg, HOLDOUT_C_RATES)
    write_csv(OUT_DIR / f"{cfg.name}_curves_holdout.csv", header, rows)
    print(f"{cfg.name}: held-out curves {holdout}")
    if only_curves:
        return
    write_csv(
        OUT_DIR / f"{cfg.name}_pulse.csv", ("time_s", "current_a", "voltage_v"), pulse_test(cfg)
    )
    print(f"{cfg.name}: pulse test done ({time.perf_counter() - t0:.1f} s)")
    pv = parameter_values(cfg)
    q_window = window_capacity_ah(pv)
    runner = PowerRunner(pv)
    af = get_airframe("ardrone2")
    specs = profile_specs(af)
    for n, spec in enumerate(specs):
        t1 = time.perf_counter()
        spec["dfn"] = run_profile(cfg, runner, q_window, spec)
        spec["dfn"]["wall_s"] = round(time.perf_counter() - t1, 3)
        if n % 20 == 0:
            print(f"  {n + 1}/{len(specs)} {spec['name']}: {spec['dfn']}")
    doc = {
        "generator": "benchmarks/make_dfn_data.py",
        "pybamm_version": pybamm.__version__,
        "model": "pybamm.lithium_ion.DFN() (isothermal, 25 °C)",
        "cell": {
            "name": cfg.name,
            "parameter_set": cfg.parameter_set,
            "electrodes_in_parallel": cfg.electrodes_in_parallel,
            "nominal_capacity_ah": cfg.nominal_capacity_ah,
            "window_capacity_ah": q_window,
            "note": cfg.note,
            "datasheet": summary,
        },
        "pack": {
            "n_series": cfg.n_series,
            "n_parallel": cfg.n_parallel,
            "converter_efficiency": EFFICIENCY,
            "v_cutoff_cell_v": DRONE_CUTOFF_V,
        },
        "airframe": af.name,
        "dt_s": 1.0,
        "soc_definition": (
            "SOC = charge left between the OCV limits / window_capacity_ah (PyBaMM initial_soc); "
            "delta_soc = charge drawn / window_capacity_ah"
        ),
        "ground_time_s": GROUND_TIME_S,
        "profiles": specs,
    }
    path = OUT_DIR / f"{cfg.name}_profiles.json"
    path.write_text(json.dumps(doc, indent=1) + "\n")
    print(f"{cfg.name}: {len(specs)} profiles -> {path} ({time.perf_counter() - t0:.1f} s)")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cell", choices=sorted(CELLS), action="append")
    parser.add_argument(
        "--only-curves", action="store_true", help="constant-current curves only (no profiles)"
    )
    args = parser.parse_args()
    for name in args.cell or sorted(CELLS):
        generate(CELLS[name], only_curves=args.only_curves)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
