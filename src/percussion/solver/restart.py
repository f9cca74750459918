"""A run restarted from a checkpoint: resumed exactly, or continued from its best state.

With the same scenario the run resumes exactly: the finished starts stay finished, the
starts in progress go on from their last state, and the run ends bit-for-bit as the
uninterrupted one. With a changed scenario (another ``q_path``, another material) the
saved ``(U, β)`` of lowest ``J`` — every saved state evaluated with the new problem's
functional at its final ``q`` — start one new run, ``"restart"``, along the part of the
new ``q_path`` below the ``q`` reached (at least its last ``q``).
"""

from __future__ import annotations

import json

import numpy as np

from ..discrete import DiscreteProblem
from ..functional import objective
from ..scenario.settings import SolverSettings
from .checkpoint import Checkpoint, CheckpointError, SolverState
from .continuation import SolveOutput

__all__ = ["continue_from", "resume"]


def _normalized(d):
    return json.loads(json.dumps(d)) if d is not None else None


def resume(restart: Checkpoint, problem: DiscreteProblem, settings: SolverSettings, scenario: dict | None,
           fingerprint: str, names: list[str]) -> tuple[list[str], dict[str, SolveOutput], dict[str, SolverState]]:
    """The starts to run (``names``, those of the settings), the finished ones and the
    states to go on from, for a run restarted from ``restart`` with the scenario
    ``scenario`` (``to_dict`` form) on the mesh of fingerprint ``fingerprint``.
    Raises :class:`CheckpointError` where the checkpoint is for another mesh."""
    saved = [(st.U, st.beta) for st in restart.running.values()]
    saved += [(r["U"], r["beta"]) for r in restart.finished.values()]
    for U, beta in saved:  # a nodal β and dim velocity components per node
        if U.shape != problem.U_before.shape:
            n, dim = np.size(beta), problem.mesh.dim
            saved_dim = U.size // max(n, 1)
            if saved_dim == dim:
                raise CheckpointError(f"the checkpoint is for {n} nodes, the mesh has {problem.n_nodes}")
            raise CheckpointError(f"the checkpoint is for a {saved_dim}-D mesh of {n} nodes, the scenario's mesh is "
                                  f"{dim}-D ({problem.n_nodes} nodes)")
    if restart.mesh is not None and restart.mesh != fingerprint:
        raise CheckpointError("the checkpoint was written for another mesh (same number of nodes, other nodes or cells)")
    if _normalized(restart.scenario) == _normalized(scenario):
        finished = {name: SolveOutput(**rec) for name, rec in restart.finished.items()}
        plan = dict(restart.running)
        names = names + [n for n in (*finished, *plan) if n not in names]  # e.g. an earlier "restart"
        return names, finished, plan
    return ["restart"], {}, {"restart": continue_from(restart, problem, settings)}


def continue_from(restart: Checkpoint, problem: DiscreteProblem, settings: SolverSettings) -> SolverState:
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
