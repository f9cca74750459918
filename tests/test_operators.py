"""Discrete operators against hand-computed values (SPEC §2)."""

import numpy as np
import pytest

from percussion import operators as op
from percussion.mesh import from_arrays, rectangle


def distorted_mesh():
    """A 4×3 mesh of [0,4]×[0,3] with the interior nodes moved: general convex quads."""
    m = rectangle(4.0, 3.0, 4, 3)
    nodes = m.nodes.copy()
    interior = np.setdiff1d(np.arange(m.n_nodes), m.boundary_nodes)
    rng = np.random.default_rng(0)
    nodes[interior] += rng.uniform(-0.2, 0.2, size=(interior.size, 2))
    return from_arrays(nodes, m.cells)


MESHES = {"structured": lambda: rectangle(4.0, 3.0, 4, 3), "distorted": distorted_mesh}


@pytest.fixture(params=list(MESHES))
def mesh(request):
    return MESHES[request.param]()


def linear_field(X, G, c=(0.0, 0.0)):
    """U(x) = c + G x: its strain rate is sym(G) everywhere."""
    return (np.asarray(c) + X @ np.asarray(G).T).ravel()


def test_strain_rate_of_linear_field_is_exact_at_every_gauss_point(mesh):
    G = np.array([[0.3, 0.2], [-0.1, 0.5]])
    E = (op.strain_rate(op.gauss_rule(mesh)) @ linear_field(mesh.nodes, G, (1.0, -2.0))).reshape(-1, 3)
    exy = 0.5 * (G[0, 1] + G[1, 0])
    expected = np.array([G[0, 0], G[1, 1], np.sqrt(2.0) * exy])
    assert E.shape == (4 * mesh.n_cells, 3)
    np.testing.assert_allclose(E, np.broadcast_to(expected, E.shape), atol=1e-13)
    # the norm of SPEC §1: ||E||² = Exx² + Eyy² + 2 Exy²
    np.testing.assert_allclose(np.sum(E**2, axis=1), 0.3**2 + 0.5**2 + 2 * exy**2)


def test_rigid_rotation_has_zero_strain_rate(mesh):
    W = np.array([[0.0, -2.0], [2.0, 0.0]])
    E = op.strain_rate(op.gauss_rule(mesh)) @ linear_field(mesh.nodes, W, (5.0, 1.0))
    assert np.abs(E).max() < 1e-12


def test_mean_divergence_of_uniform_dilation(mesh):
    D = op.mean_divergence(op.gauss_rule(mesh))
    div = D @ linear_field(mesh.nodes, np.diag([0.7, 0.7]))
    np.testing.assert_allclose(div, 1.4, atol=1e-13)
    div = D @ linear_field(mesh.nodes, [[0.0, 1.0], [-1.0, 0.0]])  # rotation
    assert np.abs(div).max() < 1e-13


def test_mass_matrix_integrates_the_area(mesh):
    rule = op.gauss_rule(mesh)
    M = op.vector_mass(rule)
    rho = 3e-5
    ex = np.tile([1.0, 0.0], mesh.n_nodes)
    assert rho * ex @ M @ ex == pytest.approx(rho * 12.0, rel=1e-13)
    # ∫ x² over [0,4]×[0,3] = 64/3 * 3 = 64 (bilinear interpolation of x is exact)
    x = mesh.nodes[:, 0]
    assert x @ op.scalar_mass(rule) @ x == pytest.approx(64.0, rel=1e-13)
    assert np.allclose((M - M.T).toarray(), 0)


def test_stiffness_annihilates_constants_and_gives_the_dirichlet_energy(mesh):
    K = op.stiffness(op.gauss_rule(mesh))
    assert np.abs(K @ np.ones(mesh.n_nodes)).max() < 1e-12
    x, y = mesh.nodes.T
    assert x @ K @ x == pytest.approx(12.0, rel=1e-12)  # ∫ |grad x|² = area
    assert (x + 2 * y) @ K @ (x + 2 * y) == pytest.approx(60.0, rel=1e-12)


def test_gauss_weights_sum_to_cell_areas(mesh):
    rule = op.gauss_rule(mesh)
    np.testing.assert_allclose(rule.weights.reshape(-1, 4).sum(axis=1), mesh.cell_areas, rtol=1e-13)


def test_facet_mass_and_load():
    m = rectangle(4.0, 1.0, 4, 1)
    bottom = m.boundary_facets[np.all(m.nodes[m.boundary_facets][..., 1] == 0.0, axis=1)]
    assert len(bottom) == 4
    Mf = op.facet_mass(m.nodes, bottom, m.n_nodes)
    one = np.ones(m.n_nodes)
    assert one @ Mf @ one == pytest.approx(4.0)
    x = m.nodes[:, 0]
    assert x @ Mf @ x == pytest.approx(64.0 / 3.0)  # ∫_0^4 x² dx
    F = op.facet_load(m.nodes, bottom, (0.5, -2.0), m.n_nodes).reshape(-1, 2)
    np.testing.assert_allclose(F.sum(axis=0), [2.0, -8.0])
    np.testing.assert_allclose(F[[0, 4]], [[0.25, -1.0], [0.25, -1.0]])
