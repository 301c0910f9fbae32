"""Generate the shipped SYNTHETIC car benchmark routes (planner/car/data/).

The seed paper's routes (Table I: Düsseldorf→Brussels 204, 226 and 210 km; Munich→Düsseldorf
615 km) came from Google Maps and are not available. These routes are made up: they have the
paper's lengths and, for #1–#3, the driving times of Table VII; their road types, traffic and
altitude profiles are random draws from a fixed seed following the recipe below. They are NOT
the paper's routes and none of their details should be read as real roads.

Recipe (every number here is an assumption, chosen to look like a German/Belgian motorway trip)
-------------------------------------------------------------------------------------------------
1. Points every 200 m along the route.
2. Road types in sections: an urban approach at both ends (50 km/h then 80 km/h, 2–6 km each),
   between them mostly motorway (130 km/h, sections of 8–40 km) with trunk-road stretches
   (100 km/h, 2–10 km; probability 0.2 per section). Speed limits in m/s.
3. Traffic: the route is cut into chunks of 1–6 km; each chunk's ``traffic_factor`` is drawn from
   the levels (1.0, 0.9, 0.8, 0.65, 0.45, 0.3) with weights (0.35, 0.25, 0.15, 0.12, 0.08,
   0.05). Then one congestion exponent ``c`` is found by bisection so that the driving time
   Σ Δd / (limit · factorᶜ) equals the target (Table VII for #1–#3; 21,600 s = 6 h for #4, an
   assumption: the paper prints no time for it); factors stay in (0, 1].
4. Altitude: a straight line between the end altitudes (Düsseldorf 40 m, Brussels 60 m, Munich
   520 m), plus 3–6 smooth hills (Gaussian, amplitude ±40…200 m, width 3–25 km), plus a 2 m
   random ripple that the paper's 5 % discretisation ignores. Route #1 also gets a 200 m
   plateau from about 55 % of its length that ends at 88 % in a steep descent (steepest
   5.9 %, about 4 km), because the paper's Fig. 7 has its regenerative braking between
   8,500 s and the end of benchmark #1. Altitudes are clipped at 0 m.
5. Deterministic: numpy ``default_rng(SEED + route number)``, ``SEED = 20190001``.

Run ``python benchmarks/make_synthetic_routes.py`` from the repository root; it rewrites the four
CSV files and ``benchmarks.json`` and prints a summary. ``tests/planner/car`` checks that the
shipped files equal a fresh generation.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

SEED = 20190001
SPACING_M = 200.0
KMH = 1.0 / 3.6  # m/s per km/h
DATA_DIR = Path(__file__).resolve().parents[1] / "planner" / "car" / "data"

TRAFFIC_LEVELS = (1.0, 0.9, 0.8, 0.65, 0.45, 0.3)
TRAFFIC_WEIGHTS = (0.35, 0.25, 0.15, 0.12, 0.08, 0.05)


@dataclass(frozen=True)
class Spec:
    number: int
    origin: str
    destination: str
    distance_km: float
    target_time_s: float
    time_source: str
    start_alt_m: float
    end_alt_m: float
    late_descent: bool


SPECS = (
    Spec(1, "Dusseldorf", "Brussels", 204.0, 9387.0, "seed Table VII", 40.0, 60.0, True),
    Spec(2, "Dusseldorf", "Brussels", 226.0, 10248.0, "seed Table VII", 40.0, 60.0, False),
    Spec(3, "Dusseldorf", "Brussels", 210.0, 9747.0, "seed Table VII", 40.0, 60.0, False),
    Spec(4, "Munich", "Dusseldorf", 615.0, 21600.0, "assumption (6 h)", 520.0, 40.0, False),
)


def _speed_limits(rng: np.random.Generator, n: int) -> np.ndarray:
    limit = np.empty(n)
    i = 0
    # urban approach at the start
    for kmh, lo, hi in ((50, 2, 4), (80, 2, 6)):
        k = int(rng.uniform(lo, hi) * 1000 / SPACING_M)
        limit[i : i + k] = kmh * KMH
        i += k
    tail = []
    for kmh, lo, hi in ((80, 2, 6), (50, 2, 4)):
        tail.append((kmh, int(rng.uniform(lo, hi) * 1000 / SPACING_M)))
    end_main = n - sum(k for _, k in tail)
    while i < end_main:
        if rng.random() < 0.2:
            kmh, k = 100, int(rng.uniform(2, 10) * 1000 / SPACING_M)
        else:
            kmh, k = 130, int(rng.uniform(8, 40) * 1000 / SPACING_M)
        k = min(k, end_main - i)
        limit[i : i + k] = kmh * KMH
        i += k
    for kmh, k in tail:
        limit[i : i + k] = kmh * KMH
        i += k
    return limit


def _traffic(rng: np.random.Generator, n: int) -> np.ndarray:
    tf = np.empty(n)
    i = 0
    while i < n:
        k = int(rng.uniform(1, 6) * 1000 / SPACING_M)
        tf[i : i + k] = rng.choice(TRAFFIC_LEVELS, p=TRAFFIC_WEIGHTS)
        i += k
    return tf


def _fit_congestion(d: np.ndarray, limit: np.ndarray, tf: np.ndarray, target_s: float) -> float:
    step = np.diff(d)

    def time_s(c: float) -> float:
        return float(np.sum(step / (limit[:-1] * tf[:-1] ** c)))

    lo, hi = 0.0, 20.0
    if not time_s(lo) <= target_s <= time_s(hi):
        raise SystemExit(f"target time {target_s} s not reachable ({time_s(lo)}, {time_s(hi)})")
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if time_s(mid) < target_s:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def _altitude(rng: np.random.Generator, d: np.ndarray, spec: Spec) -> np.ndarray:
    length = d[-1]
    h = spec.start_alt_m + (spec.end_alt_m - spec.start_alt_m) * d / length
    for _ in range(int(rng.integers(3, 7))):
        centre = rng.uniform(0.1, 0.9) * length
        width = rng.uniform(3e3, 25e3)
        amp = rng.uniform(40, 200) * rng.choice((-1.0, 1.0))
        h += amp * np.exp(-0.5 * ((d - centre) / width) ** 2)
    if spec.late_descent:
        # a 200 m plateau from ~55 % of the route (gentle climb, steepest 1.25 %) that ends in
        # a steep descent at 88 % (steepest 5.9 %, about 4 km long)
        rise = 0.5 * (1 + np.tanh((d - 0.55 * length) / 8e3))
        fall = 0.5 * (1 - np.tanh((d - 0.88 * length) / 1.7e3))
        h += 200.0 * rise * fall
    h += rng.normal(0.0, 2.0, size=d.size)
    return np.maximum(h, 0.0)


def generate(spec: Spec) -> tuple[str, dict[str, object]]:
    rng = np.random.default_rng(SEED + spec.number)
    n = round(spec.distance_km * 1000 / SPACING_M) + 1
    d = np.arange(n) * SPACING_M
    limit = _speed_limits(rng, n)
    tf = _traffic(rng, n)
    c = _fit_congestion(d, limit, tf, spec.target_time_s)
    tf = np.clip(tf**c, 1e-3, 1.0)
    alt = _altitude(rng, d, spec)
    lines = [
        f"# SYNTHETIC benchmark route #{spec.number} ({spec.origin} -> {spec.destination}, "
        f"{spec.distance_km:g} km): made up by benchmarks/make_synthetic_routes.py, "
        f"seed {SEED + spec.number}; NOT the seed paper's Google Maps route.",
        ",".join(("distance_m", "speed_limit_mps", "traffic_factor", "altitude_m")),
    ]
    for i in range(n):
        lines.append(f"{d[i]:.1f},{limit[i]:.4f},{tf[i]:.4f},{alt[i]:.1f}")
    speed = (np.round(limit, 4) * np.round(tf, 4))[:-1]
    time_s = float(np.sum(np.diff(d) / speed))
    meta: dict[str, object] = {
        "number": spec.number,
        "file": f"benchmark_{spec.number}.csv",
        "synthetic": True,
        "origin": spec.origin,
        "destination": spec.destination,
        "distance_m": float(d[-1]),
        "paper_distance_km": spec.distance_km,
        "target_driving_time_s": spec.target_time_s,
        "driving_time_source": spec.time_source,
        "driving_time_s": round(time_s, 1),
        "congestion_exponent": round(c, 6),
        "altitude_min_m": round(float(alt.min()), 1),
        "altitude_max_m": round(float(alt.max()), 1),
        "seed": SEED + spec.number,
    }
    return "\n".join(lines) + "\n", meta


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=DATA_DIR, help="output folder")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    metas = []
    for spec in SPECS:
        text, meta = generate(spec)
        (args.out / str(meta["file"])).write_text(text, encoding="utf-8")
        metas.append(meta)
        print(
            f"#{spec.number}: {meta['distance_m']} m, {meta['driving_time_s']} s "
            f"(target {spec.target_time_s} s), altitude {meta['altitude_min_m']}–"
            f"{meta['altitude_max_m']} m, c = {meta['congestion_exponent']}"
        )
    doc = {
        "synthetic": True,
        "note": (
            "SYNTHETIC routes with the seed paper's lengths (Table I) and driving times "
            "(Table VII; #4: assumed 6 h). Generated by benchmarks/make_synthetic_routes.py; "
            "not real roads and not the paper's Google Maps routes."
        ),
        "seed": SEED,
        "spacing_m": SPACING_M,
        "routes": metas,
    }
    (args.out / "benchmarks.json").write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
