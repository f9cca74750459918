"""Which start reaches the lowest J, case by case (issue 11's case set), and what the
non-local moves add.

    python benchmarks/starts.py [--quick | --calibrated] [--json FILE] [--table]

Every case is solved once per start (``continuation``, ``direct``, ``convex``,
``homotopy``, ``coarse``), each start alone in its own solve (``solver.starts = [name]``, no moves:
``solver.moves = 0``), so each start's J, pieces and time are its own; then twice with
the four starts of the earlier default together, without the moves (``four starts``),
and as a user runs it (``default``: the default starts of ``SolverSettings``, then the
moves from the best, :mod:`percussion.solver.moves`), each with its wall time. Cases: the heavy (ρ = 3e-5) and light (ρ = 3e-6)
falling bar on 200 × 10 at 1 to 50 m/s, the ring and the slab on coarse meshes
(``--quick``: the heavy bar at three velocities). Prints one row per case: each start's J
relative to the lowest, its pieces, the winner; writes the rows as JSON next to this
script (``starts.json``). Takes about 10 minutes on 2 cores (``--quick``: 1 minute).
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import percussion
from percussion.output.report import summary
from percussion.scenario.settings import STARTS, SolverSettings
from percussion.solver import SolverFailure

FOUR = ("continuation", "direct", "convex", "homotopy")
DEFAULTS = {
    "four starts": [f"solver.starts={json.dumps(list(FOUR))}", "solver.moves=0"],  # the default before
    "default": [f"solver.starts={json.dumps(list(SolverSettings().starts))}"],
}
COLUMNS = STARTS + tuple(DEFAULTS)

BAR_VELOCITIES = (1.0, 3.125, 6.25, 9.375, 12.5, 25.0, 50.0)  # m/s


def calibrated_cases() -> list[tuple[str, str, list[str]]]:
    """The calibrated bars (issue 14) near the fracture onset and at the light bar's claims."""
    out = [(f"calibrated heavy {v:g} m/s", "falling-bar-calibrated", [f"before.velocity=[0.0, {-1000.0 * v}]"])
           for v in (0.5, 1.0, 1.5625, 3.125)]
    out += [(f"calibrated light {v:g} m/s", "falling-bar-light-calibrated", [f"before.velocity=[0.0, {-1000.0 * v}]"])
            for v in (6.25, 12.5)]
    return out


def cases(quick: bool) -> list[tuple[str, str, list[str]]]:
    """(label, built-in scenario, overrides) of every case."""
    out = []
    for bar, rho in (("heavy", 3e-5), ("light", 3e-6)):
        for v in BAR_VELOCITIES:
            if quick and (bar == "light" or v not in (6.25, 9.375, 12.5)):
                continue
            out.append((f"{bar} {v:g} m/s", "falling-bar", [f"material.rho={rho}", f"before.velocity=[0.0, {-1000.0 * v}]"]))
    if not quick:
        out.append(("ring 25 m/s, size 20", "annular-disk", ["mesh.size=20"]))
        out.append(("slab 300 N s/mm², size 15", "slab-impact", ["mesh.size=15"]))
    return out


def _solve(name: str, overrides: list[str]) -> dict:
    scenario = percussion.load(name, overrides)
    t0 = time.perf_counter()
    try:
        result = percussion.solve(scenario)
    except SolverFailure as exc:
        return {"failed": str(exc)}
    s = summary(result)
    return {
        "objective": s["objective"],
        "n_fragments": s["n_fragments"],
        "regime": s["regime"]["regime"],
        "converged": s["converged"],
        "kkt_residual": s["kkt_residual"],
        "start": s["start"],
        "outer_iterations": s["iterations"],
        "conic_iterations": s["conic_iterations"],
        "moves_tried": s["moves"]["tried"],
        "moves_accepted": s["moves"]["accepted"],
        "wall_time_s": time.perf_counter() - t0,
    }


def _print_row(row: dict) -> None:
    """One line of the table: each column's J relative to the lowest of the row."""
    done = {k: v for k, v in row["starts"].items() if "objective" in v}
    best = min(done, key=lambda k: done[k]["objective"]) if done else None
    row["winner"] = best
    cells = []
    for start in COLUMNS:
        v = row["starts"].get(start, {"failed": "not run"})
        if "objective" not in v:
            cells.append(f"{'failed':>22s}")
            continue
        gap = (v["objective"] - done[best]["objective"]) / abs(done[best]["objective"])
        cells.append(f"{gap + 0.0:+10.2e} {v['n_fragments']:3d}p {v['wall_time_s']:5.1f}s")
    print(f"{row['case']:28s} " + " ".join(cells) + f"  {best}", flush=True)


def _at_lowest(row: dict, tolerance: float = 1e-9) -> bool:
    """The default's J is the lowest of its row, to ``tolerance`` relative."""
    values = [v["objective"] for v in row["starts"].values() if "objective" in v]
    default = row["starts"]["default"].get("objective", float("inf"))
    return default - min(values) <= tolerance * abs(min(values))


def _against(args) -> None:
    """The default column alone, against the default and the lowest J of an earlier run."""
    earlier = {r["case"]: r for r in json.loads(Path(args.against).read_text())["rows"]}
    print(f"machine: {platform.machine()}, python {platform.python_version()}; the default now against {args.against}")
    print(f"{'case':28s} {'J now':>15s} {'vs default then':>15s} {'vs lowest then':>15s} {'pieces':>6s} {'then':>4s} "
          f"{'wall s':>7s} {'then':>6s}")
    rows, worst = [], -float("inf")
    for label, name, overrides in (calibrated_cases() if args.calibrated else cases(args.quick)):
        now = _solve(name, overrides + DEFAULTS["default"])
        then = earlier[label]["starts"]
        lowest = min(v["objective"] for v in then.values() if "objective" in v)
        d = then["default"]
        if "objective" not in now:
            print(f"{label:28s} failed: {now['failed']}")
            continue
        rel, rel_low = (now["objective"] - d["objective"]) / abs(d["objective"]), (now["objective"] - lowest) / abs(lowest)
        worst = max(worst, rel)
        print(f"{label:28s} {now['objective']:15.9e} {rel:+15.2e} {rel_low:+15.2e} {now['n_fragments']:6d} "
              f"{d['n_fragments']:4d} {now['wall_time_s']:7.1f} {d['wall_time_s']:6.1f}", flush=True)
        rows.append({"case": label, "now": now, "default_then": d, "relative_to_default_then": rel,
                     "relative_to_lowest_then": rel_low})
    print(f"largest rise of J against the default then: {worst:+.2e}")
    if args.json != str(Path(__file__).with_name("starts.json")):
        Path(args.json).write_text(json.dumps({"against": args.against, "rows": rows}, indent=2) + "\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json", default=str(Path(__file__).with_name("starts.json")))
    ap.add_argument("--table", action="store_true", help="print the table of the --json file again, solving nothing")
    ap.add_argument("--against", metavar="FILE",
                    help="run only the default column and compare its J with the default of FILE (an earlier "
                         "--json), case by case; writes nothing unless --json is given")
    ap.add_argument("--calibrated", action="store_true",
                    help="the calibrated bars near the fracture onset instead (default JSON: starts_calibrated.json)")
    args = ap.parse_args()
    if args.against:
        _against(args)
        return
    if args.calibrated and args.json == str(Path(__file__).with_name("starts.json")):
        args.json = str(Path(__file__).with_name("starts_calibrated.json"))
    print(f"machine: {platform.machine()}, python {platform.python_version()}; J relative to the lowest of the row")
    print(f"{'case':28s} " + " ".join(f"{s:>22s}" for s in COLUMNS) + "  winner")
    if args.table:
        rows = json.loads(Path(args.json).read_text())["rows"]
        for row in rows:
            _print_row(row)
    else:
        rows = []
        for label, name, overrides in (calibrated_cases() if args.calibrated else cases(args.quick)):
            row = {"case": label, "scenario": name, "overrides": overrides, "starts": {}}
            for start in STARTS:
                row["starts"][start] = _solve(name, overrides + [f'solver.starts=["{start}"]', "solver.moves=0"])
            for label_, extra in DEFAULTS.items():
                row["starts"][label_] = _solve(name, overrides + extra)
            _print_row(row)
            rows.append(row)
    wins = {s: sum(r["winner"] == s for r in rows) for s in COLUMNS}
    lowest = sum(_at_lowest(r) for r in rows)
    print(f"default at the lowest J of its row (to 1e-9): {lowest} of {len(rows)}")
    print("wins:", wins)
    if not args.table:
        Path(args.json).write_text(json.dumps({"rows": rows, "wins": wins, "default_lowest": lowest}, indent=2) + "\n")


if __name__ == "__main__":
    main()
