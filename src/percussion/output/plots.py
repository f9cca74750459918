"""PNG pictures of the fields (matplotlib ``Figure`` objects, Agg canvas, no pyplot state).

Axes are in mm with equal aspect. Bodies much wider than tall (the 4000 × 200 mm bar)
get a 12-inch-wide figure whose height follows the body, with a horizontal colour bar
below the plot so that it does not squash it; compact bodies get a vertical colour bar.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib import colormaps
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.tri import Triangulation
from scipy.spatial import cKDTree

from ..mesh import QuadMesh
from .files import atomic_path

__all__ = ["DAMAGE_LABEL", "plot_cells", "plot_damage", "plot_fragments", "plot_lines", "plot_nodal", "plot_velocity"]

DPI = 150
DAMAGE_LABEL = "β+ (1 = sound, 0 = broken)"
_WIDE = 2.5  # aspect ratio (width / height) above which the colour bar goes below
_ARROWS = 40  # arrows along the longer side of the body in plot_velocity ...
_MAX_ARROWS = 400  # ... but about this many at most (compact bodies)


def _extent(mesh: QuadMesh) -> tuple[float, float]:
    lo, hi = mesh.bounding_box
    return float(hi[0] - lo[0]), float(hi[1] - lo[1])


def _figure(mesh: QuadMesh, title: str) -> tuple[Figure, Axes, bool]:
    """A figure sized to the body, its axes (mm, equal aspect, fitted to the body)
    and whether the body is wide."""
    lo, hi = mesh.bounding_box
    lx, ly = _extent(mesh)
    aspect = lx / ly
    wide = aspect > _WIDE
    if wide:  # 12 in wide: about 11 in of plot, its height following the body, + labels and bar
        size = (12.0, float(np.clip(11.0 / aspect, 0.4, 4.4)) + 1.7)
    else:  # about 6.5 in of plot on the longer side, vertical bar on the right
        size = (1.6 + 6.5 * min(aspect, 1.0), 1.2 + 6.5 * min(1.0 / aspect, 1.0))
    fig = Figure(figsize=size, dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    pad = 0.01 * max(lx, ly)
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_title(title)
    return fig, ax, wide


def _colorbar(fig: Figure, ax: Axes, mappable, label: str, wide: bool) -> None:
    """Horizontal bar below wide bodies, vertical bar on the right of compact ones."""
    if wide:
        fig.colorbar(mappable, ax=ax, location="bottom", label=label, aspect=60, fraction=0.08, pad=0.02)
    else:
        fig.colorbar(mappable, ax=ax, location="right", label=label, fraction=0.05)


def _save(fig: Figure, path: str | Path) -> Path:
    """Save at ``DPI`` (format from the suffix), atomically."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=DPI, format=Path(path).suffix.lstrip(".") or "png")
    return Path(path)


def _check(values: np.ndarray, size: int, what: str) -> np.ndarray:
    values = np.asarray(values, dtype=float)
    if values.shape != (size,):
        raise ValueError(f"{what} values must have shape ({size},), got {values.shape}")
    if not np.all(np.isfinite(values)):
        raise ValueError(f"{what} values contain NaN or inf")
    return values


def _triangulation(mesh: QuadMesh) -> Triangulation:
    """Each quad split into the triangles (0, 1, 2) and (0, 2, 3)."""
    c = mesh.cells
    tris = np.concatenate([c[:, [0, 1, 2]], c[:, [0, 2, 3]]])
    return Triangulation(mesh.nodes[:, 0], mesh.nodes[:, 1], tris)


def _nodal_axes(
    mesh: QuadMesh, values: np.ndarray, title: str, label: str, cmap: str, vmin: float | None, vmax: float | None
) -> tuple[Figure, Axes]:
    """Figure with a Gouraud-shaded nodal field and its colour bar."""
    values = _check(values, mesh.n_nodes, "nodal")
    fig, ax, wide = _figure(mesh, title)
    m = ax.tripcolor(_triangulation(mesh), values, shading="gouraud", cmap=cmap, vmin=vmin, vmax=vmax)
    _colorbar(fig, ax, m, label, wide)
    return fig, ax


def plot_nodal(
    path: str | Path,
    mesh: QuadMesh,
    values: np.ndarray,
    title: str,
    label: str,
    cmap: str = "viridis",
    vmin: float | None = None,
    vmax: float | None = None,
) -> Path:
    """Nodal (Q1) scalar field, Gouraud-shaded on the quads split into triangles."""
    fig, _ = _nodal_axes(mesh, values, title, label, cmap, vmin, vmax)
    return _save(fig, path)


def plot_cells(
    path: str | Path,
    mesh: QuadMesh,
    values: np.ndarray,
    title: str,
    label: str,
    cmap: str = "viridis",
    vmin: float | None = None,
    vmax: float | None = None,
) -> Path:
    """Cell (P0) scalar field: one flat colour per quad."""
    values = _check(values, mesh.n_cells, "cell")
    fig, ax, wide = _figure(mesh, title)
    quads = PolyCollection(mesh.nodes[mesh.cells], array=values, cmap=cmap, edgecolors="face", linewidths=0.2)
    quads.set_clim(vmin, vmax)
    ax.add_collection(quads)
    _colorbar(fig, ax, quads, label, wide)
    return _save(fig, path)


def plot_damage(path: str | Path, mesh: QuadMesh, beta: np.ndarray, title: str) -> Path:
    """Damage map: β+ on ``RdYlBu`` over [0, 1] (red = broken, blue = sound)."""
    return plot_nodal(path, mesh, beta, title, DAMAGE_LABEL, cmap="RdYlBu", vmin=0.0, vmax=1.0)


def _arrow_cells(mesh: QuadMesh) -> tuple[np.ndarray, float]:
    """Arrow cells and spacing ``s``: a grid of spacing ``s`` over the bounding box (about
    ``_ARROWS`` along the longer side, at most about ``_MAX_ARROWS`` in all), each point
    snapped to the nearest cell centroid, points farther than ``s`` from one dropped."""
    lo, _ = mesh.bounding_box
    lx, ly = _extent(mesh)
    s = max(max(lx, ly) / _ARROWS, np.sqrt(lx * ly / _MAX_ARROWS))
    gx = lo[0] + s * (np.arange(max(1, round(lx / s))) + 0.5)
    gy = lo[1] + s * (np.arange(max(1, round(ly / s))) + 0.5)
    grid = np.column_stack([a.ravel() for a in np.meshgrid(gx, gy)])
    dist, cell = cKDTree(mesh.cell_centroids).query(grid)
    return np.unique(cell[dist <= s]), s


def plot_velocity(path: str | Path, mesh: QuadMesh, U: np.ndarray, title: str) -> Path:
    """``|U|`` as a nodal colour map with a sparse set of velocity arrows on top.

    Arrows show the cell means of ``U`` at the centroids of a sparse set of cells; the
    longest is 0.9 of the arrow spacing.
    """
    U = np.asarray(U, dtype=float)
    if U.shape != (mesh.n_nodes, 2):
        raise ValueError(f"U must have shape ({mesh.n_nodes}, 2), got {U.shape}")
    speed = np.linalg.norm(U, axis=1)
    fig, ax = _nodal_axes(mesh, speed, title, "|U+| (mm/s)", "viridis", 0.0, None)
    cells, s = _arrow_cells(mesh)
    x, u = mesh.cell_centroids[cells], U[mesh.cells[cells]].mean(axis=1)
    top = np.linalg.norm(u, axis=1).max(initial=0.0)
    if top > 0:
        ax.quiver(x[:, 0], x[:, 1], u[:, 0], u[:, 1], angles="xy", scale_units="xy", scale=top / (0.9 * s),
                  pivot="mid", units="dots", width=2.0, color="white", edgecolor="black", linewidth=0.4)
    return _save(fig, path)


_BROKEN = (0.78, 0.78, 0.78, 1.0)  # colour of the broken cells in plot_fragments
_LEGEND_PIECES = 12  # pieces listed one by one in the legend of plot_fragments


def _piece_colour(i: int):
    return colormaps["tab20"](i % 20)


def plot_fragments(
    path: str | Path,
    mesh: QuadMesh,
    fragment_id: np.ndarray,
    fragments: list[dict],
    title: str,
) -> Path:
    """Cells coloured by fragment (broken cells grey), each fragment's mean velocity as an
    arrow in its colour from its centroid (a dot; the fastest arrow ``0.4 ×`` the body's
    smaller side long) and its id;
    the legend lists the largest pieces: velocity (m/s), angular velocity and motion.

    ``fragments``: the summary's fragment dicts (``id``, ``centroid``, ``velocity``,
    ``angular_velocity``, optionally ``motion`` and ``rotates``), ids ``0..n-1``.
    """
    fragment_id = np.asarray(fragment_id)
    if fragment_id.shape != (mesh.n_cells,):
        raise ValueError(f"fragment_id must have shape ({mesh.n_cells},), got {fragment_id.shape}")
    fig, ax, wide = _figure(mesh, title)
    colours = np.array([_BROKEN if i < 0 else _piece_colour(int(i)) for i in fragment_id])
    ax.add_collection(PolyCollection(mesh.nodes[mesh.cells], facecolors=colours, edgecolors="face", linewidths=0.2))
    lx, ly = _extent(mesh)
    if fragments:
        xc = np.array([f["centroid"] for f in fragments], dtype=float)
        v = np.array([f["velocity"] for f in fragments], dtype=float)
        top = np.linalg.norm(v, axis=1).max(initial=0.0)
        if top > 0:  # each piece's arrow in its own colour, outlined, from its centroid
            ax.quiver(xc[:, 0], xc[:, 1], v[:, 0], v[:, 1], angles="xy", scale_units="xy",
                      scale=top / (0.4 * min(lx, ly)), units="dots", width=3.0, zorder=3,
                      color=[_piece_colour(int(f["id"])) for f in fragments], edgecolor="black", linewidth=0.8)
            ax.plot(xc[:, 0], xc[:, 1], "k.", markersize=3, zorder=4)
        if len(fragments) <= 40:
            for f, x in zip(fragments, xc):
                ax.annotate(str(f["id"]), x, textcoords="offset points", xytext=(3, 3), fontsize=7, zorder=4)
    handles = []
    for f in fragments[:_LEGEND_PIECES]:
        vx, vy = (c / 1000.0 for c in f["velocity"])
        motion = f.get("motion")
        what = "" if motion is None else f", {motion}" + (", rotates" if f.get("rotates") else "")
        label = f"{f['id']}: v = ({vx:.3g}, {vy:.3g}) m/s, ω = {f['angular_velocity']:.3g} rad/s{what}"
        handles.append(Patch(facecolor=_piece_colour(int(f["id"])), label=label))
    if len(fragments) > _LEGEND_PIECES:
        handles.append(Line2D([], [], linestyle="none", label=f"… and {len(fragments) - _LEGEND_PIECES} smaller pieces"))
    handles.append(Patch(facecolor=_BROKEN, label="broken (mean β+ ≤ 0.5)"))
    if wide:
        ncol = 2 if len(handles) > 3 else 1
        rows = -(-len(handles) // ncol)
        w, _ = fig.get_size_inches()  # no colour bar: the plot, the title and labels, the legend
        fig.set_size_inches(w, float(np.clip(11.0 / (lx / ly), 0.4, 4.4)) + 1.0 + 0.2 * rows)
        fig.legend(handles=handles, loc="outside lower center", ncol=ncol, fontsize=8, frameon=False)
    else:
        w, h = fig.get_size_inches()
        fig.set_size_inches(w + 3.8, h)
        fig.legend(handles=handles, loc="outside right upper", fontsize=8, frameon=False)
    return _save(fig, path)


def plot_lines(path: str | Path, x: np.ndarray, values: np.ndarray, heights, title: str) -> Path:
    """``U+_x`` (top) and ``U+_y`` (bottom) in m/s along horizontal lines ``y = heights``
    against ``x`` (mm); ``values`` ``(n_lines, n_x, 2)`` in mm/s, NaN outside the body."""
    values = np.asarray(values, dtype=float)
    heights = np.atleast_1d(heights)
    if values.ndim != 3 or values.shape[0] != heights.size or values.shape[1:] != (np.size(x), 2):
        raise ValueError(f"values must have shape ({heights.size}, {np.size(x)}, 2), got {values.shape}")
    fig = Figure(figsize=(12.0, 6.0), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 1, sharex=True)
    fig.suptitle(title)
    for j, (ax, name) in enumerate(zip(axes, ("U+_x", "U+_y"))):
        for i, y in enumerate(heights):
            ax.plot(x, values[i, :, j] / 1000.0, label=f"y = {float(y):g} mm", linewidth=1.2)
        ax.axhline(0.0, color="0.6", linewidth=0.6)
        ax.set_ylabel(f"{name} (m/s)")
        ax.grid(True, linewidth=0.3)
    axes[0].legend(fontsize=8)
    axes[0].set_title("horizontal velocity along horizontal lines (jumps at fractures, linear on rigid pieces)",
                      fontsize=9)
    axes[1].set_xlabel("x (mm)")
    return _save(fig, path)
