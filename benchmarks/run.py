"""Performance benchmark (issue 3): the solver against its linear algebra and its peers.

    python benchmarks/run.py [--quick] [--sizes 20,10,5] [--set KEY=VALUE ...] [--previous KEY=VALUE ...]
                             [--json benchmarks/results.json]

Prints, and writes as JSON:

1. the heavy falling bar at 12.5 m/s (fractures) and 1.5625 m/s (rigid rebound) on each
   mesh size: elements, unknowns, Gauss points, wall time and peak memory of the whole
   solve (each case in a fresh process), outer iterations per continuation stage, the time
   of one factorization and one back-substitution of the SPD velocity matrix of the augmented Lagrangian (docs/solver.md)
   measured in the same process, the solve time as a multiple of their sum, and the
   growth exponent of the time between mesh sizes;
2. the discrete convex sub-problem (q = 1, λ = 0, β fixed at 1; same mesh, constraints and
   quadrature) solved by this solver, by CVXPY + Clarabel (second-order-cone formulation,
   the plastic term as a sum of norms at the Gauss points) and, on the smallest mesh only,
   by SciPy's ``minimize`` (trust-constr) on a smoothed version; objectives and their gaps.
   SciPy runs only with ``--with-scipy``, on a coarse 40 × 2 mesh (h̄ = 100).

   then the same 12.5 m/s cases on the **previous path** (``--previous``, default
   ``solver.interior_point.refinement=1``: one round of iterative refinement of every
   corrector, the default before issue 10's second step), with the ratio of the times and
   the difference of ``J``;

3. the full problem at 12.5 m/s on the first two mesh sizes with the
   convex–concave procedure (docs/solver.md) done by Clarabel (``solver.velocity_solver =
   "clarabel"``, same starts and outer iterations): time and ``J`` against ours.

``--set`` changes the path measured (every case but the previous path's), e.g. the
factorization: ``--set 'solver.interior_point.factorization="pardiso"' --previous
'solver.interior_point.factorization="qdldl"'`` compares MKL PARDISO with qdldl in one run.
``--quick`` runs h̄ = 20 only. Needs ``pip install cvxpy`` for part 2 (skipped otherwise).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import math
import multiprocessing as mp
import platform
import resource
import time

import numpy as np

BAR_12_5 = ["before.velocity=[0.0,-12500.0]"]
BAR_1_56 = ["before.velocity=[0.0,-1562.5]"]


def _mesh(h: float) -> list[str]:
    return [f"mesh.nx={int(round(4000 / h))}", f"mesh.ny={int(round(200 / h))}"]


def _cpu() -> float:
    """User + system CPU seconds of this process and of its children that have finished."""
    return sum(r.ru_utime + r.ru_stime for r in (resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)))


def _case(args) -> dict:
    """One full solve in this (fresh) process."""
    h, overrides, extra = args
    import percussion
    from percussion.discrete import discretize

    from bench_core import time_factorization, velocity_matrix

    scenario = percussion.load("falling-bar", _mesh(h) + overrides + list(extra))
    problem = discretize(scenario)
    tf, ts, linear = time_factorization(velocity_matrix(problem))
    t0, c0 = time.perf_counter(), _cpu()
    result = percussion.solve(scenario)
    wall, cpu = time.perf_counter() - t0, _cpu() - c0
    stages: dict = {}
    for rec in result.history:
        key = f"{rec['start']} q={rec['q']:g}"
        stages[key] = stages.get(key, 0) + 1
    return {
        "h": h,
        "velocity": -float(scenario.before.velocity[1]),
        "elements": problem.mesh.n_cells,
        "unknowns": int(problem.free_dofs.size),
        "gauss_points": int(problem.rule.n_points),
        "wall_time_s": wall,
        # CPU time of this process and its (finished) start workers: less sensitive to other load
        "cpu_time_s": cpu,
        # the starts run in worker processes: the largest of this process and its children
        "peak_memory_mib": max(resource.getrusage(who).ru_maxrss for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN)) / 1024.0,
        "velocity_solver": scenario.solver.velocity_solver,
        "outer_iterations": result.iterations,
        "iterations_per_stage": stages,
        "conic_iterations": result.conic_iterations,
        "factorization_s": tf,
        "back_substitution_s": ts,
        "multiple": wall / (tf + ts),
        "objective": result.objective,
        "kkt_residual": result.kkt["total"],
        "converged": result.converged,
        "n_fragments_hint": int((result.beta <= 0.5).sum()),
        "linear_solver": linear,
    }


def _case_to(queue, args) -> None:
    queue.put(_case(args))


def _run(ctx, h, overrides, extra) -> dict:
    """One case in a fresh (non-daemonic) process, so that its starts run in parallel."""
    queue = ctx.Queue()
    proc = ctx.Process(target=_case_to, args=(queue, (h, overrides, extra)))
    proc.start()
    r = queue.get()
    proc.join()
    print(f"{r['h']:4g} {r['velocity']:7g} {r['elements']:8d} {r['unknowns']:8d} {r['gauss_points']:6d} "
          f"{r['wall_time_s']:8.1f} {r['cpu_time_s']:8.1f} {r['peak_memory_mib']:6.0f} {r['outer_iterations']:5d} "
          f"{r['conic_iterations']:6d} {r['factorization_s']:9.4f} {r['back_substitution_s']:9.5f} "
          f"{r['multiple']:7.0f} {r['objective']:13.6e} {r['kkt_residual']:8.1e}  {r['velocity_solver']}", flush=True)
    print(f"      iterations per stage: {r['iterations_per_stage']}")
    return r


def convex_subproblem(h: float, with_scipy: bool) -> dict:
    """q = 1, λ = 0, β = 1 fixed (c huge: the damage cannot change): this solver vs CVXPY + Clarabel (vs SciPy)."""
    import percussion
    from percussion.functional import objective

    over = _mesh(h) + BAR_12_5 + ["material.q=1.0", "material.lambda=0.0", "material.c=1e30", "solver.q_path=[1.0]",
                                 'solver.starts=["direct"]', "solver.kkt_tolerance=1e-3"]
    scenario = percussion.load("falling-bar", over)
    t0 = time.perf_counter()
    ours = percussion.solve(scenario)
    t_ours = time.perf_counter() - t0
    problem = ours.problem
    row = {"h": h, "elements": problem.mesh.n_cells, "ours_s": t_ours, "ours_J": ours.objective}
    try:
        import cvxpy as cp
    except ImportError:
        row["cvxpy"] = "not installed"
        return row
    U, J_cvx, t_cvx = _cvxpy(problem, cp)
    row.update(cvxpy_clarabel_s=t_cvx, cvxpy_clarabel_J=objective(problem, U, problem.beta_before, 1.0))
    row["gap_cvxpy"] = (row["ours_J"] - row["cvxpy_clarabel_J"]) / abs(row["cvxpy_clarabel_J"])
    if with_scipy:
        U, t_sp = _scipy(problem)
        row.update(scipy_s=t_sp, scipy_J=objective(problem, U, problem.beta_before, 1.0))
        row["gap_scipy"] = (row["scipy_J"] - row["cvxpy_clarabel_J"]) / abs(row["cvxpy_clarabel_J"])
    return row


def _cvxpy(problem, cp):
    mat = problem.material
    free = problem.free_dofs
    n = problem.U_before.size
    Um = problem.U_before
    w = problem.weights
    x = cp.Variable(n)
    e = cp.reshape(problem.strain_rate @ (x + Um) / 2, (w.size, 3), order="C")
    J = (
        0.5 * mat.rho * cp.quad_form(x - Um, problem.mass, assume_PSD=True)
        + 0.5 * cp.quad_form(x + Um, problem.contact_mass, assume_PSD=True)
        - problem.external_load @ x
        + (2 * mat.mu * w) @ cp.norm(e, 2, axis=1)
    )
    cons = [problem.mean_divergence @ (x + Um) >= 0, problem.contact_operator @ x <= 0]
    if free.size < n:
        cons.append(x[problem.clamped_dofs] == 0)
    prob = cp.Problem(cp.Minimize(J), cons)
    t0 = time.perf_counter()
    prob.solve(solver=cp.CLARABEL)
    return np.asarray(x.value), prob.value, time.perf_counter() - t0


def _scipy(problem, eps_rel=1e-6):
    """SciPy trust-constr on the smoothed ``sqrt(||e||² + ε²)`` (small meshes only)."""
    from scipy.optimize import LinearConstraint, minimize

    mat = problem.material
    Um = problem.U_before
    V = problem.velocity_scale()
    eps = eps_rel * V / problem.mesh.h
    w = problem.weights
    B, M, Mc, F = problem.strain_rate, problem.mass, problem.contact_mass, problem.external_load

    def f(x):
        e = (B @ ((x + Um) / 2)).reshape(-1, 3)
        t = np.sqrt((e**2).sum(axis=1) + eps**2)
        val = 0.5 * mat.rho * (x - Um) @ (M @ (x - Um)) + 0.5 * (x + Um) @ (Mc @ (x + Um)) - F @ x + (2 * mat.mu * w) @ t
        grad = mat.rho * (M @ (x - Um)) + Mc @ (x + Um) - F + B.T @ (((2 * mat.mu * w) / t)[:, None] * e).ravel() / 2
        return val, grad

    cons = [
        LinearConstraint(problem.mean_divergence.toarray(), -problem.mean_divergence @ Um, np.inf),
        LinearConstraint(problem.contact_operator.toarray(), -np.inf, 0.0),
    ]
    t0 = time.perf_counter()
    res = minimize(f, -Um, jac=True, method="trust-constr", constraints=cons, options={"maxiter": 3000, "gtol": 1e-10})
    return res.x, time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="h̄ = 20 only")
    ap.add_argument("--sizes", default="20,10,5")
    ap.add_argument("--json", default=str(Path(__file__).with_name("results.json")))
    ap.add_argument("--skip-full", action="store_true", help="only the convex sub-problem")
    ap.add_argument("--skip-peer", action="store_true", help="without the Clarabel runs of the full problem")
    ap.add_argument("--skip-convex", action="store_true", help="without the convex sub-problem")
    ap.add_argument("--previous", action="append", metavar="KEY=VALUE",
                    help="the scenario overrides of the previous path, compared at 12.5 m/s "
                         "(repeatable; default solver.interior_point.refinement=1); 'none' skips it")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="scenario overrides of the path measured (repeatable), e.g. the factorization")
    ap.add_argument("--with-scipy", action="store_true",
                    help="add SciPy trust-constr on a 40 x 2 mesh (it did not finish in 15 minutes here)")
    args = ap.parse_args()
    sizes = [20.0] if args.quick else [float(s) for s in args.sizes.split(",")]
    print(f"machine: {platform.machine()}, {mp.cpu_count()} CPUs, python {platform.python_version()}")
    out: dict = {"machine": {"arch": platform.machine(), "cpus": mp.cpu_count()}, "overrides": args.set,
                 "full": [], "peer": [], "convex": []}
    if args.set:
        print(f"the path measured: {', '.join(args.set)}")
    if not args.skip_full:
        print(f"\n{'h':>4s} {'V mm/s':>7s} {'elements':>8s} {'unknowns':>8s} {'gauss':>6s} {'wall s':>8s} {'CPU s':>8s} {'MiB':>6s} "
              f"{'outer':>5s} {'conic':>6s} {'factor s':>9s} {'solve s':>9s} {'x(f+s)':>7s} {'J':>13s} {'KKT':>8s}")
        ctx = mp.get_context("spawn")
        for overrides in (BAR_12_5, BAR_1_56):
            rows = []
            for h in sizes:
                rows.append(_run(ctx, h, overrides, tuple(args.set)))
            for a, b in zip(rows, rows[1:]):
                exponent = math.log(b["wall_time_s"] / a["wall_time_s"]) / math.log(b["elements"] / a["elements"])
                print(f"      growth {a['elements']} -> {b['elements']} elements: time ~ N^{exponent:.2f}")
                b["growth_exponent"] = exponent
            out["full"] += rows
        previous = args.previous or ["solver.interior_point.refinement=1"]
        if previous != ["none"]:
            print(f"\nthe previous path ({', '.join(previous)}), same cases:")
            out["previous"] = {"overrides": previous, "rows": []}
            for h in sizes:
                old_row = _run(ctx, h, BAR_12_5, tuple(previous))
                ours = next(r for r in out["full"] if r["h"] == h and r["velocity"] == 12500.0)
                old_row["time_ratio"] = ours["wall_time_s"] / old_row["wall_time_s"]
                old_row["J_relative_to_ours"] = (old_row["objective"] - ours["objective"]) / abs(ours["objective"])
                old_row["cpu_ratio"] = ours["cpu_time_s"] / old_row["cpu_time_s"]
                print(f"      h = {h:g}: this path takes {old_row['time_ratio']:.2f} x the previous one's wall time, "
                      f"{old_row['cpu_ratio']:.2f} x its CPU time "
                      f"({ours['conic_iterations']} against {old_row['conic_iterations']} IP iterations), "
                      f"the previous J {old_row['J_relative_to_ours']:+.2e} relative to ours")
                out["previous"]["rows"].append(old_row)
        if not args.skip_peer:
            print("\nthe convex-concave procedure with Clarabel (every velocity step one Clarabel solve):")
            for h in sizes[:2]:
                peer = _run(ctx, h, BAR_12_5, (*args.set, 'solver.velocity_solver="clarabel"'))
                ours = next(r for r in out["full"] if r["h"] == h and r["velocity"] == 12500.0)
                peer["speedup"] = peer["wall_time_s"] / ours["wall_time_s"]
                peer["J_relative_to_ours"] = (peer["objective"] - ours["objective"]) / abs(ours["objective"])
                print(f"      h = {h:g}: {peer['speedup']:.1f} x slower than the interior point, its J "
                      f"{peer['J_relative_to_ours']:+.2e} relative to ours")
                out["peer"].append(peer)
    print("\nconvex sub-problem (q = 1, lambda = 0, beta = 1):")
    for h in [] if args.skip_convex else ([100.0] if args.with_scipy else []) + sizes[:2]:
        row = convex_subproblem(h, with_scipy=h >= 100.0)
        out["convex"].append(row)
        print("  " + ", ".join(f"{k} = {v:.6g}" if isinstance(v, float) else f"{k} = {v}" for k, v in row.items()),
              flush=True)
        gap = row.get("gap_cvxpy")
        if gap is not None and abs(gap) > 1e-4:
            print("  the objectives differ by more than 1e-4: the time comparison is void")
    with open(args.json, "w") as fh:
        json.dump(out, fh, indent=2)


if __name__ == "__main__":
    main()
