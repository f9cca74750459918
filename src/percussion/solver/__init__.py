"""Solver stage: alternate minimization of ``J`` from one or several starts.

The problem is non-convex, so the minimizer found depends on the path. Each *start*
(:mod:`.starts`: ``continuation``, ``direct``, ``convex``, ``homotopy``, ``coarse``) is
one run of :func:`run_continuation` (:mod:`.continuation`: the outer iteration of a
velocity step, :mod:`.velocity`, and an exact damage step, :mod:`.damage`) from the
initial state the start sets up.

From the end of the start with the lowest ``J``, non-local moves (:mod:`.moves`: a
deforming piece set in rigid motion, then a local solve) look for a lower stationary
point within a budget of local solves; a point they find is one more result,
``"<start>+moves"``. The lowest ``J`` is the answer; every start's ``J`` is reported, and
the output stage lists the distinct stationary points found. Several starts run in
parallel worker processes (:mod:`.pool`); the parent process writes the checkpoint
(:mod:`.checkpoint`) and the progress; a run restarted from a checkpoint resumes or
continues from it (:mod:`.restart`).
"""

from __future__ import annotations

import multiprocessing
import os
from dataclasses import replace
from typing import Callable

from ..discrete import DiscreteProblem
from ..scenario.settings import SolverSettings
from .checkpoint import CHECKPOINT_INTERVAL_S, Checkpoint, CheckpointError, RunRecord, SolverState, load_checkpoint, mesh_fingerprint
from .continuation import SolveOutput, SolverFailure, initial_state
from .factorization import FactorizationUnavailable, check_factorization
from .moves import MoveKind, MoveRecord, polish
from .pool import local_solves_in_processes, run_starts
from .report import StartReport, describe_degraded
from .restart import resume
from .starts import start_state, starts_to_run

__all__ = [
    "CHECKPOINT_INTERVAL_S",
    "Checkpoint",
    "CheckpointError",
    "MoveKind",
    "MoveRecord",
    "SolveOutput",
    "SolverFailure",
    "SolverState",
    "StartReport",
    "describe_degraded",
    "load_checkpoint",
    "solve_problem",
    "start_state",
]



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
    checkpoint_interval: float = CHECKPOINT_INTERVAL_S,
) -> tuple[SolveOutput, list[SolveOutput], dict[str, str]]:
    """Run every start (``starts``, default ``settings.starts``; those that would repeat
    another's path on this problem dropped, :func:`.starts.starts_to_run`) or resume from
    ``restart`` (:func:`.restart.resume`); then the moves from the best; return the best,
    all the finished ones, and the failure message of each start that broke down (the run
    fails only when every start does). ``coarse``: the coarser problem of the ``coarse``
    start (without it, that start is dropped, or is ``direct`` alone).

    The starts are independent and run in parallel processes (``workers``, default: one
    per start up to the number of CPUs; ``workers = 1`` runs them one after the other in
    this process, as in a daemonic process, which may not have children). Each start is
    deterministic, so the result does not depend on the scheduling. A checkpoint written
    to ``checkpoint_path`` holds the starts in progress and the finished ones: rewritten
    when a start ends, at the end of each of its stages, and after an outer iteration
    ``checkpoint_interval`` seconds or more after its last state was written (0: after
    every outer iteration). A run restarted from any checkpoint written ends as the
    uninterrupted one."""
    if starts is not None:
        settings = replace(settings, starts=tuple(starts))  # checked there, as every setting
    if settings.velocity_solver != "clarabel":
        try:  # an optional factorization that is not installed: say so before any start runs
            check_factorization(settings.interior_point.factorization)
        except FactorizationUnavailable as exc:
            raise SolverFailure(str(exc)) from None
    fingerprint = mesh_fingerprint(problem.mesh)
    q_path = tuple(settings.q_path)
    names = starts_to_run(settings.starts, problem, q_path, coarse)
    finished, plan = {}, {}
    if restart is not None:
        names, finished, plan = resume(restart, problem, settings, scenario_dict, fingerprint, names)
    for name in names:
        if name not in finished and name not in plan:
            plan[name] = start_state(name, initial_state(problem, settings), q_path)
    record = RunRecord(checkpoint_path, scenario_dict, fingerprint, plan, finished, progress)

    todo = [n for n in names if n in plan]
    # the moves' local solves of a round run as many at a time as the starts did (a sweep
    # sizes its workers by the starts), unless the settings say otherwise
    batch = settings.move_workers or workers or min(len(names), os.cpu_count() or 1) or 1
    workers = workers or min(len(todo), os.cpu_count() or 1) or 1
    every = None if checkpoint_path is None else checkpoint_interval
    run_starts(todo, problem, settings, plan, record.handle, coarse, workers, every)
    outputs = [record.finished[n] for n in names if n in record.finished]
    if not outputs:
        raise SolverFailure("; ".join(record.failures[n] for n in names if n in record.failures))
    best = min(outputs, key=lambda o: o.objective)
    if not any(o.moves for o in outputs):  # the moves, unless a restart found them made
        tagged = None if progress is None else (lambda rec, name=f"{best.name}+moves": progress({"start": name, **rec}))
        if batch > 1 and not multiprocessing.current_process().daemon:
            local = local_solves_in_processes(problem, settings, tagged)
        else:
            local, batch = None, 1
        polished, records = polish(problem, settings, best, progress=tagged, local_solves=local, batch=batch)
        if polished is not None:
            record.finish(polished)
            outputs.append(polished)
            best = polished
        elif records:  # tried, none lowered J: say so on the start they began from
            best = replace(best, moves=[r.to_dict() for r in records])
            record.finish(best)
            outputs = [record.finished[n] for n in names if n in record.finished]
    return best, outputs, record.failures
