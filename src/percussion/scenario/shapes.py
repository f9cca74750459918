"""The polygons of a 3-D scenario: one job, to say whether a polygon is a planar convex one.

Holds :func:`polygon_defect` (what is wrong with a polygon, or None), :func:`plane_normal`
(its unit normal by Newell's formula) and :func:`normal_angle` (the angle between an
obstacle's normal and its polygon's plane normal), with their tolerances. Nothing here
knows a mesh; the boundary queries on a mesh are :mod:`percussion.mesh.boundary`.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["polygon_defect", "plane_normal", "normal_angle", "PLANE_TOL", "REPEAT_TOL", "NORMAL_TOL", "SAME_NORMAL"]

#: a vertex may lie off the polygon's plane by this × the polygon's size (its largest
#: distance between two vertices): a few digits of rounding in a hand-written vertex
PLANE_TOL = 1e-6
#: two vertices closer than this × the polygon's size are the same vertex
REPEAT_TOL = 1e-9
#: an obstacle's normal may be this far (radians) from its polygon's plane normal
NORMAL_TOL = 1e-4
#: a normal this close (radians) to the polygon's is kept as given (exact axes stay
#: exact); a farther one, within NORMAL_TOL, is replaced by the polygon's own normal
SAME_NORMAL = 1e-12
#: the exterior angles of a simple convex polygon add up to 2π; this much slack (radians)
_TURN_TOL = 1e-6


def plane_normal(vertices) -> np.ndarray:
    """Unit normal of the plane that fits the vertices best (least squares about their
    centroid), oriented by the right-hand rule of the vertex order (Newell's
    ``Σ p_i × p_(i+1)``); for a planar polygon, its plane's normal."""
    p = np.asarray(vertices, dtype=float)
    p = p - p.mean(axis=0)  # about the centroid: no cancellation far from the origin
    n = np.linalg.svd(p)[2][-1]
    newell = np.cross(p, np.roll(p, -1, axis=0)).sum(axis=0)
    return -n if float(newell @ n) < 0 else n


def _size(p: np.ndarray) -> float:
    return float(np.max(np.linalg.norm(p[:, None, :] - p[None, :, :], axis=-1)))


def polygon_defect(vertices) -> str | None:
    """What keeps ``vertices (k ≥ 3, 3)`` from being a planar convex polygon, as the end of
    a message (``"is not planar: ..."``), or None when it is one.

    The rules: no two vertices within :data:`REPEAT_TOL` × size; not all on one line;
    every vertex within :data:`PLANE_TOL` × size of the plane through the centroid with
    best-fitting normal ``n``; seen along ``n``, the polygon turns left (or goes straight)
    at every vertex and its exterior angles add up to 2π (once around: not
    self-intersecting)."""
    p = np.asarray(vertices, dtype=float)
    size = _size(p)
    d = np.linalg.norm(p[:, None, :] - p[None, :, :], axis=-1)
    i, j = np.nonzero(np.triu(d <= REPEAT_TOL * size, k=1))
    if size == 0.0 or i.size:
        a, b = (0, 1) if size == 0.0 else (int(i[0]), int(j[0]))
        return f"repeats a vertex: vertices {a} and {b} are the same point; give each vertex once"
    spread = np.linalg.svd(p - p.mean(axis=0), compute_uv=False)
    if spread[1] <= REPEAT_TOL * size:
        return "is degenerate: its vertices lie on one line, so it spans no plane"
    n = plane_normal(p)
    edges = np.roll(p, -1, axis=0) - p
    off = np.abs((p - p.mean(axis=0)) @ n)
    k = int(np.argmax(off))
    if off[k] > PLANE_TOL * size:
        return (f"is not planar: vertex {k} is {off[k]:.3g} mm off the plane that fits its vertices best "
                f"(allowed: {PLANE_TOL:g} × its size {size:.6g} mm); a polygon must be flat")
    nxt = np.roll(edges, -1, axis=0)
    turn = np.arctan2(np.cross(edges, nxt) @ n, np.einsum("ij,ij->i", edges, nxt))  # at vertex i+1
    if np.any(turn < -_TURN_TOL):
        k = (int(np.argmin(turn)) + 1) % len(p)
        return (f"is not convex: it turns the other way at vertex {k}; a polygon must be convex, its "
                f"vertices in order around it and its edges not crossing")
    total = float(turn.sum())
    if abs(total - 2 * math.pi) > _TURN_TOL * len(p):
        return (f"intersects itself: its edges go {total / (2 * math.pi):.3g} times around; give the vertices "
                f"in order around the polygon")
    return None


def normal_angle(normal, vertices) -> float:
    """Angle (radians, in [0, π/2]) between the line of ``normal`` and the normal of the
    polygon's plane: 0 when ``normal`` is perpendicular to the polygon, either way."""
    n = np.asarray(normal, dtype=float)
    n = n / np.linalg.norm(n)
    m = plane_normal(vertices)
    c = abs(float(n @ m))
    s = float(np.linalg.norm(np.cross(n, m)))
    return math.atan2(s, c)
