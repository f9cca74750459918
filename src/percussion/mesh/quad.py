"""Quadrilateral meshes: one job, to hold a checked Q1 mesh and make or read one.

Holds :class:`QuadMesh`, :class:`MeshError`, :func:`rectangle` (structured),
:func:`from_arrays` and :func:`read` (any file meshio reads; its triangles split into
quadrilaterals by :mod:`.triangles`).

A :class:`QuadMesh` is a set of nodes and counter-clockwise quadrilateral cells. It is
checked on construction: every cell must have a positive Jacobian determinant at its
four corners (convex, positively oriented, not degenerate), and no two nodes used by the
cells may coincide (closer than 1e-9 × the mesh diameter: the cells on either side would
not share their edge and the body would be cut there without anyone saying so), or a
:class:`MeshError` names the offending cells or nodes.

Nodes that no cell uses are allowed (:func:`read` drops them). A mesh may be made of
several pieces that share no edge; :attr:`QuadMesh.n_pieces` counts them, so that a
caller can report it.
"""

from __future__ import annotations

import contextlib
import io
import sys
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from .cells import CellMesh
from .triangles import quadrangulate, signed_areas

__all__ = ["MeshError", "QuadMesh", "rectangle", "from_arrays", "read"]


class MeshError(ValueError):
    """A mesh that cannot be used: inverted, degenerate, with duplicate nodes, or not
    quadrilateral."""


DUPLICATE_TOL = 1e-9  # two nodes closer than this × the mesh diameter are the same node
PLANE_TOL = 1e-6  # z coordinates of a mesh file may vary by this × its diameter
DEGENERATE = 1e-12  # a triangle of a mesh file with |area| below this × (its diameter)² is degenerate


@dataclass(frozen=True, eq=False)
class QuadMesh(CellMesh):
    """Nodes ``(n_nodes, 2)`` and counter-clockwise Q1 cells ``(n_cells, 4)``; ``notes``:
    what a run should tell about how the mesh was made (e.g. triangles of a mesh file
    split into quadrilaterals), passed on to its warnings. The facets are the edges; the
    rest of what it answers is :class:`~.cells.CellMesh`'s."""

    nodes: np.ndarray
    cells: np.ndarray
    notes: tuple[str, ...] = ()

    dim = 2

    @staticmethod
    def _check(nodes: np.ndarray, cells: np.ndarray) -> None:
        _check(nodes, cells)

    @cached_property
    def cell_areas(self) -> np.ndarray:
        """Exact areas of the cells (shoelace formula)."""
        x = self.nodes[self.cells, 0]
        y = self.nodes[self.cells, 1]
        return 0.5 * np.sum(x * np.roll(y, -1, axis=1) - np.roll(x, -1, axis=1) * y, axis=1)

    @property
    def cell_measures(self) -> np.ndarray:
        """The cells' areas (the measure a dimension-generic caller reads)."""
        return self.cell_areas

    @cached_property
    def edges(self) -> np.ndarray:
        """Cell edges ``(n_cells, 4, 2)``: edge ``i`` joins local nodes ``i`` and ``i+1``."""
        return np.stack([self.cells, np.roll(self.cells, -1, axis=1)], axis=2)

    @property
    def cell_facets(self) -> np.ndarray:
        """The facets of the cells: their edges, each with the body on its left (a boundary
        edge runs counter-clockwise round the body)."""
        return self.edges

    @property
    def h(self) -> float:
        """Mean element size ``h̄ = sqrt(mean cell area)``."""
        return float(np.sqrt(self.cell_areas.mean()))

def _check(nodes: np.ndarray, cells: np.ndarray) -> None:
    if nodes.ndim != 2 or nodes.shape[1] != 2:
        raise MeshError(f"nodes must have shape (n, 2), got {nodes.shape}")
    if cells.ndim != 2 or cells.shape[1] != 4:
        raise MeshError(f"cells must be quadrilaterals with shape (m, 4), got {cells.shape}")
    if cells.shape[0] == 0:
        raise MeshError("the mesh has no cells")
    if not np.all(np.isfinite(nodes)):
        raise MeshError("node coordinates contain NaN or inf")
    if cells.min() < 0 or cells.max() >= nodes.shape[0]:
        raise MeshError("cells refer to nodes that do not exist")
    if np.any(np.sort(cells, axis=1)[:, 1:] == np.sort(cells, axis=1)[:, :-1]):
        bad = np.nonzero(np.any(np.sort(cells, axis=1)[:, 1:] == np.sort(cells, axis=1)[:, :-1], axis=1))[0]
        raise MeshError(f"{bad.size} cell(s) repeat a node, e.g. cell {bad[0]}: {cells[bad[0]].tolist()}")
    # Jacobian determinant of the bilinear map at each corner = cross product of the
    # two edges leaving the corner; all four positive <=> convex and counter-clockwise.
    p = nodes[cells]
    nxt = np.roll(p, -1, axis=1) - p
    prv = np.roll(p, 1, axis=1) - p
    det = nxt[..., 0] * prv[..., 1] - nxt[..., 1] * prv[..., 0]
    scale = np.max(np.abs(det), axis=1, keepdims=True)
    bad = np.nonzero(np.any(det <= 1e-12 * np.maximum(scale, np.finfo(float).tiny), axis=1))[0]
    if bad.size:
        kind = "inverted (clockwise)" if np.all(det[bad[0]] < 0) else "degenerate or non-convex"
        raise MeshError(
            f"{bad.size} cell(s) have a non-positive Jacobian; cell {bad[0]} is {kind}: "
            f"nodes {cells[bad[0]].tolist()} at {np.round(p[bad[0]], 6).tolist()}"
        )
    _check_duplicates(nodes, cells)


def _check_duplicates(nodes: np.ndarray, cells: np.ndarray) -> None:
    """No two nodes used by the cells closer than ``DUPLICATE_TOL`` × the mesh diameter."""
    from scipy.spatial import cKDTree

    used = np.unique(cells)
    x = nodes[used]
    diameter = float(np.linalg.norm(x.max(axis=0) - x.min(axis=0)))
    tol = DUPLICATE_TOL * diameter
    pairs = cKDTree(x).query_pairs(tol, output_type="ndarray")
    if len(pairs) == 0:
        return
    pairs = np.sort(used[pairs], axis=1)
    pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]
    i, j = (int(k) for k in pairs[0])
    distance = float(np.linalg.norm(nodes[i] - nodes[j]))
    more = f" ({len(pairs)} such pairs in all)" if len(pairs) > 1 else ""
    raise MeshError(
        f"duplicate nodes: nodes {i} at {nodes[i].tolist()} and {j} at {nodes[j].tolist()} are "
        f"{distance:.3g} apart, less than {DUPLICATE_TOL:g} × the mesh diameter ({tol:.3g}){more}; "
        f"merge them (the cells on either side would not share their edge: the body would be cut there)"
    )


def _other_surface_cell(kind: str) -> bool:
    """A meshio 2-D cell type other than the 4-node quadrilateral and the 3-node triangle
    (6- to 66-node triangles, 8- to 121-node quadrilaterals, polygons, VTK Lagrange cells)."""
    k = kind.lower()
    return k not in ("quad", "triangle") and k.startswith(
        ("triangle", "quad", "polygon", "vtk_lagrange_triangle", "vtk_lagrange_quad")
    )


def from_arrays(nodes, cells) -> QuadMesh:
    """A checked mesh from node coordinates and counter-clockwise quadrilateral cells."""
    return QuadMesh(np.asarray(nodes, dtype=float), np.asarray(cells, dtype=np.int64))


def rectangle(length: float, height: float, nx: int, ny: int, origin=(0.0, 0.0)) -> QuadMesh:
    """Structured ``nx × ny`` mesh of ``[x0, x0+length] × [y0, y0+height]``.

    Node ``(i, j)`` (column ``i``, row ``j``) has number ``j * (nx + 1) + i``.
    """
    if not (length > 0 and height > 0):
        raise MeshError(f"rectangle needs positive length and height, got {length}, {height}")
    if int(nx) != nx or int(ny) != ny or nx < 1 or ny < 1:
        raise MeshError(f"rectangle needs integer nx, ny >= 1, got {nx}, {ny}")
    nx, ny = int(nx), int(ny)
    x = origin[0] + np.linspace(0.0, length, nx + 1)
    y = origin[1] + np.linspace(0.0, height, ny + 1)
    X, Y = np.meshgrid(x, y)
    nodes = np.column_stack([X.ravel(), Y.ravel()])
    i, j = np.meshgrid(np.arange(nx), np.arange(ny))
    n0 = (j * (nx + 1) + i).ravel()
    cells = np.column_stack([n0, n0 + 1, n0 + nx + 2, n0 + nx + 1])
    return QuadMesh(nodes, cells)


def read(path: str | Path) -> QuadMesh:
    """Read the 4-node quadrilaterals and 3-node triangles of any mesh file meshio reads
    (.msh, .vtu, .xdmf, ...).

    Only nodes used by a cell are kept; clockwise cells are reoriented. Triangles are
    split into three quadrilaterals each (:func:`~.triangles.quadrangulate`; with them,
    quadrilaterals that share an edge with a triangle are split into four), which the
    mesh's :attr:`~QuadMesh.notes` say. Lines and vertices (boundary tags) are ignored;
    other surface cells (6-node triangles, 8- or 9-node quadrilaterals, polygons),
    degenerate triangles and points off the plane ``z = constant`` are refused.
    """
    path = Path(path)
    return _quad_mesh_from(_read_meshio(path), path)


def _read_meshio(path: Path):
    """The ``meshio.Mesh`` of the file, or a :class:`MeshError` saying why it cannot be read."""
    import meshio

    if not path.is_file():
        why = "it is a directory" if path.is_dir() else "it does not exist"
        raise MeshError(f"cannot read mesh file {path}: {why}")
    said = io.StringIO()
    try:
        # on a file it cannot parse meshio prints why and calls sys.exit(1): catch both,
        # so that the reason ends up in the MeshError instead of ending the program
        with contextlib.redirect_stdout(said), contextlib.redirect_stderr(said):
            m = meshio.read(path)
    except (Exception, SystemExit) as exc:  # meshio raises many kinds
        detail = " ".join(said.getvalue().split()).removeprefix("Error: ")
        if not isinstance(exc, SystemExit):
            detail = f"{exc}" + (f" ({detail})" if detail else "")
        raise MeshError(f"cannot read mesh file {path}: {detail or 'meshio gave up on it'}") from None
    if said.getvalue():  # what meshio said about a file it did read: pass it on
        sys.stderr.write(said.getvalue())
    return m


def _quad_mesh_from(m, path: Path) -> QuadMesh:
    """The checked :class:`QuadMesh` of the surface cells of ``m``, read from ``path`` (see :func:`read`)."""
    quads = [np.asarray(b.data, dtype=np.int64).reshape(-1, 4) for b in m.cells if b.type == "quad"]
    triangles = [np.asarray(b.data, dtype=np.int64).reshape(-1, 3) for b in m.cells if b.type == "triangle"]
    others = sorted({b.type for b in m.cells if _other_surface_cell(b.type)})
    if others:
        counts = ", ".join(f"{sum(len(b.data) for b in m.cells if b.type == k)} {k}" for k in others)
        raise MeshError(
            f"mesh file {path} has surface cells other than 4-node quadrilaterals and 3-node triangles "
            f"({counts}): only those two are supported, and dropping the others would leave holes in the body"
        )
    if not quads and not triangles:
        kinds = sorted({b.type for b in m.cells})
        raise MeshError(f"mesh file {path} has no quadrilateral or triangular cells (it has {kinds})")
    quads = np.concatenate(quads) if quads else np.zeros((0, 4), dtype=np.int64)
    triangles = np.concatenate(triangles) if triangles else np.zeros((0, 3), dtype=np.int64)
    used, renumbered = np.unique(np.concatenate([quads.ravel(), triangles.ravel()]), return_inverse=True)
    cells = renumbered[: quads.size].reshape(-1, 4)
    tri = renumbered[quads.size:].reshape(-1, 3)
    points = np.asarray(m.points, dtype=float)[used]
    nodes = points[:, :2]
    if points.shape[1] > 2:
        extent = float(np.hypot(*(nodes.max(axis=0) - nodes.min(axis=0))))
        z = points[:, 2:]
        if np.ptp(z, axis=0).max() > PLANE_TOL * max(extent, np.finfo(float).tiny):
            raise MeshError(
                f"mesh file {path} is not plane: its z coordinates range over [{z.min():.6g}, {z.max():.6g}]; "
                f"the body must lie in a plane z = constant"
            )
    signed = signed_areas(nodes, cells)
    cells[signed < 0] = cells[signed < 0][:, ::-1]
    if tri.size:
        file_nodes = np.asarray(m.points, dtype=float)[:, :2]
        try:  # the file's own cells first, in its node numbering
            if len(cells):
                _check(file_nodes, used[cells])
            _check_duplicates(file_nodes, used[np.concatenate([cells.ravel(), tri.ravel()])])
        except MeshError as exc:
            raise MeshError(f"mesh file {path}: {exc}") from None
        return _split_triangles(path, nodes, tri, cells, used)
    try:
        return QuadMesh(nodes, cells)
    except MeshError:
        pass
    # say it again in the file's own node numbering (the unused nodes are not yet dropped)
    try:
        _check(np.asarray(m.points, dtype=float)[:, :2], used[cells])
    except MeshError as exc:
        raise MeshError(f"mesh file {path}: {exc}") from None
    raise AssertionError("a mesh refused after renumbering passed before it")  # pragma: no cover


def _split_triangles(path: Path, nodes: np.ndarray, triangles: np.ndarray, quads: np.ndarray,
                     used: np.ndarray) -> QuadMesh:
    """The mesh of :func:`read` when the file has triangles: degenerate ones refused (in the
    file's node numbering), clockwise ones reoriented, then :func:`~.triangles.quadrangulate`."""
    extent = float(np.hypot(*(nodes.max(axis=0) - nodes.min(axis=0))))
    area = signed_areas(nodes, triangles)
    flat = np.flatnonzero(np.abs(area) <= DEGENERATE * max(extent, np.finfo(float).tiny) ** 2)
    if flat.size:
        i = int(flat[0])
        raise MeshError(
            f"mesh file {path}: {flat.size} triangle(s) are degenerate (zero area: their three nodes on one line); "
            f"triangle {i} has nodes {used[triangles[i]].tolist()} at {np.round(nodes[triangles[i]], 6).tolist()}"
        )
    triangles = triangles.copy()
    triangles[area < 0] = triangles[area < 0][:, ::-1]
    split_nodes, cells, quads_split = quadrangulate(nodes, triangles, quads)
    said = (f"mesh file {path.name}: its {len(triangles)} triangle(s) are split into three quadrilaterals each "
            f"(through the centroid and the edge midpoints)")
    if quads_split:
        said += (f", and its {len(quads)} quadrilateral(s) into four each (through the edge midpoints), so that "
                 f"the cells beside the triangles share their nodes")
    elif len(quads):
        said += f"; its {len(quads)} quadrilateral(s) are kept"
    try:
        mesh = QuadMesh(split_nodes, cells)
    except MeshError as exc:  # the pieces of counter-clockwise convex cells are convex: cells that overlap
        raise MeshError(f"mesh file {path}: its cells overlap or do not share their edges (splitting its triangles "
                        f"into quadrilaterals gives: {exc})") from None
    said += f": {mesh.n_cells} cells, {mesh.n_nodes} nodes, mean element size {mesh.h:.3g} mm"
    return QuadMesh(mesh.nodes, mesh.cells, notes=(said,))
