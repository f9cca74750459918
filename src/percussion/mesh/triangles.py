"""Triangles made quadrilaterals: one job, to turn the triangles of a mesh file (what most
meshers write) into the Q1 cells the model needs.

Holds :func:`quadrangulate`. Each triangle ``(a, b, c)`` is split into three
quadrilaterals through its centroid ``g = (a + b + c)/3`` and its edge midpoints
``m_ab, m_bc, m_ca``::

    (a, m_ab, g, m_ca),  (b, m_bc, g, m_ab),  (c, m_ca, g, m_bc)

In the triangle's own affine coordinates the first is ``(0,0), (1/2,0), (1/3,1/3),
(0,1/2)``, a convex quadrilateral, so every piece of a non-degenerate, counter-clockwise
triangle is convex and counter-clockwise. A midpoint is made once per edge and shared
by the two cells on either side, so the split mesh is conforming wherever the triangles
were.

Quadrilaterals of the same file are kept, unless one of them shares an edge with a
triangle: that edge gets a midpoint on the triangle's side, which the quadrilateral
would not have (a hanging node: the body would be cut along the edge). Then every
quadrilateral is split into four through its edge midpoints and its vertex mean, and
all cells share their midpoints.
"""

from __future__ import annotations

import numpy as np

__all__ = ["quadrangulate", "signed_areas"]


def signed_areas(nodes: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """Shoelace areas of polygons ``cells (m, k)`` of ``nodes``: > 0 counter-clockwise."""
    x, y = nodes[cells, 0], nodes[cells, 1]
    return 0.5 * np.sum(x * np.roll(y, -1, axis=1) - np.roll(x, -1, axis=1) * y, axis=1)


def _edge_keys(cells: np.ndarray) -> np.ndarray:
    """The edges ``(m, k, 2)`` of polygons ``cells (m, k)`` as sorted node pairs."""
    return np.sort(np.stack([cells, np.roll(cells, -1, axis=1)], axis=2), axis=2)


def quadrangulate(nodes: np.ndarray, triangles: np.ndarray, quads: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
    """``(nodes, cells, quads_split)``: the counter-clockwise ``triangles (t, 3)`` split into
    three quadrilaterals each and the counter-clockwise ``quads (q, 4)`` kept, or split into
    four each when one of them shares an edge with a triangle (module docstring).
    The new nodes (edge midpoints, then the triangles' centroids, then the quadrilaterals'
    centres) follow the given ones. Degenerate or clockwise cells are the caller's to refuse
    first (:func:`signed_areas`)."""
    nodes = np.asarray(nodes, dtype=float)
    triangles = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    quads = np.asarray(quads, dtype=np.int64).reshape(-1, 4)
    t_edges = _edge_keys(triangles).reshape(-1, 2)
    q_edges = _edge_keys(quads).reshape(-1, 2)
    key = lambda e: e[:, 0] * nodes.shape[0] + e[:, 1]  # noqa: E731 - one integer per sorted node pair
    split_quads = bool(np.intersect1d(key(t_edges), key(q_edges)).size)  # a quadrilateral beside a triangle
    edges = np.vstack([t_edges, q_edges]) if split_quads else t_edges
    unique, inverse = np.unique(edges, axis=0, return_inverse=True)
    inverse = inverse.ravel()
    n = nodes.shape[0]
    midpoints = 0.5 * (nodes[unique[:, 0]] + nodes[unique[:, 1]])
    mid_t = n + inverse[: t_edges.shape[0]].reshape(-1, 3)  # m_ab, m_bc, m_ca of each triangle
    g = n + unique.shape[0] + np.arange(triangles.shape[0])
    a, b, c = triangles.T
    m_ab, m_bc, m_ca = mid_t.T
    cells = [np.stack([a, m_ab, g, m_ca], axis=1), np.stack([b, m_bc, g, m_ab], axis=1),
             np.stack([c, m_ca, g, m_bc], axis=1)]
    # interleaved: the three pieces of triangle i are cells 3i, 3i + 1, 3i + 2
    cells = [np.stack(cells, axis=1).reshape(-1, 4)]
    new = [midpoints, nodes[triangles].mean(axis=1)]
    if split_quads:
        mid_q = n + inverse[t_edges.shape[0]:].reshape(-1, 4)  # m_01, m_12, m_23, m_30 of each quad
        centre = n + unique.shape[0] + triangles.shape[0] + np.arange(quads.shape[0])
        v0, v1, v2, v3 = quads.T
        m01, m12, m23, m30 = mid_q.T
        pieces = [np.stack([v0, m01, centre, m30], axis=1), np.stack([v1, m12, centre, m01], axis=1),
                  np.stack([v2, m23, centre, m12], axis=1), np.stack([v3, m30, centre, m23], axis=1)]
        cells.append(np.stack(pieces, axis=1).reshape(-1, 4))
        new.append(nodes[quads].mean(axis=1))
    elif quads.size:
        cells.append(quads)
    return np.vstack([nodes, *new]), np.vstack(cells), split_quads
