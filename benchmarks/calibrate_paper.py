"""Calibrate the ``paper`` preset: search ≤ 3 uncertain constants for the seed's outcomes.

Targets (seed paper, Section VI-D, Figs. 11–12; issue 4, item 5):

- set A (Table VIII), best order 6→5→2→4→3→1: battery-aware final SOC 7.81 % (± 2 %);
- set A, mirrored order 1→3→4→2→5→6: fails (the battery reaches cut-off);
- Table IX, order 5→3→4→1→6→2: classic final SOC 15 % (± 3 %);
- Table IX, same order: the battery-aware model runs flat during the last task.

Searched constants (everything else is the ``ardrone2`` airframe and the ``lipo3s5000`` pack of
battery-and-drone-models.md §8.6, §7.2):

1. ``cd_af_m2`` — horizontal drag area C_d·A_f (the vertical one stays 0.20 m²: more would
   stop the 400 g take-off at ω_max);
2. ``dwell_s`` — hover time at the destination with the parcel on board (lowering or
   hand-over; the seed lands instead, so 0 is its literal reading);
3. ``rate_c`` — the Kim & Qiao capacity-distribution constant c of the LiPo cell
   (0.9248 published for the PL-383562; lower c means a stronger rate-capacity effect).

The drone's mass and thrust constant are *not* searched: with C_t at the top of the seed's
0.01–0.05 range the 400 g payload is barely liftable at 420 g (the take-off at 3 m/s needs
ω ≈ 480 rad/s of the 500 allowed), so a heavier drone cannot fly Table VIII at all.

Run: ``python benchmarks/calibrate_paper.py [--fine]`` (about a second per candidate).
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from planner.schedule import plan
from planner.schedule.paper import SET_A, TABLE_IX
from planner.schedule.presets import PAPER_AXES, paper_model
from planner.table import build_table

MIRROR_A = (1, 3, 4, 2, 5, 6)


def evaluate(cd_af_m2: float, dwell_s: float, rate_c: float) -> dict[str, float | bool]:
    """The four target quantities for one candidate (reserve 0: pure predictions)."""
    table = build_table(paper_model(cd_af_m2=cd_af_m2, dwell_s=dwell_s, rate_c=rate_c), PAPER_AXES)
    a = plan(list(SET_A), table, policy="optimal", reserve_soc=0.0, sorties=False)
    by_id = {t.id: t for t in SET_A}
    mirror = plan(
        [by_id[i] for i in MIRROR_A], table, policy="given", reserve_soc=0.0, sorties=False
    )
    ix = plan(list(TABLE_IX), table, policy="hlf", reserve_soc=0.0, sorties=False)
    ix_rows = ix.tasks
    return {
        "a_final": a.final_soc if a.depleted_during is None and a.final_soc is not None else -1.0,
        "mirror_fails": mirror.depleted_during is not None,
        "mirror_final": -1.0 if mirror.final_soc is None else mirror.final_soc,
        "ix_classic": ix.classic_final_soc,
        "ix_flat_last": ix.depleted_during == ix_rows[-1].id,
        "ix_flat_task": -1 if ix.depleted_during is None else int(ix.depleted_during),
        "ix_before_last": -1.0 if ix_rows[-2].soc_end is None else float(ix_rows[-2].soc_end),
        "ix_final": -1.0 if ix.final_soc is None else ix.final_soc,
    }


def loss(m: dict[str, float | bool]) -> float:
    """Squared misses in units of each tolerance; 0 when every target is met exactly."""
    out = ((float(m["a_final"]) - 0.0781) / 0.02) ** 2
    out += ((float(m["ix_classic"]) - 0.15) / 0.03) ** 2
    if not m["mirror_fails"]:
        out += 1.0 + (float(m["mirror_final"]) / 0.02) ** 2
    if not m["ix_flat_last"]:
        out += 1.0 + (max(float(m["ix_final"]), 0.0) / 0.02) ** 2
    return out


def meets(m: dict[str, float | bool]) -> bool:
    return (
        abs(float(m["a_final"]) - 0.0781) <= 0.02
        and bool(m["mirror_fails"])
        and abs(float(m["ix_classic"]) - 0.15) <= 0.03
        and bool(m["ix_flat_last"])
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fine", action="store_true", help="a finer grid (slower)")
    args = parser.parse_args()
    if args.fine:
        grid = itertools.product(
            [0.04, 0.06, 0.08],
            [70, 80, 90, 100, 110],
            [0.78, 0.80, 0.82, 0.84, 0.86],
        )
    else:
        grid = itertools.product(
            [0.08, 0.10, 0.12], [60, 65, 70, 75, 80], [0.75, 0.78, 0.80, 0.82, 0.85]
        )
    rows = []
    t0 = time.perf_counter()
    for cd, dwell, c in grid:
        try:
            m = evaluate(cd, dwell, c)
        except ValueError as exc:  # e.g. a payload that can no longer be lifted
            print(f"cd_af={cd:.2f} dwell={dwell:>3} c={c:.4f}: {exc}")
            continue
        rows.append((loss(m), cd, dwell, c, m))
        print(
            f"cd_af={cd:.2f} dwell={dwell:>3} c={c:.4f}  A={float(m['a_final']):+.3f} "
            f"mirror_fails={m['mirror_fails']!s:5} IX classic={float(m['ix_classic']):.3f} "
            f"IX flat in task {int(m['ix_flat_task']):>2} loss={rows[-1][0]:.2f}",
            flush=True,
        )
    rows.sort(key=lambda r: r[0])
    print(f"\n{len(rows)} candidates in {time.perf_counter() - t0:.1f} s; best five:")
    for value, cd, dwell, c, m in rows[:5]:
        ok = "MEETS ALL TARGETS" if meets(m) else "misses"
        print(
            f"  loss={value:7.2f} cd_af_m2={cd:.2f} dwell_s={dwell} rate_c={c:.4f} {ok}: "
            + ", ".join(
                f"{k}={v if isinstance(v, bool) else round(float(v), 4)}" for k, v in m.items()
            )
        )
    if not rows or not math.isfinite(rows[0][0]):
        print("no candidate could be evaluated")


if __name__ == "__main__":
    main()
