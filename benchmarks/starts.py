"""Which start reaches the lowest J, case by case (issue 11's case set).

    python benchmarks/starts.py [--quick] [--json FILE]

Every case is solved once per start (``continuation``, ``direct``, ``convex``,
``homotopy``), each start alone in its own solve (``solver.starts = [name]``), so each
start's J, pieces and time are its own. Cases: the heavy (ρ = 3e-5) and light (ρ = 3e-6)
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
from percussion.solver import SolverFailure

STARTS = ("continuation", "direct", "convex", "homotopy")

BAR_VELOCITIES = (1.0, 3.125, 6.25, 9.375, 12.5, 25.0, 50.0)  # m/s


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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json", default=str(Path(__file__).with_name("starts.json")))
    args = ap.parse_args()
    print(f"machine: {platform.machine()}, python {platform.python_version()}; J relative to the lowest of the row")
    print(f"{'case':28s} " + " ".join(f"{s:>22s}" for s in STARTS) + "  winner")
    rows = []
    for label, name, overrides in cases(args.quick):
        row = {"case": label, "scenario": name, "overrides": overrides, "starts": {}}
        for start in STARTS:
            scenario = percussion.load(name, overrides + [f'solver.starts=["{start}"]'])
            t0 = time.perf_counter()
            try:
                result = percussion.solve(scenario)
            except SolverFailure as exc:
                row["starts"][start] = {"failed": str(exc)}
                continue
            s = summary(result)
            row["starts"][start] = {
                "objective": s["objective"],
                "n_fragments": s["n_fragments"],
                "regime": s["regime"]["regime"],
                "converged": s["converged"],
                "kkt_residual": s["kkt_residual"],
                "outer_iterations": s["iterations"],
                "conic_iterations": s["conic_iterations"],
                "wall_time_s": time.perf_counter() - t0,
            }
        done = {k: v for k, v in row["starts"].items() if "objective" in v}
        best = min(done, key=lambda k: done[k]["objective"]) if done else None
        row["winner"] = best
        cells = []
        for start in STARTS:
            v = row["starts"][start]
            if "objective" not in v:
                cells.append(f"{'failed':>22s}")
                continue
            gap = (v["objective"] - done[best]["objective"]) / abs(done[best]["objective"])
            cells.append(f"{gap:+10.2e} {v['n_fragments']:3d}p {v['wall_time_s']:5.1f}s")
        print(f"{label:28s} " + " ".join(cells) + f"  {best}", flush=True)
        rows.append(row)
    wins = {s: sum(r["winner"] == s for r in rows) for s in STARTS}
    print("wins:", wins)
    Path(args.json).write_text(json.dumps({"rows": rows, "wins": wins}, indent=2) + "\n")


if __name__ == "__main__":
    main()
