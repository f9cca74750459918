"""Mesh objectivity (the paper's Fig. 13): the heavy bar at 5 m/s on h̄ = 20, 10, 5 mm,
with the printed and with the calibrated parameters, and the ring at two element sizes.

    python benchmarks/mesh_objectivity.py [--quick] [--json FILE] [--picture FILE]

For each mesh: J, the pieces (mesh-scale debris not counted, and counted), the kinetic
energy after / before, the damaged area fraction, the wall time; the damage field β+
sampled on one common grid (400 × 20 points over the bar, by ``percussion.transfer``) and
its mean absolute difference to the finest mesh's. The gradient term ``k |∇β|²`` sets the
lengths ``sqrt(k/w)`` and ``sqrt(k/c)``: printed next to h̄. Writes the table as JSON and a
picture of the sampled damage maps. ``--quick``: h̄ = 20 and 10 only (about 2.5 minutes
on 2 cores); the full run adds h̄ = 5, whose non-local moves on 32,000 elements took more
than 9 minutes for the printed bar alone before it was stopped.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import time
from pathlib import Path

import numpy as np

import percussion
from percussion.output.report import summary
from percussion.transfer import interpolate

HERE = Path(__file__).parent
BARS = {"printed": "falling-bar", "calibrated": "falling-bar-calibrated"}
MESHES = ((200, 10), (400, 20), (800, 40))  # h̄ = 20, 10, 5 mm
GRID = np.stack(np.meshgrid(np.linspace(5.0, 3995.0, 400), np.linspace(5.0, 195.0, 20)), axis=-1).reshape(-1, 2)


def _run(name: str, overrides: list[str]) -> tuple[dict, np.ndarray | None]:
    scenario = percussion.load(name, overrides)
    t0 = time.perf_counter()
    result = percussion.solve(scenario)
    s = summary(result)
    m = scenario.material
    row = {
        "scenario": name, "overrides": overrides, "h": s["mesh"]["h"], "n_elements": s["mesh"]["n_elements"],
        "objective": s["objective"], "n_fragments": s["n_fragments"], "n_debris": s["n_debris"],
        "pieces_without_debris": s["n_fragments"] - s["n_debris"],
        "kinetic_energy_ratio": s["kinetic_energy_after"] / s["kinetic_energy_before"],
        "damaged_area_fraction": s["damaged_area_fraction"], "regime": s["regime"]["regime"],
        "converged": s["converged"], "kkt_residual": s["kkt_residual"], "start": s["start"],
        "ambiguity": s["ambiguity"], "wall_time_s": time.perf_counter() - t0,
        "length_k_over_w": math.sqrt(m.k / m.w) if m.w > 0 else None,
        "length_k_over_c": math.sqrt(m.k / m.c) if m.c > 0 else None,
    }
    sampled = interpolate(result.mesh, result.beta, GRID) if scenario.geometry.kind == "rectangle" else None
    return row, sampled


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json", default=str(HERE / "mesh_objectivity.json"))
    ap.add_argument("--picture", default=str(HERE.parent / "docs" / "img" / "mesh_objectivity.png"))
    args = ap.parse_args()
    meshes = MESHES[:2] if args.quick else MESHES
    print(f"machine: {platform.machine()}, python {platform.python_version()}; heavy bar at 5 m/s")
    rows, maps = [], {}
    for label, name in BARS.items():
        for nx, ny in meshes:
            row, beta = _run(name, [f"mesh.nx={nx}", f"mesh.ny={ny}", "before.velocity=[0.0, -5000.0]"])
            row["parameters"] = label
            rows.append(row)
            maps[(label, row["h"])] = beta
            print(f"{label:10s} h={row['h']:4g} J={row['objective']:.6e} pieces={row['pieces_without_debris']} "
                  f"(+{row['n_debris']} debris) K+/K-={row['kinetic_energy_ratio']:.3f} "
                  f"damaged={100 * row['damaged_area_fraction']:.2f}% {row['wall_time_s']:.0f}s", flush=True)
        finest = min(h for (lab, h) in maps if lab == label)
        for row in rows:
            if row["parameters"] == label:
                row["mean_abs_damage_difference_to_finest"] = float(np.mean(np.abs(maps[(label, row["h"])] - maps[(label, finest)])))
    for size in (20.0, 10.0):
        row, _ = _run("annular-disk", [f"mesh.size={size}"])
        row["parameters"] = "printed"
        rows.append(row)
        print(f"ring       size={size:g} J={row['objective']:.6e} pieces={row['pieces_without_debris']} "
              f"(+{row['n_debris']} debris) K+/K-={row['kinetic_energy_ratio']:.3f} {row['wall_time_s']:.0f}s", flush=True)
    Path(args.json).write_text(json.dumps({"rows": rows}, indent=2) + "\n")
    _picture(maps, args.picture)


def _picture(maps: dict, path: str) -> None:
    from matplotlib.figure import Figure

    keys = sorted(maps, key=lambda k: (k[0] != "printed", -k[1]))
    fig = Figure(figsize=(9.0, 0.9 * len(keys) + 0.8), layout="constrained")
    axes = fig.subplots(len(keys), 1, squeeze=False)[:, 0]
    for ax, key in zip(axes, keys):
        image = maps[key].reshape(20, 400)
        shown = ax.imshow(image, origin="lower", extent=(0, 4000, 0, 200), cmap="RdYlBu", vmin=0, vmax=1, aspect="auto")
        ax.set_yticks([])
        ax.set_ylabel(f"{key[0]}\nh̄ = {key[1]:g} mm", rotation=0, ha="right", va="center", fontsize=8)
    axes[-1].set_xlabel("x (mm)")
    fig.colorbar(shown, ax=list(axes), label="β+", shrink=0.8)
    fig.suptitle("Heavy bar at 5 m/s: β+ sampled on one 400 × 20 grid, by mesh", fontsize=10)
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    main()
