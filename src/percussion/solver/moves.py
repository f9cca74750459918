"""Non-local moves from the best point: a basin-hopping polish with a fixed budget.

Why a local method stops short: for ``r < 1`` the concave term ``(2λ/r)||e||^r`` of
``J`` (paper eq. 15) has an infinite slope at ``e = 0``. Whatever moves rigidly is
stationary with respect to small changes, and whatever *deforms* is held there by the
tangent of the concave term, which the outer iteration never lets go of: a piece of
sound material that bends (a span of the falling bar, say) stays bent at a stationary
point whose ``J`` a rigid motion of that piece, with the deformation moved into its
cracks, would lower. The KKT residual rightly accepts both.

The move that finds the lower point, **rigidify**: replace ``U`` on a deforming piece
(:func:`percussion.pieces.find_fragments` of the present ``β``; deforming when the
residual of its rigid fit exceeds ``move_residual``) by its least-squares rigid motion
``v + ω e_z × (x − x_c)`` — all the deforming pieces at once first, then each alone —
and solve locally from there: the outer iteration at the final ``q`` from that ``U`` and
the present ``β``, the tangent floor started again at each of ``move_floors`` in turn
(a larger floor lets the rigid zones of the new ``U`` move again; the floor falls to
``floor_min`` as in any start). The first local solve that lowers ``J`` by more than
``move_tolerance`` (relative) is accepted and a new round starts from it; the polish
ends when a round accepts nothing, or when ``moves`` local solves have been made.

The local solves of a round run in batches, each batch in parallel worker processes
(``move_workers``, by default as many as the starts): of a batch, the first that is
accepted wins and the later ones are dropped unrecorded, so the moves made and the result
are those of one local solve at a time, whatever the batch size.

Every local solve is a plain run of :func:`run_continuation`, so ``J`` never rises
beyond the floor's slack within it and its end is a stationary point checked by the
same KKT residual; an accepted move only ever lowers ``J``. The polish is
deterministic: the same best point gives the same moves and the same result.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from enum import Enum
from typing import Callable

import numpy as np
from threadpoolctl import threadpool_limits

from ..discrete import DiscreteProblem
from ..functional import Functional
from ..pieces import Fragment, find_fragments
from ..scenario.settings import SolverSettings
from .checkpoint import SolverState
from .continuation import SolveOutput, SolverFailure, initial_state, run_continuation

__all__ = ["MoveKind", "MoveRecord", "polish", "rigidified"]


class MoveKind(Enum):
    """What a move changes before its local solve."""

    RIGIDIFY_ALL = "rigidify all deforming pieces"
    RIGIDIFY = "rigidify one piece"


@dataclass(frozen=True)
class MoveRecord:
    """One local solve of the polish: the move, where it went, whether it was kept."""

    round: int
    kind: MoveKind
    pieces: tuple[int, ...]  # ids of the pieces moved (find_fragments' numbering at that round)
    floor: float  # the tangent floor the local solve started from (V/h̄)
    objective_before: float
    objective: float | None  # None: the local solve broke down
    accepted: bool
    outer_iterations: int
    conic_iterations: int
    wall_time_s: float
    note: str = ""

    def to_dict(self) -> dict:
        return {
            "round": self.round,
            "kind": self.kind.value,
            "pieces": list(self.pieces),
            "floor": self.floor,
            "objective_before": self.objective_before,
            "objective": self.objective,
            "relative_change": None
            if self.objective is None
            else (self.objective - self.objective_before) / abs(self.objective_before),
            "accepted": self.accepted,
            "outer_iterations": self.outer_iterations,
            "conic_iterations": self.conic_iterations,
            "wall_time_s": self.wall_time_s,
            "note": self.note,
        }


def rigidified(problem: DiscreteProblem, U: np.ndarray, pieces: list[Fragment]) -> np.ndarray:
    """``U (dim n,)`` with the nodes of every piece of ``pieces`` set to its rigid fit
    ``v + ω e_z × (x − x_c)`` (3-D: ``v + ω × (x − x_c)``, ``ω`` a 3-vector; clamped degrees
    of freedom kept at zero)."""
    mesh = problem.mesh
    nodal = U.reshape(-1, problem.dim).copy()
    for piece in pieces:
        nodes = np.unique(mesh.cells[piece.cells].ravel())
        d = mesh.nodes[nodes] - piece.centroid
        if problem.dim == 3:
            nodal[nodes] = piece.velocity[None, :] + np.cross(np.asarray(piece.angular_velocity, float)[None, :], d)
        else:
            nodal[nodes] = piece.velocity[None, :] + piece.angular_velocity * np.column_stack([-d[:, 1], d[:, 0]])
    out = nodal.ravel()
    out[problem.clamped_dofs] = 0.0
    return out


def _candidates(pieces: list[Fragment], residual: float) -> list[tuple[MoveKind, list[Fragment]]]:
    """The moves of a round, in the order tried: all deforming pieces, then each alone."""
    deforming = [p for p in pieces if p.residual > residual]
    moves = [(MoveKind.RIGIDIFY_ALL, deforming)] if len(deforming) > 1 else []
    return moves + [(MoveKind.RIGIDIFY, [p]) for p in deforming]


#: Runs local solves, each a ``(name, state)`` pair, the first of them the polish's
#: local solve number ``first``, and returns for each its end or its failure's message,
#: in the order given (in parallel processes where it can).
LocalSolves = Callable[[list[tuple[str, SolverState]], int], list["SolveOutput | str"]]


def serial_local_solves(problem: DiscreteProblem, settings: SolverSettings, progress=None) -> LocalSolves:
    """Local solves one after the other in this process; ``progress`` receives their
    iteration records tagged with ``"move"``, the number of the local solve."""

    def run(jobs, first):
        out = []
        for index, (name, state) in enumerate(jobs, start=first):
            tagged = None if progress is None else (lambda rec, i=index: progress({"move": i, **rec}))
            try:
                with threadpool_limits(limits=1, user_api="blas"):
                    out.append(run_continuation(problem, settings, state, name=name, progress=tagged))
            except SolverFailure as exc:
                out.append(str(exc))
        return out

    return run


def polish(
    problem: DiscreteProblem,
    settings: SolverSettings,
    start: SolveOutput,
    progress: Callable[[dict], None] | None = None,
    local_solves: LocalSolves | None = None,
    batch: int = 1,
) -> tuple[SolveOutput | None, list[MoveRecord]]:
    """The moves from ``start`` (the best start's end) and every local solve made.

    The first is ``None`` when no move lowered ``J``, otherwise a :class:`SolveOutput`
    named ``"<start>+moves"`` whose ``history`` is the start's followed by the accepted
    local solves' and whose ``moves`` lists every local solve (:class:`MoveRecord` as
    dicts). ``progress`` receives the local solves' iteration records, tagged with
    ``"move"`` (the index of the local solve).

    ``local_solves`` runs ``batch`` local solves of a round at a time (default:
    :func:`serial_local_solves`, with ``progress``); the first of a batch that lowers
    ``J`` is accepted and the later ones are dropped unrecorded, so the moves made, their
    records and the result are those of the one-at-a-time polish whatever ``batch`` is."""
    if settings.moves <= 0 or not Functional.has_concave_term(problem.material):  # without a concave term nothing sticks
        return None, []
    t0 = time.perf_counter()
    q = start.q
    name = f"{start.name}+moves"
    best: SolveOutput = start
    history = list(start.history)
    records: list[MoveRecord] = []
    round_ = 0
    batch = max(1, int(batch))
    run = local_solves or serial_local_solves(problem, settings, progress)
    while len(records) < settings.moves:
        pieces, _ = find_fragments(problem.mesh, best.beta, best.U.reshape(-1, problem.dim), settings.move_threshold)
        trials = [
            (kind, group, floor)
            for kind, group in _candidates(pieces, settings.move_residual)
            for floor in settings.move_floors
        ]
        accepted = None
        while trials and accepted is None and len(records) < settings.moves:
            size = min(batch, settings.moves - len(records))
            chunk, trials = trials[:size], trials[size:]
            jobs = [
                (name, replace(initial_state(problem, settings), U=rigidified(problem, best.U, group), beta=best.beta.copy(),
                               q_path=(q,), floor=floor))
                for kind, group, floor in chunk
            ]
            t = time.perf_counter()
            ends = run(jobs, len(records))
            elapsed = time.perf_counter() - t
            for (kind, group, floor), out in zip(chunk, ends):
                ids = tuple(p.id for p in group)
                if isinstance(out, str):
                    records.append(MoveRecord(round_, kind, ids, floor, best.objective, None, False, 0, 0, elapsed, note=out))
                    continue
                gain = out.objective < best.objective - settings.move_tolerance * abs(best.objective)
                records.append(
                    MoveRecord(round_, kind, ids, floor, best.objective, out.objective, gain,
                               out.iterations, out.conic_iterations, out.wall_time_s)
                )
                if gain:
                    accepted = replace(out, name=name)
                    break
        if accepted is None:
            break
        history += [{"move": len(records) - 1, **h} for h in accepted.history]
        best = accepted
        round_ += 1
    if best is start:
        return None, records
    polished = replace(
        best,
        name=name,
        iterations=start.iterations + sum(r.outer_iterations for r in records),
        conic_iterations=start.conic_iterations + sum(r.conic_iterations for r in records),
        wall_time_s=start.wall_time_s + (time.perf_counter() - t0),
        history=history,
        moves=[r.to_dict() for r in records],
    )
    return polished, records
