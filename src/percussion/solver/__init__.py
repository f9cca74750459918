"""Solver stage: alternate minimization of ``J`` from one or several starts.

The problem is non-convex, so the minimizer found depends on the path. Each *start* is
one run of :func:`run_continuation`:

* ``"continuation"`` — the paper's path: ``q`` from ``q_path[0]`` (2) down to the
  material's ``q``, each stage warm-started from the previous one;
* ``"direct"`` — straight at the material's ``q`` from ``U = U-``, ``β = β-``;
* ``"convex"`` — the problem without the concave term (``λ = 0``) at ``q = 1`` first,
  then the full problem at the material's ``q`` from its solution, the tangent floor
  started again;
* ``"homotopy"`` — as ``"direct"``, the floor held at each level until ``J`` settles;
* ``"coarse"`` — the problem on a mesh of twice the element size first (solved by the
  ``coarse_starts``, by default ``"direct"``, without moves), its solution prolonged onto this
  mesh (:func:`percussion.transfer.interpolate`), then as ``"direct"`` from there; it
  runs only when the caller gives the coarse problem (``percussion.solve`` does, for a
  rectangle or an annulus; alone without one, it is ``"direct"``).

From the end of the start with the lowest ``J``, non-local moves (:mod:`.moves`: a
deforming piece set in rigid motion, then a local solve) look for a lower stationary
point within a budget of local solves; a point they find is one more result,
``"<start>+moves"``. The lowest ``J`` is the answer; every start's ``J`` is reported, and
the output stage lists the distinct stationary points found. On the case set of
``benchmarks/starts.py`` each of the four gives the lowest ``J`` somewhere, which is why
all four run by default. Several
starts run in parallel worker processes (the solver is numpy-bound Python: threads would
share one interpreter lock); the parent process writes the checkpoint and the progress.
"""

from __future__ import annotations

import copy
import json
import multiprocessing
import os
import queue as queue_module
import signal
import sys
import threading
import time
import traceback
from dataclasses import asdict, replace
from typing import Callable

import numpy as np

from threadpoolctl import threadpool_limits

from ..discrete import DiscreteProblem
from ..functional import Functional, objective
from .checkpoint import Checkpoint, CheckpointError, SolverState, load_checkpoint, mesh_fingerprint, save_checkpoint
from .continuation import SolveOutput, SolverFailure, initial_state, run_continuation
from .factorization import FactorizationUnavailable, check_factorization, resolve
from .kernel_sets import preload_kernels
from ..transfer import interpolate
from .moves import MoveKind, MoveRecord, polish
from .processes import die_with_parent, fork_context
from .report import StartReport, describe_degraded
from ..scenario.settings import STARTS, SolverSettings

__all__ = [
    "Checkpoint",
    "CheckpointError",
    "MoveKind",
    "MoveRecord",
    "SolveOutput",
    "SolverFailure",
    "StartReport",
    "describe_degraded",
    "load_checkpoint",
    "solve_problem",
    "start_state",
]


def start_state(name: str, state: SolverState, q_path: tuple[float, ...]) -> SolverState:
    """The initial ``state`` set up for start ``name`` (see :data:`STARTS`)."""
    if name == "continuation":
        return replace(state, q_path=tuple(q_path))
    if name == "direct":
        return replace(state, q_path=(q_path[-1],))
    if name == "convex":
        return replace(state, q_path=(1.0, q_path[-1]), convex_stages=1)
    if name == "homotopy":
        return replace(state, q_path=(q_path[-1],), hold_floor=True)
    if name == "coarse":
        return replace(state, q_path=(q_path[-1],), from_coarse=True)
    raise ValueError(f"unknown start {name!r}; known starts: {', '.join(STARTS)}")


def _normalized(d):
    return json.loads(json.dumps(d)) if d is not None else None


def solve_problem(
    problem: DiscreteProblem,
    settings: SolverSettings,
    starts: tuple[str, ...] | None = None,
    restart: Checkpoint | None = None,
    checkpoint_path=None,
    scenario_dict: dict | None = None,
    progress: Callable[[dict], None] | None = None,
    workers: int | None = None,
    coarse: DiscreteProblem | None = None,
) -> tuple[SolveOutput, list[SolveOutput], dict[str, str]]:
    """Run every start (``starts``, default ``settings.starts``) or resume from
    ``restart``; return the best, all the finished ones, and the failure message of each
    start that broke down (the run fails only when every start does).

    The starts are independent and run in parallel processes (``workers``, default: one
    per start up to the number of CPUs; ``workers = 1`` runs them one after the other in
    this process, as in a daemonic process, which may not have children). Each start is
    deterministic, so the result does not depend on the scheduling.

    A checkpoint written to ``checkpoint_path`` after each outer iteration holds the
    starts in progress and the finished ones. Restarting from it with the same scenario
    resumes exactly; with a changed scenario, the saved ``(U, β)`` of lowest ``J`` — every
    saved state evaluated with the new problem's functional at its final ``q`` — start one
    new run (``"restart"``) along the part of the new ``q_path`` below the ``q`` reached
    (at least its last ``q``).
    """
    if settings.velocity_solver != "clarabel":
        try:  # an optional factorization that is not installed: say so before any start runs
            check_factorization(settings.interior_point.factorization)
        except FactorizationUnavailable as exc:
            raise SolverFailure(str(exc)) from None
    fingerprint = mesh_fingerprint(problem.mesh)
    q_path = tuple(settings.q_path)
    names = list(dict.fromkeys(settings.starts if starts is None else starts))
    if len(q_path) == 1 and "continuation" in names and "direct" in names:
        names.remove("direct")  # the same path twice
    if not Functional.of(problem).has_concave and "homotopy" in names and ({"direct", "continuation"} & set(names)):
        names.remove("homotopy")  # without the concave term the floor does nothing: 'direct' again
    if coarse is None and "coarse" in names:
        names.remove("coarse")  # no coarser mesh given
        names = names or ["direct"]  # what the coarse start is without its coarse solve
    blank = initial_state(problem, settings)
    for s in names:
        start_state(s, blank, q_path)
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
            plan = {"restart": _continue_from(restart, problem, settings)}
            names = ["restart"]
    for name in names:
        if name not in finished and name not in plan:
            plan[name] = start_state(name, initial_state(problem, settings), q_path)

    lock = threading.Lock()
    failures: dict[str, str] = {}
    published = {name: copy.deepcopy(st) for name, st in plan.items()}

    def save() -> None:  # called with the lock held
        if checkpoint_path is not None:
            done = {k: asdict(v) for k, v in finished.items()}
            save_checkpoint(checkpoint_path, Checkpoint(dict(published), done, scenario_dict, fingerprint))

    def handle(kind: str, name: str, payload) -> None:
        """One event of a start, in this process: a new state, a progress record, its end."""
        with lock:
            if kind == "state":
                published[name] = payload
                save()
            elif kind == "progress":
                if progress is not None:
                    progress({"start": name, **payload})
            elif kind == "done":
                finished[name] = payload
                published.pop(name, None)
                save()
            elif kind == "failed":  # the other starts go on; the checkpoint keeps its last state
                failures[name] = payload
            else:
                raise RuntimeError(f"start '{name}' crashed:\n{payload}")

    todo = [n for n in names if n in plan]
    # the moves' local solves of a round run as many at a time as the starts did (a sweep
    # sizes its workers by the starts), unless the settings say otherwise
    batch = settings.move_workers or workers or min(len(names), os.cpu_count() or 1) or 1
    workers = workers or min(len(todo), os.cpu_count() or 1) or 1
    # a daemonic process (a multiprocessing pool's worker, say) may not start processes
    if workers == 1 or len(todo) <= 1 or multiprocessing.current_process().daemon:
        for name in todo:
            _run_start(name, problem, settings, plan[name], lambda *event: handle(*event), coarse)
    else:
        _run_in_processes(todo, problem, settings, plan, handle, coarse)
    outputs = [finished[n] for n in names if n in finished]
    if not outputs:
        raise SolverFailure("; ".join(failures[n] for n in names if n in failures))
    best = min(outputs, key=lambda o: o.objective)
    if not any(o.moves for o in outputs):  # the moves, unless a restart found them made
        tagged = None if progress is None else (lambda record, name=f"{best.name}+moves": progress({"start": name, **record}))
        if batch > 1 and not multiprocessing.current_process().daemon:
            local = _local_solves_in_processes(problem, settings, tagged)
        else:
            local, batch = None, 1
        polished, records = polish(problem, settings, best, progress=tagged, local_solves=local, batch=batch)
        with lock:
            if polished is not None:
                finished[polished.name] = polished
                outputs.append(polished)
                best = polished
            elif records:  # tried, none lowered J: say so on the start they began from
                finished[best.name] = best = replace(best, moves=[r.to_dict() for r in records])
                outputs = [finished[n] for n in names if n in finished]
            save()
    return best, outputs, failures


def _local_solves_in_processes(problem: DiscreteProblem, settings: SolverSettings, progress) -> Callable:
    """The moves' local solves (:data:`.moves.LocalSolves`) run in parallel worker
    processes, one per local solve of a batch, as the starts are; ``progress`` receives
    their iteration records tagged with ``"move"``."""

    def run(jobs, first):
        keys = [f"{name} #{first + i}" for i, (name, _) in enumerate(jobs)]
        plan = {key: state for key, (_, state) in zip(keys, jobs)}
        ends: dict[str, object] = {}

        def handle(kind, key, payload):
            if kind == "progress":
                if progress is not None:
                    progress({"move": first + keys.index(key), **payload})
            elif kind in ("done", "failed"):
                ends[key] = payload
            elif kind != "state":
                raise RuntimeError(f"local solve '{key}' crashed:\n{payload}")

        _run_in_processes(keys, problem, settings, plan, handle)
        return [ends[key] for key in keys]

    return run


def _from_coarse(problem: DiscreteProblem, settings: SolverSettings, state: SolverState, coarse: DiscreteProblem) -> SolverState:
    """The ``coarse`` start's state: the coarse problem solved by the starts
    ``settings.coarse_starts`` (one after the other, no moves; by default ``direct``
    alone, a quarter of the cost of one start on a rectangle), its ``U+, β+`` prolonged
    onto ``problem``'s nodes (``β`` within ``[0, β-]``, the clamped degrees of freedom at
    zero)."""
    t0 = time.perf_counter()
    best, _, _ = solve_problem(coarse, replace(settings, starts=settings.coarse_starts, moves=0), workers=1)
    nodes = problem.mesh.nodes
    U = interpolate(coarse.mesh, best.U.reshape(-1, 2), nodes).ravel()
    U[problem.clamped_dofs] = 0.0
    beta = np.clip(interpolate(coarse.mesh, best.beta, nodes), 0.0, problem.beta_before)
    # the start's wall time counts the coarse solve
    return replace(state, U=U, beta=beta, from_coarse=False, elapsed_s=time.perf_counter() - t0)


def _run_start(name: str, problem, settings: SolverSettings, state: SolverState, emit, coarse=None) -> None:
    """Run one start, reporting through ``emit(kind, name, payload)``. BLAS runs on one
    thread: its products are small, and the result must not depend on the number of
    cores (a threaded BLAS sums in another order)."""
    try:
        with threadpool_limits(limits=1, user_api="blas"):
            if state.from_coarse:
                state = _from_coarse(problem, settings, state, coarse)
            out = run_continuation(
                problem,
                settings,
                state,
                name=name,
                on_iteration=lambda st: emit("state", name, copy.deepcopy(st)),
                progress=lambda record: emit("progress", name, record),
            )
    except SolverFailure as exc:
        emit("failed", name, str(exc))
        return
    emit("done", name, out)


def _worker(name: str, problem, settings: SolverSettings, state: SolverState, events, parent: int, coarse=None) -> None:
    """Body of a worker process: one start, its events sent to the parent (``parent``, the
    process id of the parent when it started the worker)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides when to stop
    die_with_parent()
    if os.getppid() != parent:  # the parent died before the request took effect
        os._exit(1)

    def emit(kind, name, payload):
        if os.getppid() != parent:  # the parent is gone (killed): nobody to report to
            os._exit(1)
        events.put((kind, name, payload))

    try:
        _run_start(name, problem, settings, state, emit, coarse)
    except BaseException:  # a defect: its traceback goes to the parent
        events.put(("error", name, traceback.format_exc()))


def _run_in_processes(todo, problem, settings: SolverSettings, plan, handle, coarse=None) -> None:
    """One worker process per start; this process handles their events until all end.
    On Ctrl-C (or any exception here) the workers are terminated: the checkpoint holds
    the last state each one reported."""
    ctx = fork_context()
    if ctx.get_start_method() == "fork" and settings.velocity_solver != "clarabel":
        ip = settings.interior_point
        preload_kernels(ip)  # once here, not once per worker
        resolve(ip.factorization, 2 * problem.n_nodes, ip.pardiso_min_unknowns)  # MKL too, where it is used
    events = ctx.Queue()
    procs = {
        name: ctx.Process(
            target=_worker,
            args=(name, problem, settings, plan[name], events, os.getpid(), coarse if name == "coarse" else None),
            daemon=True,
        )
        for name in todo
    }
    for proc in procs.values():
        proc.start()
    pending = set(todo)
    try:
        while pending:
            try:
                kind, name, payload = events.get(timeout=0.2)
            except queue_module.Empty:
                for name in list(pending):
                    code = procs[name].exitcode
                    if code not in (None, 0):  # died without a word (killed, out of memory)
                        pending.discard(name)
                        handle("failed", name, f"start '{name}': its worker process ended with exit code {code}")
                continue
            if kind in ("done", "failed", "error"):
                pending.discard(name)
            handle(kind, name, payload)
    finally:
        for proc in procs.values():
            if proc.is_alive():
                proc.terminate()
            proc.join()
        events.close()


def _continue_from(restart: Checkpoint, problem: DiscreteProblem, settings: SolverSettings) -> SolverState:
    """The saved state of lowest ``J`` in ``restart``, set to run the stages of the new
    ``q_path`` below the ``q`` it had reached, its tangent floor where it was (a finished
    start: the new run's ``floor_min``).

    The saved states are compared by the *new* problem's ``J`` at its final ``q``: a
    running start's own ``J`` is at its stage's ``q`` and with the old parameters, a
    finished one's at the old final ``q``; neither is comparable with the other."""
    q_path = tuple(settings.q_path)
    candidates = [(st.q, st.U, st.beta, st.floor) for st in restart.running.values()]
    candidates += [(r["q"], r["U"], r["beta"], 0.0) for r in restart.finished.values()]
    if not candidates:
        raise CheckpointError("the checkpoint holds no solver state")
    q_final = q_path[-1]
    reached, U, beta, floor = min(candidates, key=lambda c: objective(problem, c[1], c[2], q_final))
    path = tuple(q for q in q_path if q < reached - 1e-12) or (q_final,)
    return SolverState(U=U, beta=beta, q_path=path, floor=floor or settings.floor_min)
