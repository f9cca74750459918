"""Which outer iterations move J, and what each one costs (issue 10).

    python benchmarks/outer_iterations.py [--nx 400 --ny 20] [--start direct] [--set KEY=VALUE ...] [--json FILE]

One start of the heavy falling bar at 12.5 m/s, in this process, without the non-local
moves (``solver.starts = [START]``, ``solver.moves = 0``). Prints one row per outer
iteration — stage, ``q``, tangent floor, ``J``, its relative change, the KKT residual,
the interior-point iterations of the velocity step and their status — then the two
phases of the final stage: the floor falling (one decade per outer iteration) and the
tail at the final floor, with their outer and interior-point iterations and the change
of ``J`` over each. The whole solve's CPU time is measured in this process (one start: no
worker process). ``docs/performance.md`` has the table for ``h̄/2`` and ``h̄/4``.
"""

from __future__ import annotations

import argparse
import json
import time

import percussion
from percussion.output.report import summary


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nx", type=int, default=400)
    ap.add_argument("--ny", type=int, default=20)
    ap.add_argument("--start", default="direct")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--json", help="write the rows and the phases here")
    args = ap.parse_args()
    overrides = [f"mesh.nx={args.nx}", f"mesh.ny={args.ny}", "before.velocity=[0.0,-12500.0]",
                 f'solver.starts=["{args.start}"]', "solver.moves=0", *args.set]
    scenario = percussion.load("falling-bar", overrides)
    t0, c0 = time.perf_counter(), time.process_time()
    result = percussion.solve(scenario)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    floor_min = scenario.solver.floor_min
    pieces = summary(result)["n_fragments"]
    print(f"heavy bar 12.5 m/s, {args.nx} x {args.ny}, start {args.start}: J = {result.objective:.9e}, "
          f"{result.iterations} outer / {result.conic_iterations} IP iterations, {pieces} pieces, "
          f"CPU {cpu:.1f} s, wall {wall:.1f} s")
    print(f"{'stage':>5s} {'q':>5s} {'it':>3s} {'floor':>7s} {'J':>16s} {'change':>8s} {'KKT':>8s} {'IP':>4s}  status")
    for h in result.history:
        print(f"{h['stage']:5d} {h['q']:5g} {h['iteration']:3d} {h['floor']:7.0e} {h['objective']:16.9e} "
              f"{h['relative_change'] or 0.0:8.1e} {h['kkt']:8.1e} {h['ip_iterations']:4d}  {h['velocity_status']}")
    final = [h for h in result.history if h["stage"] == result.history[-1]["stage"]]
    phases = {
        "floor falling": [h for h in final if h["floor"] > floor_min * (1 + 1e-9)],
        "tail at the final floor": [h for h in final if h["floor"] <= floor_min * (1 + 1e-9)],
    }
    out = {"overrides": overrides, "objective": result.objective, "n_fragments": pieces, "cpu_s": cpu, "wall_s": wall,
           "rows": result.history, "phases": {}}
    for name, rows in phases.items():
        if not rows:
            continue
        falling = phases["floor falling"]
        first = rows[0]["objective"] if name == "floor falling" or not falling else falling[-1]["objective"]
        change = (rows[-1]["objective"] - first) / abs(first)
        ip = sum(h["ip_iterations"] for h in rows)
        print(f"{name}: {len(rows)} outer / {ip} IP iterations, J {first:.6e} -> {rows[-1]['objective']:.6e} "
              f"({change:+.2%}), {min(h['ip_iterations'] for h in rows)}-{max(h['ip_iterations'] for h in rows)} IP per step")
        out["phases"][name] = {"outer": len(rows), "ip": ip, "J_from": first, "J_to": rows[-1]["objective"]}
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=1)


if __name__ == "__main__":
    main()
