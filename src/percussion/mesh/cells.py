"""What every checked mesh answers, whatever its cells: one job, the questions of a mesh
that do not depend on the cell type.

Holds :class:`CellMesh`, the base of :class:`~.quad.QuadMesh` (quadrilaterals, edges as
facets) and :class:`~.hex.HexMesh` (hexahedra, faces as facets). It holds the nodes, the
cells and the notes, has them checked on construction by the subclass's ``_check``, and
answers from the subclass's :attr:`~CellMesh.cell_facets` (each cell's facets, ordered so
that a boundary facet is oriented outward) and ``cell_measures``: the counts, the
boundary facets and nodes, the cells that share a facet, the unused nodes, the pieces
(connected through shared facets, numbered by decreasing measure), the bounding box and
its diameter.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np

__all__ = ["CellMesh", "components"]


class CellMesh:
    """The mesh questions common to every cell type (see the module docstring). A subclass
    is a frozen dataclass with the fields ``nodes``, ``cells``, ``notes`` and defines
    ``dim``, ``_check(nodes, cells)``, ``cell_facets`` and ``cell_measures``."""

    dim: int

    def __post_init__(self) -> None:
        nodes = np.ascontiguousarray(self.nodes, dtype=float)
        cells = np.ascontiguousarray(self.cells, dtype=np.int64)
        object.__setattr__(self, "nodes", nodes)
        object.__setattr__(self, "cells", cells)
        self._check(nodes, cells)

    @property
    def n_nodes(self) -> int:
        return self.nodes.shape[0]

    @property
    def n_cells(self) -> int:
        return self.cells.shape[0]

    @cached_property
    def cell_centroids(self) -> np.ndarray:
        """Vertex means of the cells ``(n_cells, dim)``."""
        return self.nodes[self.cells].mean(axis=1)

    @cached_property
    def _facet_keys(self) -> tuple[np.ndarray, np.ndarray]:
        """For every facet of every cell (flat), the index of its node set among the
        distinct ones, and how many cells have each."""
        f = self.cell_facets.reshape(-1, self.cell_facets.shape[2])
        _, inverse, counts = np.unique(np.sort(f, axis=1), axis=0, return_inverse=True, return_counts=True)
        return inverse.ravel(), counts

    @cached_property
    def boundary_facet_index(self) -> np.ndarray:
        """Flat indices ``k c + i`` (cell ``c``, its facet ``i`` of ``k``) of the boundary facets."""
        inverse, counts = self._facet_keys
        return np.flatnonzero(counts[inverse] == 1)

    @cached_property
    def boundary_facets(self) -> np.ndarray:
        """The facets that one cell alone has, oriented outward (as in :attr:`cell_facets`)."""
        return self.cell_facets.reshape(-1, self.cell_facets.shape[2])[self.boundary_facet_index]

    @cached_property
    def boundary_nodes(self) -> np.ndarray:
        return np.unique(self.boundary_facets)

    @cached_property
    def cell_neighbours(self) -> np.ndarray:
        """Pairs ``(n_pairs, 2)`` of cells that share a facet."""
        per_cell = self.cell_facets.shape[1]
        key = np.sort(self.cell_facets.reshape(-1, self.cell_facets.shape[2]), axis=1)
        order = np.lexsort(key.T[::-1])
        ks = key[order]
        same = np.all(ks[1:] == ks[:-1], axis=1)
        return np.stack([order[:-1][same] // per_cell, order[1:][same] // per_cell], axis=1)

    @cached_property
    def unused_nodes(self) -> np.ndarray:
        """Nodes (sorted indices) that no cell uses: allowed in a mesh, but they carry no
        mass or stiffness, so a solver must leave them out (mesh files drop them)."""
        used = np.zeros(self.n_nodes, dtype=bool)
        used[self.cells] = True
        return np.nonzero(~used)[0]

    def components(self, selected: np.ndarray) -> tuple[np.ndarray, int]:
        """Connected pieces, through shared facets, of the cells where ``selected (m,)`` is
        true: ``(label (m,), n)`` with ``label`` −1 outside the selection and the pieces
        numbered ``0..n−1`` by decreasing measure (ties: smallest cell index first)."""
        return components(self.n_cells, self.cell_neighbours, self.cell_measures, selected)

    @cached_property
    def cell_pieces(self) -> np.ndarray:
        """Piece number ``(n_cells,)`` of each cell, ``0 .. n_pieces - 1``: the connected
        components of the cells through shared facets (by decreasing measure)."""
        return self.components(np.ones(self.n_cells, dtype=bool))[0]

    @cached_property
    def n_pieces(self) -> int:
        """Number of pieces of the mesh that share no facet (1 for a connected mesh)."""
        return int(self.cell_pieces.max()) + 1

    @property
    def bounding_box(self) -> tuple[np.ndarray, np.ndarray]:
        return self.nodes.min(axis=0), self.nodes.max(axis=0)

    @property
    def diameter(self) -> float:
        """Length of the bounding box's diagonal."""
        lo, hi = self.bounding_box
        return float(np.linalg.norm(hi - lo))


def components(n_cells: int, neighbours: np.ndarray, measures: np.ndarray, selected: np.ndarray) -> tuple[np.ndarray, int]:
    """Connected pieces of the selected cells through the ``neighbours`` pairs, numbered by
    decreasing measure (area or volume; ties: smallest cell index first)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    cells = np.flatnonzero(selected)
    label = np.full(n_cells, -1, dtype=np.int64)
    if cells.size == 0:
        return label, 0
    local = np.full(n_cells, -1, dtype=np.int64)
    local[cells] = np.arange(cells.size)
    a, b = local[neighbours[:, 0]], local[neighbours[:, 1]]
    keep = (a >= 0) & (b >= 0)
    graph = coo_matrix((np.ones(keep.sum()), (a[keep], b[keep])), shape=(cells.size, cells.size))
    n, piece = connected_components(graph, directed=False)
    measure = np.bincount(piece, measures[cells], minlength=n)
    first = np.full(n, n_cells, dtype=np.int64)
    np.minimum.at(first, piece, cells)
    rank = np.empty(n, dtype=np.int64)
    rank[np.lexsort((first, -measure))] = np.arange(n)
    label[cells] = rank[piece]
    return label, int(n)
