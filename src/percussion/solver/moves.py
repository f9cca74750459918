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
import scipy.sparse as sp
from scipy.spatial import cKDTree
from threadpoolctl import threadpool_limits

from ..discrete import DiscreteProblem
from ..functional import Functional
from ..pieces import Fragment, find_fragments
from ..scenario.settings import SolverSettings
from .checkpoint import SolverState
from .continuation import SolveOutput, SolverFailure, initial_state, run_continuation

__all__ = ["MoveKind", "MoveRecord", "Mirror", "mirror_of", "polish", "rigidified"]

#: Relative tolerance of the mirror test of the problem: its matrices and vectors (of
#: their largest entry); node positions match to 1e3 times it of the mesh diameter.
MIRROR_TOLERANCE = 1e-9
#: How far from its own mirror image the best point may be (``U`` relative to its largest
#: entry, ``β`` absolute) for a move's mirror image to be taken as giving the same ``J``:
#: the falling bar's starts end symmetric to 8e-6 and 1.2e-3 at h̄/2, and their mirror
#: moves' ``J`` then differ by at most 1.7e-6 relative.
MIRROR_STATE_TOLERANCE = (1e-4, 1e-2)
#: A move's mirror image is not solved when the move raised ``J`` or lowered it by less
#: than this fraction of ``move_tolerance``: a margin over the mirror moves' difference.
MIRROR_MARGIN = 0.5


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


@dataclass(frozen=True)
class Mirror:
    """A reflection of the problem onto itself, ``x_axis ↦ 2 c − x_axis`` (``axis`` 0: about
    the vertical line ``x = c``, 1: about the horizontal one): ``nodes[i]`` is the image of
    node ``i``, ``cells[c]`` that of cell ``c``; a velocity maps as
    ``(S U)[node] = σ ⊙ U[nodes⁻¹]`` with ``σ`` = −1 on the reflected component."""

    axis: int
    nodes: np.ndarray  # (n,) image of each node
    cells: np.ndarray  # (m,) image of each cell

    def velocity(self, U: np.ndarray) -> np.ndarray:
        """The reflected nodal velocity ``(2n,)``."""
        nodal = U.reshape(-1, 2)
        out = np.empty_like(nodal)
        out[self.nodes] = nodal
        out[:, self.axis] *= -1.0
        return out.ravel()

    def nodal(self, beta: np.ndarray) -> np.ndarray:
        """The reflected nodal scalar ``(n,)``."""
        out = np.empty_like(beta)
        out[self.nodes] = beta
        return out

    def symmetric(self, U: np.ndarray, beta: np.ndarray, tolerance=MIRROR_STATE_TOLERANCE) -> bool:
        """Whether the state ``(U, β)`` is its own mirror image, to ``tolerance`` (``U``
        relative to its largest entry, ``β`` absolute)."""
        return (_close(self.velocity(U), U, tolerance[0])
                and float(np.abs(self.nodal(beta) - beta).max(initial=0.0)) <= tolerance[1])

    def piece(self, piece: Fragment, pieces: list[Fragment]) -> Fragment | None:
        """The piece of ``pieces`` that is the image of ``piece`` (``None``: none, or itself)."""
        image = np.sort(self.cells[piece.cells])
        for other in pieces:
            if other.id != piece.id and other.cells.size == image.size and np.array_equal(np.sort(other.cells), image):
                return other
        return None


def _close(a, b, tolerance: float) -> bool:
    """``max |a − b| ≤ tolerance · max(|a|, |b|)`` for arrays or sparse matrices."""
    if sp.issparse(a):
        a, b = a.tocsr(), b.tocsr()
        diff = abs(a - b).max() if (a - b).nnz else 0.0
        scale = max(abs(a).max() if a.nnz else 0.0, abs(b).max() if b.nnz else 0.0)
    else:
        diff = float(np.abs(a - b).max(initial=0.0))
        scale = max(float(np.abs(a).max(initial=0.0)), float(np.abs(b).max(initial=0.0)))
    return diff <= tolerance * scale


def _image_index(points: np.ndarray, images: np.ndarray, tolerance: float) -> np.ndarray | None:
    """For each row of ``images``, the row of ``points`` at the same place (``None`` where
    one has no partner within ``tolerance``)."""
    tree = cKDTree(points)
    distance, index = tree.query(images, distance_upper_bound=tolerance)
    if not np.all(np.isfinite(distance)):
        return None
    if np.unique(index).size != index.size:
        return None
    return index


def mirror_of(problem: DiscreteProblem) -> Mirror | None:
    """A reflection about the vertical or the horizontal mid-line of the bounding box that
    maps the discrete problem onto itself — its mesh, the matrices of ``J`` (velocity and
    damage masses, damage stiffness, contact mass, mean divergence), the load, the velocity
    and damage before, the clamped degrees of freedom and the contact rows — or ``None``.
    For such a problem the image of a stationary point is one with the same ``J``, and
    every step of the solver maps onto itself (up to rounding)."""
    mesh = problem.mesh
    if getattr(mesh, "dim", 2) != 2:
        return None
    lo, hi = mesh.bounding_box
    tol_x = MIRROR_TOLERANCE * max(mesh.diameter, 1e-300) * 1e3  # node positions: of the diameter
    for axis in (0, 1):
        reflected = mesh.nodes.copy()
        reflected[:, axis] = (lo[axis] + hi[axis]) - reflected[:, axis]
        index = _image_index(mesh.nodes, reflected, tol_x)  # nodes[index[i]] = image of node i
        if index is None:
            continue
        cent = mesh.cell_centroids.copy()
        cent[:, axis] = (lo[axis] + hi[axis]) - cent[:, axis]
        cells = _image_index(mesh.cell_centroids, cent, tol_x)
        if cells is None:
            continue
        mirror = Mirror(axis, index, cells)
        if _problem_invariant(problem, mirror):
            return mirror
    return None


def _problem_invariant(problem: DiscreteProblem, mirror: Mirror) -> bool:
    """Whether the problem's data map onto themselves under ``mirror``."""
    n = problem.mesh.n_nodes
    tol = MIRROR_TOLERANCE
    rows = np.arange(n)
    Pn = sp.csr_matrix((np.ones(n), (mirror.nodes, rows)), shape=(n, n))  # (Pn β)[image(i)] = β[i]
    sign = np.ones(2 * n)
    sign[mirror.axis :: 2] = -1.0
    dof_image = (2 * mirror.nodes[:, None] + np.arange(2)[None, :]).ravel()
    S = sp.csr_matrix((sign, (dof_image, np.arange(2 * n))), shape=(2 * n, 2 * n))
    m = problem.mesh.n_cells
    Pc = sp.csr_matrix((np.ones(m), (mirror.cells, np.arange(m))), shape=(m, m))
    checks = [
        (S @ problem.mass @ S.T, problem.mass),
        (S @ problem.contact_mass @ S.T, problem.contact_mass),
        (Pn @ problem.damage_mass @ Pn.T, problem.damage_mass),
        (Pn @ problem.damage_stiffness @ Pn.T, problem.damage_stiffness),
        (Pc @ problem.mean_divergence @ S.T, problem.mean_divergence),
        (S @ problem.external_load, problem.external_load),
        (S @ problem.U_before, problem.U_before),
        (Pn @ problem.beta_before, problem.beta_before),
    ]
    if not all(_close(a, b, tol) for a, b in checks):
        return False
    clamped = np.zeros(2 * n, dtype=bool)
    clamped[problem.clamped_dofs] = True
    if not np.array_equal(clamped[dof_image], clamped):
        return False
    # the contact rows: (node, normal) pairs map onto (image node, reflected normal) pairs
    normals = problem.contact_normals.copy()
    normals[:, mirror.axis] *= -1.0
    pairs = {(int(a), tuple(np.round(b, 9))) for a, b in zip(problem.contact_nodes, problem.contact_normals)}
    images = {(int(mirror.nodes[a]), tuple(np.round(b, 9))) for a, b in zip(problem.contact_nodes, normals)}
    return pairs == images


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


def _clearly_rejected(record: MoveRecord, settings: SolverSettings) -> bool:
    """The local solve of ``record`` ended, and raised ``J`` or lowered it by less than
    ``MIRROR_MARGIN · move_tolerance`` (relative)."""
    if record.objective is None or record.accepted:
        return False
    return record.objective >= record.objective_before - MIRROR_MARGIN * settings.move_tolerance * abs(record.objective_before)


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
    mirror = mirror_of(problem) if settings.move_mirror else None
    while len(records) < settings.moves:
        pieces, _ = find_fragments(problem.mesh, best.beta, best.U.reshape(-1, problem.dim), settings.move_threshold)
        trials = [
            (kind, group, floor)
            for kind, group in _candidates(pieces, settings.move_residual)
            for floor in settings.move_floors
        ]
        # the mirror image of each one-piece move, where the best point is symmetric
        images = {}
        if mirror is not None and mirror.symmetric(best.U, best.beta):
            images = {p.id: image.id for p in pieces if (image := mirror.piece(p, pieces)) is not None}
        done: dict[tuple[int, float], int] = {}  # (piece, floor) of this round's one-piece moves -> record
        accepted = None

        def twin_of(trial) -> int | None:
            """The record of the clearly rejected mirror image of ``trial``, if any."""
            kind, group, floor = trial
            twin = done.get((images.get(group[0].id, -1), floor)) if kind is MoveKind.RIGIDIFY else None
            return twin if twin is not None and _clearly_rejected(records[twin], settings) else None

        while trials and accepted is None and len(records) < settings.moves:
            twin = twin_of(trials[0])
            if twin is not None:
                # its mirror image was solved and clearly rejected: this one ends at the mirror
                # image of that end, with the same J, so it is rejected too
                (kind, group, floor), trials = trials[0], trials[1:]
                records.append(MoveRecord(round_, kind, (group[0].id,), floor, best.objective, records[twin].objective,
                                          False, 0, 0, 0.0, note=f"the mirror image of local solve {twin}: not solved"))
                done[(group[0].id, floor)] = len(records) - 1
                continue
            size = min(batch, settings.moves - len(records))
            chunk = []
            while trials and len(chunk) < size and (not chunk or twin_of(trials[0]) is None):
                chunk.append(trials.pop(0))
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
                if kind is MoveKind.RIGIDIFY:
                    done[(ids[0], floor)] = len(records) - 1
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
