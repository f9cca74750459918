"""Mesh construction and checks."""

import meshio
import numpy as np
import pytest

from percussion.mesh import MeshError, from_arrays, read, rectangle


def test_rectangle_counts_and_boundary():
    m = rectangle(4000.0, 200.0, 200, 10)
    assert (m.n_cells, m.n_nodes) == (2000, 201 * 11)
    assert m.h == pytest.approx(20.0)
    assert len(m.boundary_facets) == 2 * (200 + 10)
    # boundary facets are oriented with the body on their left: outward normal (dy, -dx)
    a, b = m.nodes[m.boundary_facets[:, 0]], m.nodes[m.boundary_facets[:, 1]]
    mid, t = 0.5 * (a + b), b - a
    outward = np.column_stack([t[:, 1], -t[:, 0]])
    assert np.all(np.sum((mid - [2000.0, 100.0]) * outward, axis=1) > 0)


def test_inverted_cell_is_rejected():
    m = rectangle(2.0, 1.0, 2, 1)
    cells = m.cells.copy()
    cells[1] = cells[1][::-1]
    with pytest.raises(MeshError, match="cell 1 is inverted"):
        from_arrays(m.nodes, cells)


def test_degenerate_and_nonconvex_cells_are_rejected():
    nodes = np.array([[0, 0], [1, 0], [2, 0], [0, 1.0]])
    with pytest.raises(MeshError, match="non-positive Jacobian"):
        from_arrays(nodes, [[0, 1, 2, 3]])
    arrow = np.array([[0, 0], [2, 0], [0.5, 0.5], [0, 2.0]])
    with pytest.raises(MeshError, match="non-convex"):
        from_arrays(arrow, [[0, 1, 2, 3]])
    with pytest.raises(MeshError, match="repeat a node"):
        from_arrays(nodes, [[0, 1, 1, 3]])


def test_read_quadrilateral_file_and_reorient(tmp_path):
    m = rectangle(3.0, 2.0, 3, 2)
    cells = m.cells.copy()
    cells[0] = cells[0][::-1]  # a clockwise cell in the file is reoriented on reading
    path = tmp_path / "m.vtu"
    meshio.write(path, meshio.Mesh(np.column_stack([m.nodes, np.zeros(m.n_nodes)]), [("quad", cells)]))
    r = read(path)
    assert r.n_cells == 6 and r.cell_areas.sum() == pytest.approx(6.0)


def test_read_rejects_a_file_without_surface_cells_and_missing_files(tmp_path):
    path = tmp_path / "t.vtu"  # (triangles are split into quadrilaterals: tests/test_triangle_meshes.py)
    meshio.write(path, meshio.Mesh(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0]]), [("line", [[0, 1], [1, 2]])]))
    with pytest.raises(MeshError, match=r"has no quadrilateral or triangular cells \(it has \['line'\]\)"):
        read(path)
    with pytest.raises(MeshError, match="cannot read"):
        read(tmp_path / "missing.msh")
