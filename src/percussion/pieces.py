"""Pieces: the connected parts of the sound cells of a damage field, and their rigid motions.

A cell is *sound* when the mean of β+ over its four nodes exceeds a threshold; the
fragments are the connected components of the sound cells, two cells being connected
when they share an edge. Each fragment's velocity U+ is fitted in the least-squares
sense by a rigid motion ``U(x) ≈ v + ω e_z × (x − x_c)`` with the 2×2 Gauss rule of
:func:`percussion.operators.gauss_rule`.

It sits with the discrete operators, below the solver, because both the solver (its
non-local moves, :mod:`percussion.solver.moves`, set a deforming piece in rigid motion)
and the post-processing (the fragments reported after the collision) need it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .mesh import QuadMesh
from .operators import gauss_rule

__all__ = ["DEBRIS_AREA", "DEBRIS_CELLS", "Fragment", "cell_mean", "find_fragments", "is_debris"]

#: A piece of fewer cells (smaller than 3 × 3 elements), or of less than this fraction of
#: the body's area, is mesh-scale debris: a cell or two cut out between cracks, whose size
#: is the mesh's, not a prediction of the model.
DEBRIS_CELLS = 9
DEBRIS_AREA = 0.01


@dataclass(frozen=True, eq=False)
class Fragment:
    """A connected piece of sound cells and its rigid motion ``v + ω e_z × (x − centroid)``.

    ``residual = ‖U+ − fit‖ / ‖U+‖`` in the area-weighted L² norm over the fragment
    (0 when U+ ≡ 0 there).
    """

    id: int
    cells: np.ndarray
    area: float
    centroid: np.ndarray
    velocity: np.ndarray
    angular_velocity: float
    residual: float

    def to_dict(self) -> dict:
        """JSON-friendly summary (plain floats and lists)."""
        return {
            "id": int(self.id),
            "n_cells": int(self.cells.size),
            "area": float(self.area),
            "centroid": [float(c) for c in self.centroid],
            "velocity": [float(c) for c in self.velocity],
            "angular_velocity": float(self.angular_velocity),
            "fit_residual": float(self.residual),
        }


def cell_mean(mesh: QuadMesh, nodal: np.ndarray) -> np.ndarray:
    """Mean of a nodal field over each cell's four nodes, ``(m,)`` (or ``(m, k)``)."""
    nodal = np.asarray(nodal, dtype=float)
    if nodal.shape[0] != mesh.n_nodes:
        raise ValueError(f"nodal field has {nodal.shape[0]} values, the mesh has {mesh.n_nodes} nodes")
    return nodal[mesh.cells].mean(axis=1)


def find_fragments(
    mesh: QuadMesh, beta_plus: np.ndarray, U_plus: np.ndarray, threshold: float = 0.5
) -> tuple[list[Fragment], np.ndarray]:
    """Fragments of the cells with ``cell_mean(β+) > threshold`` and their rigid fits.

    Returns the fragments, sorted by decreasing area (ties: smallest cell index first)
    with ids ``0..n−1`` in that order, and ``fragment_id (m,)``: the id of each cell's
    fragment, −1 for broken cells. With Gauss points ``x_g``, weights ``w_g = det J``
    and ``d = x_g − x_c``:

        x_c = Σ w x / Σ w,   v = Σ w U / Σ w,   ω = Σ w (d_x U_y − d_y U_x) / Σ w |d|².
    """
    beta_plus = np.asarray(beta_plus, dtype=float)
    U_plus = np.asarray(U_plus, dtype=float)
    if beta_plus.shape != (mesh.n_nodes,):
        raise ValueError(f"beta_plus must have shape ({mesh.n_nodes},), got {beta_plus.shape}")
    if U_plus.shape != (mesh.n_nodes, 2):
        raise ValueError(f"U_plus must have shape ({mesh.n_nodes}, 2), got {U_plus.shape}")

    fragment_id, n = mesh.components(cell_mean(mesh, beta_plus) > threshold)
    if n == 0:
        return [], fragment_id
    sound = np.flatnonzero(fragment_id >= 0)
    label = fragment_id[sound]
    area = np.bincount(label, mesh.cell_areas[sound], minlength=n)

    # Gauss-point positions, velocities and weights of the sound cells: (k, 4, ...).
    rule = gauss_rule(mesh)
    X = rule.points[sound].reshape(-1, 2)
    U = np.einsum("ga,kai->kgi", rule.N, U_plus[mesh.cells[sound]]).reshape(-1, 2)
    w = rule.weights.reshape(-1, 4)[sound].ravel()
    g = np.repeat(label, 4)

    def total(f: np.ndarray) -> np.ndarray:
        return np.bincount(g, w * f, minlength=n)

    W = total(np.ones_like(w))
    xc = np.column_stack([total(X[:, 0]), total(X[:, 1])]) / W[:, None]
    v = np.column_stack([total(U[:, 0]), total(U[:, 1])]) / W[:, None]
    d = X - xc[g]
    omega = total(d[:, 0] * U[:, 1] - d[:, 1] * U[:, 0]) / total(d[:, 0] ** 2 + d[:, 1] ** 2)
    r = U - v[g] - omega[g, None] * np.column_stack([-d[:, 1], d[:, 0]])
    norm2 = total(np.sum(U**2, axis=1))
    res2 = total(np.sum(r**2, axis=1))
    residual = np.sqrt(np.divide(res2, norm2, out=np.zeros(n), where=norm2 > 0))

    members = np.split(sound[np.argsort(label, kind="stable")], np.cumsum(np.bincount(label, minlength=n))[:-1])
    fragments = [
        Fragment(
            id=i,
            cells=members[i],
            area=float(area[i]),
            centroid=xc[i],
            velocity=v[i],
            angular_velocity=float(omega[i]),
            residual=float(residual[i]),
        )
        for i in range(n)
    ]
    return fragments, fragment_id


def is_debris(fragment: Fragment, body_area: float) -> bool:
    """The piece is mesh-scale debris: under :data:`DEBRIS_CELLS` cells or
    :data:`DEBRIS_AREA` of ``body_area``."""
    return len(fragment.cells) < DEBRIS_CELLS or fragment.area < DEBRIS_AREA * body_area
