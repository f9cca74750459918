"""Cost of the default collision (heavy falling bar, 12.5 m/s) against its linear algebra.

    python benchmarks/bench_core.py [--sizes 20,10]

For each mesh size h̄ it prints: elements, unknowns, Gauss points, wall time and outer
iterations of the solve, conic (interior-point) iterations, the time of one
factorization and one back-substitution of the SPD velocity matrix of the augmented Lagrangian (docs/solver.md)
(``ρM + λsMΓ + r_a BᵀWB + r_b DᵀD + r_c CᵀC``, with qdldl, the LDLᵀ the solver uses),
and the solve time as a multiple of (factorization + back-substitution).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import scipy.sparse as sp

import percussion
from percussion.discrete import discretize


def velocity_matrix(problem) -> sp.csc_matrix:
    """The fixed-penalty matrix of the augmented-Lagrangian velocity step (docs/solver.md#against-independent-solvers)."""
    mat, h = problem.material, problem.mesh.h
    V = problem.velocity_scale()
    r_a = 100.0 * 2.0 * mat.mu * h / V
    r_b = r_a
    lam_s = max((problem.contact_mass.diagonal().max() / h) if problem.contact_mass.nnz else 0.0, 1e-300)
    r_c = 10.0 * lam_s + mat.rho * h
    W = sp.diags(np.repeat(problem.weights, 3))
    B, D, C = problem.strain_rate, problem.mean_divergence, problem.contact_operator
    A = mat.rho * problem.mass + problem.contact_mass + r_a * (B.T @ W @ B) + r_b * (D.T @ sp.diags(problem.mesh.cell_areas) @ D) + r_c * (C.T @ C)
    free = problem.free_dofs
    return A.tocsc()[free][:, free].tocsc()


def time_factorization(A: sp.csc_matrix, repeat: int = 3) -> tuple[float, float, str]:
    """One factorization (symbolic analysis included) and one back-substitution of ``A``
    with qdldl, the sparse LDLᵀ the solver uses; best of ``repeat``."""
    import qdldl

    b = np.ones(A.shape[0])
    upper = sp.triu(A, format="csc")
    tf, ts = [], []
    for _ in range(repeat):
        t = time.perf_counter()
        f = qdldl.Solver(upper, upper=True)
        tf.append(time.perf_counter() - t)
        t = time.perf_counter()
        f.solve(b)
        ts.append(time.perf_counter() - t)
    return min(tf), min(ts), "qdldl (LDLᵀ, AMD)"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="20,10", help="element sizes h̄ in mm (20 = 200×10 mesh)")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    rows = []
    print(f"{'h':>5s} {'elements':>8s} {'unknowns':>8s} {'gauss':>6s} {'wall s':>8s} {'outer':>6s} {'conic':>6s} "
          f"{'factor s':>9s} {'solve s':>9s} {'x(f+s)':>8s} {'J':>13s}  linear solver")
    for h in [float(x) for x in args.sizes.split(",")]:
        nx, ny = int(round(4000 / h)), int(round(200 / h))
        scenario = percussion.load("falling-bar", [f"mesh.nx={nx}", f"mesh.ny={ny}"])
        problem = discretize(scenario)
        tf, ts, name = time_factorization(velocity_matrix(problem))
        t0 = time.perf_counter()
        result = percussion.solve(scenario)
        wall = time.perf_counter() - t0
        row = {
            "h": h,
            "elements": problem.mesh.n_cells,
            "unknowns": int(problem.free_dofs.size),
            "gauss_points": int(problem.rule.n_points),
            "wall_time_s": wall,
            "outer_iterations": result.iterations,
            "conic_iterations": result.conic_iterations,
            "factorization_s": tf,
            "back_substitution_s": ts,
            "multiple": wall / (tf + ts),
            "objective": result.objective,
            "converged": result.converged,
            "linear_solver": name,
        }
        rows.append(row)
        print(f"{h:5g} {row['elements']:8d} {row['unknowns']:8d} {row['gauss_points']:6d} {wall:8.1f} "
              f"{row['outer_iterations']:6d} {row['conic_iterations']:6d} {tf:9.4f} {ts:9.5f} {row['multiple']:8.0f} "
              f"{row['objective']:13.6e}  {name}", flush=True)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=2)


if __name__ == "__main__":
    main()
