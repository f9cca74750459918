"""What a 3-D collision costs: the falling bar in 3-D on three meshes.

    python benchmarks/bench_3d.py [--runs 80,40,20] [--steps 80,40,20] [--json FILE]

``--runs``: for each mesh size (``mesh.size`` in mm of ``falling-bar-3d``: 80 → 50 × 3 × 3
hexahedra, 40 → 100 × 5 × 5, the default, 20 → 200 × 10 × 10), ``percussion run
falling-bar-3d`` in a fresh process, as a user runs it (two starts in parallel worker
processes): wall time, CPU time (user + system, every process), the peak resident memory
of the largest process (as ``/usr/bin/time`` reports it: the run holds the parent and one
worker per start), and, from ``summary.json``, each start's outer and interior-point
iterations and ``J``.

``--steps``: for each size, in this process, the first velocity step of the run (the
tangent start at ``q = 1.01``, a cold interior point) solved once with timers around the
parts of an interior-point iteration: the numeric factorization, the back-substitutions,
the kernels (per-point work and the cell blocks, :mod:`percussion.solver.kernels_general`)
and the sparse products with ``E``, ``Eᵀ``, ``G``, ``Gᵀ`` and ``P`` (CPU time); and the
fill: nonzeros of the reduced matrix (upper triangle) and of its Cholesky factor (MKL
PARDISO's count).

Prints both tables with the machine and writes them to ``--json`` (default
``benchmarks/bench_3d.json``). ``--runs 20`` takes tens of minutes on two cores.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

SCENARIO = "falling-bar-3d"


def machine() -> dict:
    """The machine the numbers come from."""
    model = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        mem = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
    except (ValueError, OSError):
        mem = float("nan")
    return {"arch": platform.machine(), "cpu": model, "cpus": os.cpu_count(), "memory_gib": round(mem, 1),
            "python": platform.python_version()}


def run_case(size: float) -> dict:
    """``percussion run falling-bar-3d --set mesh.size=<size>`` in a fresh process."""
    exe = Path(sys.executable).with_name("percussion")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-c", "from percussion.cli import main; main()"]
    with tempfile.TemporaryDirectory(prefix="bench3d-") as out:
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd + ["run", SCENARIO, "--set", f"mesh.size={size:g}", "--out", out],
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        err = proc.stderr.read()
        proc.returncode = os.waitstatus_to_exitcode(status)
        if proc.returncode != 0:
            raise RuntimeError(f"percussion run failed ({proc.returncode}): {err.strip().splitlines()[-1:]}")
        summary = json.loads((Path(out) / "summary.json").read_text())
    mesh = summary["mesh"]
    return {
        "size_mm": size,
        "cells": mesh["n_elements"],
        "nodes": mesh["n_nodes"],
        "unknowns": 3 * mesh["n_nodes"],
        "wall_s": wall,
        "cpu_s": usage.ru_utime + usage.ru_stime,
        "peak_rss_mib": usage.ru_maxrss / 1024,  # kB on Linux: the largest process
        "objective": summary["objective"],
        "start": summary["start"],
        "starts": {s["name"]: {"outer_iterations": s["iterations"], "ip_iterations": s["report"]["ip_iterations"],
                               "objective": s["objective"], "wall_time_s": s["wall_time_s"]} for s in summary["starts"]},
    }


class _Clock:
    """CPU seconds accumulated per part."""

    def __init__(self) -> None:
        self.parts: dict[str, float] = {}

    def wrap(self, part: str, fn):
        def timed(*args, **kwargs):
            t0 = time.process_time()
            try:
                return fn(*args, **kwargs)
            finally:
                self.parts[part] = self.parts.get(part, 0.0) + time.process_time() - t0

        return timed


class _TimedMatrix:
    """A sparse matrix whose products ``A @ x`` are timed."""

    def __init__(self, A, clock: _Clock) -> None:
        self.A, self.shape = A, A.shape
        self._matmul = clock.wrap("sparse products", A.__matmul__)

    def __matmul__(self, x):
        return self._matmul(x)


def step_case(size: float) -> dict:
    """The first velocity step of the run at ``size``, its interior point timed by parts,
    BLAS on one thread as in a start's process."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        return _step_case(size)


def _step_case(size: float) -> dict:
    import numpy as np

    from percussion import load
    from percussion.discrete import discretize
    from percussion.functional import strain_rate_norm
    from percussion.solver.interior_point import ConeQPSolver
    from percussion.solver.kernel_sets import preload_kernels
    from percussion.solver.velocity import VelocityStep

    scenario = load(SCENARIO, [f"mesh.size={size:g}"])
    p = discretize(scenario)
    settings = scenario.solver.interior_point
    preload_kernels(settings, 7)
    step = VelocityStep(p, scenario.material.q)
    tangent = np.maximum(strain_rate_norm(p, p.U_before), scenario.solver.floor_start * p.velocity_scale() / p.mesh.h)
    a, b = step.point_costs(p.beta_before, tangent)
    x0 = p.U_before / step.V
    t0 = time.process_time()
    solver = ConeQPSolver(step.qp, settings)
    setup = time.process_time() - t0
    solver.solve(a, b, x0)  # the analysis (ordering, symbolic factorization) and first touches

    clock = _Clock()
    kern, factor = solver.kernels, solver.system.factor
    for name in ("point_terms", "scaling", "matrix_values", "reduce_rhs", "recover", "cone_residuals",
                 "complementarity_rhs", "max_step", "gap_after", "inside_after", "restore_stationarity"):
        setattr(kern, name, clock.wrap("cell blocks" if name == "matrix_values" else "per-point kernels",
                                       getattr(kern, name)))
    factor_numeric = factor.factorize
    factor.factorize = clock.wrap("factorization", factor_numeric)
    factor.solve = clock.wrap("back-substitution", factor.solve)
    for attr in ("E", "ET", "G", "GT"):
        setattr(solver, attr, _TimedMatrix(getattr(solver, attr), clock))
    solver.qp = replace(solver.qp, P=_TimedMatrix(solver.qp.P, clock))
    t0 = time.process_time()
    result = solver.solve(a, b, x0)
    total = time.process_time() - t0
    its = max(result.iterations, 1)
    parts = {k: 1e3 * v / its for k, v in clock.parts.items()}
    parts["other"] = 1e3 * total / its - sum(parts.values())
    return {
        "size_mm": size,
        "cells": p.mesh.n_cells,
        "unknowns": solver.system.n,
        "factorization": solver.factorization,
        "matrix_nonzeros": int(solver.system.nnz),
        "factor_nonzeros": int(getattr(factor, "factor_nonzeros", 0)) or None,
        "setup_s": setup,
        "ip_iterations": result.iterations,
        "ms_per_ip_iteration": 1e3 * total / its,
        "ms_per_ip_iteration_parts": parts,
    }


def _sizes(text: str) -> list[float]:
    return [float(s) for s in text.split(",") if s.strip()]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", default="80,40", help="mesh sizes (mm) of whole runs; '' for none")
    ap.add_argument("--steps", default="80,40,20", help="mesh sizes (mm) of the timed velocity step; '' for none")
    ap.add_argument("--json", default=str(Path(__file__).with_name("bench_3d.json")))
    args = ap.parse_args()
    mach = machine()
    print(f"machine: {mach['arch']}, {mach['cpu']}, {mach['cpus']} CPUs, {mach['memory_gib']} GiB, "
          f"python {mach['python']}")
    out = {"machine": mach, "runs": [], "steps": []}
    if _sizes(args.runs):
        print(f"\n{SCENARIO}, percussion run (starts in parallel processes):")
        print(f"{'size':>5s} {'cells':>7s} {'unknowns':>8s} {'wall s':>8s} {'CPU s':>8s} {'peak MiB':>8s}  "
              f"outer / IP iterations per start")
    for size in _sizes(args.runs):
        r = run_case(size)
        out["runs"].append(r)
        its = ", ".join(f"{n} {s['outer_iterations']} / {s['ip_iterations']}" for n, s in r["starts"].items())
        print(f"{size:5g} {r['cells']:7d} {r['unknowns']:8d} {r['wall_s']:8.1f} {r['cpu_s']:8.1f} "
              f"{r['peak_rss_mib']:8.0f}  {its}", flush=True)
    if _sizes(args.steps):
        print("\nthe first velocity step, CPU ms per interior-point iteration:")
        print(f"{'size':>5s} {'cells':>7s} {'unknowns':>8s} {'nnz K':>10s} {'nnz L':>11s} {'IP it':>5s} {'ms/it':>8s} "
              f"{'factor':>7s} {'solves':>7s} {'blocks':>7s} {'points':>7s} {'sparse':>7s} {'other':>7s}")
    for size in _sizes(args.steps):
        r = step_case(size)
        out["steps"].append(r)
        p = r["ms_per_ip_iteration_parts"]
        print(f"{size:5g} {r['cells']:7d} {r['unknowns']:8d} {r['matrix_nonzeros']:10d} {r['factor_nonzeros'] or 0:11d} "
              f"{r['ip_iterations']:5d} {r['ms_per_ip_iteration']:8.1f} {p.get('factorization', 0):7.1f} "
              f"{p.get('back-substitution', 0):7.1f} {p.get('cell blocks', 0):7.1f} {p.get('per-point kernels', 0):7.1f} "
              f"{p.get('sparse products', 0):7.1f} {p['other']:7.1f}", flush=True)
    Path(args.json).write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
