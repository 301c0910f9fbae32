"""The rested voltage bound on SOC tables compiled with numba
(planner.safety.voltage_bound_compiled) against the Python walk it stands in for: the same
answer with tolerance 0 (the same bound, the same piece, the same lowest SOC, or no bound on
both), on random routes that include empty and zero-power pieces, regeneration, unreachable
targets and SOCs on the tables' knots, their ends and the RC floor, for the SOC-table packs
with each unavailable-charge model the kernel knows (Kim–Qiao, a usable-capacity table, none).
"""

from __future__ import annotations

import random

import pytest

from planner.battery.parameters import PackParams
from planner.safety import voltage_bound_compiled
from planner.safety.voltage import PROBE_STEP_S, Piece, scaled_pack
from planner.safety.voltage_bound_tables import bound_on_tables
from tests.planner.safety.test_voltage_bound import PACKS

pytest.importorskip("numba")


#: The SOC-table packs of the Python walk's own tests (tests/planner/safety/test_voltage_bound.py),
#: one per unavailable-charge model the kernel knows.
_NAMES = ("ecker3s1p", "model_s", "ecker_usable_table", "ecker_no_rate_capacity")


def _packs() -> dict[str, PackParams]:
    return {name: PACKS[name] for name in _NAMES}


def _route(rng: random.Random, pack: PackParams) -> list[Piece]:
    scale = pack.capacity_ah * pack.v_nominal_v  # W at 1C
    out = []
    for k in range(rng.randint(1, 8)):
        power = rng.uniform(0.0, 4.0) * scale * rng.choice([1.0, 1.0, 0.2])
        duration = rng.choice([rng.uniform(1.0, 30.0), rng.uniform(30.0, 300.0)])
        kind = rng.random()
        if kind < 0.05:
            power = 0.0
        elif kind < 0.08:
            duration = 0.0
        elif kind < 0.1:
            power = -power  # regeneration: not bounded
        out.append(Piece(f"p{k}", power, duration))
    return out


@pytest.mark.parametrize("name", sorted(_packs()))
def test_compiled_bound_is_the_python_bound(name: str) -> None:
    if voltage_bound_compiled.kernels() is None:
        pytest.skip("numba disabled (SOCPLAN_NO_NUMBA)")
    base = _packs()[name]
    cell = base.cell
    knots = [*cell.voc_v.soc, *cell.r_series_ohm.soc, *cell.r_ts_ohm.soc]  # type: ignore[union-attr]
    rng = random.Random(7 + len(name))
    answered = refused = 0
    for _ in range(500):
        rf = rng.choice([1.0, rng.uniform(1.0, 6.0)])
        pack = scaled_pack(base, rf)
        pieces = _route(rng, pack)
        s0 = rng.choice(
            [1.0, 0.0, rng.uniform(0.05, 1.0), rng.choice(knots), float(cell.rc_soc_floor)]
        )
        mult = rng.choice([1.0, rng.uniform(1.0, 3.0)])
        target = pack.v_cutoff_v + rng.choice([0.0, 0.2, rng.uniform(0.0, 0.5)])
        fast = bound_on_tables(pack, pieces, s0, mult, target, PROBE_STEP_S)
        slow = bound_on_tables(pack, pieces, s0, mult, target, PROBE_STEP_S, compiled=False)
        assert fast == slow, (s0, mult, rf, target, pieces)
        answered += fast is not None
        refused += fast is None
    assert answered >= 50 and refused >= 50, (answered, refused)
