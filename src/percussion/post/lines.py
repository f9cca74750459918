"""A nodal Q1 field along horizontal lines (the paper's Fig. 4: ``U+_x`` along two lines).

On a hexahedral mesh the lines run along ``x`` at the heights ``y`` and at mid-depth
``z`` (the middle of the bounding box): each sample point is located in its hexahedron
and interpolated by :func:`percussion.transfer.locate` (Newton's method on the trilinear
map); points outside the body get NaN there too.

:func:`sample_lines` evaluates the field at points ``(x, y)`` of horizontal lines
``y = const``: for each line it finds the interval that each crossed cell cuts out of
the line (convex quads: the extreme crossings of its four edges), locates every sample
point in those intervals by a binary search, inverts the cell's bilinear map by Newton's
method and interpolates with the four Q1 shape functions of
:func:`percussion.operators.shape_functions` — all vectorized. Points
outside the body (the hole of a ring, beyond its ends) get NaN.
:func:`lines_csv_text` formats the result as CSV, one column per line and component
(``output/report.py`` writes it as ``lines.csv``).
"""

from __future__ import annotations

import io
import numpy as np

from ..mesh import QuadMesh
from ..operators import shape_functions
from ..mesh.hex import trilinear_shape_functions as trilinear
from ..transfer import locate

__all__ = ["default_heights", "mid_depth", "sample_lines", "lines_csv_text", "column_names"]

_INSIDE = 1e-9  # a point is in a hexahedron when max |ξ_i| ≤ 1 + this


def mid_depth(mesh) -> float | None:
    """The depth ``z`` of the lines on a 3-D mesh (the middle of its bounding box); None in 2-D."""
    if mesh.dim != 3:
        return None
    lo, hi = mesh.bounding_box
    return float(0.5 * (lo[2] + hi[2]))


def default_heights(mesh: QuadMesh) -> tuple[float, float]:
    """1/4 and 3/4 of the height of the body's bounding box."""
    lo, hi = mesh.bounding_box
    return float(lo[1] + 0.25 * (hi[1] - lo[1])), float(lo[1] + 0.75 * (hi[1] - lo[1]))


def _inverse_map(corners: np.ndarray, points: np.ndarray, iterations: int = 30) -> tuple[np.ndarray, np.ndarray]:
    """Reference coordinates ``(ξ, η)`` of ``points (k, 2)`` in the quads ``corners (k, 4, 2)``."""
    xi = np.zeros(len(points))
    eta = np.zeros(len(points))
    scale = np.abs(corners - corners.mean(axis=1, keepdims=True)).max(axis=(1, 2))
    for _ in range(iterations):
        N, dN = shape_functions(np.column_stack([xi, eta]))
        r = np.einsum("ka,kai->ki", N, corners) - points
        if np.all(np.abs(r).max(axis=1) <= 1e-14 * scale):
            break
        J = np.einsum("kaj,kai->kij", dN, corners)  # J[k, i, j] = d x_i / d ξ_j
        step = np.linalg.solve(J, r[..., None])[..., 0]
        xi, eta = xi - step[:, 0], eta - step[:, 1]
    return xi, eta


def _line_intervals(mesh: QuadMesh, y: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cells crossed by the line ``y`` and the interval ``[x_lo, x_hi]`` each cuts out of it."""
    p = mesh.nodes[mesh.cells]  # (m, 4, 2)
    ya, yb = p[..., 1], np.roll(p[..., 1], -1, axis=1)
    xa, xb = p[..., 0], np.roll(p[..., 0], -1, axis=1)
    lo_y, hi_y = np.minimum(ya, yb), np.maximum(ya, yb)
    crosses = (lo_y <= y) & (y <= hi_y)
    flat = ya == yb
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(flat, 0.0, (y - ya) / (yb - ya))
    x = xa + t * (xb - xa)
    lo = np.where(crosses, np.where(flat, np.minimum(xa, xb), x), np.inf).min(axis=1)
    hi = np.where(crosses, np.where(flat, np.maximum(xa, xb), x), -np.inf).max(axis=1)
    cells = np.flatnonzero(np.isfinite(lo))
    return cells, lo[cells], hi[cells]


def sample_lines(
    mesh: QuadMesh, field: np.ndarray, heights, x: np.ndarray | None = None, spacing: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Values of the nodal ``field`` (``(n,)`` or ``(n, k)``) along the lines ``y = heights``.

    ``x``: the abscissae (default: from the left to the right end of the bounding box with
    ``spacing``, default a quarter of the mean element size). Returns ``(x (p,),
    values (n_lines, p) or (n_lines, p, k))``, NaN where a point is outside the body.
    """
    field = np.asarray(field, dtype=float)
    if field.shape[0] != mesh.n_nodes:
        raise ValueError(f"the field has {field.shape[0]} rows, the mesh has {mesh.n_nodes} nodes")
    heights = np.atleast_1d(np.asarray(heights, dtype=float))
    lo, hi = mesh.bounding_box
    if x is None:
        spacing = 0.25 * mesh.h if spacing is None else float(spacing)
        n = max(2, int(np.ceil((hi[0] - lo[0]) / spacing)) + 1)
        x = np.linspace(lo[0], hi[0], n)
    x = np.asarray(x, dtype=float)
    if mesh.dim == 3:
        return x, _sample_lines_3d(mesh, field, heights, x)
    tol = 1e-9 * float(np.hypot(*(hi - lo)))
    values = np.full((heights.size, x.size) + field.shape[1:], np.nan)
    flat = field.reshape(mesh.n_nodes, -1)
    for i, y in enumerate(heights):
        cells, a, b = _line_intervals(mesh, y)
        if cells.size == 0:
            continue
        order = np.lexsort((b, a))  # by start, the longest last among equal starts
        cells, a, b = cells[order], a[order], b[order]
        k = np.searchsorted(a, x + tol, side="right") - 1
        inside = (k >= 0) & (x <= b[np.maximum(k, 0)] + tol)
        if not inside.any():
            continue
        c = cells[k[inside]]
        pts = np.column_stack([x[inside], np.full(inside.sum(), y)])
        xi, eta = _inverse_map(mesh.nodes[mesh.cells[c]], pts)
        N, _ = shape_functions(np.clip(np.column_stack([xi, eta]), -1, 1))
        v = np.einsum("ka,kaj->kj", N, flat[mesh.cells[c]])
        values[i, inside] = v.reshape((-1,) + field.shape[1:])
    return x, values


def _sample_lines_3d(mesh, field: np.ndarray, heights: np.ndarray, x: np.ndarray) -> np.ndarray:
    """:func:`sample_lines` on a hexahedral mesh: the lines ``(x, y = height, z = mid-depth)``."""
    z = mid_depth(mesh)
    points = np.column_stack([np.tile(x, heights.size), np.repeat(heights, x.size), np.full(x.size * heights.size, z)])
    cell, xi = locate(mesh, points, clamp=False)
    inside = np.abs(xi).max(axis=1) <= 1.0 + _INSIDE
    N, _ = trilinear(np.clip(xi, -1.0, 1.0))
    flat = field.reshape(mesh.n_nodes, -1)
    v = np.einsum("ka,kaj->kj", N, flat[mesh.cells[cell]])
    v[~inside] = np.nan
    return v.reshape((heights.size, x.size) + field.shape[1:])


def column_names(heights, components=("x", "y"), depth: float | None = None) -> list[str]:
    """CSV header with units: ``x (mm)``, then ``U+_<c> at y=<height> mm (mm/s)`` for
    each line and component (``at y=<height> mm z=<depth> mm`` on a 3-D body's lines)."""
    at = "" if depth is None else f" z={float(depth):g} mm"
    return ["x (mm)"] + [f"U+_{c} at y={float(y):g} mm{at} (mm/s)" for y in np.atleast_1d(heights) for c in components]


def lines_csv_text(x: np.ndarray, values: np.ndarray, heights, depth: float | None = None) -> str:
    """CSV text: column ``x`` (mm), then one column per line and velocity component
    (mm/s), units in the header (:func:`column_names`; ``depth``: the lines' ``z`` on a
    3-D body); empty where the point is outside the body."""
    heights = np.atleast_1d(heights)
    columns = [x] + [values[i, :, j] for i in range(len(heights)) for j in range(values.shape[2])]
    table = np.column_stack(columns)
    out = io.StringIO()
    out.write(",".join(column_names(heights, ("x", "y", "z")[: values.shape[2]], depth)) + "\n")
    for row in table:
        out.write(",".join("" if np.isnan(v) else repr(float(v)) for v in row) + "\n")
    return out.getvalue()
