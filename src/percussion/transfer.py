"""Transfer of nodal Q1 fields between meshes of the same body.

:func:`interpolate` evaluates a nodal field of one mesh at any points: for each point,
the cell that holds it and the reference coordinates ``(ξ, η)`` there (the bilinear map
``x(ξ, η) = Σ_a N_a(ξ, η) x_a`` inverted by Newton's method), then
``u(x) = Σ_a N_a(ξ, η) u_a`` with the shape functions of
:func:`percussion.operators.shape_functions`. On a hexahedral mesh the same with the
trilinear map ``x(ξ, η, ζ) = Σ_a N_a x_a`` and the eight shape functions
``N_a = (1 + ξ ξ_a)(1 + η η_a)(1 + ζ ζ_a)/8`` (:func:`~percussion.mesh.hex.trilinear_shape_functions`). A point outside every
cell (the nodes of a
finer mesh on a curved boundary lie outside the coarser polygon) takes the value at the
nearest point of the cell it is closest to in reference coordinates (``ξ, η`` clamped to
``[−1, 1]``). It is exact for fields that are Q1 on the source mesh, so it prolongs a
coarse solution onto a finer mesh (the ``coarse`` start of the solver) and restricts the
state before the collision onto the coarser one.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from .mesh import QuadMesh
from .mesh.hex import trilinear_shape_functions as trilinear
from .operators import shape_functions

__all__ = ["interpolate", "locate"]

_NEWTON_ITERATIONS = 12



def locate(mesh: QuadMesh, points: np.ndarray, clamp: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """``(cell (p,), xi (p, dim))``: the cell of ``mesh`` holding each point and the point's
    reference coordinates in it (clamped to ``[−1, 1]^dim`` for a point outside the mesh
    unless ``clamp`` is false: then a point is inside the mesh when ``max |ξ_i| ≤ 1``)."""
    points = np.asarray(points, dtype=float).reshape(-1, mesh.dim)
    X = mesh.nodes[mesh.cells]  # (m, 4, 2) or (m, 8, 3)
    centroids = X.mean(axis=1)
    radius = float(np.linalg.norm(X - centroids[:, None, :], axis=2).max())
    tree = cKDTree(centroids)
    # every cell whose centroid is within its circumradius (the largest) of the point
    near = tree.query_ball_point(points, r=radius * (1 + 1e-9))
    counts = np.fromiter((len(c) for c in near), dtype=np.int64, count=len(near))
    lonely = np.flatnonzero(counts == 0)
    if lonely.size:  # outside the mesh: the few nearest cells
        _, nearest = tree.query(points[lonely], k=min(4, mesh.n_cells))
        for i, cells in zip(lonely, np.atleast_2d(nearest)):
            near[i] = list(np.atleast_1d(cells))
        counts[lonely] = [len(near[i]) for i in lonely]
    point = np.repeat(np.arange(len(points)), counts)
    cell = np.concatenate([np.asarray(c, dtype=np.int64) for c in near]) if len(points) else np.zeros(0, np.int64)
    xi = _inverse_map(X[cell], points[point])
    outside = np.abs(xi).max(axis=1)
    # per point, the candidate cell with the smallest reference distance (inside: ≤ 1)
    order = np.lexsort((outside, point))
    first = np.ones(order.size, dtype=bool)
    first[1:] = point[order][1:] != point[order][:-1]
    best = order[first]
    return cell[best], np.clip(xi[best], -1.0, 1.0) if clamp else xi[best]


def interpolate(mesh: QuadMesh, values: np.ndarray, points: np.ndarray) -> np.ndarray:
    """The nodal field ``values (n, ...)`` of ``mesh`` at ``points (p, dim)``: ``(p, ...)``."""
    values = np.asarray(values, dtype=float)
    if values.shape[0] != mesh.n_nodes:
        raise ValueError(f"values must have one row per node ({mesh.n_nodes}), got {values.shape}")
    cell, xi = locate(mesh, points)
    N, _ = shape_functions(xi)  # (p, 4) or (p, 8)
    return np.einsum("pa,pa...->p...", N, values[mesh.cells[cell]])


def _inverse_map(X: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Reference coordinates of the points ``x (k, 2)`` in the cells of corners
    ``X (k, 4, 2)``, by Newton's method on ``Σ_a N_a(ξ) X_a = x`` from the cell centre
    (``(k, 3)`` in hexahedra ``(k, 8, 3)``: :func:`_inverse_trilinear`)."""
    if x.shape[1] == 3:
        return _inverse_trilinear(X, x)
    xi = np.zeros((len(x), 2))
    for _ in range(_NEWTON_ITERATIONS):
        N, dN = shape_functions(xi)
        r = np.einsum("ka,kai->ki", N, X) - x
        Jac = np.einsum("kai,kaj->kij", X, dN)  # dx_i/dξ_j
        det = Jac[:, 0, 0] * Jac[:, 1, 1] - Jac[:, 0, 1] * Jac[:, 1, 0]
        det = np.where(np.abs(det) > 0, det, 1.0)
        step = np.column_stack(
            [(Jac[:, 1, 1] * r[:, 0] - Jac[:, 0, 1] * r[:, 1]) / det, (-Jac[:, 1, 0] * r[:, 0] + Jac[:, 0, 0] * r[:, 1]) / det]
        )
        xi = np.clip(xi - step, -3.0, 3.0)  # far outside a cell the map is meaningless: keep ξ bounded
    return xi


def _inverse_trilinear(X: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Reference coordinates of the points ``x (k, 3)`` in the hexahedra of corners
    ``X (k, 8, 3)``: Newton's method on ``Σ_a N_a(ξ) X_a = x`` from the cell centre."""
    xi = np.zeros((len(x), 3))
    for _ in range(_NEWTON_ITERATIONS):
        N, dN = trilinear(xi)
        r = np.einsum("ka,kai->ki", N, X) - x
        Jac = np.einsum("kai,kaj->kij", X, dN)  # dx_i/dξ_j
        singular = np.abs(np.linalg.det(Jac)) <= 0
        Jac[singular] = np.eye(3)
        step = np.linalg.solve(Jac, r[..., None])[..., 0]
        xi = np.clip(xi - step, -3.0, 3.0)  # far outside a cell the map is meaningless: keep ξ bounded
    return xi
