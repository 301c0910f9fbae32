"""socplan against a physics-based battery: fit from "datasheet" curves, predict held-out flights.

For each DFN reference cell under ``tests/data/dfn/`` (made by ``make_dfn_data.py`` with
PyBaMM):

1. fit socplan's ECM from the constant-current curves alone, and from the curves plus the pulse
   test (``planner.battery.fit.fit_cell``);
2. simulate every held-out drone profile (single deliveries at several payloads, speeds,
   distances and start SOCs; the 6-task sets of seed Tables VIII–IX) with the battery-aware
   model (``simulate_power``) and the classic model (``classic_delta_soc``);
3. print, per profile and at worst, the error of each against the DFN: ΔSOC, end voltage,
   cut-off (hit or not, and when). The scaled 850 mAh Chen & Rincón-Mora cell (the
   cell of ``lipo3s5000``, the drone default before issue 9) is run on the same profiles for
   comparison.

``python benchmarks/validate_pybamm.py`` uses the committed data (no PyBaMM needed);
``--regenerate`` first re-runs ``make_dfn_data.py`` (needs the ``validate`` extra);
``--per-profile`` prints every profile; ``--json OUT`` writes the figures.

ΔSOC is compared as the charge drawn over the reference capacity: for the DFN the charge
between its OCV limits (what PyBaMM's ``initial_soc`` refers to), for socplan the coulomb count
``soc[0] − soc[end]`` over the fitted capacity. socplan's planning quantity, the effective ΔSOC
(``SimResult.delta_soc``, which adds the Kim & Qiao unavailable charge left at the end), is
reported next to it. The classic model uses the fitted cell's capacity and nominal voltage (its
best case).

The timing line compares socplan's batch simulation of all profiles with the DFN's wall time for
the same profiles as recorded when the data were generated (same machine class).
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from planner.battery import (  # noqa: E402
    PackParams,
    classic_delta_soc,
    get_cell,
    get_pack,
    simulate_current,
    simulate_power,
)
from planner.battery.fit import (  # noqa: E402
    CellFit,
    fit_cell,
    load_discharge_curves,
    load_pulse_test,
    save_fitted_cell,
)

DATA_DIR = REPO / "tests" / "data" / "dfn"
PRESET_DIR = REPO / "planner" / "battery" / "data"
CELLS = ("ecker2015_5ah", "chen2020_lgm50")


def load_reference(cell: str, data_dir: Path = DATA_DIR) -> dict[str, Any]:
    """The profiles document of one DFN cell."""
    doc: dict[str, Any] = json.loads((data_dir / f"{cell}_profiles.json").read_text())
    return doc


def fit_reference_cell(
    cell: str, *, use_pulse: bool, data_dir: Path = DATA_DIR, name: str | None = None
) -> CellFit:
    """Fit socplan's ECM from the DFN's datasheet curves (and pulse test) only."""
    ref = load_reference(cell, data_dir)
    nominal = float(ref["cell"]["nominal_capacity_ah"])
    curves = load_discharge_curves(data_dir / f"{cell}_curves.csv")
    pulse = load_pulse_test(data_dir / f"{cell}_pulse.csv", nominal) if use_pulse else None
    return fit_cell(
        curves,
        name=name or cell,
        nominal_capacity_ah=nominal,
        pulse=pulse,
        v_cutoff_v=float(ref["pack"]["v_cutoff_cell_v"]),
        source=(
            f"fitted by planner.battery.fit to PyBaMM DFN '{ref['cell']['parameter_set']}' "
            f"datasheet curves{' and pulse test' if use_pulse else ''} "
            f"(tests/data/dfn/{cell}_*.csv); {ref['cell']['note']}"
        ),
        assumptions=(
            "reference cell is an isothermal (25 °C) DFN simulation, not a measured cell",
            f"v_cutoff_v = {ref['pack']['v_cutoff_cell_v']} V: the seed's 9.0 V for a 3S pack",
        ),
    )


def reference_pack(
    cell_params: Any, ref: dict[str, Any], n_parallel: float | None = None
) -> PackParams:
    """The reference's pack (Ns, Np, η) built from ``cell_params``."""
    pk = ref["pack"]
    return PackParams(
        cell=cell_params,
        n_series=int(pk["n_series"]),
        n_parallel=float(pk["n_parallel"] if n_parallel is None else n_parallel),
        converter_efficiency=float(pk["converter_efficiency"]),
        name=f"{cell_params.name}_{pk['n_series']}s{pk['n_parallel']}p",
    )


def profile_matrix(ref: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """(N, T) motor power at dt = 1 s, zero padded, and each profile's length."""
    dt = float(ref["dt_s"])
    rows = []
    for spec in ref["profiles"]:
        parts = [np.full(round(d / dt), p) for d, p in spec["steps"]]
        rows.append(np.concatenate(parts))
    lengths = np.array([r.size for r in rows])
    out = np.zeros((len(rows), int(lengths.max())))
    for i, r in enumerate(rows):
        out[i, : r.size] = r
    return out, lengths


@dataclass(frozen=True)
class Comparison:
    """Per-profile predictions of one model set-up against the DFN."""

    label: str
    names: list[str]
    kinds: list[str]
    dfn_delta_soc: np.ndarray
    aware_delta_soc: np.ndarray  # coulomb count
    aware_eff_delta_soc: np.ndarray  # SimResult.delta_soc
    classic_delta_soc: np.ndarray
    dfn_v_end: np.ndarray  # pack [V], NaN where the DFN hit cut-off
    aware_v_end: np.ndarray
    dfn_hit: np.ndarray
    aware_hit: np.ndarray
    classic_hit: np.ndarray
    dfn_cut_s: np.ndarray
    aware_cut_s: np.ndarray
    sim_wall_s: float

    def errors(self, which: str, *, mask: np.ndarray | None = None) -> np.ndarray:
        pred = {
            "aware": self.aware_delta_soc,
            "aware_eff": self.aware_eff_delta_soc,
            "classic": self.classic_delta_soc,
        }[which]
        err = pred - self.dfn_delta_soc
        return err if mask is None else err[mask]

    @property
    def both_complete(self) -> np.ndarray:
        """Profiles that neither the DFN nor socplan's aware model cut off."""
        return ~self.dfn_hit & ~self.aware_hit

    def summary(self) -> dict[str, Any]:
        m = self.both_complete
        out: dict[str, Any] = {"label": self.label, "profiles": len(self.names)}
        for which in ("aware", "aware_eff", "classic"):
            e = self.errors(which, mask=m)
            out[f"{which}_max_abs_dsoc"] = float(np.max(np.abs(e)))
            out[f"{which}_mean_abs_dsoc"] = float(np.mean(np.abs(e)))
        for which in ("aware", "aware_eff", "classic"):
            out[f"{which}_max_abs_dsoc_all"] = float(np.max(np.abs(self.errors(which))))
        worst = int(np.argmax(np.abs(self.errors("aware"))))
        out["aware_worst_profile_all"] = self.names[worst]
        out["completed_by_both"] = int(m.sum())
        dv = (self.aware_v_end - self.dfn_v_end)[m]
        out["aware_max_abs_v_end"] = float(np.max(np.abs(dv)))
        out["aware_rms_v_end"] = float(np.sqrt(np.mean(dv**2)))
        out["cutoff_dfn"] = int(self.dfn_hit.sum())
        out["cutoff_agree_aware"] = int((self.aware_hit == self.dfn_hit).sum())
        out["cutoff_agree_classic"] = int((self.classic_hit == self.dfn_hit).sum())
        both = self.dfn_hit & self.aware_hit
        out["cutoff_time_max_abs_s"] = (
            float(np.max(np.abs(self.aware_cut_s[both] - self.dfn_cut_s[both])))
            if both.any()
            else None
        )
        out["sim_wall_s"] = self.sim_wall_s
        return out


def compare(pack: PackParams, ref: dict[str, Any], label: str) -> Comparison:
    """Run every held-out profile of ``ref`` through ``pack`` (aware and classic)."""
    power, lengths = profile_matrix(ref)
    profiles = ref["profiles"]
    soc0 = np.array([p["soc0"] for p in profiles], dtype=float)
    t0 = time.perf_counter()
    res = simulate_power(pack, power, float(ref["dt_s"]), soc0, lengths=lengths)
    classic = classic_delta_soc(pack, power, float(ref["dt_s"]))
    wall = time.perf_counter() - t0
    n = len(profiles)
    rows = np.arange(n)
    end = res.end_index
    aware = res.soc[rows, 0] - res.soc[rows, end]
    # Terminal voltage during the last simulated step.
    last = np.clip(end - 1, 0, None)
    v_end = res.voltage_v[rows, last]
    ns = float(ref["pack"]["n_series"])
    dfn = [p["dfn"] for p in profiles]
    dfn_hit = np.array([d["hit_cutoff"] for d in dfn])
    dfn_v = np.array([d["v_end_cell_v"] * ns for d in dfn])
    return Comparison(
        label=label,
        names=[p["name"] for p in profiles],
        kinds=[p["kind"] for p in profiles],
        dfn_delta_soc=np.array([d["delta_soc"] for d in dfn]),
        aware_delta_soc=aware,
        aware_eff_delta_soc=np.asarray(res.delta_soc),
        classic_delta_soc=np.asarray(classic),
        dfn_v_end=np.where(dfn_hit, np.nan, dfn_v),
        aware_v_end=np.where(res.hit_cutoff, np.nan, v_end),
        dfn_hit=dfn_hit,
        aware_hit=np.asarray(res.hit_cutoff),
        classic_hit=np.asarray(classic) >= soc0,
        dfn_cut_s=np.array(
            [math.nan if d["cutoff_time_s"] is None else d["cutoff_time_s"] for d in dfn]
        ),
        aware_cut_s=np.asarray(res.cutoff_time_s),
        sim_wall_s=wall,
    )


def holdout_curves(
    fit: CellFit, cell: str, data_dir: Path = DATA_DIR
) -> dict[str, dict[str, float]]:
    """The fitted cell on the DFN's held-out 3C and 4C constant-current curves (never fitted):
    RMS voltage error down to the cell's cut-off, and the charge delivered to it [V, A·h]."""
    ref = load_reference(cell, data_dir)
    nominal = float(ref["cell"]["nominal_capacity_ah"])
    v_cut = fit.cell.v_cutoff_v
    out: dict[str, dict[str, float]] = {}
    pack = PackParams(cell=fit.cell, n_series=1, n_parallel=1.0, converter_efficiency=1.0)
    for curve in load_discharge_curves(data_dir / f"{cell}_curves_holdout.csv"):
        current = curve.c_rate * nominal
        n = int(curve.capacity_ah[-1] * 3600.0 / current * 1.5) + 2
        res = simulate_current(pack, np.full(n, current), 1.0, 1.0)
        steps = int(res.cutoff_time_s[0]) if res.hit_cutoff[0] else n
        q_model = current * steps / 3600.0
        v = curve.voltage_v
        below = np.nonzero(v <= v_cut)[0]
        if below.size:
            k = int(below[0])
            f = (v[k - 1] - v_cut) / (v[k - 1] - v[k])
            q_dfn = float(
                curve.capacity_ah[k - 1] + f * (curve.capacity_ah[k] - curve.capacity_ah[k - 1])
            )
        else:
            q_dfn = float(curve.capacity_ah[-1])
        k_idx = np.round(curve.capacity_ah * 3600.0 / current).astype(int)
        ok = (k_idx < steps) & (v > v_cut)
        err = res.voltage_v[0, k_idx[ok]] - v[ok]
        out[f"{curve.c_rate:g}C"] = {
            "rms_v": float(np.sqrt(np.mean(err**2))) if ok.any() else math.nan,
            "capacity_dfn_ah": q_dfn,
            "capacity_model_ah": q_model,
        }
    return out


def chained_sequences(pack: PackParams, ref: dict[str, Any]) -> list[dict[str, Any]]:
    """The 6-task sets planned the way the table is used: each task simulated from a rested
    battery at the SOC the previous task left (effective ΔSOC, ``SimResult.delta_soc``), against
    the DFN's continuous flight of the whole set."""
    dt = float(ref["dt_s"])
    ground = float(ref["ground_time_s"])
    out = []
    for spec in ref["profiles"]:
        if spec["kind"] != "sequence":
            continue
        power = np.concatenate([np.full(round(d / dt), p) for d, p in spec["steps"]])
        soc = float(spec["soc0"])
        soc_cc = soc
        start = 0.0
        planned, planned_cc = [], []
        for end in spec["task_end_s"]:
            seg = power[round(start / dt) : round(end / dt)]
            res = simulate_power(pack, seg, dt, soc)
            soc -= float(res.delta_soc[0])
            res_cc = simulate_power(pack, seg, dt, soc_cc)
            soc_cc -= float(res_cc.soc[0, 0] - res_cc.soc[0, int(res_cc.end_index[0])])
            planned.append(soc)
            planned_cc.append(soc_cc)
            start = end + ground
        dfn = [float(spec["soc0"]) - x for x in spec["dfn"]["task_delta_soc"]]
        out.append(
            {
                "name": spec["name"],
                "dfn_soc_end": dfn[-1],
                "dfn_hit": spec["dfn"]["hit_cutoff"],
                "chained_eff_soc_end": planned[-1],
                "chained_charge_soc_end": planned_cc[-1],
                "max_abs_err_eff": float(np.max(np.abs(np.array(planned) - dfn))),
                "max_abs_err_charge": float(np.max(np.abs(np.array(planned_cc) - dfn))),
            }
        )
    return out


def run_cell(cell: str, data_dir: Path = DATA_DIR) -> dict[str, Any]:
    """All comparisons for one reference cell: fitted (curves; curves + pulse), scaled Chen."""
    ref = load_reference(cell, data_dir)
    out: dict[str, Any] = {"cell": cell, "ref": ref, "fits": {}, "comparisons": {}}
    for use_pulse in (False, True):
        key = "curves+pulse" if use_pulse else "curves"
        t0 = time.perf_counter()
        fit = fit_reference_cell(cell, use_pulse=use_pulse, data_dir=data_dir)
        out["fits"][key] = {
            "fit": fit,
            "wall_s": time.perf_counter() - t0,
            "holdout": holdout_curves(fit, cell, data_dir),
        }
        out["comparisons"][key] = compare(reference_pack(fit.cell, ref), ref, f"fitted ({key})")
    out["chained"] = chained_sequences(
        reference_pack(out["fits"]["curves+pulse"]["fit"].cell, ref), ref
    )
    chen = get_cell("chen2006")
    pack_q = float(ref["cell"]["window_capacity_ah"]) * float(ref["pack"]["n_parallel"])
    out["comparisons"]["chen2006 scaled"] = compare(
        reference_pack(chen, ref, n_parallel=pack_q / chen.capacity_ah),
        ref,
        f"chen2006 ×{pack_q / chen.capacity_ah:.2f}p (same capacity)",
    )
    if int(ref["pack"]["n_parallel"]) == 1 and int(ref["pack"]["n_series"]) == 3:
        # The current drone default, as shipped (5.0 A·h): the operator's alternative.
        out["comparisons"]["lipo3s5000"] = compare(get_pack("lipo3s5000"), ref, "lipo3s5000")
    return out


def _pct(x: float) -> str:
    return f"{100.0 * x:6.2f}"


def print_cell(result: dict[str, Any], *, per_profile: bool) -> None:
    ref = result["ref"]
    cell = ref["cell"]
    pk = ref["pack"]
    print(
        f"\n=== {cell['name']}: PyBaMM {ref['pybamm_version']} DFN '{cell['parameter_set']}', "
        f"{pk['n_series']}S{pk['n_parallel']}P, "
        f"window capacity {cell['window_capacity_ah']:.3f} A·h"
    )
    for key, f in result["fits"].items():
        rep = f["fit"].report
        c = f["fit"].cell
        rms = ", ".join(f"{k} {1e3 * v:.1f}" for k, v in rep.rms_v.items())
        pulse = "" if rep.pulse_rms_v is None else f"; pulse {1e3 * rep.pulse_rms_v:.1f} mV"
        tau = (c.r_ts_ohm.values[0] * c.c_ts_f.values[0], c.r_tl_ohm.values[0] * c.c_tl_f.values[0])
        print(
            f"fit [{key}] in {f['wall_s']:.2f} s: RMS mV {rms}{pulse}; "
            f"Q = {c.capacity_ah:.3f} A·h, "
            f"c = {c.rate_capacity.c:.3f}, k' = {c.rate_capacity.k_per_s:.2e}/s, "
            f"τ = {tau[0]:.0f} s / {tau[1]:.0f} s"
        )
        for rate, h in f["holdout"].items():
            print(
                f"    held-out {rate} curve: {1e3 * h['rms_v']:.1f} mV RMS to "
                f"{c.v_cutoff_v:g} V; capacity to {c.v_cutoff_v:g} V: DFN "
                f"{h['capacity_dfn_ah']:.3f} A·h, fitted model {h['capacity_model_ah']:.3f} A·h"
            )
    comps: dict[str, Comparison] = result["comparisons"]
    if per_profile:
        base = comps["curves+pulse"]
        print(
            f"\n{'profile':28s} {'DFN ΔSOC%':>9s} {'aware':>7s} {'err':>6s} {'classic':>7s} "
            f"{'err':>6s} {'V_end DFN':>9s} {'aware':>7s} {'cut DFN/aware [s]':>18s}"
        )
        for i, name in enumerate(base.names):
            cut = ""
            if base.dfn_hit[i] or base.aware_hit[i]:
                cut = f"{base.dfn_cut_s[i]:7.0f} / {base.aware_cut_s[i]:7.0f}"
            print(
                f"{name:28s} {_pct(base.dfn_delta_soc[i]):>9s} {_pct(base.aware_delta_soc[i]):>7s} "
                f"{_pct(base.errors('aware')[i]):>6s} {_pct(base.classic_delta_soc[i]):>7s} "
                f"{_pct(base.errors('classic')[i]):>6s} {base.dfn_v_end[i]:9.3f} "
                f"{base.aware_v_end[i]:7.3f} {cut:>18s}"
            )
    print(
        f"\n{'model (profiles neither cuts off)':44s} {'max|ΔSOC err|%':>14s} {'mean%':>6s} "
        f"{'max|V_end err|':>14s} {'cut-off agree':>13s} {'max cut-time err':>16s}"
    )
    for key, comp in comps.items():
        s = comp.summary()
        s_all = (
            f"    all {s['profiles']} profiles (incl. cut-off ones): max|ΔSOC err| aware "
            f"{_pct(s['aware_max_abs_dsoc_all'])} % ({s['aware_worst_profile_all']}), "
            f"classic {_pct(s['classic_max_abs_dsoc_all'])} %"
        )
        cut_t = "—" if s["cutoff_time_max_abs_s"] is None else f"{s['cutoff_time_max_abs_s']:.0f} s"
        print(
            f"{'aware, ' + comp.label:44s} {_pct(s['aware_max_abs_dsoc']):>14s} "
            f"{_pct(s['aware_mean_abs_dsoc']):>6s} {s['aware_max_abs_v_end']:12.3f} V "
            f"{s['cutoff_agree_aware']:>5d}/{s['profiles']:<7d} {cut_t:>16s}"
        )
        print(
            f"{'  (effective ΔSOC, SimResult.delta_soc)':44s} "
            f"{_pct(s['aware_eff_max_abs_dsoc']):>14s} "
            f"{_pct(s['aware_eff_mean_abs_dsoc']):>6s}"
        )
        if key not in ("chen2006 scaled", "lipo3s5000"):
            print(
                f"{'classic, ' + comp.label:44s} {_pct(s['classic_max_abs_dsoc']):>14s} "
                f"{_pct(s['classic_mean_abs_dsoc']):>6s} {'—':>14s} "
                f"{s['cutoff_agree_classic']:>5d}/{s['profiles']:<7d}"
            )
        print(s_all)
    base = comps["curves+pulse"]
    seq = [i for i, k in enumerate(base.kinds) if k == "sequence"]
    print("\n6-task sets (seed Tables VIII–IX), fitted (curves+pulse): SOC at the end")
    for i in seq:
        soc0 = ref["profiles"][i]["soc0"]
        dfn_end = soc0 - base.dfn_delta_soc[i]
        tag = lambda hit: " (cut-off)" if hit else ""  # noqa: E731
        print(
            f"  {base.names[i]:20s} DFN {_pct(dfn_end)}%{tag(base.dfn_hit[i]):10s} "
            f"aware {_pct(soc0 - base.aware_delta_soc[i])}%{tag(base.aware_hit[i]):10s} "
            f"classic {_pct(soc0 - base.classic_delta_soc[i])}%"
        )
    print(
        "\n6-task sets planned task by task as the table does (each task from a rested battery "
        "at the SOC the previous one left), fitted (curves+pulse): SOC after the last task"
    )
    for row in result["chained"]:
        print(
            f"  {row['name']:20s} DFN {_pct(row['dfn_soc_end'])}%"
            f"{' (cut-off)' if row['dfn_hit'] else '':10s} chained effective ΔSOC "
            f"{_pct(row['chained_eff_soc_end'])}% (worst task {_pct(row['max_abs_err_eff'])}), "
            f"chained charge ΔSOC {_pct(row['chained_charge_soc_end'])}% "
            f"(worst task {_pct(row['max_abs_err_charge'])})"
        )
    dfn_wall = sum(p["dfn"].get("wall_s", math.nan) for p in ref["profiles"])
    print(
        f"\ntiming: socplan batch simulation of {len(base.names)} profiles "
        f"{base.sim_wall_s:.3f} s; DFN (recorded at generation) {dfn_wall:.1f} s; "
        f"ratio DFN/socplan {dfn_wall / base.sim_wall_s:.0f}×"
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cell", choices=CELLS, action="append")
    parser.add_argument("--regenerate", action="store_true", help="re-run make_dfn_data.py")
    parser.add_argument("--per-profile", action="store_true")
    parser.add_argument("--json", type=Path, help="write the summary figures here")
    parser.add_argument(
        "--write-presets",
        action="store_true",
        help="save the curves+pulse fits as presets under planner/battery/data/",
    )
    args = parser.parse_args()
    cells = args.cell or list(CELLS)
    if args.regenerate:
        cmd = [sys.executable, str(REPO / "benchmarks" / "make_dfn_data.py")]
        for c in cells:
            cmd += ["--cell", c]
        subprocess.run(cmd, check=True)
    figures = {}
    for cell in cells:
        result = run_cell(cell)
        print_cell(result, per_profile=args.per_profile)
        figures[cell] = {
            "fits": {
                k: {**v["fit"].report.to_dict(), "holdout": v["holdout"]}
                for k, v in result["fits"].items()
            },
            "comparisons": {k: c.summary() for k, c in result["comparisons"].items()},
        }
        if args.write_presets:
            fit = result["fits"]["curves+pulse"]["fit"]
            validation = {
                k: {key: val for key, val in summ.items() if key not in ("sim_wall_s", "label")}
                for k, summ in figures[cell]["comparisons"].items()
            }
            extra = {
                "reference": f"tests/data/dfn/{cell}_*",
                "pybamm_version": result["ref"]["pybamm_version"],
                "validation_vs_dfn": validation,
            }
            path = PRESET_DIR / f"{cell}.json"
            save_fitted_cell(CellFit(fit.cell, fit.report, extra), path)
            print(f"wrote preset {fit.cell.name!r} -> {path.relative_to(REPO)}")
    if args.json:
        args.json.write_text(json.dumps(figures, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
