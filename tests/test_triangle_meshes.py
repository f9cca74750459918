"""Mesh files of triangles: each triangle is split into three quadrilaterals through its
centroid and edge midpoints (``mesh.triangles.quadrangulate``), said in the run's
warnings; a mixed file keeps its quadrilaterals unless they touch a triangle.

The independent truths: the pieces of a triangle by hand (three of a third of its
area each), the conformity of the split mesh (the boundary of a rectangle is its
perimeter, each edge halved: no internal cut), and the rigid limit's closed form
(SPEC §1, ``test_solver.restitution``) on the split mesh as on the structured one.

Mutations checked (each made in ``src/``, seen to make the named tests fail, undone):

- ``mesh.triangles.quadrangulate``: the midpoints made per triangle edge instead of per
  unique edge (``np.arange`` for ``inverse``: neighbours do not share them):
  test_neighbours_share_their_midpoints, test_a_split_rectangle_is_conforming; the
  centroid as ``(a + b)/2``: test_one_triangle_by_hand; the pieces' order ``(a, m_ca, g,
  m_ab)`` (clockwise): test_one_triangle_by_hand (refused as inverted); quadrilaterals
  beside triangles kept (``split_quads = False``): test_a_mixed_file_splits_the_quadrilaterals_it_must;
- ``mesh.quad.read``: clockwise triangles not reoriented: test_a_split_rectangle_is_conforming
  (a refused mesh); the degenerate check removed: test_a_degenerate_triangle_is_refused;
- ``api.solve``: the mesh's notes not in the warnings: test_the_rigid_limit_on_a_split_rectangle.
"""

from __future__ import annotations

import json

import meshio
import numpy as np
import pytest

from conftest import BLOCK, make
from test_solver import RIGID_LIMIT, restitution

from percussion import solve
from percussion.cli import main
from percussion.mesh import MeshError, read, rectangle
from percussion.mesh.triangles import quadrangulate

RECT = rectangle(100.0, 50.0, 6, 3)  # BLOCK's body and mesh


def triangles_of(mesh, flip_every_other=True):
    """Each cell of a structured mesh cut along a diagonal; every other triangle written
    clockwise (as some files do) when ``flip_every_other``."""
    tris = np.vstack([mesh.cells[:, [0, 1, 2]], mesh.cells[:, [0, 2, 3]]])
    if flip_every_other:
        tris[::2] = tris[::2, ::-1]
    return tris


def write(path, nodes, blocks, **kwargs):
    meshio.write(path, meshio.Mesh(np.column_stack([nodes, np.zeros(len(nodes))]), blocks), **kwargs)
    return path


def test_one_triangle_by_hand():
    nodes = np.array([[0.0, 0.0], [3.0, 0.0], [0.0, 3.0]])
    new_nodes, cells, split = quadrangulate(nodes, np.array([[0, 1, 2]]), np.zeros((0, 4), dtype=np.int64))
    assert not split and cells.shape == (3, 4)
    # the edge midpoints (one per edge, in the order of the sorted edges (0,1), (0,2), (1,2)) then the centroid
    np.testing.assert_array_equal(new_nodes[3:], [[1.5, 0.0], [0.0, 1.5], [1.5, 1.5], [1.0, 1.0]])
    from percussion.mesh import from_arrays

    mesh = from_arrays(new_nodes, cells)  # checked: convex, counter-clockwise
    np.testing.assert_allclose(mesh.cell_areas, [1.5, 1.5, 1.5], rtol=1e-15)  # a third of 4.5 each
    assert sorted(cells[:, 0].tolist()) == [0, 1, 2] and np.all(cells[:, 2] == 6)  # a vertex, ..., the centroid


def test_neighbours_share_their_midpoints():
    """Two triangles on one edge: 4 vertices + 5 edge midpoints + 2 centroids = 11 nodes."""
    nodes = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    new_nodes, cells, _ = quadrangulate(nodes, np.array([[0, 1, 2], [0, 2, 3]]), np.zeros((0, 4), dtype=np.int64))
    assert new_nodes.shape == (11, 2) and cells.shape == (6, 4)
    shared = 4 + 1  # the midpoint of edge (0, 2), the second of the sorted edges (0,1), (0,2), (0,3), ...
    assert np.array_equal(new_nodes[shared], [0.5, 0.5])
    assert sum(shared in c for c in cells.tolist()) == 4  # two pieces on each side use it


def test_a_split_rectangle_is_conforming(tmp_path):
    """The 6 × 3 rectangle cut into 36 triangles (half of them clockwise in the file) and
    read back: 108 quadrilaterals, 28 + 63 + 36 = 127 nodes, the area, and as boundary only
    the perimeter (18 edges, halved: 36) — no edge inside the body is a boundary."""
    mesh = read(write(tmp_path / "t.msh", RECT.nodes, [("triangle", triangles_of(RECT))], file_format="gmsh22"))
    assert (mesh.n_cells, mesh.n_nodes) == (108, 127)
    assert mesh.cell_areas.sum() == pytest.approx(5000.0, rel=1e-14) and mesh.cell_areas.min() > 0
    facets = mesh.nodes[mesh.boundary_facets]
    on_perimeter = ((np.isclose(facets[..., 0], 0) | np.isclose(facets[..., 0], 100)).all(axis=1)
                    | (np.isclose(facets[..., 1], 0) | np.isclose(facets[..., 1], 50)).all(axis=1))
    assert len(facets) == 36 and on_perimeter.all()
    assert mesh.n_pieces == 1
    assert mesh.notes == ("mesh file t.msh: its 36 triangle(s) are split into three quadrilaterals each (through the "
                          "centroid and the edge midpoints): 108 cells, 127 nodes, mean element size 6.8 mm",)
    assert mesh.h == pytest.approx(np.sqrt(5000.0 / 108))


def test_a_mixed_file_splits_the_quadrilaterals_it_must(tmp_path):
    """Quadrilaterals and triangles: kept when no quadrilateral shares an edge with a
    triangle (two pieces of a body side by side), split into four when one does (else the
    triangle's midpoint on their common edge would hang)."""
    two = rectangle(100.0, 50.0, 2, 1)  # the left cell cut into triangles, the right one a quadrilateral
    l0, l1, l2, l3 = two.cells[0]
    # the right cell shares the edge x = 50 with the triangles: split
    m = read(write(tmp_path / "mixed.vtu", two.nodes, [("quad", two.cells[1:]),
                                                       ("triangle", [[l0, l1, l2], [l0, l2, l3]])]))
    assert m.n_cells == 6 + 4 and len(m.boundary_facets) == 2 * 6  # conforming: the perimeter's 6 edges, halved
    assert "and its 1 quadrilateral(s) into four each" in m.notes[0]
    # a quadrilateral that touches the triangles at one node only is kept
    nodes = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [2, 1], [2, 2], [1, 2]], dtype=float)
    m = read(write(tmp_path / "corner.vtu", nodes, [("quad", [[2, 4, 5, 6]]), ("triangle", [[0, 1, 2], [0, 2, 3]])]))
    assert m.n_cells == 6 + 1 and m.n_pieces == 2 and "its 1 quadrilateral(s) are kept" in m.notes[0]
    np.testing.assert_array_equal(m.nodes[m.cells[-1]], nodes[[2, 4, 5, 6]])


def test_a_degenerate_triangle_is_refused(tmp_path):
    nodes = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [1.0, 1.0]])
    path = write(tmp_path / "flat.vtu", nodes, [("triangle", [[0, 1, 3], [0, 1, 2]])])
    with pytest.raises(MeshError, match=r"flat.vtu: 1 triangle\(s\) are degenerate \(zero area: their three nodes "
                                        r"on one line\); triangle 1 has nodes \[0, 1, 2\]"):
        read(path)


BLOCK_ON_FILE = """
name = "block-on-file"
[geometry]
kind = "mesh"
file = "{file}"
[material]
rho = {rho}
mu = 1e4
lambda = 0.0
r = 0.5
q = 1.0
c = 1000.0
k = 0.1
w = 1e12
[[obstacles]]
segment = [[0.0, 0.0], [100.0, 0.0]]
normal = [0.0, 1.0]
lambda_s = {lambda_s}
[before]
velocity = [0.0, -1000.0]
[solver]
q_path = [1.0]
tolerance = 1e-7
max_iterations = 30
"""


@pytest.mark.parametrize("case", ["rebounds: λs A = 20 m", "stops: λs A = 0.4 m"])
@pytest.mark.parametrize("kind", ["triangles", pytest.param("mixed", marks=pytest.mark.slow)])
def test_the_rigid_limit_on_a_split_rectangle(case, kind, tmp_path, capsys):
    """The block of test_solver's rigid limit on its rectangle cut into triangles (or
    half triangles, half quadrilaterals): the same rigid speed after the collision as the
    structured mesh, the closed form ``V (λs A − m)/(λs A + m)`` (or 0), and the same J;
    the run's warnings say that the triangles were split."""
    rho, lambda_s = RIGID_LIMIT[case]
    if kind == "triangles":
        blocks = [("triangle", triangles_of(RECT))]
    else:  # the left half triangles, the right half quadrilaterals (split: they touch)
        left = RECT.cell_centroids[:, 0] < 50.0
        tris = np.vstack([RECT.cells[left][:, [0, 1, 2]], RECT.cells[left][:, [0, 2, 3]]])
        blocks = [("quad", RECT.cells[~left]), ("triangle", tris)]
    write(tmp_path / "body.vtu", RECT.nodes, blocks)
    (tmp_path / "block.toml").write_text(BLOCK_ON_FILE.format(file="body.vtu", rho=rho, lambda_s=lambda_s))
    code = main(["run", str(tmp_path / "block.toml"), "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 0, err
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    structured = solve(make(BLOCK, material={"rho": rho}, obstacles=[dict(BLOCK["obstacles"][0], lambda_s=lambda_s)]))
    V, m, A = 1000.0, rho * 5000.0, 100.0
    expected = restitution(V, m, lambda_s * A)
    (piece,) = s["fragments"]
    assert piece["area"] == pytest.approx(5000.0, rel=1e-12)
    assert piece["velocity"][1] == pytest.approx(expected, rel=1e-8, abs=1e-6 * V)
    assert piece["velocity"][1] == pytest.approx(float(structured.U_plus[:, 1].mean()), rel=1e-8, abs=1e-6 * V)
    assert abs(piece["velocity"][0]) <= 1e-6 * V and abs(piece["angular_velocity"]) <= 1e-9
    assert s["damaged_area_fraction"] == 0.0
    assert s["objective"] == pytest.approx(structured.objective, rel=1e-8)
    told = [w for w in s["warnings"] if w.startswith("mesh file body.vtu: its ")]
    assert len(told) == 1 and "split into three quadrilaterals each" in told[0]
    assert f"percussion: warning: {told[0]}" in err.splitlines()
