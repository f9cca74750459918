"""Solver stage: alternate minimization of ``J`` from one or several starts.

The problem is non-convex, so the minimizer found depends on the path. Each *start* is
one run of :func:`run_continuation`:

* ``"continuation"`` — the paper's path: ``q`` from ``q_path[0]`` (2) down to the
  material's ``q``, each stage warm-started from the previous one;
* ``"direct"`` — straight at the material's ``q`` from ``U = U-``, ``β = β-``.

The start with the lowest ``J`` is the answer; every start's ``J`` is reported.
"""

from __future__ import annotations

import json
from dataclasses import asdict, replace
from typing import Callable

from ..discrete import DiscreteProblem
from .checkpoint import Checkpoint, CheckpointError, SolverState, load_checkpoint, save_checkpoint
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
) -> tuple[SolveOutput, list[SolveOutput]]:
    """Run every start (or resume from ``restart``); return the best and all of them.

    A checkpoint written to ``checkpoint_path`` after each outer iteration holds the
    start in progress and the finished ones. Restarting from it with the same scenario
    resumes exactly; with a changed scenario, the saved ``(U, β)`` start one new run
    along the part of the new ``q_path`` below the ``q`` reached (at least its last ``q``).
    """
    q_path = tuple(options.q_path)
    names = [s for s in dict.fromkeys(starts) if not (s == "direct" and len(q_path) == 1 and "continuation" in starts)]
    for s in names:
        _start_path(s, q_path)
    finished: dict[str, SolveOutput] = {}
    plan: list[tuple[str, SolverState]] = []

    if restart is not None:
        if restart.state.U.shape != problem.U_before.shape:
            raise CheckpointError(
                f"the checkpoint is for {restart.state.U.size // 2} nodes, the mesh has {problem.n_nodes}"
            )
        if _normalized(restart.scenario) == _normalized(scenario_dict):
            for name, rec in restart.finished.items():
                finished[name] = SolveOutput(**rec)
            plan.append((restart.start, restart.state))
            after = names[names.index(restart.start) + 1 :] if restart.start in names else []
            names = after
        else:
            reached = restart.state.q
            path = tuple(q for q in q_path if q < reached - 1e-12) or (q_path[-1],)
            state = SolverState(
                U=restart.state.U, beta=restart.state.beta, q_path=path, floor=restart.state.floor
            )
            plan.append(("restart", state))
            names = []
    plan += [(name, replace(initial_state(problem, options), q_path=_start_path(name, q_path))) for name in names]

    for name, state in plan:
        def save(st: SolverState, name=name) -> None:
            if checkpoint_path is not None:
                done = {k: asdict(v) for k, v in finished.items()}
                save_checkpoint(checkpoint_path, Checkpoint(name, st, done, scenario_dict))

        def report(record: dict, name=name) -> None:
            if progress is not None:
                progress({"start": name, **record})

        finished[name] = run_continuation(problem, options, state, name=name, on_iteration=save, progress=report)
        save(state)
    outputs = list(finished.values())
    best = min(outputs, key=lambda o: o.objective)
    return best, outputs
