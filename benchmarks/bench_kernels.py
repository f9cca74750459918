"""The interior point's per-point work, numpy against Numba kernels, side by side (issue 10).

    python benchmarks/bench_kernels.py [--sizes 20,10] [--repeat 1] [--json FILE] [--starts direct,...]

For each mesh size h̄ (heavy falling bar at 12.5 m/s, ``percussion run``'s scenario) and
each kernel set (``solver.interior_point.kernels``), one after the other in the same run,
each solve in a fresh process with the scenario's starts (or ``--starts``) run as
``percussion run`` runs them, in parallel worker processes:

* wall time of ``percussion.solve`` (imports and kernel loading excluded, meshing and
  discretization included as in ``benchmarks/run.py``);
* interior-point iterations (= factorizations, every start);
* time per interior-point iteration: the CPU time spent in ``ConeQPSolver.solve`` over
  its iterations, summed over the starts (each start is a process of its own, single-
  threaded; CPU time, because the starts outnumber the cores and share them);
* ``J``, the KKT residual, and the velocity steps that went to Clarabel (fallback or redo);
* the 1-minute load average when the solve began (other work on the machine shows there);

``--repeat N`` runs the numpy/numba pair N times, alternating;

then the kernels' compile time: a small velocity step solved twice in a fresh process,
with an empty Numba cache (compilation), with the cache filled (loading) and with numpy.

``--kernels-3d NX,NY,NZ`` adds the kernels' CPU time per interior-point iteration (the
calls one iteration makes, and the factorization apart) on a random cone program of the
3-D shapes (:func:`random_cone_qp_3d`: cones of 7, 8 points and 24 dofs per cell, on a box
of NX × NY × NZ hexahedra), numpy against Numba, next to the same on the 2-D bar with as
many Gauss points (cones of 4); ``--sizes ""`` skips the solves.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

BAR_12_5 = ["before.velocity=[0.0,-12500.0]"]


def _mesh(h: float) -> list[str]:
    return [f"mesh.nx={int(round(4000 / h))}", f"mesh.ny={int(round(200 / h))}"]


def _small_step(kernels: str):
    """A solver of one velocity step of the 40 × 2 bar, and its arguments."""
    import numpy as np

    from percussion import load
    from percussion.discrete import discretize
    from percussion.functional import strain_rate_norm
    from percussion.scenario import InteriorPointSettings
    from percussion.solver.interior_point import ConeQPSolver
    from percussion.solver.velocity import VelocityStep

    p = discretize(load("falling-bar", ["mesh.nx=40", "mesh.ny=2"]))
    step = VelocityStep(p, 1.01)
    tangent = np.maximum(strain_rate_norm(p, p.U_before), 1e-2 * p.velocity_scale() / p.mesh.h)
    a, b = step.point_costs(p.beta_before, tangent)
    return ConeQPSolver(step.qp, InteriorPointSettings(kernels=kernels)), (a, b, p.U_before / step.V)


def _case(h: float, kernels: str, starts: list[str], queue) -> None:
    """One solve in this fresh process; the interior-point time is recorded by every
    start's process (they are forked from this one) in a file of its own. The kernels are
    loaded (compiled, or read from the cache) before the clock starts: see
    :func:`compile_time` for that cost."""
    import percussion
    from percussion.solver import interior_point

    solver, args = _small_step(kernels)
    solver.solve(*args)

    record = tempfile.mkdtemp(prefix="ipm-times-")
    original = interior_point.ConeQPSolver.solve

    def timed(self, *args, **kwargs):
        t0 = time.process_time()  # CPU time of this process: the starts share the cores
        try:
            return original(self, *args, **kwargs)
        finally:
            with open(os.path.join(record, f"{os.getpid()}.txt"), "a") as fh:
                fh.write(f"{time.process_time() - t0}\n")

    interior_point.ConeQPSolver.solve = timed
    load = os.getloadavg()[0]
    over = _mesh(h) + BAR_12_5 + [f'solver.interior_point.kernels="{kernels}"']
    if starts:
        over.append("solver.starts=[" + ",".join(f'"{s}"' for s in starts) + "]")
    scenario = percussion.load("falling-bar", over)
    t0 = time.perf_counter()
    result = percussion.solve(scenario)
    wall = time.perf_counter() - t0
    ip_time = sum(float(line) for f in Path(record).iterdir() for line in f.read_text().split())
    shutil.rmtree(record)
    ip_iterations = sum(s["report"]["ip_iterations"] for s in result.starts)
    clarabel_steps = sum(s["report"]["routes"].get(r, 0) for s in result.starts for r in ("clarabel fallback", "clarabel redo"))
    queue.put(
        {
            "h": h,
            "kernels": kernels,
            "elements": result.problem.mesh.n_cells,
            "wall_time_s": wall,
            "ip_iterations": ip_iterations,
            "ip_time_s": ip_time,
            "time_per_ip_iteration_ms": 1e3 * ip_time / max(ip_iterations, 1),
            "objective": result.objective,
            "kkt_residual": result.kkt["total"],
            "clarabel_steps": clarabel_steps,
            "load_average": load,
            "starts": {s["name"]: {"objective": s["objective"], "ip_iterations": s["report"]["ip_iterations"],
                                   "wall_time_s": s["wall_time_s"]} for s in result.starts},
        }
    )


def _run(ctx, h: float, kernels: str, starts: list[str]) -> dict:
    queue = ctx.Queue()
    proc = ctx.Process(target=_case, args=(h, kernels, starts, queue))
    proc.start()
    row = queue.get()
    proc.join()
    print(f"{row['h']:4g} {row['elements']:8d} {row['kernels']:>6s} {row['wall_time_s']:8.2f} {row['ip_iterations']:6d} "
          f"{row['time_per_ip_iteration_ms']:8.2f} {row['objective']:16.9e} {row['kkt_residual']:8.1e} {row['clarabel_steps']:4d} "
          f"{row['load_average']:5.1f}",
          flush=True)
    return row


_COMPILE_PROBE = """
import sys, time
sys.path.insert(0, sys.argv[2])
from bench_kernels import _small_step
solver, args = _small_step(sys.argv[1])
t0 = time.perf_counter()
solver.solve(*args)
t1 = time.perf_counter()
solver.solve(*args)
print(t1 - t0, time.perf_counter() - t1)
"""


def compile_time() -> dict:
    """First solve minus second solve of the same small step, in fresh processes."""
    out = {}
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        for label, kernels in (("numba, empty cache", "numba"), ("numba, cache filled", "numba"), ("numpy", "numpy")):
            first, second = map(float, subprocess.run([sys.executable, "-c", _COMPILE_PROBE, kernels, str(Path(__file__).parent)], env=env, check=True,
                                                      capture_output=True, text=True).stdout.split())
            out[label] = {"first_solve_s": first, "second_solve_s": second, "first_call_overhead_s": first - second}
            print(f"  {label:22s} first solve {first:6.2f} s, second {second:6.3f} s: first-call overhead {first - second:6.2f} s")
    return out


def random_cone_qp_3d(divisions, seed=0, n_contact=20):
    """A :class:`~percussion.solver.interior_point.ConeQP` of the 3-D shapes on the cells of
    a hexahedral box: random strain blocks ``(m, 8, 6, 24)`` on the dofs ``3 node + comp``
    with the zeros of a strain rate's (``Exx`` reads the ``x`` dofs only, ``√2 Eyz`` the
    ``y`` and ``z`` dofs, ...: the cell blocks skip them), ``P`` the sum of random SPD
    cell blocks plus ``0.05 I``, random cell rows, contact rows at ``n_contact`` nodes;
    and random costs ``(a, b)``. (The kernels' time does not depend on the values; the
    factorization's pattern is a 3-D Q1 velocity matrix's.)"""
    import numpy as np
    import scipy.sparse as sp

    from percussion.mesh.hex import box
    from percussion.solver.interior_point import ConeQP

    rng = np.random.default_rng(seed)
    mesh = box((1.0, 1.0, 1.0), divisions)
    cells = mesh.cells
    m, n, k, ns, npt = cells.shape[0], 3 * mesh.n_nodes, 24, 6, 8
    dofs = (3 * cells[:, :, None] + np.arange(3)).reshape(m, k)
    reads = np.zeros((ns, 3), dtype=bool)  # the velocity components each strain component reads
    for row, comps in enumerate(((0,), (1,), (2,), (1, 2), (0, 2), (0, 1))):
        reads[row, list(comps)] = True
    E_local = rng.normal(size=(m, npt, ns, k)) * np.tile(reads, (1, k // 3))
    ng = m * npt
    rows = np.broadcast_to((ns * np.arange(ng).reshape(m, npt))[:, :, None, None] + np.arange(ns)[:, None], E_local.shape)
    E = sp.csr_matrix((E_local.ravel(), (rows.ravel(), np.broadcast_to(dofs[:, None, None, :], E_local.shape).ravel())),
                      shape=(ns * ng, n))
    R = rng.normal(size=(m, k, k)) / k
    blocks = np.einsum("cij,ckj->cik", R, R)
    P = sp.csr_matrix((blocks.ravel(), (np.repeat(dofs, k, axis=1).ravel(), np.tile(dofs, (1, k)).ravel())), shape=(n, n))
    P = (P + 0.05 * sp.identity(n)).tocsr()
    G_cell = rng.normal(size=(m, k))
    nodes = rng.choice(mesh.n_nodes, size=n_contact, replace=False)
    normals = rng.normal(size=(n_contact, 3))
    normals /= np.linalg.norm(normals, axis=1)[:, None]
    node_dofs = 3 * nodes[:, None] + np.arange(3)
    G = sp.vstack([sp.csr_matrix((G_cell.ravel(), (np.repeat(np.arange(m), k), dofs.ravel())), shape=(m, n)),
                   sp.csr_matrix((normals.ravel(), (np.repeat(np.arange(n_contact), 3), node_dofs.ravel())), shape=(n_contact, n))],
                  format="csr")
    qp = ConeQP(P=P, c=rng.normal(size=n), E=E, f=0.5 * rng.normal(size=(ng, ns)), E_local=E_local, cell_dofs=dofs, G=G,
                h=np.concatenate([rng.uniform(0.1, 1.0, m), np.zeros(n_contact)]), G_cell=G_cell, G_node=normals,
                node_dofs=node_dofs, clamped=np.zeros(n, dtype=bool), q=1.01)
    return qp, rng.uniform(0.0, 1.0, ng), rng.uniform(0.2, 1.0, ng)


def _iteration_times(solver, kernels, repeat: int = 5) -> dict:
    """CPU ms of the kernel calls of one interior-point iteration (on random points inside
    the cones) and of one factorization, the best of ``repeat``."""
    import numpy as np

    rng = np.random.default_rng(1)
    k, ng, nl = solver.cone, solver.ng, solver.qp.h.size

    def inside(n):
        v = rng.normal(size=(k - 1, n))
        return np.vstack([np.linalg.norm(v, axis=0) * (1.0 + rng.uniform(0.01, 2.0, n)), v])

    s, z = inside(ng), inside(ng)
    a, b, d2 = rng.uniform(0.0, 1.0, ng), rng.uniform(0.2, 1.0, ng), rng.uniform(0.0, 10.0, ng)
    sl, y, D = rng.uniform(0.1, 1.0, nl), rng.uniform(0.1, 1.0, nl), rng.uniform(0.1, 1.0, nl)
    R2, R3, de = rng.normal(size=ng), rng.normal(size=(k, ng)), rng.normal(size=(k - 1, ng))

    def iteration():
        kernels.point_terms(s, z, a, b, 1.01, 1e-11)
        sc = kernels.scaling(s, z, d2)
        data = kernels.matrix_values(sc, D)
        for corrector in (False, True):
            rc = kernels.complementarity_rhs(sc, R3, R3, 0.1) if corrector else kernels.complementarity_rhs(sc)
            u, _ = kernels.reduce_rhs(sc, R2, rc)
            ds, dz = kernels.recover(sc, R2, u, de)
            kernels.max_step(s, ds, z, dz, sl, D, y, D)
        kernels.gap_after(s, ds, z, dz, sl, D, y, D, 0.5)
        kernels.inside_after(s, ds, z, dz, 1e-3)
        kernels.restore_stationarity(s, z.copy(), a, b, 1.01, 1e-8)
        return data

    data = iteration()  # compiled or loaded before the clock
    best = best_f = float("inf")
    for _ in range(repeat):
        t0 = time.process_time()
        iteration()
        t1 = time.process_time()
        solver.system.factorize(data)
        best, best_f = min(best, t1 - t0), min(best_f, time.process_time() - t1)
    return {"kernels_ms": 1e3 * best, "factorization_ms": 1e3 * best_f}


def kernels_3d(divisions) -> list[dict]:
    """Kernel time per iteration, numpy and Numba, on the random 3-D program and on the 2-D
    bar with as many Gauss points (the unrolled kernels of cones of 4)."""
    from percussion import load
    from percussion.discrete import discretize
    from percussion.scenario import InteriorPointSettings
    from percussion.solver.interior_point import ConeQPSolver
    from percussion.solver.velocity import VelocityStep

    qp3, _, _ = random_cone_qp_3d(divisions)
    ng = qp3.f.shape[0]
    ny = max(2, int(round((ng / 4 / 20) ** 0.5)))
    p2 = discretize(load("falling-bar", [f"mesh.nx={int(round(ng / 4 / ny))}", f"mesh.ny={ny}"]))
    rows = []
    print(f"\n{'problem':>8s} {'cells':>7s} {'points':>7s} {'dofs':>7s} {'kernels':>7s} {'ms/it':>8s} {'fact. ms':>9s}")
    for label, qp in (("3-D", qp3), ("2-D", VelocityStep(p2, 1.01).qp)):
        for name in ("numpy", "numba"):
            solver = ConeQPSolver(qp, InteriorPointSettings(kernels=name, factorization="qdldl"))
            t = _iteration_times(solver, solver.kernels)
            row = {"problem": label, "cells": solver.n_cell, "points": solver.ng, "dofs": qp.P.shape[0], "cone": solver.cone,
                   "kernels": name, "kernel_set": type(solver.kernels).__name__, **t}
            rows.append(row)
            print(f"{label:>8s} {row['cells']:7d} {row['points']:7d} {row['dofs']:7d} {name:>7s} {t['kernels_ms']:8.2f} "
                  f"{t['factorization_ms']:9.1f}", flush=True)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="20,10")
    ap.add_argument("--starts", default="", help="comma-separated; default: the scenario's")
    ap.add_argument("--kernels", default="numpy,numba")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--json", default=str(Path(__file__).with_name("kernels.json")))
    ap.add_argument("--kernels-3d", default="", help="NX,NY,NZ: kernel time per iteration on a random 3-D program")
    args = ap.parse_args()
    starts = [s for s in args.starts.split(",") if s]
    print(f"machine: {platform.machine()}, {mp.cpu_count()} CPUs, python {platform.python_version()}; "
          f"starts: {starts or 'the scenario default'}")
    if any(args.sizes.split(",")):
        print(f"\n{'h':>4s} {'elements':>8s} {'kernels':>6s} {'wall s':>8s} {'IP it':>6s} {'ms/IP it':>8s} {'J':>16s} {'KKT':>8s} {'Clar':>4s} {'load':>5s}")
    ctx = mp.get_context("spawn")
    rows = [_run(ctx, float(h), k, starts) for h in args.sizes.split(",") if h for _ in range(args.repeat)
            for k in args.kernels.split(",")]
    out = {"machine": {"arch": platform.machine(), "cpus": mp.cpu_count()}, "starts": starts, "rows": rows}
    if rows:
        print("\nkernel compile time (a 40 x 2 velocity step, fresh processes):")
        out["compile"] = compile_time()
    if args.kernels_3d:
        out["kernels_3d"] = kernels_3d(tuple(int(d) for d in args.kernels_3d.split(",")))
    Path(args.json).write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
