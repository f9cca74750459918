"""Fragments and their rigid fits on hand-made velocity and damage fields."""

import json

import numpy as np
import pytest

from percussion.mesh import QuadMesh, rectangle
from percussion.pieces import Fragment, cell_mean, find_fragments


def rigid(x: np.ndarray, v: tuple[float, float], omega: float, about: tuple[float, float]) -> np.ndarray:
    """U(x) = v + ω e_z × (x − about)."""
    d = x - np.asarray(about)
    return np.asarray(v) + omega * np.column_stack([-d[:, 1], d[:, 0]])


def ring(n_r: int = 8, n_t: int = 64, r0: float = 1.0, r1: float = 2.0) -> tuple[QuadMesh, np.ndarray]:
    """Structured annulus; returns the mesh and each node's angular column index."""
    r, t = np.meshgrid(np.linspace(r0, r1, n_r + 1), 2 * np.pi * np.arange(n_t) / n_t)  # (n_t, n_r+1)
    nodes = np.column_stack([(r * np.cos(t)).ravel(), (r * np.sin(t)).ravel()])
    j, i = np.meshgrid(np.arange(n_t), np.arange(n_r), indexing="ij")
    num = lambda j, i: (j % n_t) * (n_r + 1) + i  # noqa: E731
    cells = np.column_stack([num(j, i).ravel(), num(j, i + 1).ravel(), num(j + 1, i + 1).ravel(), num(j + 1, i).ravel()])
    return QuadMesh(nodes, cells), np.repeat(np.arange(n_t), n_r + 1)


@pytest.fixture
def bar() -> QuadMesh:
    return rectangle(4.0, 0.4, 40, 4)


def test_cell_mean(bar):
    x = bar.nodes[:, 0]
    np.testing.assert_allclose(cell_mean(bar, x), bar.cell_centroids[:, 0], atol=1e-14)
    with pytest.raises(ValueError):
        cell_mean(bar, x[:-1])


def test_band_gives_two_fragments_with_their_rigid_motions(bar):
    x = bar.nodes
    beta = np.where(np.isclose(x[:, 0], 1.5), 0.0, 1.0)  # cells of columns 14, 15 have mean 0.5
    right_c = (2.8, 0.2)
    U = np.where(x[:, :1] < 1.5, rigid(x, (1.0, -2.0), 0.0, (0, 0)), rigid(x, (0.0, 0.0), 3.0, right_c))
    frags, fid = find_fragments(bar, beta, U)
    assert len(frags) == 2 and [f.id for f in frags] == [0, 1]
    right, left = frags  # sorted by decreasing area
    col = np.arange(bar.n_cells) % 40
    np.testing.assert_array_equal(right.cells, np.flatnonzero(col >= 16))
    np.testing.assert_array_equal(left.cells, np.flatnonzero(col <= 13))
    np.testing.assert_array_equal(fid, np.select([col <= 13, col >= 16], [1, 0], -1))
    assert right.area == pytest.approx(2.4 * 0.4, abs=1e-12)
    assert left.area == pytest.approx(1.4 * 0.4, abs=1e-12)
    np.testing.assert_allclose(right.centroid, right_c, atol=1e-12)
    np.testing.assert_allclose(left.centroid, (0.7, 0.2), atol=1e-12)
    np.testing.assert_allclose(right.velocity, 0.0, atol=1e-10)
    assert right.angular_velocity == pytest.approx(3.0, abs=1e-10)
    np.testing.assert_allclose(left.velocity, (1.0, -2.0), atol=1e-10)
    assert left.angular_velocity == pytest.approx(0.0, abs=1e-10)
    assert right.residual < 1e-12 and left.residual < 1e-12


def test_fit_of_a_general_rigid_motion_and_non_rigid_residual(bar):
    x = bar.nodes
    U = rigid(x, (5.0, 1.0), -0.7, (10.0, -3.0))
    (f,), fid = find_fragments(bar, np.ones(bar.n_nodes), U)
    np.testing.assert_allclose(f.velocity, rigid(f.centroid[None], (5.0, 1.0), -0.7, (10.0, -3.0))[0], atol=1e-10)
    assert f.angular_velocity == pytest.approx(-0.7, abs=1e-10)
    assert f.residual < 1e-12
    (g,), _ = find_fragments(bar, np.ones(bar.n_nodes), U + np.column_stack([x[:, 0] ** 2, 0 * x[:, 0]]))
    assert 1e-3 < g.residual < 1


def test_undamaged_body_is_one_fragment(bar):
    (f,), fid = find_fragments(bar, np.ones(bar.n_nodes), np.zeros((bar.n_nodes, 2)))
    np.testing.assert_array_equal(f.cells, np.arange(bar.n_cells))
    np.testing.assert_array_equal(fid, 0)
    assert f.area == pytest.approx(1.6, abs=1e-12)
    np.testing.assert_allclose(f.centroid, (2.0, 0.2), atol=1e-12)
    assert f.residual == 0.0 and f.angular_velocity == 0.0
    d = f.to_dict()
    assert json.loads(json.dumps(d)) == d
    assert d["n_cells"] == bar.n_cells and d["velocity"] == [0.0, 0.0] and d["fit_residual"] == 0.0
    assert set(d) >= {"area", "centroid", "velocity", "angular_velocity", "fit_residual", "n_cells"}


def test_fully_broken_body_has_no_fragment(bar):
    frags, fid = find_fragments(bar, np.zeros(bar.n_nodes), np.ones((bar.n_nodes, 2)))
    assert frags == [] and fid.shape == (bar.n_cells,) and np.all(fid == -1)


def test_threshold_is_strict_and_ties_go_to_smallest_cell(bar):
    beta = np.where(np.isclose(bar.nodes[:, 0], 2.0), 0.0, 1.0)  # symmetric cut: equal areas
    frags, _ = find_fragments(bar, beta, np.zeros((bar.n_nodes, 2)))
    assert len(frags) == 2 and frags[0].area == pytest.approx(frags[1].area)
    assert frags[0].cells[0] == 0 and frags[1].cells.min() > frags[0].cells.min()
    frags, _ = find_fragments(bar, beta, np.zeros((bar.n_nodes, 2)), threshold=0.4)
    assert len(frags) == 1


def test_corner_contact_does_not_connect():
    mesh = rectangle(2.0, 2.0, 2, 2)  # cells 0 (bottom left) and 3 (top right) touch at a node
    beta = np.zeros(mesh.n_nodes)
    beta[mesh.cells[[0, 3]].ravel()] = 1.0  # cells 1, 2 then have mean 0.75
    frags, fid = find_fragments(mesh, beta, np.zeros((9, 2)), threshold=0.8)
    assert [f.cells.tolist() for f in frags] == [[0], [3]]
    np.testing.assert_array_equal(fid, [0, -1, -1, 1])


def test_cracked_ring_gives_two_pieces():
    mesh, column = ring()
    omega = 2.0
    U = rigid(mesh.nodes, (0.0, 0.0), omega, (0.0, 0.0))
    once = np.where(column == 0, 0.0, 1.0)
    (c_shape,), _ = find_fragments(mesh, once, U)  # one crack: still one (C-shaped) piece
    assert c_shape.cells.size == 62 * 8

    twice = np.where((column == 0) | (column == 20), 0.0, 1.0)
    frags, fid = find_fragments(mesh, twice, U)
    assert len(frags) == 2
    cell_column = np.arange(mesh.n_cells) // 8
    np.testing.assert_array_equal(frags[0].cells, np.flatnonzero((cell_column >= 21) & (cell_column <= 62)))
    np.testing.assert_array_equal(frags[1].cells, np.flatnonzero((cell_column >= 1) & (cell_column <= 18)))
    for f in frags:
        assert f.area == pytest.approx(mesh.cell_areas[f.cells].sum(), rel=1e-12)
        assert f.angular_velocity == pytest.approx(omega, abs=1e-10)
        np.testing.assert_allclose(f.velocity, rigid(f.centroid[None], (0, 0), omega, (0, 0))[0], atol=1e-10)
        assert f.residual < 1e-12
    assert np.all(fid[(cell_column == 0) | (cell_column == 63) | (cell_column == 19) | (cell_column == 20)] == -1)


def test_shape_errors(bar):
    with pytest.raises(ValueError, match="beta_plus"):
        find_fragments(bar, np.ones(3), np.zeros((bar.n_nodes, 2)))
    with pytest.raises(ValueError, match="U_plus"):
        find_fragments(bar, np.ones(bar.n_nodes), np.zeros((bar.n_nodes, 3)))


def test_fragment_is_a_frozen_dataclass():
    f = Fragment(0, np.arange(2), 1.0, np.zeros(2), np.zeros(2), 0.0, 0.0)
    with pytest.raises(AttributeError):
        f.area = 2.0
