"""Pieces: the connected parts of the sound cells of a damage field, and their rigid motions.

A cell is *sound* when the mean of β+ over its nodes (four in 2-D, eight in 3-D) exceeds
a threshold; the fragments are the connected components of the sound cells, two cells
being connected when they share an edge (2-D) or a face (3-D). Each fragment's velocity
U+ is fitted in the least-squares sense by a rigid motion with the Gauss rule of
:func:`percussion.operators.gauss_rule`: ``U(x) ≈ v + ω e_z × (x − x_c)`` with a scalar
``ω`` in 2-D, ``U(x) ≈ v + ω × (x − x_c)`` with a vector ``ω`` in 3-D.

It sits with the discrete operators, below the solver, because both the solver (its
non-local moves, :mod:`percussion.solver.moves`, set a deforming piece in rigid motion)
and the post-processing (the fragments reported after the collision) need it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .mesh import QuadMesh
from .operators import gauss_rule

__all__ = [
    "DEBRIS_AREA", "DEBRIS_CELLS", "Fragment", "cell_mean", "find_fragments", "is_debris", "rigid_fit", "rigid_velocity",
]

#: A piece of fewer cells (smaller than 3 × 3 elements), or of less than this fraction of
#: the body's area (its volume in 3-D), is mesh-scale debris: a cell or two cut out
#: between cracks, whose size is the mesh's, not a prediction of the model.
DEBRIS_CELLS = 9
DEBRIS_AREA = 0.01


def rigid_velocity(velocity, angular_velocity, centroid, x: np.ndarray) -> np.ndarray:
    """The rigid motion at the points ``x (k, dim)``: ``v + ω e_z × (x − x_c)`` in 2-D
    (``ω`` a number), ``v + ω × (x − x_c)`` in 3-D (``ω`` a 3-vector)."""
    x = np.asarray(x, dtype=float)
    d = x - np.asarray(centroid, dtype=float)
    v = np.asarray(velocity, dtype=float)
    if x.shape[1] == 3:
        return v[None, :] + np.cross(np.asarray(angular_velocity, dtype=float), d)
    return v[None, :] + float(angular_velocity) * np.column_stack([-d[:, 1], d[:, 0]])


@dataclass(frozen=True, eq=False)
class Fragment:
    """A connected piece of sound cells and its rigid motion: ``v + ω e_z × (x − centroid)``
    in 2-D (``angular_velocity`` a number), ``v + ω × (x − centroid)`` in 3-D
    (``angular_velocity`` a 3-vector).

    ``measure``: its area in 2-D, its volume in 3-D (``area`` and ``volume`` name it too).
    ``residual = ‖U+ − fit‖ / ‖U+‖`` in the measure-weighted L² norm over the fragment
    (0 when U+ ≡ 0 there).
    """

    id: int
    cells: np.ndarray
    measure: float
    centroid: np.ndarray
    velocity: np.ndarray
    angular_velocity: float | np.ndarray
    residual: float

    @property
    def dim(self) -> int:
        return int(np.size(self.centroid))

    @property
    def area(self) -> float:
        """The piece's area (2-D; in 3-D its volume, :attr:`measure`)."""
        return self.measure

    @property
    def volume(self) -> float:
        """The piece's volume (3-D; in 2-D its area per unit depth, :attr:`measure`)."""
        return self.measure

    def rigid_velocity(self, x: np.ndarray) -> np.ndarray:
        """The fitted rigid motion at the points ``x (k, dim)`` (:func:`rigid_velocity`)."""
        return rigid_velocity(self.velocity, self.angular_velocity, self.centroid, x)

    def to_dict(self) -> dict:
        """JSON-friendly summary (plain floats and lists): ``area`` and a number
        ``angular_velocity`` in 2-D, ``volume`` and a 3-vector ``angular_velocity`` in 3-D."""
        three = self.dim == 3
        return {
            "id": int(self.id),
            "n_cells": int(self.cells.size),
            "volume" if three else "area": float(self.measure),
            "centroid": [float(c) for c in self.centroid],
            "velocity": [float(c) for c in self.velocity],
            "angular_velocity": [float(c) for c in self.angular_velocity] if three else float(self.angular_velocity),
            "fit_residual": float(self.residual),
        }


def cell_mean(mesh: QuadMesh, nodal: np.ndarray) -> np.ndarray:
    """Mean of a nodal field over each cell's nodes, ``(m,)`` (or ``(m, k)``)."""
    nodal = np.asarray(nodal, dtype=float)
    if nodal.shape[0] != mesh.n_nodes:
        raise ValueError(f"nodal field has {nodal.shape[0]} values, the mesh has {mesh.n_nodes} nodes")
    return nodal[mesh.cells].mean(axis=1)


def rigid_fit(X: np.ndarray, U: np.ndarray, w: np.ndarray, label: np.ndarray, n: int):
    """Least-squares rigid motions of ``n`` groups of weighted points: ``X, U (k, dim)``,
    weights ``w (k,)``, the group ``label (k,)`` of each point. Returns ``(x_c (n, dim),
    v (n, dim), ω (n,) or (n, 3), residual (n,))``. With ``d = x − x_c`` and sums over a
    group's points weighted by ``w``:

        x_c = Σ x / Σ 1,   v = Σ U / Σ 1,
        2-D:  ω = Σ (d_x U_y − d_y U_x) / Σ |d|²,
        3-D:  I ω = Σ d × U,   I = Σ (|d|² 1 − d dᵀ) (the inertia tensor),

    (``v`` and ``ω`` decouple because ``Σ d = 0``), and ``residual = ‖U − fit‖ / ‖U‖``
    (0 where ``U ≡ 0``)."""
    dim = X.shape[1]

    def total(f: np.ndarray) -> np.ndarray:
        return np.bincount(label, w * f, minlength=n)

    W = total(np.ones_like(w))
    xc = np.column_stack([total(X[:, i]) for i in range(dim)]) / W[:, None]
    v = np.column_stack([total(U[:, i]) for i in range(dim)]) / W[:, None]
    d = X - xc[label]
    if dim == 2:
        omega = total(d[:, 0] * U[:, 1] - d[:, 1] * U[:, 0]) / total(d[:, 0] ** 2 + d[:, 1] ** 2)
        fit = omega[label, None] * np.column_stack([-d[:, 1], d[:, 0]])
    else:
        moment = np.column_stack([total(c) for c in np.cross(d, U).T])  # Σ d × U, (n, 3)
        dd = np.einsum("ki,kj->kij", d, d).reshape(-1, 9)
        inertia = -np.column_stack([total(dd[:, j]) for j in range(9)]).reshape(n, 3, 3)
        inertia += total(np.sum(d**2, axis=1))[:, None, None] * np.eye(3)
        omega = np.linalg.solve(inertia, moment[..., None])[..., 0]
        fit = np.cross(omega[label], d)
    r = U - v[label] - fit
    norm2 = total(np.sum(U**2, axis=1))
    res2 = total(np.sum(r**2, axis=1))
    residual = np.sqrt(np.divide(res2, norm2, out=np.zeros(n), where=norm2 > 0))
    return xc, v, omega, residual


def find_fragments(
    mesh: QuadMesh, beta_plus: np.ndarray, U_plus: np.ndarray, threshold: float = 0.5
) -> tuple[list[Fragment], np.ndarray]:
    """Fragments of the cells with ``cell_mean(β+) > threshold`` and their rigid fits
    (:func:`rigid_fit` at the Gauss points, weights ``w_g = det J``); ``U_plus`` is nodal,
    ``(n, dim)``.

    Returns the fragments, sorted by decreasing measure (area, volume in 3-D; ties:
    smallest cell index first) with ids ``0..n−1`` in that order, and ``fragment_id
    (m,)``: the id of each cell's fragment, −1 for broken cells.
    """
    beta_plus = np.asarray(beta_plus, dtype=float)
    U_plus = np.asarray(U_plus, dtype=float)
    dim = mesh.dim
    if beta_plus.shape != (mesh.n_nodes,):
        raise ValueError(f"beta_plus must have shape ({mesh.n_nodes},), got {beta_plus.shape}")
    if U_plus.shape != (mesh.n_nodes, dim):
        raise ValueError(f"U_plus must have shape ({mesh.n_nodes}, {dim}), got {U_plus.shape}")

    fragment_id, n = mesh.components(cell_mean(mesh, beta_plus) > threshold)
    if n == 0:
        return [], fragment_id
    sound = np.flatnonzero(fragment_id >= 0)
    label = fragment_id[sound]
    measure = np.bincount(label, mesh.cell_measures[sound], minlength=n)

    # Gauss-point positions, velocities and weights of the sound cells: (k, n_gauss, ...).
    rule = gauss_rule(mesh)
    n_gauss = rule.N.shape[0]
    X = rule.points[sound].reshape(-1, dim)
    U = np.einsum("ga,kai->kgi", rule.N, U_plus[mesh.cells[sound]]).reshape(-1, dim)
    w = rule.weights.reshape(-1, n_gauss)[sound].ravel()
    xc, v, omega, residual = rigid_fit(X, U, w, np.repeat(label, n_gauss), n)

    members = np.split(sound[np.argsort(label, kind="stable")], np.cumsum(np.bincount(label, minlength=n))[:-1])
    fragments = [
        Fragment(
            id=i,
            cells=members[i],
            measure=float(measure[i]),
            centroid=xc[i],
            velocity=v[i],
            angular_velocity=omega[i] if dim == 3 else float(omega[i]),
            residual=float(residual[i]),
        )
        for i in range(n)
    ]
    return fragments, fragment_id


def is_debris(fragment: Fragment, body_measure: float) -> bool:
    """The piece is mesh-scale debris: under :data:`DEBRIS_CELLS` cells or
    :data:`DEBRIS_AREA` of ``body_measure`` (the body's area, its volume in 3-D)."""
    return len(fragment.cells) < DEBRIS_CELLS or fragment.measure < DEBRIS_AREA * body_measure
