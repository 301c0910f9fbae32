"""``socplan simulate``: a motor power profile through a pack, battery-aware and classic.

::

    socplan simulate PROFILE.csv --cell CELL.json|PRESET --series 3 --parallel 1 --soc 0.9
                     [--efficiency 0.9] [--json]

``PROFILE.csv`` holds a power profile at the motors: ``time_s, power_w``, steps even or not (a
flight log); the power of a row lasts until the next row (the last row as long as the step
before it), and every step is integrated exactly with its own length. ``--cell`` is a preset
name or a cell file (``socplan cell fit``, :mod:`api.cli.battery`).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from api.cli import CliError
from api.cli.battery import pack_summary


def register(subparsers: Any) -> None:
    sim = subparsers.add_parser(
        "simulate",
        help="run a motor power profile through a pack (battery-aware and classic)",
        description=(
            "Simulate a power profile at the motors (CSV: time_s, power_w; uneven steps are "
            "integrated as they are) on a "
            "pack of --series × --parallel cells and print the end SOC, ΔSOC, the minimum "
            "voltage, whether the cut-off was hit (and when) and the classic model's ΔSOC."
        ),
    )
    sim.add_argument("profile", type=Path, metavar="PROFILE.csv")
    sim.add_argument("--cell", required=True, help="cell preset name or cell JSON file")
    sim.add_argument("--series", type=int, default=3, help="cells in series (default 3)")
    sim.add_argument(
        "--parallel",
        type=float,
        default=1.0,
        help="cells in parallel (default 1; may be effective)",
    )
    sim.add_argument("--soc", type=float, default=1.0, help="start SOC, 0-1 (default 1)")
    sim.add_argument(
        "--efficiency", type=float, default=0.9, help="converter efficiency (default 0.9)"
    )
    sim.add_argument("--json", action="store_true", help="print the result as JSON")
    sim.set_defaults(func=run_simulate)


def read_power_profile(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Motor power samples and the length of each step from a CSV with ``time_s, power_w``.

    Row k's power lasts until row k+1; the last row lasts as long as the step before it.

    Raises
    ------
    CliError
        Missing columns, non-numeric values, fewer than two rows, times not increasing.
    """
    with path.open(newline="", encoding="utf-8") as fh:
        reader = csv.DictReader(fh)
        fields = [f.strip() for f in reader.fieldnames or []]
        reader.fieldnames = fields
        missing = [c for c in ("time_s", "power_w") if c not in fields]
        if missing:
            raise CliError(
                f"{path}: missing column(s) {', '.join(missing)}; expected time_s, power_w"
            )
        t: list[float] = []
        p: list[float] = []
        for n, row in enumerate(reader, start=2):
            try:
                t.append(float(row["time_s"]))
                p.append(float(row["power_w"]))
            except (TypeError, ValueError):
                raise CliError(
                    f"{path}: line {n}: time_s and power_w must be numbers, "
                    f"got {row.get('time_s')!r}, {row.get('power_w')!r}"
                ) from None
    if len(t) < 2:
        raise CliError(f"{path}: needs at least two rows, got {len(t)}")
    ta, pa = np.asarray(t), np.asarray(p)
    if not (np.all(np.isfinite(ta)) and np.all(np.isfinite(pa))):
        raise CliError(f"{path}: time_s and power_w must be finite")
    dt = np.diff(ta)
    if np.any(dt <= 0.0):
        k = int(np.flatnonzero(dt <= 0.0)[0])
        raise CliError(
            f"{path}: time_s must increase from row to row; line {k + 3} has {ta[k + 1]:g} s "
            f"after {ta[k]:g} s"
        )
    steps = np.append(dt, dt[-1])
    if np.allclose(steps, steps[0], rtol=1e-9, atol=0.0):
        steps = np.full(steps.size, float(steps[0]))
    return pa, steps


def run_simulate(args: argparse.Namespace) -> int:
    from planner.battery import PackParams, classic_delta_soc, get_cell, simulate_power
    from planner.errors import ParameterError

    if not 0.0 <= args.soc <= 1.0:
        raise ParameterError(f"--soc must be a fraction in [0, 1], got {args.soc:g}")
    from planner.battery.envelope import check_current

    power, dts = read_power_profile(args.profile)
    cell = get_cell(args.cell)
    pack = PackParams(
        cell=cell,
        n_series=args.series,
        n_parallel=args.parallel,
        converter_efficiency=args.efficiency,
        name=f"{cell.name} {args.series}S{args.parallel:g}P",
    )
    res = simulate_power(pack, power, dts, args.soc)
    classic = float(classic_delta_soc(pack, power, dts)[0])
    end = int(res.end_index[0])
    v = res.voltage_v[0, : max(end, 1)]
    validity = check_current(
        cell.envelope,
        cell.name,
        res.current_a[0, : max(end, 1)],
        pack.n_parallel,
        cell.capacity_ah,
        min_soc=float(np.min(res.soc_eff[0, : end + 1])),
    )
    duration = float(np.sum(dts))
    even = bool(np.all(dts == dts[0]))
    hit = bool(res.hit_cutoff[0])
    cut_t = float(res.cutoff_time_s[0])
    out = {
        "cell": cell.name,
        "pack": pack_summary(pack),
        "duration_s": duration,
        "steps": {
            "n": int(power.size),
            "even": even,
            "dt_min_s": float(dts.min()),
            "dt_max_s": float(dts.max()),
        },
        "soc0": args.soc,
        "soc_end": float(res.soc_eff[0, end]),
        "delta_soc": float(res.delta_soc[0]),
        "v_min_v": float(np.min(v)),
        "hit_cutoff": hit,
        "cutoff_time_s": cut_t if hit and math.isfinite(cut_t) else None,
        "classic": {"delta_soc": classic, "soc_end": args.soc - classic},
        "validity": validity.to_dict(),
    }
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(
        f"pack {pack.name}: {pack.capacity_ah:.3g} A·h, {pack.energy_wh:.3g} Wh nominal, "
        f"cut-off {pack.v_cutoff_v:g} V, η {pack.converter_efficiency:g}"
    )
    if even:
        print(f"profile {args.profile.name}: {power.size} steps of {dts[0]:g} s ({duration:g} s)")
    else:
        print(
            f"profile {args.profile.name}: {power.size} uneven steps of {dts.min():g}-"
            f"{dts.max():g} s ({duration:g} s), each integrated with its own length"
        )
    print(f"soc_end      {out['soc_end']:.4f}")
    print(f"delta_soc    {out['delta_soc']:.4f}")
    print(f"v_min        {out['v_min_v']:.3f} V")
    if hit:
        print(f"hit_cutoff   yes, at t = {cut_t:g} s")
    else:
        print("hit_cutoff   no")
    print(f"classic      delta_soc {classic:.4f} (soc_end {args.soc - classic:.4f})")
    print(f"validity     {'in range' if validity.in_range else 'OUT OF RANGE'}: {validity.reason}")
    return 0
