"""The falling-bar cases of docs/paper-claims.md, with the printed parameters: behaviour and J.

    python benchmarks/reference_cases.py [--set KEY=VALUE ...] [--json FILE]

For each case: pieces, the vertical velocity of the pieces, the lowest J found by this
solver and the lowest J reached by the independent solvers of docs/solver.md#against-independent-solvers (where listed).
Prints a table; writes the table as JSON. Takes a few minutes on 2 cores. ``--set``
applies scenario overrides to every case (e.g. another factorization:
``--set 'solver.interior_point.factorization="pardiso"'``).
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import percussion
from percussion.output.report import summary

# (bar, U- in m/s, rho, J of the independent solvers or None, behaviour they found)
CASES = [
    ("heavy", 1.0, 3e-5, None, "one piece, rigid rebound"),
    ("heavy", 1.5625, 3e-5, 1.17133e8, "one piece, rigid rebound"),
    ("heavy", 3.125, 3e-5, None, "one piece, rigid rebound"),
    ("heavy", 6.25, 3e-5, 1.54922e9, "3 pieces"),
    ("heavy", 12.5, 3e-5, 3.93938e9, "7 pieces: blocks over supports up at +V, spans down at about -0.47 V"),
    ("light", 6.25, 3e-6, 1.87505e8, "one piece, rigid rebound"),
    ("light", 12.5, 3e-6, None, "one piece, rigid rebound"),
]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", default=str(Path(__file__).with_name("reference_cases.json")))
    ap.add_argument("--only", help="run only cases whose label contains this, e.g. 'heavy 12.5'")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="overrides of every case")
    args = ap.parse_args()
    rows = []
    print(f"machine: {platform.machine()}, {platform.processor() or 'cpu'}, python {platform.python_version()}")
    header = f"{'bar':6s} {'U- m/s':>7s} {'pieces':>6s} {'piece vy / V':>28s} {'J':>13s} {'J indep.':>12s} {'J/J_ind':>9s} {'KKT':>8s} {'conv':>5s} {'time s':>7s}"
    print(header)
    for bar, v, rho, j_spec, expected in CASES:
        label = f"{bar} {v:g}"
        if args.only and args.only not in label:
            continue
        scenario = percussion.load("falling-bar", [f"material.rho={rho}", f"before.velocity=[0.0, {-1000.0 * v}]", *args.set])
        t0 = time.perf_counter()
        result = percussion.solve(scenario)
        elapsed = time.perf_counter() - t0
        s = summary(result)
        V = 1000.0 * v
        vys = sorted({round(f["velocity"][1] / V, 2) for f in s["fragments"]})
        ratio = s["objective"] / j_spec if j_spec else None
        rows.append(
            {
                "bar": bar,
                "velocity_m_s": v,
                "rho": rho,
                "n_fragments": s["n_fragments"],
                "fragment_vy_over_V": vys,
                "objective": s["objective"],
                "objective_spec": j_spec,
                "ratio": ratio,
                "starts": s["starts"],
                "kkt_residual": s["kkt_residual"],
                "converged": s["converged"],
                "wall_time_s": elapsed,
                "spec_behaviour": expected,
            }
        )
        print(
            f"{bar:6s} {v:7.4g} {s['n_fragments']:6d} {str(vys):>28s} {s['objective']:13.6e} "
            f"{(f'{j_spec:12.5e}' if j_spec else '-'):>12s} {(f'{ratio:9.5f}' if ratio else '-'):>9s} "
            f"{s['kkt_residual']:8.1e} {str(s['converged']):>5s} {elapsed:7.1f}",
            flush=True,
        )
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(rows, indent=2) + "\n")


if __name__ == "__main__":
    main()
