"""PNG pictures of the fields (matplotlib ``Figure`` objects, Agg canvas, no pyplot state).

Axes are in mm with equal aspect. Bodies much wider than tall (the 4000 × 200 mm bar)
get a 12-inch-wide figure whose height follows the body, with a horizontal colour bar
below the plot so that it does not squash it; compact bodies get a vertical colour bar.

Every picture of the body draws its boundary conditions (:mod:`.conditions`).

One function per picture and the layout helpers they share (figure size, colour bar,
legend, title, atomic save): about 450 lines, kept in one module so that every picture
follows the same layout rules.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib import colormaps
from matplotlib.collections import PolyCollection
from matplotlib.colors import Normalize, SymLogNorm
from matplotlib.figure import Figure
from matplotlib.patches import Patch
from matplotlib.tri import Triangulation
from scipy.spatial import cKDTree

from ..pieces import DEBRIS_AREA, DEBRIS_CELLS
from ..mesh import QuadMesh
from .conditions import NO_CONDITIONS, Conditions, bounds, draw_conditions, extent
from .files import atomic_path

__all__ = [
    "DAMAGE_LABEL",
    "DEBRIS_AREA",
    "DEBRIS_CELLS",
    "split_pieces",
    "plot_cells",
    "plot_damage",
    "plot_divergence",
    "divergence_scale",
    "plot_fragments",
    "plot_lines",
    "plot_nodal",
    "plot_temperature",
    "plot_velocity",
    "piece_labels",
    "reference_speed",
]

DPI = 150
DAMAGE_LABEL = "β+ (1 = sound, 0 = broken)"
_WIDE = 2.5  # aspect ratio (width / height) above which the colour bar goes below
_ARROWS = 40  # arrows along the longer side of the body in plot_velocity ...
_MAX_ARROWS = 400  # ... but about this many at most (compact bodies)


def _figure(mesh: QuadMesh, title: str, conditions: Conditions = NO_CONDITIONS) -> tuple[Figure, Axes, bool, list]:
    """A figure sized to the body and its drawn conditions, its axes (mm, equal aspect,
    fitted to them, the conditions drawn), whether the body is wide and the legend
    handles of the conditions."""
    lo, hi = bounds(mesh, conditions)
    lx, ly = float(hi[0] - lo[0]), float(hi[1] - lo[1])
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
    ax.set_title(_fit_title(title, size[0]))
    return fig, ax, wide, draw_conditions(ax, mesh, conditions)


def _fit_title(title: str, width_in: float) -> str:
    """``title`` on two lines (at its `` — ``) when it is too long for the figure's width
    at 12 pt, so that it is never clipped."""
    if len(title) * 12 * 0.55 / 72 > 0.92 * width_in and " — " in title:
        return title.replace(" — ", "\n", 1)
    return title


def _colorbar(fig: Figure, ax: Axes, mappable, label: str, wide: bool):
    """Horizontal bar below wide bodies, vertical bar on the right of compact ones."""
    if wide:
        return fig.colorbar(mappable, ax=ax, location="bottom", label=label, aspect=40, fraction=0.08, pad=0.02,
                            shrink=0.6)
    return fig.colorbar(mappable, ax=ax, location="right", label=label, fraction=0.05)


def _conditions_legend(fig: Figure, ax: Axes, handles: list, wide: bool) -> None:
    """A one-row legend of the drawn conditions in the figure's lower right corner (the
    scale key of :func:`plot_velocity` takes the lower left one; a wide body's colour bar
    is shortened to leave both free)."""
    if handles:
        fig.legend(handles=handles, loc="lower right", bbox_to_anchor=(1.0, 0.0), ncol=len(handles), fontsize=7,
                   frameon=False, borderaxespad=0.3, handlelength=1.6, columnspacing=1.2)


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
    mesh: QuadMesh, values: np.ndarray, title: str, label: str, cmap: str, vmin: float | None, vmax: float | None,
    conditions: Conditions = NO_CONDITIONS,
) -> tuple[Figure, Axes, bool]:
    """Figure with a Gouraud-shaded nodal field, its colour bar and the conditions."""
    values = _check(values, mesh.n_nodes, "nodal")
    fig, ax, wide, handles = _figure(mesh, title, conditions)
    m = ax.tripcolor(_triangulation(mesh), values, shading="gouraud", cmap=cmap, vmin=vmin, vmax=vmax)
    _colorbar(fig, ax, m, label, wide)
    _conditions_legend(fig, ax, handles, wide)
    return fig, ax, wide


def plot_nodal(
    path: str | Path,
    mesh: QuadMesh,
    values: np.ndarray,
    title: str,
    label: str,
    cmap: str = "viridis",
    vmin: float | None = None,
    vmax: float | None = None,
    conditions: Conditions = NO_CONDITIONS,
) -> Path:
    """Nodal (Q1) scalar field, Gouraud-shaded on the quads split into triangles."""
    fig, _, _ = _nodal_axes(mesh, values, title, label, cmap, vmin, vmax, conditions)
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
    conditions: Conditions = NO_CONDITIONS,
    norm: Normalize | None = None,
    ticks=None,
) -> Path:
    """Cell (P0) scalar field: one flat colour per quad (``norm`` replaces ``vmin, vmax``;
    ``ticks`` those of the colour bar)."""
    values = _check(values, mesh.n_cells, "cell")
    fig, ax, wide, handles = _figure(mesh, title, conditions)
    quads = PolyCollection(mesh.nodes[mesh.cells], array=values, cmap=cmap, edgecolors="face", linewidths=0.2,
                           norm=norm)
    if norm is None:
        quads.set_clim(vmin, vmax)
    ax.add_collection(quads)
    bar = _colorbar(fig, ax, quads, label, wide)
    if ticks is not None:
        bar.set_ticks(ticks, labels=[f"{t:.3g}" for t in ticks])
    _conditions_legend(fig, ax, handles, wide)
    return _save(fig, path)


def divergence_scale(div: np.ndarray, opening: float):
    """``(norm, colour-bar label, ticks)`` of :func:`plot_divergence`: symmetric-log,
    linear below ``opening``, when the largest ``|div|`` is above ten times it; linear
    otherwise (ticks None: matplotlib's)."""
    top = float(np.abs(div).max(initial=0.0))
    low = min(0.0, float(np.min(div, initial=0.0)))
    if opening > 0 and top > 10 * opening:
        norm = SymLogNorm(linthresh=opening, linscale=0.3, vmin=low, vmax=top, base=10)
        label = f"div U+ (1/s); log scale above {opening:.3g} = 0.01 V/h (opening)"
        decades = 10.0 ** np.arange(np.ceil(np.log10(opening)), np.floor(np.log10(top)) + 1)
        return norm, label, [0.0, opening, *decades[decades > 2 * opening]]
    return Normalize(vmin=low, vmax=max(top, opening, 1e-300)), "div U+ (1/s)", None


def plot_divergence(
    path: str | Path,
    mesh: QuadMesh,
    div: np.ndarray,
    title: str,
    opening: float,
    conditions: Conditions = NO_CONDITIONS,
) -> Path:
    """``div U+`` per cell on a symmetric-log scale, linear below ``opening`` (1/s: the
    regime's opening threshold, ``0.01 V / h̄``), so that the opening cracks, orders of
    magnitude below the brightest cell, still show; a plain linear scale when every
    value is below ``opening``."""
    div = _check(div, mesh.n_cells, "cell")
    norm, label, ticks = divergence_scale(div, opening)
    return plot_cells(path, mesh, div, title, label, cmap="magma", conditions=conditions, norm=norm, ticks=ticks)


def plot_damage(path: str | Path, mesh: QuadMesh, beta: np.ndarray, title: str,
                conditions: Conditions = NO_CONDITIONS) -> Path:
    """Damage map: β+ on ``RdYlBu`` over [0, 1] (red = broken, blue = sound)."""
    return plot_nodal(path, mesh, beta, title, DAMAGE_LABEL, cmap="RdYlBu", vmin=0.0, vmax=1.0,
                      conditions=conditions)


def plot_temperature(path: str | Path, mesh: QuadMesh, T_rise: np.ndarray, title: str, hottest,
                     conditions: Conditions = NO_CONDITIONS, label: str = "T+ − T- (K)") -> Path:
    """The temperature rise ``T+ − T-`` per cell (K) on ``inferno`` from 0 (black) to the
    largest rise (light yellow), the ``hottest`` cell (an index, or the indices of the
    cells as hot as the hottest, e.g. a symmetric pair) ringed, labelled with the rise and
    the positions (of a pair, both; of more, the first and how many more)."""
    T_rise = _check(T_rise, mesh.n_cells, "cell")
    cells = np.atleast_1d(np.asarray(hottest, dtype=np.int64))
    hottest = int(cells[0])
    fig, ax, wide, handles = _figure(mesh, title, conditions)
    quads = PolyCollection(mesh.nodes[mesh.cells], array=T_rise, cmap="inferno", edgecolors="face", linewidths=0.2)
    quads.set_clim(0.0, max(float(T_rise.max()), 1e-300))
    ax.add_collection(quads)
    _colorbar(fig, ax, quads, label, wide)
    ringed = mesh.cell_centroids[cells]
    ax.plot(ringed[:, 0], ringed[:, 1], linestyle="none", marker="o", markersize=9, markerfacecolor="none",
            markeredgecolor="cyan", markeredgewidth=1.5, zorder=6)
    x, y = mesh.cell_centroids[hottest]
    lo, hi = mesh.bounding_box
    right = x <= 0.5 * float(lo[0] + hi[0])
    where = " and ".join(f"({a:.0f}, {b:.0f})" for a, b in ringed)  # one cell or a pair: each named
    if len(ringed) > 2:
        where = f"({x:.0f}, {y:.0f}) and {len(ringed) - 1} more cells (ringed)"
    ax.annotate(f"hottest: +{T_rise[hottest]:.3g} K at {where} mm", (x, y), textcoords="offset points",
                xytext=(8 if right else -8, 8), ha="left" if right else "right", fontsize=8, zorder=7,
                bbox=dict(boxstyle="round,pad=0.2", facecolor="white", edgecolor="none", alpha=0.8))
    _conditions_legend(fig, ax, handles, wide)
    return _save(fig, path)


def _arrow_cells(mesh: QuadMesh) -> tuple[np.ndarray, float]:
    """Arrow cells and spacing ``s``: a grid of spacing ``s`` over the bounding box (about
    ``_ARROWS`` along the longer side, at most about ``_MAX_ARROWS`` in all), each point
    snapped to the nearest cell centroid, points farther than ``s`` from one dropped."""
    lo, _ = mesh.bounding_box
    lx, ly = extent(mesh)
    s = max(max(lx, ly) / _ARROWS, np.sqrt(lx * ly / _MAX_ARROWS))
    gx = lo[0] + s * (np.arange(max(1, round(lx / s))) + 0.5)
    gy = lo[1] + s * (np.arange(max(1, round(ly / s))) + 0.5)
    grid = np.column_stack([a.ravel() for a in np.meshgrid(gx, gy)])
    dist, cell = cKDTree(mesh.cell_centroids).query(grid)
    return np.unique(cell[dist <= s]), s


def reference_speed(top: float) -> float:
    """A round speed (mm/s) for the scale key: 1, 2 or 5 × 10^k, at most ``top``."""
    if top <= 0:
        return 0.0
    k = np.floor(np.log10(top))
    for m in (5.0, 2.0, 1.0):
        if m * 10**k <= top * (1 + 1e-12):
            return float(m * 10**k)
    return float(10**k)


def plot_velocity(path: str | Path, mesh: QuadMesh, U: np.ndarray, title: str,
                  conditions: Conditions = NO_CONDITIONS) -> Path:
    """``|U|`` (``U`` in mm/s, shown in m/s) as a nodal colour map with a sparse set of
    velocity arrows on top and a scale key (a reference arrow of a round speed) in the
    lower left corner.

    Arrows show the cell means of ``U`` at the centroids of a sparse set of cells; the
    longest is 0.9 of the arrow spacing.
    """
    U = np.asarray(U, dtype=float)
    if U.shape != (mesh.n_nodes, 2):
        raise ValueError(f"U must have shape ({mesh.n_nodes}, 2), got {U.shape}")
    speed = np.linalg.norm(U, axis=1)
    fig, ax, _ = _nodal_axes(mesh, speed / 1000.0, title, "|U+| (m/s)", "viridis", 0.0, None, conditions)
    cells, s = _arrow_cells(mesh)
    x, u = mesh.cell_centroids[cells], U[mesh.cells[cells]].mean(axis=1)
    top = np.linalg.norm(u, axis=1).max(initial=0.0)
    if top > 0:
        arrows = ax.quiver(x[:, 0], x[:, 1], u[:, 0], u[:, 1], angles="xy", scale_units="xy", scale=top / (0.9 * s),
                           pivot="mid", units="dots", width=2.0, color="white", edgecolor="black", linewidth=0.4,
                           zorder=4)
        ref = reference_speed(top)
        ax.quiverkey(arrows, X=0.06, Y=0.03, U=ref, label=f"scale: {ref / 1000.0:g} m/s", labelpos="E",
                     coordinates="figure", color="black", labelsep=0.05, fontproperties={"size": 8})
    return _save(fig, path)


_BROKEN = (0.78, 0.78, 0.78, 1.0)  # colour of the broken cells in plot_fragments
_DEBRIS = (0.45, 0.45, 0.45, 1.0)  # colour of the pieces too small to be listed
_LEGEND_PIECES = 12  # pieces listed one by one in the legend of plot_fragments, at most
_NOISE = 1e-3  # velocity components below this fraction of the largest speed show as 0


def _piece_colour(i: int):
    return colormaps["tab20"](i % 20)


def _clean(value: float, scale: float) -> float:
    """``value`` with float noise (below ``_NOISE × scale``) rounded to 0."""
    return 0.0 if abs(value) < _NOISE * scale else float(value)


def split_pieces(fragments: list[dict], fragment_id: np.ndarray, cell_areas: np.ndarray):
    """``(listed, small, rest)`` of :func:`plot_fragments`: the pieces of at least
    :data:`DEBRIS_CELLS` cells and :data:`DEBRIS_AREA` of the body's area, the
    ``_LEGEND_PIECES`` largest of them (``listed``); the mesh-scale debris below either
    bound (``small``); everything not listed (``rest``, ``small`` included)."""
    total = float(np.sum(cell_areas))
    cells = {int(f["id"]): fragment_id == int(f["id"]) for f in fragments}
    area = {i: float(np.sum(cell_areas[c])) for i, c in cells.items()}
    big = lambda f: cells[int(f["id"])].sum() >= DEBRIS_CELLS and area[int(f["id"])] >= DEBRIS_AREA * total  # noqa: E731
    by_size = sorted(fragments, key=lambda f: -area[int(f["id"])])
    listed = [f for f in by_size if big(f)][:_LEGEND_PIECES]
    ids = {int(f["id"]) for f in listed}
    return listed, [f for f in by_size if not big(f)], [f for f in fragments if int(f["id"]) not in ids]


def piece_labels(pieces: list[dict], v_scale: float, size: float) -> list[str]:
    """The legend line of each listed piece: ``id: v = (vx, vy) m/s, ω = ... rad/s,
    motion[, rotates]``, components below ``_NOISE × v_scale`` and angular velocities
    below ``_NOISE × v_scale / size`` shown as 0; a piece that deforms: ``id: deforms,
    U+·n from a to b m/s`` (its ``normal_velocity_range``, else ``|U+|`` over
    ``speed_range``)."""
    labels = []
    for f in pieces:
        vx, vy = (_clean(c, v_scale) / 1000.0 for c in f["velocity"])
        omega = _clean(float(f["angular_velocity"]), v_scale / size)
        motion = f.get("motion")
        what = "" if motion is None else f", {motion}" + (", rotates" if f.get("rotates") else "")
        label = f"{f['id']}: v = ({vx:.3g}, {vy:.3g}) m/s, ω = {omega:.3g} rad/s{what}"
        spread = f.get("normal_velocity_range") or f.get("speed_range")
        if motion == "deforms" and spread:  # not one velocity: the range over the piece
            kind = "U+·n" if f.get("normal_velocity_range") else "|U+|"
            label = f"{f['id']}: deforms, {kind} from {spread[0] / 1000.0:.3g} to {spread[1] / 1000.0:.3g} m/s"
        labels.append(label)
    return labels


def plot_fragments(
    path: str | Path,
    mesh: QuadMesh,
    fragment_id: np.ndarray,
    fragments: list[dict],
    title: str,
    conditions: Conditions = NO_CONDITIONS,
) -> Path:
    """Cells coloured by fragment (broken cells light grey), each listed fragment's mean
    velocity as an arrow in its colour from the cell nearest its centroid (a dot; the
    fastest arrow ``0.4 ×`` the body's smaller side long) with its id; a legend below the
    plot: each listed piece's velocity (m/s), angular velocity and motion, the debris.

    A piece that deforms (``motion``) gets no arrow: the legend gives the range of its
    normal velocity (``normal_velocity_range``, else ``speed_range``).

    Listed are the pieces of at least :data:`DEBRIS_CELLS` cells and :data:`DEBRIS_AREA`
    of the body's area (the ``_LEGEND_PIECES`` largest; :func:`split_pieces`); smaller
    ones are mesh-scale debris: drawn dark grey, counted in the legend, given no arrow
    and no velocity (so are pieces past the largest ``_LEGEND_PIECES``). Components below
    ``_NOISE`` times the largest listed speed (and angular velocities below ``_NOISE``
    times that speed over the body's smaller side) show as 0.

    ``fragments``: the summary's fragment dicts (``id``, ``n_cells``, ``area``, ``centroid``,
    ``velocity``, ``angular_velocity``, optionally ``motion`` and ``rotates``), ids ``0..n-1``.
    """
    fragment_id = np.asarray(fragment_id)
    if fragment_id.shape != (mesh.n_cells,):
        raise ValueError(f"fragment_id must have shape ({mesh.n_cells},), got {fragment_id.shape}")
    listed, small, debris = split_pieces(fragments, fragment_id, mesh.cell_areas)
    listed_ids = {int(f["id"]) for f in listed}
    fig, ax, wide, condition_handles = _figure(mesh, title, conditions)
    colours = np.array([_BROKEN if i < 0 else (_piece_colour(int(i)) if int(i) in listed_ids else _DEBRIS)
                        for i in fragment_id])
    ax.add_collection(PolyCollection(mesh.nodes[mesh.cells], facecolors=colours, edgecolors="face", linewidths=0.2))
    lx, ly = extent(mesh)
    listed = sorted(listed, key=lambda f: int(f["id"]))
    v_scale = max((float(np.linalg.norm(f["velocity"])) for f in listed), default=0.0)
    if listed:
        centroids = mesh.cell_centroids
        anchors = []
        for f in listed:  # the piece's cell nearest its centroid: inside the piece (a ring's centroid is not)
            cells = np.flatnonzero(fragment_id == int(f["id"]))
            c = np.asarray(f["centroid"], dtype=float)
            anchors.append(centroids[cells[np.argmin(np.linalg.norm(centroids[cells] - c, axis=1))]] if cells.size
                           else c)
        xc = np.array(anchors)
        v = np.array([[0.0, 0.0] if f.get("motion") == "deforms" else [_clean(c, v_scale) for c in f["velocity"]]
                      for f in listed], dtype=float)
        if v_scale > 0:  # each piece's arrow in its own colour, outlined
            ax.quiver(xc[:, 0], xc[:, 1], v[:, 0], v[:, 1], angles="xy", scale_units="xy",
                      scale=v_scale / (0.4 * min(lx, ly)), units="dots", width=3.0, zorder=3,
                      color=[_piece_colour(int(f["id"])) for f in listed], edgecolor="black", linewidth=0.8)
        ax.plot(xc[:, 0], xc[:, 1], "k.", markersize=3, zorder=4)
        middle = 0.5 * float(mesh.bounding_box[0][0] + mesh.bounding_box[1][0])
        for f, x in zip(listed, xc):  # the id on the side toward the middle: never under a clamp or an edge
            right = x[0] <= middle
            ax.annotate(str(f["id"]), x, textcoords="offset points", xytext=(3 if right else -3, 3),
                        ha="left" if right else "right", fontsize=7, zorder=7,
                        bbox=dict(boxstyle="round,pad=0.1", facecolor="white", edgecolor="none", alpha=0.7))
    handles = [Patch(facecolor=_piece_colour(int(f["id"])), label=label)
               for f, label in zip(listed, piece_labels(listed, v_scale, min(lx, ly)))]
    if small:
        handles.append(Patch(facecolor=_DEBRIS, label=f"{len(small)} piece(s) under {DEBRIS_CELLS} cells or "
                             f"{100 * DEBRIS_AREA:g} % of the area: mesh-scale debris, no velocity shown"))
    if len(debris) > len(small):
        handles.append(Patch(facecolor=_DEBRIS, label=f"{len(debris) - len(small)} more piece(s), smaller than the "
                             f"{_LEGEND_PIECES} listed: no velocity shown"))
    if np.any(fragment_id < 0):
        handles.append(Patch(facecolor=_BROKEN, label="broken (mean β+ ≤ 0.5)"))
    handles += condition_handles
    ncol = 2 if len(handles) > 3 else 1
    rows = -(-len(handles) // ncol)
    w, h = fig.get_size_inches()  # no colour bar: the plot, the title and labels, the legend below
    if wide:
        fig.set_size_inches(w, h - 0.7 + 0.2 * rows)
    else:
        fig.set_size_inches(max(w, 9.0 if ncol == 2 else w), h + 0.2 * rows)
    fig.legend(handles=handles, loc="outside lower center", ncol=ncol, fontsize=8, frameon=False)
    return _save(fig, path)


_STYLES = ("-", "--", ":", "-.")


def plot_lines(path: str | Path, x: np.ndarray, values: np.ndarray, heights, title: str) -> Path:
    """``U+_x`` (top) and ``U+_y`` (bottom) in m/s along horizontal lines ``y = heights``
    against ``x`` (mm); ``values`` ``(n_lines, n_x, 2)`` in mm/s, NaN outside the body
    (``(n_lines, n_x, 3)`` on a 3-D body: a third panel, ``U+_z``).
    Each line has its own colour and dash pattern, the later ones drawn thinner on top,
    so that coinciding curves (the two halves of a symmetric ring) both show; a panel
    whose values all lie within ``_NOISE`` of the largest speed is drawn at ``±`` that
    bound, so that float noise shows as the flat 0 it is."""
    values = np.asarray(values, dtype=float)
    heights = np.atleast_1d(heights)
    if values.ndim != 3 or values.shape[0] != heights.size or values.shape[1] != np.size(x) or \
            values.shape[2] not in (2, 3):
        raise ValueError(f"values must have shape ({heights.size}, {np.size(x)}, 2 or 3), got {values.shape}")
    k = values.shape[2]
    fig = Figure(figsize=(12.0, 3.0 * k), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(k, 1, sharex=True)
    fig.suptitle(title)
    scale = float(np.nanmax(np.abs(values), initial=0.0))
    for j, (ax, name) in enumerate(zip(axes, ("U+_x", "U+_y", "U+_z"))):
        for i, y in enumerate(heights):
            ax.plot(x, values[i, :, j] / 1000.0, label=f"y = {float(y):g} mm", linestyle=_STYLES[i % len(_STYLES)],
                    linewidth=2.2 - 0.8 * min(i, 1), zorder=2 + i)
        ax.axhline(0.0, color="0.6", linewidth=0.6)
        lo, hi = ax.get_ylim()
        floor = _NOISE * scale / 1000.0  # float noise (1e-12 m/s on a rigid rebound) stays a flat 0
        if hi - lo < 2 * floor:
            ax.set_ylim(-floor, floor)
        ax.set_ylabel(f"{name} (m/s)")
        ax.grid(True, linewidth=0.3)
        ax.legend(fontsize=8, loc="best")
    axes[0].set_title("U+ along horizontal lines (jumps at fractures, linear on rigid pieces; gaps outside the body)",
                      fontsize=9)
    axes[-1].set_xlabel("x (mm)")
    return _save(fig, path)
