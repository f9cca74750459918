"""Mesh files: one job, to read a body's mesh from any file meshio reads, 2-D or 3-D.

Holds :func:`read`: the file's cells decide the dimension. Volume cells (3-D) give a
:class:`~.hex.HexMesh` of its 8-node hexahedra (4-node tetrahedra are split into four
hexahedra each by :func:`split_tetrahedra`); otherwise its quadrilaterals and triangles
give a :class:`~.quad.QuadMesh` (:func:`percussion.mesh.quad.read`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .hex import HEX_MIRROR, HexMesh, _check as _check_hexahedra, corner_jacobians
from .quad import MeshError, QuadMesh, _quad_mesh_from, _read_meshio

__all__ = ["read", "split_tetrahedra"]

_VOLUME_PREFIXES = ("tetra", "hexahedron", "wedge", "pyramid", "polyhedron", "vtk_lagrange_tetra",
                    "vtk_lagrange_hexa", "vtk_lagrange_wedge", "vtk_lagrange_pyramid")
_SURFACE_PREFIXES = ("triangle", "quad", "polygon", "vtk_lagrange_triangle", "vtk_lagrange_quad")

# the four hexahedra of a tetrahedron (a, b, c, d), one at each vertex, as local indices
# into [a, b, c, d, 6 edge midpoints, 4 face centroids, centroid]: edges ab ac ad bc bd cd
# are 4..9, faces abc abd acd bcd are 10..13, the centroid 14. The hexahedron at vertex p
# of the even permutation (p, q, r, s) is p, E_pq, F_pqr, E_pr below and E_ps, F_pqs, C,
# F_prs above: ξ along pq, η along pr, ζ along ps, positively oriented when the tetrahedron is.
_EDGE = {frozenset(e): 4 + k for k, e in enumerate([(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)])}
_FACE = {frozenset(f): 10 + k for k, f in enumerate([(0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3)])}
_TET_HEXES = np.array([
    [p, _EDGE[frozenset((p, q))], _FACE[frozenset((p, q, r))], _EDGE[frozenset((p, r))],
     _EDGE[frozenset((p, s))], _FACE[frozenset((p, q, s))], 14, _FACE[frozenset((p, r, s))]]
    for p, q, r, s in [(0, 1, 2, 3), (1, 0, 3, 2), (2, 3, 0, 1), (3, 2, 1, 0)]
])


def _is_volume(kind: str) -> bool:
    return kind.lower().startswith(_VOLUME_PREFIXES)


def _is_surface(kind: str) -> bool:
    return kind.lower().startswith(_SURFACE_PREFIXES)


def read(path: str | Path) -> QuadMesh | HexMesh:
    """The mesh of any file meshio reads (.msh, .vtu, .xdmf, ...), its dimension from its cells.

    A file with volume cells is 3-D: its 8-node hexahedra make a :class:`~.hex.HexMesh`
    (only nodes used by a cell kept; a hexahedron whose eight corner Jacobians are all
    negative, its nodes in the mirror order, is reoriented; one inverted in part is
    refused, named in the file's numbering). A file of 4-node tetrahedra only is split
    into four hexahedra per tetrahedron (:func:`split_tetrahedra`, said in the mesh's
    ``notes``). Other volume cells (wedges, pyramids, 20- or 27-node hexahedra, 10-node
    tetrahedra, ...), hexahedra mixed with tetrahedra, and surface cells that are not on
    the boundary of the volume cells (a 2-D body beside the 3-D one) are refused;
    surface cells on the boundary, lines and vertices are tags and ignored. A file without
    volume cells is 2-D: :func:`percussion.mesh.quad.read`.
    """
    path = Path(path)
    m = _read_meshio(path)
    if not any(_is_volume(b.type) for b in m.cells):
        return _quad_mesh_from(m, path)
    return _hex_mesh_from(m, path)


def _count(m, kinds) -> str:
    return ", ".join(f"{sum(len(b.data) for b in m.cells if b.type == k)} {k}" for k in kinds)


def _hex_mesh_from(m, path: Path) -> HexMesh:
    kinds = sorted({b.type for b in m.cells if _is_volume(b.type)})
    others = [k for k in kinds if k not in ("hexahedron", "tetra")]
    if others:
        raise MeshError(
            f"mesh file {path} has volume cells other than 8-node hexahedra and 4-node tetrahedra "
            f"({_count(m, others)}): only those two are supported (tetrahedra split into hexahedra), and dropping "
            f"the others would leave holes in the body"
        )
    if len(kinds) == 2:
        raise MeshError(
            f"mesh file {path} mixes hexahedra and tetrahedra ({_count(m, kinds)}): a hexahedron and a tetrahedron "
            f"share no face (a conforming mesh of both needs pyramids), so give hexahedra only, or tetrahedra only "
            f"(split into four hexahedra each)"
        )
    points = np.asarray(m.points, dtype=float)
    if points.ndim != 2 or points.shape[1] != 3:
        raise MeshError(f"mesh file {path} has volume cells but its points have {points.shape[1]} coordinates, not 3")
    notes: tuple[str, ...] = ()
    if kinds == ["tetra"]:
        tetra = np.concatenate([np.asarray(b.data, dtype=np.int64).reshape(-1, 4) for b in m.cells if b.type == "tetra"])
        used, renumbered = np.unique(tetra, return_inverse=True)
        try:
            nodes, cells = split_tetrahedra(points[used], renumbered.reshape(-1, 4))
        except MeshError as exc:
            raise MeshError(f"mesh file {path}: {exc}") from None
        mesh = _checked(path, nodes, cells, nodes, cells)
        notes = (f"mesh file {path.name}: its {len(tetra)} tetrahedra are split into four hexahedra each (through "
                 f"the edge midpoints, the face centroids and the centroid): {mesh.n_cells} cells, {mesh.n_nodes} "
                 f"nodes, mean element size {mesh.h:.3g} mm",)
    else:
        cells = np.concatenate([np.asarray(b.data, dtype=np.int64).reshape(-1, 8) for b in m.cells
                                if b.type == "hexahedron"])
        cells = _reoriented(points, cells)
        used, renumbered = np.unique(cells, return_inverse=True)
        mesh = _checked(path, points, cells, points[used], renumbered.reshape(-1, 8))
    _check_surface_tags(m, path, mesh, used)
    return HexMesh(mesh.nodes, mesh.cells, notes=notes) if notes else mesh


def _reoriented(points: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """The hexahedra with those whose eight corner Jacobians are all negative (nodes in the
    mirror order) put in :data:`~.hex.HEX_MIRROR` order; the others as they are."""
    det = corner_jacobians(points, cells)
    mirrored = np.all(det < 0, axis=1)
    cells = cells.copy()
    cells[mirrored] = cells[mirrored][:, HEX_MIRROR]
    return cells


def _checked(path: Path, file_points, file_cells, nodes, cells) -> HexMesh:
    """The :class:`HexMesh` of the renumbered ``nodes, cells``; when refused, the reason
    in the file's own numbering (``file_points, file_cells``)."""
    try:
        return HexMesh(nodes, cells)
    except MeshError:
        pass
    try:
        _check_hexahedra(file_points, file_cells)
    except MeshError as exc:
        raise MeshError(f"mesh file {path}: {exc}") from None
    raise AssertionError("a mesh refused after renumbering passed before it")  # pragma: no cover


def _check_surface_tags(m, path: Path, mesh: HexMesh, used: np.ndarray) -> None:
    """Surface cells of a 3-D file are boundary tags: every node of theirs a boundary node
    of the volume mesh; otherwise the file mixes a 2-D body with the 3-D one."""
    on_boundary = np.zeros(len(m.points), dtype=bool)
    boundary = mesh.boundary_nodes
    on_boundary[used[boundary[boundary < len(used)]]] = True  # the file's own nodes (not those of a split)
    for b in m.cells:
        if not _is_surface(b.type):
            continue
        data = np.asarray(b.data, dtype=np.int64)
        off = np.flatnonzero(~on_boundary[data].all(axis=1))
        if off.size:
            k = int(off[0])
            raise MeshError(
                f"mesh file {path} mixes 2-D and 3-D cells: {off.size} of its {len(data)} {b.type} cells are not on "
                f"the boundary of its volume cells (e.g. {b.type} {k}, nodes {data[k].tolist()}); a body is 2-D "
                f"(quadrilaterals, triangles) or 3-D (hexahedra), not both"
            )


def split_tetrahedra(nodes: np.ndarray, tetra: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Four hexahedra per tetrahedron: ``(nodes', hexahedra (4 m, 8))``.

    ``nodes'`` are the tetrahedra's vertices, then their edge midpoints, face centroids
    (each shared one once) and centroids; the hexahedron at a vertex has that vertex,
    the midpoints of its three edges, the centroids of its three faces and the
    tetrahedron's centroid as corners. Tetrahedra with negative volume are reoriented;
    degenerate ones (zero volume) refused."""
    nodes = np.asarray(nodes, dtype=float)
    tetra = np.asarray(tetra, dtype=np.int64).copy()
    p = nodes[tetra]
    volume = np.einsum("ci,ci->c", p[:, 1] - p[:, 0], np.cross(p[:, 2] - p[:, 0], p[:, 3] - p[:, 0])) / 6.0
    extent = float(np.linalg.norm(nodes.max(axis=0) - nodes.min(axis=0)))
    flat = np.flatnonzero(np.abs(volume) <= 1e-12 * max(extent, np.finfo(float).tiny) ** 3)
    if flat.size:
        i = int(flat[0])
        raise MeshError(f"{flat.size} tetrahedra are degenerate (zero volume), e.g. tetrahedron {i} with nodes "
                        f"{tetra[i].tolist()}")
    tetra[volume < 0] = tetra[volume < 0][:, [0, 2, 1, 3]]
    n, m = len(nodes), len(tetra)
    edge_pairs = np.array(sorted((tuple(sorted(e)) for e in _EDGE), key=lambda e: _EDGE[frozenset(e)]))
    face_triples = np.array(sorted((tuple(sorted(f)) for f in _FACE), key=lambda f: _FACE[frozenset(f)]))
    edges = np.sort(tetra[:, edge_pairs], axis=2).reshape(-1, 2)  # (6 m, 2)
    faces = np.sort(tetra[:, face_triples], axis=2).reshape(-1, 3)  # (4 m, 3)
    edge_keys, edge_of = np.unique(edges, axis=0, return_inverse=True)
    face_keys, face_of = np.unique(faces, axis=0, return_inverse=True)
    new_nodes = np.concatenate([
        nodes,
        nodes[edge_keys].mean(axis=1),
        nodes[face_keys].mean(axis=1),
        nodes[tetra].mean(axis=1),
    ])
    local = np.concatenate([
        tetra,
        n + edge_of.reshape(m, 6),
        n + len(edge_keys) + face_of.reshape(m, 4),
        (n + len(edge_keys) + len(face_keys) + np.arange(m))[:, None],
    ], axis=1)  # (m, 15) in the order of _TET_HEXES' local indices
    hexahedra = local[:, _TET_HEXES].reshape(-1, 8)
    return new_nodes, hexahedra
