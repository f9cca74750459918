"""Discrete operators of the Q1–P0 discretization (paper section 4), in 2-D and 3-D.

The elements are defined here once (``post/`` uses them too): :data:`QUAD4`, the
bilinear quadrilateral with the 2×2 Gauss rule, and :data:`HEX8`, the trilinear
hexahedron with the 2×2×2 rule, each with its facet element (:data:`SEGMENT2`, the
2-node segment; :data:`FACE4`, the 4-node bilinear face with its own 2×2 rule);
:func:`element_of` picks the mesh's by ``mesh.dim``. Everything is assembled once,
vectorized over cells and Gauss points:

* velocity unknowns are nodal (Q1), interleaved: ``dof(node, comp) = dim·node + comp``;
* volume integrals use the element's Gauss rule; Gauss point ``g`` of cell ``c`` has the
  flat index ``n_gauss·c + g`` (point ``g`` at the reference corner ``g`` over ``√3``);
* the strain rate at a Gauss point is the vector ``[Exx, Eyy, √2 Exy]`` (2-D, plane
  strain) or ``[Exx, Eyy, Ezz, √2 Eyz, √2 Exz, √2 Exy]`` (3-D), so that ``||E||² = E:E`` is
  its Euclidean norm;
* the divergence constraint is imposed on the cell mean (P0 pressure).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .mesh.hex import HEX_CORNERS, trilinear_shape_functions

__all__ = [
    "Element",
    "FacetElement",
    "QUAD4",
    "HEX8",
    "SEGMENT2",
    "FACE4",
    "SHEAR_FACTOR",
    "element_of",
    "GaussRule",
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

#: the factor on the shear components of the strain vector (``SHEAR_FACTOR·Exy``, ...)
#: that makes ``||E||² = E:E`` its Euclidean norm, in both elements
SHEAR_FACTOR = np.sqrt(2.0)

_G = 1.0 / np.sqrt(3.0)  # the 2-point Gauss abscissa on [−1, 1] (weight 1)
_QUAD_CORNERS = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])


def _quad_shape_functions(xi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``N_a = (1+ξ ξ_a)(1+η η_a)/4`` at ``xi (k, 2)`` and their ``(ξ, η)``-gradients."""
    s = 1.0 + xi[:, None, 0] * _QUAD_CORNERS[None, :, 0]
    t = 1.0 + xi[:, None, 1] * _QUAD_CORNERS[None, :, 1]
    N = 0.25 * s * t
    dN = np.stack([0.25 * _QUAD_CORNERS[None, :, 0] * t, 0.25 * _QUAD_CORNERS[None, :, 1] * s], axis=-1)
    return N, dN  # (k, 4), (k, 4, 2)

@dataclass(frozen=True, eq=False)
class FacetElement:
    """The element of a boundary facet: ``n_nodes`` nodes (in the order of the mesh's
    boundary facets) on the reference ``[−1, 1]^(dim−1)``, its Gauss rule ``points``
    ``(k, dim−1)`` with ``weights`` ``(k,)`` (None: integrated in closed form, the straight
    segment)."""

    name: str
    n_nodes: int
    points: np.ndarray | None = None
    weights: np.ndarray | None = None

    def mass_local(self, nodes: np.ndarray, facets: np.ndarray) -> np.ndarray:
        """``(f, k, k)``: ``∫_f N_a N_b dΓ`` on each facet."""
        if self.points is None:  # the straight segment: ℓ/6 [[2,1],[1,2]]
            length = np.linalg.norm(nodes[facets[:, 1]] - nodes[facets[:, 0]], axis=1)
            return length[:, None, None] / 6.0 * np.array([[2.0, 1.0], [1.0, 2.0]])[None]
        N, da = self._at_points(nodes, facets)
        return np.einsum("fg,ga,gb->fab", da, N, N)

    def integral_local(self, nodes: np.ndarray, facets: np.ndarray) -> np.ndarray:
        """``(f, k)``: ``∫_f N_a dΓ`` on each facet."""
        if self.points is None:  # ℓ/2 per end
            length = np.linalg.norm(nodes[facets[:, 1]] - nodes[facets[:, 0]], axis=1)
            return np.repeat(0.5 * length[:, None], 2, axis=1)
        N, da = self._at_points(nodes, facets)
        return np.einsum("fg,ga->fa", da, N)

    def areas(self, nodes: np.ndarray, facets: np.ndarray) -> np.ndarray:
        """``(f,)``: the measure ``∫_f dΓ`` of each facet (length or area)."""
        return self.integral_local(nodes, facets).sum(axis=1)

    def _at_points(self, nodes, facets):
        """Shape values ``(k, 4)`` at the Gauss points and the weighted area elements
        ``w_g |∂x/∂s × ∂x/∂t|`` ``(f, k)`` of the bilinear face ``x(s, t) = Σ N_a x_a``."""
        N, dN = _quad_shape_functions(self.points)
        X = nodes[facets]  # (f, 4, 3)
        xs = np.einsum("fai,ga->fgi", X, dN[..., 0])
        xt = np.einsum("fai,ga->fgi", X, dN[..., 1])
        return N, self.weights[None, :] * np.linalg.norm(np.cross(xs, xt), axis=-1)


@dataclass(frozen=True, eq=False)
class Element:
    """A Q1 cell element: ``dim``, the reference ``corners`` ``(k, dim)`` of
    ``[−1, 1]^dim`` (local node ``a`` is corner ``a``), the Gauss ``points`` ``(n_gauss,
    dim)`` and ``weights``, the strain vector (its rows the pairs ``(i, j)`` of
    ``strain_pairs``: ``E_ii``, or ``shear_factor·E_ij`` for ``i ≠ j``) and its ``facet``
    element."""

    name: str
    dim: int
    corners: np.ndarray
    points: np.ndarray
    weights: np.ndarray
    strain_pairs: tuple[tuple[int, int], ...]
    facet: FacetElement
    shear_factor: float = SHEAR_FACTOR

    @property
    def n_nodes(self) -> int:
        """Nodes per cell (4 or 8)."""
        return self.corners.shape[0]

    @property
    def n_gauss(self) -> int:
        """Gauss points per cell (4 or 8)."""
        return self.points.shape[0]

    @property
    def n_strain(self) -> int:
        """Length of the strain vector (3 or 6); the cones have size ``1 + n_strain``."""
        return len(self.strain_pairs)

    @property
    def n_cell_dofs(self) -> int:
        """Velocity dofs per cell, ``dim · n_nodes`` (8 or 24)."""
        return self.dim * self.n_nodes

    def shape_functions(self, xi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Shape functions ``N (k, n_nodes)`` at reference points ``xi (k, dim)`` and their
        reference gradients ``dN (k, n_nodes, dim)``."""
        return _quad_shape_functions(xi) if self.dim == 2 else trilinear_shape_functions(xi)


#: the 2-node straight segment (the quadrilateral's edge), integrated in closed form
SEGMENT2 = FacetElement("segment2", 2)
#: the 4-node bilinear face (the hexahedron's), 2×2 Gauss on ``[−1, 1]²``
FACE4 = FacetElement("face4", 4, _G * _QUAD_CORNERS, np.ones(4))
#: the bilinear quadrilateral, 2×2 Gauss, strain ``[Exx, Eyy, √2 Exy]`` (plane strain)
QUAD4 = Element("quad4", 2, _QUAD_CORNERS, _G * _QUAD_CORNERS, np.ones(4), ((0, 0), (1, 1), (0, 1)), SEGMENT2)
#: the trilinear hexahedron (VTK order), 2×2×2 Gauss, strain
#: ``[Exx, Eyy, Ezz, √2 Eyz, √2 Exz, √2 Exy]``
HEX8 = Element(
    "hex8", 3, HEX_CORNERS, _G * HEX_CORNERS, np.ones(8), ((0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1)), FACE4
)
_ELEMENTS = {2: QUAD4, 3: HEX8}


def element_of(mesh) -> Element:
    """The cell element of ``mesh`` (by ``mesh.dim``): :data:`QUAD4` or :data:`HEX8`."""
    return _ELEMENTS[mesh.dim]


def shape_functions(xi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Shape functions at reference points ``xi (k, dim)`` and their reference gradients,
    ``N (k, n_nodes)``, ``dN (k, n_nodes, dim)``: the quadrilateral's
    ``N_a = (1+ξ ξ_a)(1+η η_a)/4`` for ``dim = 2`` (local node ``a`` the corner
    ``(ξ_a, η_a)``, counter-clockwise from ``(−1, −1)``), the hexahedron's for ``dim = 3``."""
    return _ELEMENTS[xi.shape[1]].shape_functions(xi)


@dataclass(frozen=True)
class GaussRule:
    """Gauss points of all cells of one ``element``: ``weights = w_ref · detJ``, ``N`` the
    shape values ``(n_gauss, n_nodes)`` [point, local node], ``grad`` the physical
    gradients ``(m, n_gauss, n_nodes, dim)`` [cell, point, local node, direction],
    ``points`` ``(m, n_gauss, dim)``."""

    weights: np.ndarray
    N: np.ndarray
    grad: np.ndarray
    points: np.ndarray
    cells: np.ndarray
    n_nodes: int
    element: Element

    @property
    def n_points(self) -> int:
        return self.weights.size

    @property
    def n_gauss(self) -> int:
        """Gauss points per cell."""
        return self.element.n_gauss

    @property
    def dim(self) -> int:
        return self.element.dim

    def interpolation(self) -> sp.csr_matrix:
        """``(n_points, n)`` matrix: nodal scalar field -> values at the Gauss points."""
        m, k = self.cells.shape
        ng = self.n_gauss
        rows = np.repeat(np.arange(ng * m), k)
        cols = np.repeat(self.cells, ng, axis=0).ravel()
        vals = np.tile(self.N.ravel(), m)
        return sp.csr_matrix((vals, (rows, cols)), shape=(ng * m, self.n_nodes))


def gauss_rule(mesh) -> GaussRule:
    """The element's Gauss rule on every cell of ``mesh`` (a ``QuadMesh`` or a ``HexMesh``)."""
    element = element_of(mesh)
    N, dN = element.shape_functions(element.points)
    X = mesh.nodes[mesh.cells]  # (m, nodes, dim)
    # J[c, g, i, j] = d x_i / d ξ_j
    J = np.einsum("cai,gaj->cgij", X, dN)
    if element.dim == 2:
        det = J[..., 0, 0] * J[..., 1, 1] - J[..., 0, 1] * J[..., 1, 0]
        inv = np.empty_like(J)
        inv[..., 0, 0] = J[..., 1, 1] / det
        inv[..., 1, 1] = J[..., 0, 0] / det
        inv[..., 0, 1] = -J[..., 0, 1] / det
        inv[..., 1, 0] = -J[..., 1, 0] / det
        weights = det.ravel()  # reference weights 1
    else:
        det = np.linalg.det(J)
        inv = np.linalg.inv(J)
        weights = (det * element.weights[None, :]).ravel()
    # dN/dx_i = dN/dξ_j (J^-1)_{j i}
    grad = np.einsum("gaj,cgji->cgai", dN, inv)
    points = np.einsum("ga,cai->cgi", N, X)
    return GaussRule(weights, N, grad, points, mesh.cells, mesh.n_nodes, element)


def scalar_mass(rule: GaussRule) -> sp.csr_matrix:
    """``M_ab = ∫ N_a N_b`` (consistent Q1 mass, exact on parallelograms and parallelepipeds)."""
    w = rule.weights.reshape(-1, rule.n_gauss)
    ke = np.einsum("cg,ga,gb->cab", w, rule.N, rule.N)
    return _assemble(rule.cells, ke, rule.n_nodes)


def vector_mass(rule: GaussRule) -> sp.csr_matrix:
    """``∫ U·V`` on interleaved velocity dofs: the scalar mass on each of the ``dim`` components."""
    return _interleave(scalar_mass(rule), rule.dim)


def stiffness(rule: GaussRule) -> sp.csr_matrix:
    """``K_ab = ∫ grad N_a · grad N_b`` (damage gradient term)."""
    w = rule.weights.reshape(-1, rule.n_gauss)
    ke = np.einsum("cg,cgai,cgbi->cab", w, rule.grad, rule.grad)
    return _assemble(rule.cells, ke, rule.n_nodes)


def cell_dofs(cells: np.ndarray, dim: int) -> np.ndarray:
    """``(m, dim·k)`` velocity dofs of each cell, ordered (local node, component)."""
    m, k = cells.shape
    return (dim * cells[:, :, None] + np.arange(dim)[None, None, :]).reshape(m, dim * k)


def strain_rate_local(rule: GaussRule) -> np.ndarray:
    """``(m, n_gauss, n_strain, dim·k)`` blocks of the strain-rate operator at Gauss point
    ``g`` of cell ``c`` from the cell's dofs :func:`cell_dofs`: row ``(i, i)`` of the
    element's ``strain_pairs`` is ``E_ii = ∂_i u_i``, row ``(i, j)`` is
    ``√2 E_ij = (∂_j u_i + ∂_i u_j)/√2``."""
    element = rule.element
    s = 1.0 / element.shear_factor  # E_ij = (∂_j u_i + ∂_i u_j)/2, times the shear factor
    grad = [rule.grad[..., i] for i in range(element.dim)]  # each (m, pts, nodes)
    zero = np.zeros_like(grad[0])
    rows = []
    for i, j in element.strain_pairs:
        comps = [zero] * element.dim
        if i == j:
            comps[i] = grad[i]
        else:
            comps[i], comps[j] = s * grad[j], s * grad[i]
        rows.append(np.stack(comps, axis=-1))
    vals = np.stack(rows, axis=2)  # values[c, g, k, a, comp]
    return vals.reshape(*vals.shape[:3], element.n_cell_dofs)


def strain_rate(rule: GaussRule) -> sp.csr_matrix:
    """``(n_strain n_points, dim n)`` operator ``U -> E(U)`` (the strain vector of
    :func:`strain_rate_local`) at every Gauss point (row ``n_strain p + k`` for component
    ``k`` of point ``p``). ``E(U) = sym grad U``."""
    m = rule.cells.shape[0]
    ng, ns = rule.n_gauss, rule.element.n_strain
    vals = strain_rate_local(rule)
    rows = np.broadcast_to(
        (ns * np.arange(ng * m).reshape(m, ng)[:, :, None, None] + np.arange(ns)[None, None, :, None]),
        vals.shape,
    )
    cols = np.broadcast_to(cell_dofs(rule.cells, rule.dim)[:, None, None, :], vals.shape)
    B = sp.csr_matrix((vals.ravel(), (rows.ravel(), cols.ravel())), shape=(ng * ns * m, rule.dim * rule.n_nodes))
    B.eliminate_zeros()
    return B


def mean_divergence_local(rule: GaussRule) -> np.ndarray:
    """``(m, dim·k)``: the cell-mean divergence ``(1/|K|) ∫_K div U`` from the cell's dofs."""
    m = rule.cells.shape[0]
    w = rule.weights.reshape(m, rule.n_gauss)
    measure = w.sum(axis=1)
    return (np.einsum("cg,cgai->cai", w, rule.grad) / measure[:, None, None]).reshape(m, rule.element.n_cell_dofs)


def mean_divergence(rule: GaussRule) -> sp.csr_matrix:
    """``(m, dim n)`` operator ``U -> (1/|K|) ∫_K div U`` (one value per cell, P0)."""
    m = rule.cells.shape[0]
    nd = rule.element.n_cell_dofs
    rows = np.repeat(np.arange(m), nd)
    cols = cell_dofs(rule.cells, rule.dim).ravel()
    return sp.csr_matrix((mean_divergence_local(rule).ravel(), (rows, cols)), shape=(m, rule.dim * rule.n_nodes))


def _facet_element(facets: np.ndarray) -> FacetElement:
    """The facet element of ``facets (f, k)``: the 2-node segment or the 4-node face."""
    return SEGMENT2 if facets.shape[1] == 2 else FACE4


def facet_mass_local(nodes: np.ndarray, facets: np.ndarray) -> np.ndarray:
    """``(f, k, k)``: ``∫_f N_a N_b`` on each facet: ``ℓ/6 [[2,1],[1,2]]`` on a 2-node
    segment; on a 4-node bilinear face the 2×2 Gauss rule with the area element
    ``|∂x/∂s × ∂x/∂t|`` (exact on a planar face, ``A/36 [[4,2,1,2], ...]`` on a
    parallelogram; a warped face's area element is not polynomial, so there it is the
    rule's approximation)."""
    return _facet_element(facets).mass_local(nodes, facets)


def facet_mass(nodes: np.ndarray, facets: np.ndarray, n_nodes: int) -> sp.csr_matrix:
    """Scalar boundary mass ``∫_Γ N_a N_b`` on the given facets (:func:`facet_mass_local`)."""
    if len(facets) == 0:
        return sp.csr_matrix((n_nodes, n_nodes))
    return _assemble(facets, facet_mass_local(nodes, facets), n_nodes)


def boundary_facets(mesh) -> tuple[np.ndarray, np.ndarray]:
    """``(facets (f, k), cell (f,))``: each boundary facet (as ``mesh.boundary_facets``: in
    2-D the edges with the body on their left, in 3-D the 4-node faces counter-clockwise
    seen from outside) and the cell it belongs to."""
    if mesh.dim == 3:
        index = mesh.boundary_facet_index
        return mesh.boundary_facets, index // mesh.faces.shape[1]
    e = mesh.edges.reshape(-1, 2)
    key = np.sort(e, axis=1)
    _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    on = np.flatnonzero(counts[inverse.ravel()] == 1)
    return e[on], on // mesh.edges.shape[1]


def facet_load(nodes: np.ndarray, facets: np.ndarray, traction, n_nodes: int) -> np.ndarray:
    """Interleaved nodal vector ``∫_Γ P·N_a`` for a uniform ``P`` (``dim`` components) on
    the facets (``ℓ/2`` per node of a segment; ``∫_f N_a`` by the face's rule on a face)."""
    P = np.asarray(traction, float)
    F = np.zeros((n_nodes, P.size))
    if len(facets):
        if facets.shape[1] == 2:
            length = np.linalg.norm(nodes[facets[:, 1]] - nodes[facets[:, 0]], axis=1)
            for end in (0, 1):
                np.add.at(F, facets[:, end], 0.5 * length[:, None] * P[None, :])
        else:
            share = _facet_element(facets).integral_local(nodes, facets)  # (f, k)
            np.add.at(F, facets.ravel(), share.ravel()[:, None] * P[None, :])
    return F.ravel()


def _assemble(conn: np.ndarray, ke: np.ndarray, n: int) -> sp.csr_matrix:
    k = conn.shape[1]
    rows = np.repeat(conn, k, axis=1).ravel()
    cols = np.tile(conn, (1, k)).ravel()
    return sp.csr_matrix((ke.ravel(), (rows, cols)), shape=(n, n))


def _interleave(A: sp.spmatrix, dim: int) -> sp.csr_matrix:
    """Scalar operator -> the same operator on each of ``dim`` interleaved components."""
    return sp.kron(A, sp.identity(dim), format="csr")
