"""The worker pool of the solver: starts (and the moves' local solves) run one per process.

The solver is numpy-bound Python: threads would share one interpreter lock, so work that
runs side by side runs in worker processes, forked where the platform allows it (the
problem is then shared, not pickled; :mod:`.processes`). A start reports through
``emit(kind, name, payload)``, in this process or from a worker through a queue:

* ``("state", name, SolverState)`` for the checkpoint, where one is written: after an
  outer iteration once ``every`` seconds have passed since the last state sent, and
  after the last outer iteration of each stage before the final one;
* ``("progress", name, record)`` for the progress display;
* ``("done", name, SolveOutput)`` or ``("failed", name, message)`` at its end;
* ``("error", name, traceback)`` — a defect in the worker (the parent raises it).

The parent process handles every event (it writes the checkpoint and the progress); the
result does not depend on the scheduling, since each start is deterministic.
"""

from __future__ import annotations

import copy
import multiprocessing
import os
import queue as queue_module
import signal
import time
import traceback
from typing import TYPE_CHECKING, Callable

from threadpoolctl import threadpool_limits

from ..discrete import DiscreteProblem
from ..scenario.settings import SolverSettings
from .checkpoint import SolverState
from .continuation import SolverFailure, run_continuation
from .factorization import resolve
from .kernel_sets import preload_kernels
from .processes import die_with_parent, fork_context
from .starts import Coarse

if TYPE_CHECKING:
    from .moves import LocalSolves

__all__ = ["local_solves_in_processes", "run_in_processes", "run_start", "run_starts"]

#: ``handle(kind, name, payload)``: the parent's handler of the starts' events.
Handler = Callable[[str, str, object], None]


def run_start(name: str, problem: DiscreteProblem, settings: SolverSettings, state: SolverState, emit: Handler,
              coarse: DiscreteProblem | None = None, every: float | None = None) -> None:
    """Run one start from ``state``, reporting through ``emit(kind, name, payload)``; a
    coarse start's state still to be prepared (``state.from_coarse``) is prepared from
    ``coarse`` first (:meth:`.starts.Coarse.prepare`). Its state is sent (a copy: the
    start goes on changing its own) after an outer iteration ``every`` seconds or more
    after the last one sent, and after the last outer iteration of each stage but the
    final one (whose end is the start's output, sent next); with
    ``every = None`` never (no checkpoint is written). BLAS runs on one thread: its
    products are small, and the result must not depend on the number of cores (a threaded
    BLAS sums in another order)."""
    sent = time.monotonic()

    def on_iteration(st: SolverState) -> None:
        nonlocal sent
        now = time.monotonic()
        # the final stage's end is sent as the start's output ("done") right after
        if (st.stage_done and st.stage < len(st.q_path) - 1) or now - sent >= every:
            sent = now
            emit("state", name, copy.deepcopy(st))

    try:
        with threadpool_limits(limits=1, user_api="blas"):
            if state.from_coarse:
                state = Coarse.prepare(problem, settings, state, coarse)
            out = run_continuation(
                problem,
                settings,
                state,
                name=name,
                on_iteration=None if every is None else on_iteration,
                progress=lambda record: emit("progress", name, record),
            )
    except SolverFailure as exc:
        if every is not None:  # its last outer iteration, for the checkpoint
            emit("state", name, copy.deepcopy(state))
        emit("failed", name, str(exc))
        return
    emit("done", name, out)


def run_starts(todo: list[str], problem: DiscreteProblem, settings: SolverSettings, plan: dict[str, SolverState],
               handle: Handler, coarse: DiscreteProblem | None, workers: int, every: float | None = None) -> None:
    """Run the starts ``todo`` from their states in ``plan``: one after the other in this
    process where ``workers`` is 1, where there is one start, or where this process is
    daemonic (a multiprocessing pool's worker, say, which may not start processes);
    otherwise one worker process each (:func:`run_in_processes`). ``every``: the seconds
    between the states each start sends (:func:`run_start`; ``None``: none)."""
    if workers == 1 or len(todo) <= 1 or multiprocessing.current_process().daemon:
        for name in todo:
            run_start(name, problem, settings, plan[name], handle, coarse, every)
    else:
        run_in_processes(todo, problem, settings, plan, handle, coarse, every)


def _worker(name: str, problem, settings: SolverSettings, state: SolverState, events, parent: int, coarse=None,
            every: float | None = None) -> None:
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
        run_start(name, problem, settings, state, emit, coarse, every)
    except BaseException:  # a defect: its traceback goes to the parent
        events.put(("error", name, traceback.format_exc()))


def run_in_processes(todo, problem, settings: SolverSettings, plan, handle: Handler, coarse=None,
                     every: float | None = None) -> None:
    """One worker process per start; this process handles their events until all end.
    The kernels (and MKL, where it is used) are loaded here first, so that the forked
    workers inherit them. On Ctrl-C (or any exception here) the workers are terminated:
    the checkpoint holds the last state each one reported."""
    ctx = fork_context()
    if ctx.get_start_method() == "fork" and settings.velocity_solver != "clarabel":
        ip = settings.interior_point
        preload_kernels(ip, 1 + problem.n_strain)  # once here, not once per worker (the cones' size)
        resolve(ip.factorization, problem.U_before.size, ip.pardiso_min_unknowns, problem.dim)  # MKL too, where it is used
    events = ctx.Queue()
    procs = {
        name: ctx.Process(
            target=_worker,
            args=(name, problem, settings, plan[name], events, os.getpid(), coarse if name == "coarse" else None, every),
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


def local_solves_in_processes(problem: DiscreteProblem, settings: SolverSettings, progress) -> LocalSolves:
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
            else:
                raise RuntimeError(f"local solve '{key}' crashed:\n{payload}")

        run_in_processes(keys, problem, settings, plan, handle)
        return [ends[key] for key in keys]

    return run
