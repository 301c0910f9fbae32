"""``socplan cell fit|show``: cells from datasheet curves (``socplan simulate``, a power
profile through a pack, is :mod:`api.cli.simulate`).

::

    socplan cell fit CURVES.csv [--pulse PULSE.csv] --name NAME --out CELL.json
                     [--nominal-ah Q] [--cutoff-v V] [--v-max V] [--json]
    socplan cell show CELL.json|PRESET [--json]

``CURVES.csv`` holds constant-current discharge curves from a full cell, several rates in one
file: ``c_rate, capacity_ah, voltage_v`` (capacity delivered so far). ``PULSE.csv`` holds a
pulse test from a full, rested cell: ``time_s, current_a, voltage_v`` (discharge > 0).

A fitted cell file is a cell like any preset: ``--cell FILE.json`` works wherever a cell is
asked for (table build, plans, the service, sitl_mock).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from api.cli import CliError


def register(subparsers: Any) -> None:
    cell = subparsers.add_parser(
        "cell",
        help="fit a cell from datasheet curves, or show a cell",
        description="Cell models: fit one from datasheet discharge curves, or show one.",
    )
    sub = cell.add_subparsers(dest="cell_command", metavar="SUBCOMMAND")
    fit = sub.add_parser(
        "fit",
        help="fit a cell (OCV, R, two RC pairs, rate capacity) to discharge curves",
        description=(
            "Fit the Chen & Rincón-Mora ECM with the Kim & Qiao rate-capacity term to "
            "constant-current discharge curves (CSV: c_rate, capacity_ah, voltage_v; two or "
            "more rates) and optionally a pulse test (CSV: time_s, current_a, voltage_v)."
        ),
    )
    fit.add_argument("curves", type=Path, metavar="CURVES.csv")
    fit.add_argument("--pulse", type=Path, metavar="PULSE.csv", help="pulse test from full")
    fit.add_argument("--name", required=True, help="name of the fitted cell (preset name)")
    fit.add_argument("--out", required=True, type=Path, metavar="CELL.json")
    fit.add_argument(
        "--nominal-ah",
        type=float,
        default=None,
        help="capacity the C-rates refer to [A·h] (default: what the lowest rate delivers)",
    )
    fit.add_argument(
        "--cutoff-v", type=float, default=None, help="cell cut-off [V] (default: curve ends)"
    )
    fit.add_argument("--v-max", type=float, default=None, help="cell maximum voltage [V]")
    fit.add_argument("--json", action="store_true", help="print the fit report as JSON")
    fit.set_defaults(func=run_fit)

    show = sub.add_parser(
        "show", help="print a cell or a pack (cell or pack preset name, or JSON file)"
    )
    show.add_argument("cell", metavar="CELL.json|PACK.json|PRESET")
    show.add_argument("--json", action="store_true", help="print the cell document as JSON")
    show.set_defaults(func=run_show)
    cell.set_defaults(func=_cell_help(cell))


def _cell_help(parser: argparse.ArgumentParser) -> Any:
    def show_help(_args: argparse.Namespace) -> int:
        parser.print_help()
        return 2

    return show_help


# ---------------------------------------------------------------------------------------------
# cell fit / show
# ---------------------------------------------------------------------------------------------


def run_fit(args: argparse.Namespace) -> int:
    from planner.battery.fit import (
        fit_cell,
        load_discharge_curves,
        load_pulse_test,
        save_fitted_cell,
    )

    curves = load_discharge_curves(args.curves)
    pulse = None
    if args.pulse is not None:
        nominal = args.nominal_ah if args.nominal_ah is not None else curves[0].capacity_ah[-1]
        pulse = load_pulse_test(args.pulse, float(nominal))
    out: Path = args.out
    if not out.parent.is_dir():
        raise CliError(f"--out: directory {str(out.parent)!r} does not exist")
    fit = fit_cell(
        curves,
        name=args.name,
        nominal_capacity_ah=args.nominal_ah,
        pulse=pulse,
        v_cutoff_v=args.cutoff_v,
        v_max_v=args.v_max,
        source=f"fitted by socplan cell fit from {args.curves.name}"
        + (f" and {args.pulse.name}" if args.pulse is not None else ""),
    )
    save_fitted_cell(fit, out)
    for warning in fit.report.bound_warnings:
        print(f"warning: {warning}", file=sys.stderr)
    if args.json:
        print(
            json.dumps({"cell": fit.cell.name, "out": str(out), **fit.report.to_dict()}, indent=2)
        )
        return 0
    print(f"fitted cell {fit.cell.name!r} -> {out}")
    if args.nominal_ah is None:
        print(
            f"  note: C-rates taken relative to {fit.report.nominal_capacity_ah:.4g} A·h (what "
            f"the {curves[0].c_rate:g}C curve delivers); give --nominal-ah if the datasheet's "
            "nominal capacity differs"
        )
    _print_cell_summary(fit.cell)
    _print_report(fit.report.to_dict())
    return 0


def _print_report(rep: dict[str, Any]) -> None:
    print("fit residuals (RMS / max voltage error, capacity delivered data → model):")
    for key, rms in rep["rms_v"].items():
        cap = rep["capacity_ah"][key]
        print(
            f"  {key:>6s}: {1e3 * rms:6.1f} mV RMS, {1e3 * rep['max_abs_v'][key]:6.1f} mV max, "
            f"{cap['data']:.4g} → {cap['model']:.4g} A·h"
        )
    if rep.get("pulse_rms_v") is not None:
        print(
            f"   pulse: {1e3 * rep['pulse_rms_v']:6.1f} mV RMS, "
            f"{1e3 * rep['pulse_max_abs_v']:6.1f} mV max"
        )
    tau = "fitted to the pulse test" if rep["rc_fitted"] else "held fixed (no pulse test)"
    print(f"  RC time constants {tau}; C-rates relative to {rep['nominal_capacity_ah']:g} A·h")


def _print_cell_summary(cell: Any) -> None:
    rc = cell.rate_capacity
    s = np.array([0.0, 0.1, 0.5, 0.9, 1.0])
    print(f"  capacity {cell.capacity_ah:.4g} A·h, voltages {cell.v_cutoff_v:g} / "
          f"{cell.v_nominal_v:.3f} / {cell.v_max_v:g} V (cut-off / nominal / max)")  # fmt: skip
    print("  SOC      " + " ".join(f"{x:7.2f}" for x in s))
    print("  Voc  [V] " + " ".join(f"{float(cell.voc_v(x)):7.3f}" for x in s))
    print("  R0 [mΩ]  " + " ".join(f"{1e3 * float(cell.r_series_ohm(x)):7.2f}" for x in s))
    r_ts, c_ts = float(cell.r_ts_ohm(0.5)), float(cell.c_ts_f(0.5))
    r_tl, c_tl = float(cell.r_tl_ohm(0.5)), float(cell.c_tl_f(0.5))
    print(
        f"  RC at SOC 0.5: short {1e3 * r_ts:.2f} mΩ / {c_ts:.4g} F (τ {r_ts * c_ts:.0f} s), "
        f"long {1e3 * r_tl:.2f} mΩ / {c_tl:.4g} F (τ {r_tl * c_tl:.0f} s)"
    )
    if rc is None:
        print("  rate capacity: none")
    elif hasattr(rc, "k_per_s"):
        print(f"  rate capacity: Kim & Qiao c = {rc.c:.4f}, k' = {rc.k_per_s:.3g} /s")
    else:
        pairs = ", ".join(f"{r:g}C {f:.3f}" for r, f in zip(rc.c_rate, rc.usable_frac, strict=True))
        print(f"  rate capacity: usable fraction {pairs}")


def _looks_like_file(spec: str) -> bool:
    return spec.endswith(".json") or "/" in spec


def _pack_or_none(spec: str) -> Any:
    """The pack a spec names (a pack preset or a pack file), or None when it is not one."""
    from planner.battery import get_pack

    try:
        return get_pack(spec)
    except (ValueError, FileNotFoundError, KeyError, TypeError):
        return None


def run_show(args: argparse.Namespace) -> int:
    from planner.battery import cell_to_dict, get_cell

    try:
        cell = get_cell(args.cell)
    except (ValueError, FileNotFoundError):
        pack = _pack_or_none(args.cell)
        if pack is None:
            if _looks_like_file(args.cell):
                raise
            from planner.battery.presets import CELL_PRESETS, PACK_PRESETS

            raise CliError(
                f"{args.cell!r} is neither a cell nor a pack: cells {sorted(CELL_PRESETS)}, "
                f"packs {sorted(PACK_PRESETS)}"
            ) from None
        return _show_pack(pack, args.json)
    report = _fit_report_of(args.cell)
    if args.json:
        doc = cell_to_dict(cell)
        if report is not None:
            doc["fit_report"] = report
        print(json.dumps(doc, indent=2))
        return 0
    print(f"cell {cell.name!r}: {cell.source}")
    _print_cell_summary(cell)
    if cell.assumptions:
        print("  assumptions:")
        for a in cell.assumptions:
            print(f"    - {a}")
    if report is not None:
        _print_report(report)
    return 0


def pack_summary(pack: Any) -> dict[str, Any]:
    """A pack's size and limits as ``socplan cell show`` and ``socplan simulate`` print them."""
    return {
        "n_series": pack.n_series,
        "n_parallel": pack.n_parallel,
        "capacity_ah": pack.capacity_ah,
        "energy_wh": pack.energy_wh,
        "v_cutoff_v": pack.v_cutoff_v,
        "converter_efficiency": pack.converter_efficiency,
    }


def _show_pack(pack: Any, as_json: bool) -> int:
    from planner.battery import cell_to_dict

    doc = {
        "name": pack.name,
        **pack_summary(pack),
        "capacity_fade_frac": pack.capacity_fade_frac,
        "resistance_growth_frac": pack.resistance_growth_frac,
        "cell": cell_to_dict(pack.cell),
    }
    if as_json:
        print(json.dumps(doc, indent=2))
        return 0
    print(
        f"pack {pack.name!r}: {pack.n_series}S × {pack.n_parallel:g}P, "
        f"{pack.capacity_ah:.3g} A·h, {pack.energy_wh:.3g} Wh nominal, cut-off "
        f"{pack.v_cutoff_v:g} V, converter η {pack.converter_efficiency:g}"
    )
    if pack.capacity_fade_frac or pack.resistance_growth_frac:
        print(
            f"  ageing: capacity −{100 * pack.capacity_fade_frac:.1f} %, resistance "
            f"+{100 * pack.resistance_growth_frac:.1f} %"
        )
    print(f"cell {pack.cell.name!r}: {pack.cell.source}")
    _print_cell_summary(pack.cell)
    return 0


def _fit_report_of(spec: str) -> dict[str, Any] | None:
    """The ``fit_report`` of a cell JSON file or of a data-file preset, if it has one."""
    from planner.battery import presets

    path = Path(spec)
    if not (spec.endswith(".json") or "/" in spec):
        path = Path(presets.DATA_DIR) / f"{spec}.json"
        if not path.is_file():
            return None
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    rep = doc.get("fit_report") if isinstance(doc, dict) else None
    return rep if isinstance(rep, dict) and "rms_v" in rep else None
