"""Hexahedral meshes: one job, to hold a checked 3-D Q1 mesh and make a structured one.

Holds :class:`HexMesh` and :func:`box`. A :class:`HexMesh` is a set of nodes ``(n, 3)``
and 8-node hexahedra ``(m, 8)`` in VTK's order: local nodes 0–3 the face ``ζ = −1``
counter-clockwise seen from ``+ζ``, nodes 4–7 the face ``ζ = +1`` above them, so that
local node ``a`` is the corner :data:`HEX_CORNERS` ``[a]`` of the reference cube
``[−1, 1]³``.

It is checked on construction, as :class:`~.quad.QuadMesh` is: every cell must have a
positive Jacobian determinant at its eight corners (positively oriented, not inverted or
degenerate), and no two nodes used by the cells may coincide, or a :class:`~.quad.MeshError`
names the offending cells or nodes. It answers the same questions as a
:class:`~.quad.QuadMesh` (``cell_volumes``, ``boundary_facets``, ``cell_neighbours``,
``components``, ``n_pieces``, ``h``, ...), with faces in place of edges: a boundary facet
is a 4-node face, ordered counter-clockwise seen from outside the body (its right-hand
normal points out).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .cells import CellMesh
from .quad import MeshError, _check_duplicates

__all__ = ["HexMesh", "HEX_CORNERS", "HEX_FACES", "HEX_MIRROR", "box", "corner_jacobians"]

#: local node ``a`` of a hexahedron is the corner ``HEX_CORNERS[a]`` of ``[−1, 1]³`` (VTK order)
HEX_CORNERS = np.array(
    [[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1], [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]],
    dtype=float,
)

#: the six faces of a hexahedron as local nodes, each counter-clockwise seen from outside:
#: ``ζ = −1``, ``ζ = +1``, ``η = −1``, ``ξ = +1``, ``η = +1``, ``ξ = −1``
HEX_FACES = np.array(
    [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]], dtype=np.int64
)

#: a hexahedron's local nodes with its faces ``ζ = ±1`` swapped: the order that turns an
#: inverted hexahedron (nodes in the mirror order, every corner Jacobian negative) right
HEX_MIRROR = np.array([4, 5, 6, 7, 0, 1, 2, 3], dtype=np.int64)

# the three neighbours of each corner along the reference axes ξ, η, ζ (an edge leaving it)
_ALONG = np.array([[1, 3, 4], [0, 2, 5], [3, 1, 6], [2, 0, 7], [5, 7, 0], [4, 6, 1], [7, 5, 2], [6, 4, 3]])
# the sign of each reference axis from corner a to its neighbour
_SIGN = np.array([[1, 1, 1], [-1, 1, 1], [-1, -1, 1], [1, -1, 1], [1, 1, -1], [-1, 1, -1], [-1, -1, -1], [1, -1, -1]], dtype=float)


@dataclass(frozen=True, eq=False)
class HexMesh(CellMesh):
    """Nodes ``(n_nodes, 3)`` and Q1 hexahedra ``(n_cells, 8)`` (VTK order); ``notes``:
    what a run should tell about how the mesh was made. The facets are the faces; the rest
    of what it answers is :class:`~.cells.CellMesh`'s."""

    nodes: np.ndarray
    cells: np.ndarray
    notes: tuple[str, ...] = ()

    dim = 3

    @staticmethod
    def _check(nodes: np.ndarray, cells: np.ndarray) -> None:
        _check(nodes, cells)

    @cached_property
    def cell_volumes(self) -> np.ndarray:
        """Exact volumes of the cells: ``∫ det J`` by the 2×2×2 Gauss rule, exact for the
        trilinear map (``det J`` is at most quadratic in each reference coordinate)."""
        g = 1.0 / np.sqrt(3.0)
        points = HEX_CORNERS * g
        dN = trilinear_shape_functions(points)[1]  # (8 pts, 8 nodes, 3)
        J = np.einsum("cai,gaj->cgij", self.nodes[self.cells], dN)
        return np.linalg.det(J).sum(axis=1)

    @property
    def cell_measures(self) -> np.ndarray:
        """The cells' volumes (the measure a dimension-generic caller reads)."""
        return self.cell_volumes

    @cached_property
    def faces(self) -> np.ndarray:
        """Cell faces ``(n_cells, 6, 4)`` (:data:`HEX_FACES`), each counter-clockwise seen
        from outside its cell."""
        return self.cells[:, HEX_FACES]

    @property
    def cell_facets(self) -> np.ndarray:
        """The facets of the cells: their faces, outward by the right-hand rule."""
        return self.faces

    @property
    def h(self) -> float:
        """Mean element size ``h̄ = (mean cell volume)^(1/3)``."""
        return float(np.cbrt(self.cell_volumes.mean()))

def trilinear_shape_functions(xi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The trilinear shape functions ``N_a = (1+ξ ξ_a)(1+η η_a)(1+ζ ζ_a)/8`` at reference
    points ``xi (k, 3)`` of ``[−1, 1]³`` and their ``(ξ, η, ζ)``-gradients: ``N (k, 8)``,
    ``dN (k, 8, 3)``; local node ``a`` is the corner :data:`HEX_CORNERS` ``[a]``."""
    f = 1.0 + xi[:, None, :] * HEX_CORNERS[None, :, :]  # (k, 8, 3) the three factors
    d = 0.125 * HEX_CORNERS[None, :, :]
    N = 0.125 * f[..., 0] * f[..., 1] * f[..., 2]
    dN = np.stack(
        [d[..., 0] * f[..., 1] * f[..., 2], f[..., 0] * d[..., 1] * f[..., 2], f[..., 0] * f[..., 1] * d[..., 2]],
        axis=-1,
    )
    return N, dN

def corner_jacobians(nodes: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """``(m, 8)`` Jacobian determinants of the trilinear map at the eight corners: the
    triple product of the three edges leaving each corner along ``ξ, η, ζ``."""
    p = nodes[cells]  # (m, 8, 3)
    edges = (p[:, _ALONG, :] - p[:, :, None, :]) * _SIGN[None, :, :, None]  # (m, 8 corners, 3 axes, 3)
    return np.einsum("cai,cai->ca", edges[:, :, 0], np.cross(edges[:, :, 1], edges[:, :, 2]))


def _check(nodes: np.ndarray, cells: np.ndarray) -> None:
    if nodes.ndim != 2 or nodes.shape[1] != 3:
        raise MeshError(f"nodes must have shape (n, 3), got {nodes.shape}")
    if cells.ndim != 2 or cells.shape[1] != 8:
        raise MeshError(f"cells must be hexahedra with shape (m, 8), got {cells.shape}")
    if cells.shape[0] == 0:
        raise MeshError("the mesh has no cells")
    if not np.all(np.isfinite(nodes)):
        raise MeshError("node coordinates contain NaN or inf")
    if cells.min() < 0 or cells.max() >= nodes.shape[0]:
        raise MeshError("cells refer to nodes that do not exist")
    s = np.sort(cells, axis=1)
    repeat = np.any(s[:, 1:] == s[:, :-1], axis=1)
    if repeat.any():
        bad = np.nonzero(repeat)[0]
        raise MeshError(f"{bad.size} cell(s) repeat a node, e.g. cell {bad[0]}: {cells[bad[0]].tolist()}")
    det = corner_jacobians(nodes, cells)
    scale = np.max(np.abs(det), axis=1, keepdims=True)
    bad = np.nonzero(np.any(det <= 1e-12 * np.maximum(scale, np.finfo(float).tiny), axis=1))[0]
    if bad.size:
        c = int(bad[0])
        kind = "inverted (its nodes in the mirror order)" if np.all(det[c] < 0) else "degenerate or badly distorted"
        raise MeshError(
            f"{bad.size} hexahedron(s) have a non-positive Jacobian; cell {c} is {kind}: "
            f"nodes {cells[c].tolist()} at {np.round(nodes[cells[c]], 6).tolist()}"
        )
    _check_duplicates(nodes, cells)


def box(size, divisions, origin=(0.0, 0.0, 0.0)) -> HexMesh:
    """Structured ``nx × ny × nz`` mesh of ``[x0, x0+Lx] × [y0, y0+Ly] × [z0, z0+Lz]``.

    Node ``(i, j, k)`` has number ``(k (ny + 1) + j)(nx + 1) + i``; cell ``(i, j, k)`` is
    number ``(k ny + j) nx + i``."""
    size = np.asarray(size, dtype=float)
    if size.shape != (3,) or not np.all(size > 0):
        raise MeshError(f"box needs three positive side lengths, got {size.tolist()}")
    if len(divisions) != 3 or any(int(d) != d or d < 1 for d in divisions):
        raise MeshError(f"box needs three integer divisions >= 1, got {list(divisions)}")
    nx, ny, nz = (int(d) for d in divisions)
    axes = [origin[a] + np.linspace(0.0, size[a], n + 1) for a, n in enumerate((nx, ny, nz))]
    Z, Y, X = np.meshgrid(axes[2], axes[1], axes[0], indexing="ij")
    nodes = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
    k, j, i = np.meshgrid(np.arange(nz), np.arange(ny), np.arange(nx), indexing="ij")
    n0 = ((k * (ny + 1) + j) * (nx + 1) + i).ravel()
    sx, sy = 1, nx + 1
    sz = (nx + 1) * (ny + 1)
    bottom = np.column_stack([n0, n0 + sx, n0 + sx + sy, n0 + sy])
    return HexMesh(nodes, np.hstack([bottom, bottom + sz]))
