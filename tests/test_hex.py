"""The 3-D discretization (Q1 hexahedra, 2×2×2 Gauss, P0 pressure) against independent truth.

* The operators on one non-affine hexahedron (the trilinear map ``φ(ξ) = p + Aξ + b1 ξη +
  b2 ηζ + b3 ξζ + c ξηζ``, so that its Jacobian is known in closed form), on a distorted
  box mesh and on a parallelepiped: volumes and moments against the 3-point
  Gauss–Legendre rule applied to ``det ∂φ/∂ξ`` written out here (exact to degree 5: it
  shares nothing with the element's 2-point rule), the strain rate of a linear field at
  every Gauss point (the six rows in their order, the √2 on the shears), its mean
  divergence, the Dirichlet energy of a linear scalar, the facet mass and load on planar
  faces against the polygon's own area and moments.
* The discrete problem on a box: a clamp of one component, a contact on a polygon face
  (the contact mass integrates ``λn`` and ``λt`` over the face), the percussion's total,
  the rigid velocity before ``v + ω × (x − x_c)``.
* ``J`` at a uniform velocity change against closed forms; the strain-rate and damage
  terms on distorted (non-affine) hexahedra against closed forms.
* Plane strain: a 2-D problem and that of its prism (:func:`percussion.mesh.prism.prism`,
  one and two layers) at the same in-plane fields with ``U_z = 0``: every term of ``J``,
  its ``U``- and ``β``-derivatives (summed up the prism) and its energy equal ``depth ×``
  the 2-D ones, and the strain-rate norms are the same at the Gauss points above each
  other. (The terms' derivatives against finite differences in 3-D: ``test_terms``, on the
  prism.)
* The prism's numbering, and the solver end to end (Clarabel's velocity step) on a prism:
  its ``J`` and ``U+`` are the 2-D ones carried up.

Mutations checked (each made in a scratch copy of ``src/``, the named tests seen to fail):
``HEX8`` strain pairs ``(1, 2)`` ↔ ``(0, 2)``: test_strain_rate_*; ``HEX8`` shear factor
2 (``E_ij/2`` on the shear rows): test_strain_rate_*, test_plane_strain_* (its ``√2 Exy``
row); the face rule's area element ``|x_s × x_t|²``: test_face_mass_*, test_facet_load_*,
test_a_warped_face_*, test_contact_*, test_the_percussion_*, test_J_at_*,
test_plane_strain_*; ``velocity_before`` with ``d × ω``: test_velocity_before_*,
test_plane_strain_*; a clamp's components ignored: test_clamp_*,
test_plane_strain_the_prism_*; the boundary faces' cells ``// 8``: test_boundary_facets_*,
test_plane_strain_every_energy_* (the contact heat per cell); ``λn`` and ``λt`` swapped
in the contact block: test_contact_*, test_J_at_*; the Norton–Hoff factor ``2.1μ/q``:
test_the_strain_rate_and_damage_terms_*.
"""

from dataclasses import replace

import numpy as np
import pytest

from hex_cases import discretize3d, prism_scenario
from test_functional import CELLS, NODES, SCENARIO, polygon_moments
from percussion import functional as F
from percussion import operators as op
from percussion.discrete import discretize
from percussion.mesh import HexMesh, MeshError, box, from_arrays, rectangle
from percussion.mesh.hex import HEX_CORNERS
from percussion.mesh.prism import extrude_nodal, extrude_velocity, prism
from percussion.scenario import ScenarioError
from percussion.scenario.model import Before, Clamp, Obstacle, Percussion

# ------------------------------------------------------------------ one non-affine hexahedron
P0 = np.array([0.31, -0.17, 0.53])
A_MAP = np.array([[1.13, 0.21, -0.07], [0.09, 0.87, 0.15], [-0.11, 0.06, 1.41]])
B1, B2, B3 = np.array([0.07, -0.05, 0.03]), np.array([-0.04, 0.06, 0.08]), np.array([0.05, 0.02, -0.06])
C_MAP = np.array([0.03, -0.04, 0.05])


def phi(xi):
    """The trilinear map of the reference cube onto the distorted hexahedron, ``(k, 3)``."""
    x, y, z = xi[:, 0:1], xi[:, 1:2], xi[:, 2:3]
    return P0 + xi @ A_MAP.T + B1 * x * y + B2 * y * z + B3 * x * z + C_MAP * x * y * z


def jacobian_det(xi):
    """``det ∂φ/∂ξ`` from the map's own derivatives."""
    x, y, z = xi[:, 0:1], xi[:, 1:2], xi[:, 2:3]
    dx = A_MAP[:, 0] + B1 * y + B3 * z + C_MAP * y * z
    dy = A_MAP[:, 1] + B1 * x + B2 * z + C_MAP * x * z
    dz = A_MAP[:, 2] + B2 * y + B3 * x + C_MAP * x * y
    return np.einsum("ki,ki->k", dx, np.cross(dy, dz))


def legendre3(f):
    """``∫_{[−1,1]³} f(ξ) dξ`` by the 3×3×3 Gauss–Legendre rule (exact to degree 5 each way)."""
    t, w = np.polynomial.legendre.leggauss(3)
    xi = np.stack(np.meshgrid(t, t, t, indexing="ij"), axis=-1).reshape(-1, 3)
    W = np.einsum("i,j,k->ijk", w, w, w).ravel()
    return float(W @ f(xi))


def one_hex():
    return HexMesh(phi(HEX_CORNERS), np.arange(8)[None, :])


def distorted_box():
    """A 3 × 2 × 2 box mesh of [0, 3.3] × [0, 2.2] × [0, 1.9] with its interior nodes moved."""
    m = box((3.3, 2.2, 1.9), (3, 2, 2))
    nodes = m.nodes.copy()
    interior = np.setdiff1d(np.arange(m.n_nodes), m.boundary_nodes)
    nodes[interior] += np.random.default_rng(0).uniform(-0.15, 0.15, size=(interior.size, 3))
    return HexMesh(nodes, m.cells)


SHEAR = np.array([[0.0, 0.41, 0.0], [0.0, 0.0, 0.0], [0.23, -0.19, 0.0]])  # x += 0.41 y, z += 0.23 x − 0.19 y


def parallelepiped():
    """The 2 × 3 × 2 box mesh of [0, 2.6] × [0, 1.7] × [0, 1.3] sheared by ``I + SHEAR``: affine."""
    m = box((2.6, 1.7, 1.3), (2, 3, 2))
    return HexMesh(m.nodes @ (np.eye(3) + SHEAR).T, m.cells)


MESHES = {"one hex": one_hex, "distorted box": distorted_box, "parallelepiped": parallelepiped}


@pytest.fixture(params=list(MESHES))
def mesh(request):
    return MESHES[request.param]()


G = np.array([[0.3, 0.2, -0.7], [-0.1, 0.5, 0.45], [0.65, -0.35, -0.25]])  # every entry different


def linear_field(X, G, c=(0.0, 0.0, 0.0)):
    """``U(x) = c + G x`` interleaved: its strain rate is ``sym G`` everywhere."""
    return (np.asarray(c) + X @ np.asarray(G).T).ravel()


def test_the_hex_rule_and_its_element():
    e = op.HEX8
    assert (e.dim, e.n_nodes, e.n_gauss, e.n_strain, e.n_cell_dofs) == (3, 8, 8, 6, 24)
    assert e.facet is op.FACE4 and op.QUAD4.facet is op.SEGMENT2
    assert (op.QUAD4.n_strain, op.QUAD4.n_gauss) == (3, 4)
    np.testing.assert_allclose(np.abs(e.points), 1 / np.sqrt(3.0))
    N, dN = e.shape_functions(e.corners)
    np.testing.assert_array_equal(N, np.eye(8))  # nodal: local node a is the corner a
    N, dN = e.shape_functions(e.points)
    np.testing.assert_allclose(N.sum(axis=1), 1.0, rtol=1e-15)
    np.testing.assert_allclose(dN.sum(axis=1), 0.0, atol=1e-15)


def test_volume_and_first_moments_of_the_non_affine_hex():
    """``Σ w_g = ∫ det J`` and ``∫ x`` by the mass matrix (``x det J`` is cubic in each
    reference coordinate: the 2-point rule is exact) against the 3-point Legendre rule."""
    m = one_hex()
    rule = op.gauss_rule(m)
    volume = legendre3(jacobian_det)
    assert rule.weights.sum() == pytest.approx(volume, rel=1e-14)
    assert m.cell_volumes[0] == pytest.approx(volume, rel=1e-14)
    M = op.scalar_mass(rule)
    one = np.ones(8)
    assert one @ M @ one == pytest.approx(volume, rel=1e-14)
    for i in range(3):
        moment = legendre3(lambda xi: phi(xi)[:, i] * jacobian_det(xi))
        assert m.nodes[:, i] @ M @ one == pytest.approx(moment, rel=1e-13)
        np.testing.assert_allclose(rule.points.reshape(-1, 3)[:, i] @ rule.weights, moment, rtol=1e-13)


def test_second_moments_by_the_mass_matrix_on_the_parallelepiped():
    """``∫ xy``, ``∫ z²`` (exact on an affine cell): the sheared box's from the box's by the map."""
    m = parallelepiped()
    M = op.scalar_mass(op.gauss_rule(m))
    # ∫ over the sheared body = ∫ over the box of the mapped integrand, det = 1 (SHEAR has no diagonal)
    L = np.array([2.6, 1.7, 1.3])
    second = np.diag(L**2 / 3) + np.outer(L, L) / 4 - np.diag(L**2 / 4)  # ∫_box x xᵀ / |box|
    S = (np.eye(3) + SHEAR) @ second @ (np.eye(3) + SHEAR).T * L.prod()
    x, y, z = m.nodes.T
    assert x @ M @ y == pytest.approx(S[0, 1], rel=1e-13)
    assert z @ M @ z == pytest.approx(S[2, 2], rel=1e-13)
    assert y @ M @ z == pytest.approx(S[1, 2], rel=1e-13)
    ex = np.tile([1.0, 0.0, 0.0], m.n_nodes)
    assert ex @ op.vector_mass(op.gauss_rule(m)) @ ex == pytest.approx(L.prod(), rel=1e-13)


def test_gauss_weights_sum_to_cell_volumes(mesh):
    rule = op.gauss_rule(mesh)
    assert rule.weights.shape == (8 * mesh.n_cells,) and rule.grad.shape == (mesh.n_cells, 8, 8, 3)
    np.testing.assert_allclose(rule.weights.reshape(-1, 8).sum(axis=1), mesh.cell_volumes, rtol=1e-13)


def test_strain_rate_of_a_linear_field_is_exact_at_every_gauss_point(mesh):
    rule = op.gauss_rule(mesh)
    B = op.strain_rate(rule)
    assert B.shape == (6 * 8 * mesh.n_cells, 3 * mesh.n_nodes)
    E = (B @ linear_field(mesh.nodes, G, (1.0, -2.0, 0.5))).reshape(-1, 6)
    s = np.sqrt(2.0) / 2
    expected = [G[0, 0], G[1, 1], G[2, 2], s * (G[1, 2] + G[2, 1]), s * (G[0, 2] + G[2, 0]), s * (G[0, 1] + G[1, 0])]
    np.testing.assert_allclose(E, np.broadcast_to(expected, E.shape), atol=1e-13)
    sym = 0.5 * (G + G.T)
    np.testing.assert_allclose(np.sum(E**2, axis=1), np.sum(sym * sym), rtol=1e-12)  # ||E||² = E:E
    # the local blocks are the same operator on the cells' dofs
    local = op.strain_rate_local(rule)
    U = linear_field(mesh.nodes, G)
    dofs = op.cell_dofs(mesh.cells, 3)
    np.testing.assert_allclose(np.einsum("cgkd,cd->cgk", local, U[dofs]).reshape(-1, 6), (B @ U).reshape(-1, 6), atol=1e-13)


def test_a_rigid_motion_has_no_strain_rate_and_no_divergence(mesh):
    W = np.array([[0.0, -0.3, 0.7], [0.3, 0.0, -1.1], [-0.7, 1.1, 0.0]])
    rule = op.gauss_rule(mesh)
    U = linear_field(mesh.nodes, W, (5.0, 1.0, -2.0))
    assert np.abs(op.strain_rate(rule) @ U).max() < 1e-12
    assert np.abs(op.mean_divergence(rule) @ U).max() < 1e-12


def test_mean_divergence_of_a_linear_field(mesh):
    D = op.mean_divergence(op.gauss_rule(mesh))
    assert D.shape == (mesh.n_cells, 3 * mesh.n_nodes)
    np.testing.assert_allclose(D @ linear_field(mesh.nodes, G, (0.3, 0.1, 0.2)), np.trace(G), atol=1e-13)


def test_stiffness_annihilates_constants_and_gives_the_dirichlet_energy(mesh):
    """``K 1 = 0``; ``aᵀ x`` linear: ``∫ |grad|² = |a|² |Ω|`` (``det J`` alone: exact)."""
    K = op.stiffness(op.gauss_rule(mesh))
    assert np.abs(K @ np.ones(mesh.n_nodes)).max() < 1e-12
    a = np.array([1.0, -2.0, 3.0])
    f = mesh.nodes @ a
    assert f @ K @ f == pytest.approx(14.0 * mesh.cell_volumes.sum(), rel=1e-12)


def test_interpolation_of_a_linear_field_at_the_gauss_points(mesh):
    rule = op.gauss_rule(mesh)
    a = np.array([0.7, -1.3, 2.1])
    np.testing.assert_allclose(rule.interpolation() @ (mesh.nodes @ a + 0.4), rule.points.reshape(-1, 3) @ a + 0.4,
                               rtol=1e-13, atol=1e-14)


def test_boundary_facets_are_the_outward_faces_of_their_cells():
    m = distorted_box()
    facets, cells = op.boundary_facets(m)
    assert facets.shape == (2 * (3 * 2 + 2 * 2 + 3 * 2), 4)
    for f, c in zip(facets, cells):
        assert set(f) <= set(m.cells[c])
    X = m.nodes[facets]
    normal = np.cross(X[:, 2] - X[:, 0], X[:, 3] - X[:, 1])  # outward by the right-hand rule
    out = X.mean(axis=1) - m.cell_centroids[cells]
    assert np.all(np.einsum("fi,fi->f", normal, out) > 0)


# ------------------------------------------------------------------ facets
ROTATION = np.linalg.qr(np.array([[0.3, -1.2, 0.5], [0.8, 0.4, -0.7], [0.2, 0.9, 1.1]]))[0]
SHIFT = np.array([1.3, -0.4, 2.2])


def planar_face(corners2d):
    """A 2-D counter-clockwise quadrilateral placed in 3-D by ``ROTATION`` and ``SHIFT``."""
    P = np.column_stack([corners2d, np.zeros(4)])
    return P @ ROTATION.T + SHIFT


def test_face_mass_of_a_parallelogram():
    e1, e2 = np.array([1.7, 0.3, -0.4]), np.array([-0.2, 0.9, 0.6])
    p = np.array([0.5, 0.1, -0.3])
    nodes = np.array([p, p + e1, p + e1 + e2, p + e2])
    M = op.facet_mass_local(nodes, np.arange(4)[None, :])[0]
    area = np.linalg.norm(np.cross(e1, e2))
    expected = area / 36 * np.array([[4, 2, 1, 2], [2, 4, 2, 1], [1, 2, 4, 2], [2, 1, 2, 4]])
    np.testing.assert_allclose(M, expected, rtol=1e-13)
    assert M.sum() == pytest.approx(area, rel=1e-14)


def test_face_mass_of_a_planar_trapezoid_against_its_polygon():
    """``∫ 1``, ``∫ k·x`` and ``∫ (k·x)²`` on a general planar quadrilateral (the integrand
    is cubic each way: exact) against its area and moments (shoelace-type formulas)."""
    Q = np.array([[0.0, 0.0], [2.3, 0.2], [1.9, 1.4], [0.3, 1.1]])
    nodes = planar_face(Q)
    M = op.facet_mass(nodes, np.arange(4)[None, :], 4).toarray()
    area, centroid, second = polygon_moments(Q)
    one = np.ones(4)
    assert one @ M @ one == pytest.approx(area, rel=1e-13)
    k = np.array([0.6, -1.1, 0.8])
    f = nodes @ k
    kt, kc = (ROTATION.T @ k)[:2], k @ SHIFT
    assert f @ M @ one == pytest.approx(area * (kt @ centroid + kc), rel=1e-13)
    expected = kt @ second @ kt + 2 * kc * area * (kt @ centroid) + kc**2 * area
    assert f @ M @ f == pytest.approx(expected, rel=1e-13)


def test_facet_load_total_and_share():
    Q = np.array([[0.0, 0.0], [2.3, 0.2], [1.9, 1.4], [0.3, 1.1]])
    nodes = planar_face(Q)
    P = np.array([0.61, -2.3, 0.4])
    F = op.facet_load(nodes, np.arange(4)[None, :], P, 4).reshape(-1, 3)
    area = polygon_moments(Q)[0]
    np.testing.assert_allclose(F.sum(axis=0), P * area, rtol=1e-13)
    # ∫ N_a = the rows of the face mass
    M = op.facet_mass_local(nodes, np.arange(4)[None, :])[0]
    np.testing.assert_allclose(F, M.sum(axis=1)[:, None] * P[None, :], rtol=1e-13)
    # a parallelogram: a quarter each
    e1, e2 = np.array([1.7, 0.3, -0.4]), np.array([-0.2, 0.9, 0.6])
    para = np.array([np.zeros(3), e1, e1 + e2, e2])
    F = op.facet_load(para, np.arange(4)[None, :], P, 4).reshape(-1, 3)
    np.testing.assert_allclose(F, np.broadcast_to(P * np.linalg.norm(np.cross(e1, e2)) / 4, (4, 3)), rtol=1e-13)


def test_a_warped_face_mass_is_symmetric_positive_and_its_rows_the_load():
    nodes = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.2], [1.1, 1.0, -0.1], [0.0, 0.9, 0.3]])
    M = op.facet_mass_local(nodes, np.arange(4)[None, :])[0]
    np.testing.assert_allclose(M, M.T, rtol=1e-15)
    assert np.linalg.eigvalsh(M).min() > 0
    # the area of the bilinear face by a fine rule (its area element is not polynomial)
    t, w = np.polynomial.legendre.leggauss(12)
    s, r = np.meshgrid(t, t, indexing="ij")
    N, dN = op.QUAD4.shape_functions(np.column_stack([s.ravel(), r.ravel()]))
    xs, xt = dN[..., 0] @ nodes, dN[..., 1] @ nodes
    area = np.outer(w, w).ravel() @ np.linalg.norm(np.cross(xs, xt), axis=1)
    assert M.sum() == pytest.approx(area, rel=1e-3)


# ------------------------------------------------------------------ the discrete problem on a box
L3 = np.array([4.3, 2.1, 3.7])
DIVISIONS = (4, 2, 3)
RHO, MU, LAM, R, Q, C, K, W = 2.3e-3, 37.0, 5.3, 0.37, 1.3, 11.0, 0.7, 2.9
LAMBDA_N, LAMBDA_T = 0.83, 0.29
V_BEFORE, OMEGA = np.array([3.1, -7.3, 1.1]), np.array([0.2, -0.1, 0.3])
IMPULSE = np.array([0.61, -2.3, 0.4])
X_HALF = L3[0] / 2  # the obstacle under x ≤ X_HALF, the percussion on top over x ≥ X_HALF


def face(axis, value, lo=(0.0, 0.0), hi=None):
    """The rectangle ``x_axis = value`` over ``[lo, hi]`` of the other two coordinates (in order)."""
    others = [a for a in range(3) if a != axis]
    hi = [L3[a] for a in others] if hi is None else hi
    corners = [(lo[0], lo[1]), (hi[0], lo[1]), (hi[0], hi[1]), (lo[0], hi[1])]
    out = []
    for u, v in corners:
        p = [0.0, 0.0, 0.0]
        p[axis], p[others[0]], p[others[1]] = value, u, v
        out.append(tuple(p))
    return tuple(out)


def box_scenario(**before):
    sc = prism_scenario({**SCENARIO, "percussions": [], "obstacles": []}, 1.0)
    return replace(
        sc,
        obstacles=(Obstacle(None, (0.0, 1.0, 0.0), None, 0.0, LAMBDA_N, LAMBDA_T, face(1, 0.0, hi=(X_HALF, L3[2]))),),
        clamped=(Clamp(polygon=face(0, 0.0), components=("z",)),),
        percussions=(Percussion(impulse=tuple(IMPULSE), polygon=face(1, L3[1], lo=(X_HALF, 0.0))),),
        before=Before(tuple(V_BEFORE), tuple(OMEGA), **before),
    )


@pytest.fixture(scope="module")
def box_problem():
    return discretize3d(box_scenario(damage=0.91), box(L3, DIVISIONS))


def test_the_box_problem_has_the_3d_sizes(box_problem):
    p = box_problem
    n, m = p.n_nodes, p.mesh.n_cells
    assert (p.dim, p.n_strain, p.element) == (3, 6, op.HEX8)
    assert p.mass.shape == (3 * n, 3 * n) and p.strain_rate.shape == (6 * 8 * m, 3 * n)
    assert p.mean_divergence.shape == (m, 3 * n) and p.interpolation.shape == (8 * m, n)
    assert p.U_before.shape == (3 * n,) and p.external_load.shape == (3 * n,)
    assert p.measure == p.volume == p.area == pytest.approx(L3.prod(), rel=1e-13)
    assert p.strain_rate_at(p.U_before).shape == (8 * m, 6)


def test_velocity_before_is_the_rigid_motion_about_the_centroid(box_problem):
    p = box_problem
    d = p.mesh.nodes - L3 / 2
    np.testing.assert_allclose(p.U_before.reshape(-1, 3), V_BEFORE + np.cross(OMEGA, d), rtol=1e-13, atol=1e-13)
    assert np.abs(p.strain_rate @ p.U_before).max() < 1e-12
    assert p.velocity_scale() == pytest.approx(np.abs(p.U_before).max(), rel=1e-15)


def test_clamp_of_one_component_holds_only_its_dofs(box_problem):
    p = box_problem
    held = np.flatnonzero(np.isclose(p.mesh.nodes[:, 0], 0.0))
    assert held.size == 3 * 4
    np.testing.assert_array_equal(p.clamped_dofs, 3 * held + 2)
    assert p.free_dofs.size == 3 * p.n_nodes - held.size
    assert np.intersect1d(p.free_dofs, p.clamped_dofs).size == 0


def test_clamp_components_outside_the_body_are_refused():
    sc = make_2d()
    with pytest.raises(ScenarioError, match=r"clamped\[0\].components.*'z'"):
        discretize(replace(sc, clamped=(Clamp(segment=((0.0, 0.0), (13.7, 0.0)), components=("z",)),)),
                   mesh=from_arrays(NODES, CELLS))
    x_only = discretize(replace(sc, clamped=(Clamp(segment=((0.0, 0.0), (13.7, 0.0)), components=("x",)),)),
                        mesh=from_arrays(NODES, CELLS))
    np.testing.assert_array_equal(x_only.clamped_dofs, [0, 2])


def make_2d():
    from conftest import make

    return make(SCENARIO)


def test_contact_on_a_polygon_face(box_problem):
    """The contact mass integrates ``λn n nᵀ + λt (I − n nᵀ)`` over the face: a uniform unit
    velocity along each axis gives ``λ·A``."""
    p = box_problem
    area = X_HALF * L3[2]
    on = np.isclose(p.mesh.nodes[:, 1], 0.0) & (p.mesh.nodes[:, 0] <= X_HALF + 1e-12)
    np.testing.assert_array_equal(p.contact_nodes, np.flatnonzero(on))
    np.testing.assert_array_equal(p.contact_normals, np.broadcast_to([0.0, -1.0, 0.0], (on.sum(), 3)))
    assert p.contact_facets.shape == (2 * 3, 4) and p.contact_facet_blocks.shape == (6, 3, 3)
    for axis, lam in enumerate((LAMBDA_T, LAMBDA_N, LAMBDA_T)):
        e = np.zeros(3)
        e[axis] = 1.0
        u = np.tile(e, p.n_nodes)
        assert u @ p.contact_mass @ u == pytest.approx(lam * area, rel=1e-13)
        other = np.tile(np.roll(e, 1), p.n_nodes)
        assert abs(other @ p.contact_mass @ u) < 1e-13
    # U·N at the contact nodes
    U = np.random.default_rng(1).standard_normal(3 * p.n_nodes)
    np.testing.assert_allclose(p.contact_operator @ U, -U.reshape(-1, 3)[p.contact_nodes, 1])


def test_the_percussion_on_a_polygon_face(box_problem):
    p = box_problem
    area = (L3[0] - X_HALF) * L3[2]
    F = p.external_load.reshape(-1, 3)
    np.testing.assert_allclose(F.sum(axis=0), IMPULSE * area, rtol=1e-13)
    struck = np.isclose(p.mesh.nodes[:, 1], L3[1]) & (p.mesh.nodes[:, 0] >= X_HALF - 1e-12)
    assert np.all(F[~struck] == 0.0) and np.all(F[struck] != 0.0)


def test_J_at_a_uniform_velocity_change_against_closed_forms():
    """``U- = v`` uniform, ``U = v + 2w``: ``e = 0``; ``β`` linear. Kinetic
    ``ρ/2 |2w|² V``, contact ``½(λn s_N² + λt |s_T|²) A`` with ``s = 2(v + w)``, external
    ``−P·(v + 2w) A``, viscosity ``c ∫(β − β-)²``, gradient ``k|g|² V``, cohesion ``2w ∫(1 − β)``."""
    mesh = box(L3, DIVISIONS)
    p = discretize3d(box_scenario(damage=0.91), mesh, U_before=np.tile(V_BEFORE, (mesh.n_nodes, 1)))
    w = np.array([-0.4, 1.9, 0.7])
    U = np.tile(V_BEFORE + 2 * w, mesh.n_nodes)
    g, b0 = np.array([-0.013, 0.021, 0.017]), 0.55
    beta = b0 + mesh.nodes @ g
    centre = L3 / 2
    V = L3.prod()
    values = F.objective_terms(p, U, beta, Q)
    s = 2 * (V_BEFORE + w)
    A_contact, A_struck = X_HALF * L3[2], (L3[0] - X_HALF) * L3[2]
    mean_beta = b0 + g @ centre
    var = np.sum(g**2 * L3**2) / 12  # ∫ (g·(x − x_c))² / V on the box
    expected = {
        "kinetic": 0.5 * RHO * 4 * (w @ w) * V,
        "concave_dissipation": 0.0,
        "plastic_dissipation": 0.0,
        "damage_viscosity": C * V * ((mean_beta - 0.91) ** 2 + var),
        "damage_gradient": K * (g @ g) * V,
        "cohesion": 2 * W * (1 - mean_beta) * V,
        "contact": 0.5 * (LAMBDA_N * s[1] ** 2 + LAMBDA_T * (s[0] ** 2 + s[2] ** 2)) * A_contact,
        "external_work": -IMPULSE @ (V_BEFORE + 2 * w) * A_struck,
    }
    assert values.keys() == expected.keys()
    scale = 2 * LAM / R * V * (1e-13 * np.abs(V_BEFORE).max() / mesh.h) ** R  # e = 0 to rounding
    for name, value in expected.items():
        assert values[name] == pytest.approx(value, rel=1e-12, abs=scale), name


def distorted_box_L3():
    """The box of ``L3`` on ``DIVISIONS`` with its interior nodes moved: non-affine cells,
    the same body (its volume and centroid those of the box)."""
    m = box(L3, DIVISIONS)
    nodes = m.nodes.copy()
    interior = np.setdiff1d(np.arange(m.n_nodes), m.boundary_nodes)
    nodes[interior] += np.random.default_rng(7).uniform(-0.2, 0.2, size=(interior.size, 3))
    return HexMesh(nodes, m.cells)


def test_the_strain_rate_and_damage_terms_on_distorted_hexahedra_against_closed_forms():
    """Non-affine hexahedra, ``(U + U-)/2 = G x`` (a constant strain rate ``e = sym G``,
    reproduced exactly by Q1) and ``β = b0 + g·x``: concave ``(2λ/r)|e|^r V``, Norton–Hoff
    ``(2μ/q)|e|^q ∫(β- + β)/2 = (2μ/q)|e|^q (β- + b0 + g·x_c) V/2``, gradient ``k|g|² V``,
    cohesion ``2w (1 − b0 − g·x_c) V`` (the element's 2×2×2 rule is exact for each: the
    integrands are of degree ≤ 3 in each reference coordinate), with ``V`` and the
    centroid ``x_c`` those of the box whatever the interior nodes."""
    mesh = distorted_box_L3()
    assert not np.allclose(mesh.cell_volumes, mesh.cell_volumes[0])  # the cells really differ
    p = discretize3d(box_scenario(damage=0.91), mesh)
    X = mesh.nodes
    mean = linear_field(X, G)
    U = 2 * mean - p.U_before
    g, b0 = np.array([-0.013, 0.021, 0.017]), 0.55
    beta = b0 + X @ g
    V, centre = L3.prod(), L3 / 2
    e = 0.5 * (G + G.T)
    norm = np.sqrt(np.sum(e**2))  # E:E, the strain vector's Euclidean norm
    values = F.objective_terms(p, U, beta, Q)
    expected = {
        "concave_dissipation": 2 * LAM / R * norm**R * V,
        "plastic_dissipation": 2 * MU / Q * norm**Q * 0.5 * (0.91 + b0 + g @ centre) * V,
        "damage_gradient": K * (g @ g) * V,
        "cohesion": 2 * W * (1 - b0 - g @ centre) * V,
    }
    for name, value in expected.items():
        assert values[name] == pytest.approx(value, rel=1e-12), name


# ------------------------------------------------------------------ plane strain
DEPTH = 2.9


def rectangle_mesh():
    return rectangle(4.0, 2.0, 4, 2)


PLANE = {"distorted": lambda: from_arrays(NODES, CELLS), "rectangle": rectangle_mesh}


def planar_data(name):
    """The scenario of ``test_terms`` (``λn ≠ λt``, struck top, the bar's obstacle) for
    the mesh ``name``; the rectangle's obstacle and percussion on its own edges."""
    data = {**SCENARIO}
    data["obstacles"] = [{**SCENARIO["obstacles"][0], "lambda_n": 0.83, "lambda_t": 0.29}]
    data["obstacles"][0].pop("lambda_s")
    data["before"] = {**SCENARIO["before"], "angular_velocity": 0.37}
    if name == "rectangle":
        data["obstacles"][0]["segment"] = [[0.0, 0.0], [2.0, 0.0]]
        data["percussions"] = [{"segment": [[1.0, 2.0], [4.0, 2.0]], "impulse": [0.61, -2.3]}]
    return data


def planar_scenario(name):
    """:func:`planar_data` as a scenario; the rectangle's right side held along ``x``."""
    from conftest import make

    sc = make(planar_data(name))
    if name == "rectangle":
        sc = replace(sc, clamped=(Clamp(segment=((4.0, 0.0), (4.0, 2.0)), components=("x",)),))
    return sc


@pytest.fixture(scope="module", params=[(name, layers) for name in PLANE for layers in (1, 2)],
                ids=lambda p: f"{p[0]}-{p[1]} layer(s)")
def plane_pair(request):
    name, layers = request.param
    mesh2 = PLANE[name]()
    rng = np.random.default_rng(4)
    beta_before = rng.uniform(0.5, 1.0, mesh2.n_nodes)
    p2 = discretize(planar_scenario(name), mesh=mesh2, beta_before=beta_before)
    p3 = discretize3d(prism_scenario(planar_scenario(name), DEPTH), prism(mesh2, DEPTH, layers),
                      beta_before=extrude_nodal(beta_before, layers))
    U2 = p2.U_before + p2.velocity_scale() * rng.standard_normal(p2.U_before.size)
    U2[p2.clamped_dofs] = 0.0
    beta2 = p2.beta_before * rng.uniform(0.0, 1.0, p2.n_nodes)
    return p2, p3, layers, (U2, beta2), (extrude_velocity(U2, layers), extrude_nodal(beta2, layers))


def up_the_prism(values, layers, dim=None):
    """A nodal field of the prism summed over its layers of nodes: ``(n,)`` or the
    in-plane part ``(2n,)`` (with ``dim = 3``), and the z part."""
    if dim is None:
        return values.reshape(layers + 1, -1).sum(axis=0), None
    v = values.reshape(layers + 1, -1, 3)
    return v[..., :2].sum(axis=0).ravel(), v[..., 2]


def test_plane_strain_the_prism_has_the_2d_state_before(plane_pair):
    p2, p3, layers, _, _ = plane_pair
    np.testing.assert_allclose(p3.U_before, extrude_velocity(p2.U_before, layers), rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(p3.clamped_dofs, np.sort(np.concatenate(
        [3 * (p2.clamped_dofs // 2 + l * p2.n_nodes) + p2.clamped_dofs % 2 for l in range(layers + 1)])))
    assert p3.measure == pytest.approx(DEPTH * p2.measure, rel=1e-13)


def test_plane_strain_every_term_is_depth_times_the_2d_one(plane_pair):
    p2, p3, layers, (U2, b2), (U3, b3) = plane_pair
    J2, J3 = F.Functional.of(p2, Q), F.Functional.of(p3, Q)
    v2, v3 = J2.values(U2, b2), J3.values(U3, b3)
    for name in v2:
        assert v3[name] == pytest.approx(DEPTH * v2[name], rel=1e-12), name
        assert v2[name] != 0.0 or name not in ("contact", "external_work", "plastic_dissipation"), name
    assert J3.value(U3, b3) == pytest.approx(DEPTH * J2.value(U2, b2), rel=1e-12)
    # the strain-rate norm at the Gauss points: the same at ζ = ±1/√3 of every layer as in 2-D
    t2 = F.strain_rate_norm(p2, U2).reshape(-1, 4)
    t3 = F.strain_rate_norm(p3, U3).reshape(layers, -1, 8)
    for half in (slice(0, 4), slice(4, 8)):
        np.testing.assert_allclose(t3[:, :, half], np.broadcast_to(t2, t3[:, :, half].shape), rtol=1e-12)


def test_plane_strain_every_derivative_is_depth_times_the_2d_one(plane_pair):
    """``Σ_layers ∂J3/∂U3 (in-plane) = depth ∂J2/∂U2`` (the prism's field is the 2-D one
    carried up: the chain rule), ``∂J3/∂U_z = 0``; the same for ``β``."""
    p2, p3, layers, (U2, b2), (U3, b3) = plane_pair
    t2, t3 = F.strain_rate_norm(p2, U2), F.strain_rate_norm(p3, U3)
    J2, J3 = F.Functional.of(p2, Q), F.Functional.of(p3, Q)
    for T2, T3 in zip(J2.terms, J3.terms):
        f2, f3 = T2.force(U2, b2), T3.force(U3, b3)
        inplane, z = up_the_prism(f3, layers, 3)
        scale = np.abs(f2).max(initial=0.0) + 1e-300
        np.testing.assert_allclose(inplane, DEPTH * f2, rtol=1e-11, atol=1e-12 * DEPTH * scale, err_msg=T2.name)
        assert np.abs(z).max() <= 1e-12 * DEPTH * scale, T2.name
        g2, g3 = T2.damage_gradient(b2, t2), T3.damage_gradient(b3, t3)
        assert (g2 is None) == (g3 is None)
        if g2 is not None:
            summed, _ = up_the_prism(g3, layers)
            np.testing.assert_allclose(summed, DEPTH * g2, rtol=1e-11, atol=1e-12 * DEPTH * np.abs(g2).max(), err_msg=T2.name)
    # the damage step's Hessian: the same chain rule, Eᵀ H3 E = depth H2
    E = np.tile(np.eye(p2.n_nodes), (layers + 1, 1))
    np.testing.assert_allclose(E.T @ J3.damage_hessian().toarray() @ E, DEPTH * J2.damage_hessian().toarray(),
                               rtol=1e-11, atol=1e-12 * DEPTH * np.abs(J2.damage_hessian()).max())


def test_plane_strain_every_energy_is_depth_times_the_2d_one(plane_pair):
    p2, p3, layers, (U2, b2), (U3, b3) = plane_pair
    e2, e3 = F.Functional.of(p2, Q).energies(U2, b2), F.Functional.of(p3, Q).energies(U3, b3)
    m2 = p2.mesh.n_cells
    for name in e2:
        assert e3[name].work == pytest.approx(DEPTH * e2[name].work, rel=1e-11, abs=1e-12), name
        assert e3[name].supplied == pytest.approx(DEPTH * e2[name].supplied, rel=1e-12), name
        for part, heat in e2[name].heat.items():
            per_cell = e3[name].heat[part].reshape(layers, m2).sum(axis=0)
            np.testing.assert_allclose(per_cell, DEPTH * heat, rtol=1e-11, atol=1e-12 * np.abs(heat).max(), err_msg=name)
        stored2 = np.broadcast_to(e2[name].stored, (m2,))
        stored3 = np.broadcast_to(e3[name].stored, (layers * m2,)).reshape(layers, m2).sum(axis=0)
        np.testing.assert_allclose(stored3, DEPTH * stored2, rtol=1e-11, atol=1e-12 * np.abs(stored2).max(), err_msg=name)


# ------------------------------------------------------------------ prisms and a solve
def test_prism_numbering_volumes_and_faces():
    m2 = from_arrays(NODES, CELLS)
    m3 = prism(m2, DEPTH, 3)
    assert (m3.n_nodes, m3.n_cells) == (4 * m2.n_nodes, 3 * m2.n_cells)
    np.testing.assert_array_equal(m3.nodes[2 * m2.n_nodes + 5], [*m2.nodes[5], 2 * DEPTH / 3])
    np.testing.assert_array_equal(m3.cells[m2.n_cells + 1], np.concatenate([m2.cells[1], m2.cells[1] + m2.n_nodes])
                                  + m2.n_nodes)
    np.testing.assert_allclose(m3.cell_volumes, np.tile(m2.cell_areas, 3) * DEPTH / 3, rtol=1e-13)
    n_edges = len(m2.boundary_facets)
    assert len(m3.boundary_facets) == 3 * n_edges + 2 * m2.n_cells
    for bad in ({"depth": 0.0}, {"depth": DEPTH, "layers": 0}, {"depth": DEPTH, "layers": 1.5}):
        with pytest.raises(MeshError):
            prism(m2, **bad)


def test_a_prism_of_the_block_collides_as_the_block():
    """The solver end to end (Clarabel's velocity step) on the prism of the conftest block
    and on the block: ``J3 = depth J2`` and ``U3`` the 2-D ``U+`` carried up, to the
    solver's tolerance."""
    from conftest import BLOCK, make
    from percussion.solver import solve_problem

    sc2 = make({**BLOCK, "mesh": {"nx": 4, "ny": 2}})
    m2 = rectangle(100.0, 50.0, 4, 2)
    p2 = discretize(sc2, mesh=m2)
    p3 = discretize3d(prism_scenario(sc2, 20.0), prism(m2, 20.0, 1))
    settings = replace(sc2.solver, velocity_solver="clarabel")
    best2, _, _ = solve_problem(p2, settings, workers=1)
    best3, _, _ = solve_problem(p3, settings, workers=1)
    assert best2.converged and best3.converged
    assert best3.objective == pytest.approx(20.0 * best2.objective, rel=1e-8)
    np.testing.assert_allclose(best3.U, extrude_velocity(best2.U, 1), atol=1e-6 * p2.velocity_scale())
