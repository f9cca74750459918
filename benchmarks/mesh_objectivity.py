"""Mesh objectivity (the paper's Fig. 13): the heavy bar at 5 m/s on h̄ = 20, 10 (and 5) mm,
with the printed and with the calibrated parameters, and the ring at two element sizes.

    python benchmarks/mesh_objectivity.py [--quick] [--out DIR] [--workers N] [--json FILE] [--picture FILE]
                                          [--set KEY=VALUE ...] [--no-ring]

A thin wrapper of :mod:`percussion.studies.objectivity` (the computation, also part of
``percussion reproduce``): the cases run as sweeps into ``--out`` (default
``results/mesh-objectivity/``; rerunning reuses the finished cases), then the table is
written as JSON and the sampled damage maps as a picture. ``--quick``: h̄ = 20 and 10 only
(about 2.5 minutes on 2 cores); the full run adds h̄ = 5, whose non-local moves on
32,000 elements took more than 9 minutes for the printed bar alone before it was stopped.
``--set KEY=VALUE`` (repeatable) applies to every case, e.g. ``--set solver.moves=0`` (no
non-local moves: the three meshes in about 12 minutes); ``--no-ring`` leaves the ring out.
"""

from __future__ import annotations

import argparse
import json
import platform
from pathlib import Path

from percussion.studies.objectivity import picture, run

HERE = Path(__file__).parent


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default="results/mesh-objectivity")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--json", default=str(HERE / "mesh_objectivity.json"))
    ap.add_argument("--picture", default=str(HERE.parent / "docs" / "img" / "mesh_objectivity.png"))
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a scenario override for every case")
    ap.add_argument("--no-ring", action="store_true", help="the bars only")
    args = ap.parse_args()
    sizes = (20.0, 10.0) if args.quick else (20.0, 10.0, 5.0)
    print(f"machine: {platform.machine()}, python {platform.python_version()}; heavy bar at 5 m/s"
          + (f"; every case with {', '.join(args.set)}" if args.set else ""))
    study, _ = run(args.out, sizes, () if args.no_ring else (20.0, 10.0), sets=args.set, workers=args.workers, progress="log",
                   say=lambda text: print(text, flush=True))
    for r in study.rows:
        if "h" not in r:
            print(f"{r['study']:5s} {r['parameters']:10s} size={r['size']}: {r['status']}: {r.get('message', '')}")
            continue
        diff = r.get("mean_abs_damage_difference_to_finest")
        print(f"{r['study']:5s} {r['parameters']:10s} h={r['h']:6.3g} J={r['objective']:.6e} "
              f"pieces={r['pieces_without_debris']} (+{r['n_debris']} debris) K+/K-={r['kinetic_energy_ratio']:.3f} "
              f"damaged={100 * r['damaged_area_fraction']:.2f}%" + ("" if diff is None else f" |dβ|={diff:.3f}")
              + f" {r['wall_time_s'] or 0:.0f}s")
    Path(args.json).write_text(json.dumps({"sets": args.set, "rows": study.rows}, indent=2) + "\n")
    picture(study, args.picture, dpi=110)


if __name__ == "__main__":
    main()
