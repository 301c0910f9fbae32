"""Fault matrix (issue 13): how often a GO is unsafe, and a NO-GO needless, when the battery or
the drone is not what the model says — the executor's per-step path (its EKF, anomaly latch,
learned multiplier and ``planner.safety`` rule) beside the old rule and the classic model.

The package :mod:`benchmarks.faults` holds the parts (see its modules). Run from the
repository root::

    python benchmarks/bench_faults.py --quick            # 300 sets, all kinds
    python benchmarks/bench_faults.py [--sets 1000] [--seed 1] [--kinds sag4x@50,fade50@50]

Prints the matrix, the wall and CPU time, and (``--explain``) every unsafe GO that remains
after an observable fault (with what the executor's in-flight rule made of it) and every
outcome still unsafe with the in-flight rule.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from benchmarks.faults.loop import Ctx, Sensor  # noqa: E402
from benchmarks.faults.report import format_matrix, format_reasons, run_matrix  # noqa: E402
from benchmarks.faults.scenario import bench_table, fault_kinds  # noqa: E402


def _what_if_anomaly(capacity_frac_limit: float, n_sigma: float) -> None:
    """Replace, in this process only, the anomaly check the executor's hooks call."""
    import functools

    import api.executor.anomaly as check
    import api.executor.learning as learn
    from planner.safety import battery_anomaly

    patched = functools.partial(
        battery_anomaly, capacity_frac_limit=capacity_frac_limit, n_sigma=n_sigma
    )
    check.battery_anomaly = patched  # type: ignore[assignment]
    learn.battery_anomaly = patched  # type: ignore[assignment]
    print(f"WHAT-IF: anomaly limits capacity < {capacity_frac_limit:g}, {n_sigma:g} sigma")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--sets", type=int, default=1000, help="task sets per fault kind")
    ap.add_argument("--quick", action="store_true", help="300 sets (a few minutes on 2 cores)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--kinds", default="", help="comma-separated fault names (default: all)")
    ap.add_argument("--sample-s", type=int, default=1, help="telemetry interval [s] (PX4: 2)")
    ap.add_argument("--no-noise", action="store_true", help="the mock's quantisation only")
    ap.add_argument("--explain", action="store_true", help="list unsafe GOs after a seen fault")
    ap.add_argument(
        "--what-if-anomaly",
        default="",
        metavar="CAP_FRAC,N_SIGMA",
        help="what-if only: run the executor's anomaly check with these limits (default "
        "planner.safety.anomaly's 0.85,3)",
    )
    ap.add_argument(
        "--what-if-clone",
        action="store_true",
        help="what-if only: learn from the flight's SOC drop with the sigma of the difference "
        "(a cloned SOC state in the EKF) instead of two independent estimates",
    )
    ap.add_argument("--reasons", action="store_true", help="tally the safe rule's NO-GO reasons")
    args = ap.parse_args(argv)
    n_sets = 300 if args.quick else args.sets
    if n_sets < 1 or args.sample_s < 1:
        print("bench_faults: --sets and --sample-s must be >= 1", file=sys.stderr)
        return 2
    kinds = fault_kinds()
    if args.kinds:
        want = set(args.kinds.split(","))
        unknown = want - {k.name for k in kinds}
        if unknown:
            print(f"bench_faults: unknown fault kind(s) {sorted(unknown)}", file=sys.stderr)
            return 2
        kinds = [k for k in kinds if k.name in want]
    if args.what_if_anomaly:
        try:
            cap, nsig = (float(x) for x in args.what_if_anomaly.split(","))
        except ValueError:
            print("bench_faults: --what-if-anomaly wants CAP_FRAC,N_SIGMA", file=sys.stderr)
            return 2
        _what_if_anomaly(cap, nsig)
    sensor = Sensor(sample_s=args.sample_s)
    if args.no_noise:
        sensor = Sensor(
            sample_s=args.sample_s, v_noise_per_cell=0.0, i_noise_frac=0.0, i_noise_a=0.0
        )
    w0, c0 = time.perf_counter(), time.process_time()
    ctx = Ctx.of(bench_table(), sensor, clone=args.what_if_clone)
    if args.what_if_clone:
        print("WHAT-IF: the flight's SOC drop from a cloned SOC state (sigma of the difference)")
    w1, c1 = time.perf_counter(), time.process_time()
    log: list[Any] = []
    results = run_matrix(n_sets, args.seed, kinds, ctx, log)
    w2, c2 = time.perf_counter(), time.process_time()
    print(format_matrix(results, n_sets))
    print(f"sensor: {sensor}")
    print(
        f"timing: table {w1 - w0:.1f} s wall / {c1 - c0:.1f} s CPU; matrix {w2 - w1:.1f} s wall"
        f" / {c2 - c1:.1f} s CPU ({len(kinds)} kinds x 3 rules x {n_sets} sets, seed {args.seed})"
    )
    if args.reasons:
        print(format_reasons(log))
    if args.explain:
        for row in log:
            if row["rule"] == "safe" and row["unsafe"] and row["observable"]:
                print("unsafe GO after an observable fault:", row)
        for row in log:
            if row["rule"] == "safe" and row.get("ifr_unsafe"):
                print("unsafe with the in-flight rule:", row)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
