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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="20,10")
    ap.add_argument("--starts", default="", help="comma-separated; default: the scenario's")
    ap.add_argument("--kernels", default="numpy,numba")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--json", default=str(Path(__file__).with_name("kernels.json")))
    args = ap.parse_args()
    starts = [s for s in args.starts.split(",") if s]
    print(f"machine: {platform.machine()}, {mp.cpu_count()} CPUs, python {platform.python_version()}; "
          f"starts: {starts or 'the scenario default'}")
    print(f"\n{'h':>4s} {'elements':>8s} {'kernels':>6s} {'wall s':>8s} {'IP it':>6s} {'ms/IP it':>8s} {'J':>16s} {'KKT':>8s} {'Clar':>4s} {'load':>5s}")
    ctx = mp.get_context("spawn")
    rows = [_run(ctx, float(h), k, starts) for h in args.sizes.split(",") for _ in range(args.repeat)
            for k in args.kernels.split(",")]
    print("\nkernel compile time (a 40 x 2 velocity step, fresh processes):")
    out = {"machine": {"arch": platform.machine(), "cpus": mp.cpu_count()}, "starts": starts, "rows": rows,
           "compile": compile_time()}
    Path(args.json).write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
