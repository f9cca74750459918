"""Discrete operators of the Q1–P0 discretization (paper section 4).

The Q1 element is defined here once: its shape functions :func:`shape_functions` and
the 2×2 Gauss rule :func:`gauss_rule` (``post/`` uses them too). Everything is assembled once, vectorized over cells and Gauss points:

* velocity unknowns are nodal (Q1), interleaved: ``dof(node, comp) = 2 node + comp``;
* volume integrals use the 2×2 Gauss rule; Gauss point ``g`` of cell ``c`` has the flat
  index ``4 c + g``;
* the strain rate at a Gauss point is the vector ``[Exx, Eyy, √2 Exy]`` so that
  ``||E||² = Exx² + Eyy² + 2 Exy²`` (plane strain) is its Euclidean norm;
* the divergence constraint is imposed on the cell mean (P0 pressure).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .mesh import QuadMesh

__all__ = [
    "GaussRule",
    "N_STRAIN",
    "SHEAR_FACTOR",
    "gauss_rule",
    "shape_functions",
    "scalar_mass",
    "vector_mass",
    "stiffness",
    "cell_dofs",
    "strain_rate",
    "strain_rate_local",
    "mean_divergence",
    "mean_divergence_local",
    "facet_mass",
    "facet_mass_local",
    "facet_load",
    "boundary_facets",
]

#: the plane-strain strain vector ``[Exx, Eyy, SHEAR_FACTOR·Exy]`` of this element: its
#: length and the factor on the shear that make ``||E||² = E:E`` its Euclidean norm (the
#: terms of ``J`` read both from the operators, not from here)
N_STRAIN = 3
SHEAR_FACTOR = np.sqrt(2.0)

_REF = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
_G = 1.0 / np.sqrt(3.0)
_GAUSS = np.array([[-_G, -_G], [_G, -_G], [_G, _G], [-_G, _G]])


def shape_functions(xi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bilinear shape functions ``N_a = (1+ξ ξ_a)(1+η η_a)/4`` at reference points
    ``xi (k, 2)`` of ``[−1, 1]²`` and their ``(ξ, η)``-gradients: ``N (k, 4)``,
    ``dN (k, 4, 2)``; local node ``a`` is the corner ``(ξ_a, η_a)`` of ``_REF``
    (counter-clockwise from ``(−1, −1)``)."""
    s = 1.0 + xi[:, None, 0] * _REF[None, :, 0]
    t = 1.0 + xi[:, None, 1] * _REF[None, :, 1]
    N = 0.25 * s * t
    dN = np.stack([0.25 * _REF[None, :, 0] * t, 0.25 * _REF[None, :, 1] * s], axis=-1)
    return N, dN  # (ng, 4), (ng, 4, 2)


@dataclass(frozen=True)
class GaussRule:
    """Gauss points of all cells: ``weights = detJ`` (ref. weights are 1), ``N`` the
    shape values ``(4,4)`` [point, local node], ``grad`` the physical gradients
    ``(m, 4, 4, 2)`` [cell, point, local node, x/y], ``points`` ``(m, 4, 2)``."""

    weights: np.ndarray
    N: np.ndarray
    grad: np.ndarray
    points: np.ndarray
    cells: np.ndarray
    n_nodes: int

    @property
    def n_points(self) -> int:
        return self.weights.size

    def interpolation(self) -> sp.csr_matrix:
        """``(4m, n)`` matrix: nodal scalar field -> values at the Gauss points."""
        m = self.cells.shape[0]
        rows = np.repeat(np.arange(4 * m), 4)
        cols = np.repeat(self.cells, 4, axis=0).ravel()
        vals = np.tile(self.N.ravel(), m)
        return sp.csr_matrix((vals, (rows, cols)), shape=(4 * m, self.n_nodes))


def gauss_rule(mesh: QuadMesh) -> GaussRule:
    N, dN = shape_functions(_GAUSS)
    X = mesh.nodes[mesh.cells]  # (m, 4 nodes, 2)
    # J[c, g, i, j] = d x_i / d ξ_j
    J = np.einsum("cai,gaj->cgij", X, dN)
    det = J[..., 0, 0] * J[..., 1, 1] - J[..., 0, 1] * J[..., 1, 0]
    inv = np.empty_like(J)
    inv[..., 0, 0] = J[..., 1, 1] / det
    inv[..., 1, 1] = J[..., 0, 0] / det
    inv[..., 0, 1] = -J[..., 0, 1] / det
    inv[..., 1, 0] = -J[..., 1, 0] / det
    # dN/dx_i = dN/dξ_j (J^-1)_{j i}
    grad = np.einsum("gaj,cgji->cgai", dN, inv)
    points = np.einsum("ga,cai->cgi", N, X)
    return GaussRule(det.ravel(), N, grad, points, mesh.cells, mesh.n_nodes)


def scalar_mass(rule: GaussRule) -> sp.csr_matrix:
    """``M_ab = ∫ N_a N_b`` (consistent Q1 mass, exact on parallelograms)."""
    w = rule.weights.reshape(-1, 4)
    ke = np.einsum("cg,ga,gb->cab", w, rule.N, rule.N)
    return _assemble(rule.cells, ke, rule.n_nodes)


def vector_mass(rule: GaussRule) -> sp.csr_matrix:
    """``∫ U·V`` on interleaved 2-D velocity dofs: the scalar mass on each component."""
    return _interleave(scalar_mass(rule))


def stiffness(rule: GaussRule) -> sp.csr_matrix:
    """``K_ab = ∫ grad N_a · grad N_b`` (damage gradient term)."""
    w = rule.weights.reshape(-1, 4)
    ke = np.einsum("cg,cgai,cgbi->cab", w, rule.grad, rule.grad)
    return _assemble(rule.cells, ke, rule.n_nodes)


def cell_dofs(cells: np.ndarray) -> np.ndarray:
    """``(m, 8)`` velocity dofs of each cell, ordered (local node, component)."""
    return (2 * cells[:, :, None] + np.arange(2)[None, None, :]).reshape(cells.shape[0], 8)


def strain_rate_local(rule: GaussRule) -> np.ndarray:
    """``(m, 4, 3, 8)`` blocks of the strain-rate operator: ``[Exx, Eyy, √2 Exy]`` at Gauss
    point ``g`` of cell ``c`` from the cell's dofs :func:`cell_dofs`."""
    gx = rule.grad[..., 0]  # (m, 4 pts, 4 nodes)
    gy = rule.grad[..., 1]
    s = 1.0 / SHEAR_FACTOR  # E_xy = (∂x u_y + ∂y u_x)/2, times the shear factor
    zero = np.zeros_like(gx)
    # values[c, g, k, a, comp]
    vals = np.stack(
        [
            np.stack([gx, zero], axis=-1),
            np.stack([zero, gy], axis=-1),
            np.stack([s * gy, s * gx], axis=-1),
        ],
        axis=2,
    )
    return vals.reshape(*vals.shape[:3], 8)


def strain_rate(rule: GaussRule) -> sp.csr_matrix:
    """``(3 n_points, 2 n)`` operator ``U -> [Exx, Eyy, √2 Exy]`` at every Gauss point
    (row ``3 p + k`` for component ``k`` of point ``p``). ``E(U) = sym grad U``."""
    m = rule.cells.shape[0]
    vals = strain_rate_local(rule)
    rows = np.broadcast_to(
        (N_STRAIN * np.arange(4 * m).reshape(m, 4)[:, :, None, None] + np.arange(N_STRAIN)[None, None, :, None]),
        vals.shape,
    )
    cols = np.broadcast_to(cell_dofs(rule.cells)[:, None, None, :], vals.shape)
    B = sp.csr_matrix((vals.ravel(), (rows.ravel(), cols.ravel())), shape=(4 * N_STRAIN * m, 2 * rule.n_nodes))
    B.eliminate_zeros()
    return B


def mean_divergence_local(rule: GaussRule) -> np.ndarray:
    """``(m, 8)``: the cell-mean divergence ``(1/|K|) ∫_K div U`` from the cell's dofs."""
    m = rule.cells.shape[0]
    w = rule.weights.reshape(m, 4)
    area = w.sum(axis=1)
    return (np.einsum("cg,cgai->cai", w, rule.grad) / area[:, None, None]).reshape(m, 8)


def mean_divergence(rule: GaussRule) -> sp.csr_matrix:
    """``(m, 2n)`` operator ``U -> (1/|K|) ∫_K div U`` (one value per cell, P0)."""
    m = rule.cells.shape[0]
    rows = np.repeat(np.arange(m), 8)
    cols = cell_dofs(rule.cells).ravel()
    return sp.csr_matrix((mean_divergence_local(rule).ravel(), (rows, cols)), shape=(m, 2 * rule.n_nodes))


def facet_mass_local(nodes: np.ndarray, facets: np.ndarray) -> np.ndarray:
    """``(f, 2, 2)``: ``∫_f N_a N_b`` on each 2-node facet, ``ℓ/6 [[2,1],[1,2]]``."""
    length = np.linalg.norm(nodes[facets[:, 1]] - nodes[facets[:, 0]], axis=1)
    return length[:, None, None] / 6.0 * np.array([[2.0, 1.0], [1.0, 2.0]])[None]


def facet_mass(nodes: np.ndarray, facets: np.ndarray, n_nodes: int) -> sp.csr_matrix:
    """Scalar boundary mass ``∫_Γ N_a N_b`` on the given 2-node facets (:func:`facet_mass_local`)."""
    if len(facets) == 0:
        return sp.csr_matrix((n_nodes, n_nodes))
    return _assemble(facets, facet_mass_local(nodes, facets), n_nodes)


def boundary_facets(mesh: QuadMesh) -> tuple[np.ndarray, np.ndarray]:
    """``(facets (f, 2), cell (f,))``: each boundary edge (as ``mesh.boundary_facets``,
    the body on its left) and the cell it belongs to."""
    e = mesh.edges.reshape(-1, 2)
    key = np.sort(e, axis=1)
    _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    on = np.flatnonzero(counts[inverse.ravel()] == 1)
    return e[on], on // mesh.edges.shape[1]


def facet_load(nodes: np.ndarray, facets: np.ndarray, traction, n_nodes: int) -> np.ndarray:
    """Interleaved nodal vector ``∫_Γ P·N_a`` for a uniform ``P`` on the facets (``ℓ/2`` per node)."""
    F = np.zeros((n_nodes, 2))
    if len(facets):
        length = np.linalg.norm(nodes[facets[:, 1]] - nodes[facets[:, 0]], axis=1)
        for end in (0, 1):
            np.add.at(F, facets[:, end], 0.5 * length[:, None] * np.asarray(traction, float)[None, :])
    return F.ravel()


def _assemble(conn: np.ndarray, ke: np.ndarray, n: int) -> sp.csr_matrix:
    k = conn.shape[1]
    rows = np.repeat(conn, k, axis=1).ravel()
    cols = np.tile(conn, (1, k)).ravel()
    return sp.csr_matrix((ke.ravel(), (rows, cols)), shape=(n, n))


def _interleave(A: sp.spmatrix) -> sp.csr_matrix:
    """Scalar operator -> the same operator on each of two interleaved components."""
    return sp.kron(A, sp.identity(2), format="csr")
