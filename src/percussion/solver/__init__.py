"""Solver stage: alternate minimization of ``J`` from one or several starts.

The problem is non-convex, so the minimizer found depends on the path. Each *start* is
one run of :func:`run_continuation`:

* ``"continuation"`` — the paper's path: ``q`` from ``q_path[0]`` (2) down to the
  material's ``q``, each stage warm-started from the previous one;
* ``"direct"`` — straight at the material's ``q`` from ``U = U-``, ``β = β-``.

The start with the lowest ``J`` is the answer; every start's ``J`` is reported.
"""

from __future__ import annotations

import copy
import json
import os
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, replace
from typing import Callable

from ..discrete import DiscreteProblem
from .checkpoint import Checkpoint, CheckpointError, SolverState, load_checkpoint, mesh_fingerprint, save_checkpoint
from .continuation import ContinuationOptions, SolveOutput, SolverFailure, initial_state, run_continuation

__all__ = [
    "STARTS",
    "Checkpoint",
    "CheckpointError",
    "ContinuationOptions",
    "SolveOutput",
    "SolverFailure",
    "load_checkpoint",
    "solve_problem",
]

STARTS = ("continuation", "direct")


def _start_path(name: str, q_path: tuple[float, ...]) -> tuple[float, ...]:
    if name == "continuation":
        return tuple(q_path)
    if name == "direct":
        return (q_path[-1],)
    raise ValueError(f"unknown start {name!r}; known starts: {', '.join(STARTS)}")


def _normalized(d):
    return json.loads(json.dumps(d)) if d is not None else None


def solve_problem(
    problem: DiscreteProblem,
    options: ContinuationOptions,
    starts: tuple[str, ...] = STARTS,
    restart: Checkpoint | None = None,
    checkpoint_path=None,
    scenario_dict: dict | None = None,
    progress: Callable[[dict], None] | None = None,
    workers: int | None = None,
) -> tuple[SolveOutput, list[SolveOutput], dict[str, str]]:
    """Run every start (or resume from ``restart``); return the best, all the finished
    ones, and the failure message of each start that broke down (the run fails only when
    every start does).

    The starts are independent and run in parallel threads (``workers``, default: one
    per start up to the number of CPUs; the conic solver releases the GIL). Each start
    is deterministic, so the result does not depend on the scheduling.

    A checkpoint written to ``checkpoint_path`` after each outer iteration holds the
    starts in progress and the finished ones. Restarting from it with the same scenario
    resumes exactly; with a changed scenario, the saved ``(U, β)`` of lowest ``J`` start
    one new run (``"restart"``) along the part of the new ``q_path`` below the ``q``
    reached (at least its last ``q``).
    """
    fingerprint = mesh_fingerprint(problem.mesh)
    q_path = tuple(options.q_path)
    names = list(dict.fromkeys(starts))
    if len(q_path) == 1 and "continuation" in names and "direct" in names:
        names.remove("direct")  # the same path twice
    for s in names:
        _start_path(s, q_path)
    finished: dict[str, SolveOutput] = {}
    plan: dict[str, SolverState] = {}

    if restart is not None:
        saved = [st.U for st in restart.running.values()] + [r["U"] for r in restart.finished.values()]
        for U in saved:
            if U.shape != problem.U_before.shape:
                raise CheckpointError(f"the checkpoint is for {U.size // 2} nodes, the mesh has {problem.n_nodes}")
        if restart.mesh is not None and restart.mesh != fingerprint:
            raise CheckpointError("the checkpoint was written for another mesh (same number of nodes, other nodes or cells)")
        if _normalized(restart.scenario) == _normalized(scenario_dict):
            finished = {name: SolveOutput(**rec) for name, rec in restart.finished.items()}
            plan = dict(restart.running)
            names += [n for n in (*finished, *plan) if n not in names]  # e.g. an earlier "restart"
        else:
            plan = {"restart": _continue_from(restart, q_path)}
            names = ["restart"]
    for name in names:
        if name not in finished and name not in plan:
            plan[name] = replace(initial_state(problem, options), q_path=_start_path(name, q_path))

    lock = threading.Lock()
    stop = threading.Event()
    failures: dict[str, str] = {}
    published = {name: copy.deepcopy(st) for name, st in plan.items()}

    def save() -> None:  # called with the lock held
        if checkpoint_path is not None:
            done = {k: asdict(v) for k, v in finished.items()}
            save_checkpoint(checkpoint_path, Checkpoint(dict(published), done, scenario_dict, fingerprint))

    def work(name: str) -> None:
        def on_iteration(st: SolverState) -> None:
            with lock:
                published[name] = copy.deepcopy(st)
                save()
            if stop.is_set():
                raise _Stopped

        def report(record: dict) -> None:
            if progress is not None:
                with lock:
                    progress({"start": name, **record})

        try:
            out = run_continuation(problem, options, plan[name], name=name, on_iteration=on_iteration, progress=report)
        except SolverFailure as exc:  # the other starts go on; the checkpoint keeps this one's last state
            with lock:
                failures[name] = str(exc)
            return
        with lock:
            finished[name] = out
            published.pop(name, None)
            save()

    todo = [n for n in names if n in plan]
    workers = workers or min(len(todo), os.cpu_count() or 1) or 1
    if workers == 1 or len(todo) <= 1:
        for name in todo:
            work(name)
    else:
        pool = ThreadPoolExecutor(max_workers=workers)
        try:
            for future in [pool.submit(work, name) for name in todo]:
                future.result()
        except BaseException:  # Ctrl-C or a defect: stop the other starts at their next iteration
            stop.set()
            pool.shutdown(wait=True, cancel_futures=True)
            raise
        pool.shutdown()
    outputs = [finished[n] for n in names if n in finished]
    if not outputs:
        raise SolverFailure("; ".join(failures[n] for n in names if n in failures))
    best = min(outputs, key=lambda o: o.objective)
    return best, outputs, failures


class _Stopped(Exception):
    """Raised in a worker thread to stop its start when the run is interrupted."""


def _continue_from(restart: Checkpoint, q_path: tuple[float, ...]) -> SolverState:
    """The state of lowest ``J`` in ``restart``, set to run the stages of ``q_path``
    below the ``q`` it had reached."""
    candidates = [(st.objective_previous, st.q, st.U, st.beta, st.floor) for st in restart.running.values()]
    candidates += [(r["objective"], r["q"], r["U"], r["beta"], 0.0) for r in restart.finished.values()]
    if not candidates:
        raise CheckpointError("the checkpoint holds no solver state")
    _, reached, U, beta, floor = min(candidates, key=lambda c: c[0])
    path = tuple(q for q in q_path if q < reached - 1e-12) or (q_path[-1],)
    return SolverState(U=U, beta=beta, q_path=path, floor=floor or ContinuationOptions.floor_min)
