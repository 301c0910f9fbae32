"""Running the matrix over the fault kinds, and printing it."""

from __future__ import annotations

from typing import Any

from benchmarks.faults.loop import RULES, Ctx, run_kind
from benchmarks.faults.scenario import RESERVE, UNSAFE_BELOW, Fault, fault_kinds, task_sets


def run_matrix(
    n_sets: int, seed: int, kinds: list[Fault], ctx: Ctx, log: list[Any] | None = None
) -> dict[str, dict[str, Any]]:
    """``{fault name: {rule: counts}}`` on the same ``n_sets`` task sets for every kind."""
    soc0, payload, distance = task_sets(n_sets, seed)
    # each kind's noise seed from its place in the full list: a kind's row does not depend
    # on which other kinds are run
    place = {f.name: i for i, f in enumerate(fault_kinds())}
    return {
        f.name: run_kind(f, ctx, soc0, payload, distance, seed + 17 * place.get(f.name, 99), log)
        for f in kinds
    }


def format_matrix(results: dict[str, dict[str, Any]], n_sets: int) -> str:
    lines = [
        f"fault matrix: {n_sets} task sets (2 tasks each) per fault kind, reserve {RESERVE}; "
        f"unsafe GO = cut-off or end < {UNSAFE_BELOW:.2f}; false NO-GO = the truth would have "
        "ended >= reserve; all decisions [second task after a flown first: the fault was "
        "observable]; EKF: |SOC_eff error| <= 2 sigma at the decisions (safe rule), RMS; "
        "safe+in-flight: the safe rule's GOs followed by the executor's in-flight rule "
        "(unsafe outcomes, RTLs, stays, lands where it is [after an observable fault]; held: "
        "second tasks not flown after a stay or a land away from base)",
        f"{'fault':<16}"
        + "".join(f"{r + ' unsafe':>17}{r + ' false-NO-GO':>20}" for r in RULES)
        + f"{'EKF in 2s':>11}{'RMS':>7}"
        + f"{'safe+in-flight unsafe':>23}{'RTL':>11}{'stay':>11}{'land':>11}{'held':>6}",
    ]
    for name, row in results.items():
        cells = ""
        for r in RULES:
            c = row[r]
            cells += f"{c['unsafe']:>9d} [{c['obs_unsafe']:>4d}] "
            cells += f"{c['false_no_go']:>12d} [{c['obs_false_no_go']:>4d}] "
        s = row["safe"]
        cover = s["est_in_2sigma"] / max(s["est_n"], 1)
        ifr = f"{s['ifr_unsafe']:>14d} [{s['ifr_obs_unsafe']:>4d}] "
        ifr += f"{s['rtl']:>4d} [{s['obs_rtl']:>4d}] {s['stay']:>4d} [{s['obs_stay']:>4d}] "
        ifr += f"{s['land']:>4d} [{s['obs_land']:>4d}] "
        lines.append(f"{name:<16}{cells}{cover:>10.3f}{s['est_rms']:>8.4f}{ifr}{s['held']:>5d}")
    for r in RULES:
        tot = sum(results[n][r]["decisions"] for n in results)
        gos = sum(results[n][r]["go"] for n in results)
        obs = sum(results[n][r]["obs_decisions"] for n in results)
        lines.append(f"{r}: {tot} decisions, {gos} GO, {obs} after an observable fault")
    s_tot = {
        k: sum(results[n]["safe"][k] for n in results)
        for k in (
            "unsafe",
            "obs_unsafe",
            "ifr_unsafe",
            "ifr_obs_unsafe",
            "rtl",
            "stay",
            "land",
            "rtl_then_land",
            "rtl_land_needed",
            "rtl_rewatch_differs",
        )
    }
    lines.append(
        f"safe + in-flight rule: unsafe {s_tot['unsafe']} -> {s_tot['ifr_unsafe']} (after an "
        f"observable fault {s_tot['obs_unsafe']} -> {s_tot['ifr_obs_unsafe']}); "
        f"{s_tot['rtl']} RTL, {s_tot['stay']} stays (deliveries lost), {s_tot['land']} lands "
        f"where it is, of which {s_tot['rtl_then_land']} by the watch after an RTL "
        f"({s_tot['rtl_land_needed']} of these RTLs flown on were unsafe; traces that differed "
        f"before the RTL: {s_tot['rtl_rewatch_differs']})"
    )  # fmt: skip
    return "\n".join(lines)


def reason_class(reason: str) -> str:
    """The kind of a safe-rule NO-GO, from its reason."""
    if reason.startswith("battery behaves unlike its model: R"):
        return "anomaly R"
    if reason.startswith("battery behaves unlike its model: capacity"):
        return "anomaly capacity"
    if reason.startswith("uncertain"):
        return "k-sigma margin"
    if reason.startswith("model out of range"):
        return "out of range"
    return "plain reserve / cut-off"


def format_reasons(log: list[dict[str, Any]]) -> str:
    """Per fault kind: the safe rule's NO-GOs after an observable fault, by reason."""
    tally: dict[str, dict[str, int]] = {}
    for r in log:
        if r["rule"] == "safe" and r["observable"] and not r["go"]:
            row = tally.setdefault(r["fault"], {})
            key = reason_class(r["reason"])
            row[key] = row.get(key, 0) + 1
    lines = ["safe NO-GOs after an observable fault, by reason:"]
    for name, row in tally.items():
        lines.append(f"  {name:<16}" + ", ".join(f"{k} {v}" for k, v in sorted(row.items())))
    return "\n".join(lines)
