"""PNG pictures of 3-D fields on hexahedral meshes (matplotlib ``Figure`` objects, Agg canvas).

Two kinds of picture, each following the layout rules of :mod:`.plots` (DPI, titles,
atomic save, the pieces' colours and legend lines):

* **the outer surface** (:func:`plot_surface_damage`, :func:`plot_surface_pieces`): the
  boundary faces (``mesh.boundary_facets``, outward) seen from a stated direction
  (:func:`view_direction`, written in the title: ``seen from (1, −1, 1)``), drawn with
  ``mpl_toolkits.mplot3d``'s ``Poly3DCollection`` in an orthographic projection. Only the
  faces turned toward the viewer are drawn (their outward normal has a positive
  component along the direction of view), so a convex body has no face hidden behind
  another and the depth sort of the collection only matters for a body with a hole
  (a ring); each face is flat-coloured (the mean of the nodal field over its four nodes,
  or its cell's piece) and shaded by a light from above and to the left of the viewer,
  so that the body's sides differ in brightness. The box aspect is the body's true
  extents (``set_box_aspect``): a 4000 × 200 × 200 bar stays twenty times longer than
  thick. The clamped, struck and obstacle polygons of the scenario are outlined;
* **the three mid-planes** (:func:`plot_sections`): the sections ``x``, ``y``, ``z`` =
  the middle of the bounding box (:func:`section`: the polygon each cut cell leaves in
  the plane, flat-coloured by the mean of the field at its vertices for a nodal field,
  the cell's value for a cell field), each in its own panel with equal aspect; panels
  much wider than tall (the bar's ``x–y`` and ``x–z`` sections) get a full-width row
  each, the compact ones share a row, and one colour bar below serves all.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.cm import ScalarMappable
from matplotlib.collections import PolyCollection
from matplotlib.colors import Normalize, to_rgba_array
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from ..pieces import DEBRIS_AREA, DEBRIS_CELLS
from .plots import (
    _BROKEN, _DEBRIS, _LEGEND_PIECES, _NOISE, _WIDE, DAMAGE_LABEL, DPI, _check, _clean, _fit_title, _piece_colour,
    _save, split_pieces,
)

__all__ = [
    "DEFAULT_VIEW",
    "Outline",
    "outlines_of",
    "view_direction",
    "camera",
    "visible_faces",
    "section",
    "surface_patches",
    "plot_surface",
    "plot_surface_damage",
    "plot_surface_pieces",
    "plot_sections",
    "piece_labels_3d",
]

#: the isometric view: from the right (+x), above (+y: the height, as in the 2-D
#: pictures) and in front (+z)
DEFAULT_VIEW = (1.0, 1.0, 1.0)
#: a body this many times longer along one axis than along the others is seen from a
#: direction more nearly across that axis, so that it fills a wide picture
_LONG = 4.0
_LIGHT_MIX = (0.45, 0.55)  # face brightness: first + second × max(0, n · light)
_SECTION_AXES = {0: (2, 1), 1: (0, 2), 2: (0, 1)}  # the in-plane (horizontal, vertical) axes of each section
_NAMES = "xyz"
#: the twelve edges of a hexahedron (local nodes, VTK order)
_HEX_EDGES = np.array([[0, 1], [1, 2], [2, 3], [3, 0], [4, 5], [5, 6], [6, 7], [7, 4], [0, 4], [1, 5], [2, 6], [3, 7]])


# ----------------------------------------------------------------------- the view


def view_direction(mesh) -> tuple[float, float, float]:
    """The direction the surface is seen from (toward the viewer, not normalized), ``y``
    up: the isometric :data:`DEFAULT_VIEW` ``(1, 1, 1)``; for a body at least
    :data:`_LONG` times longer along one axis than across, a direction nearly across that
    axis, so that the body runs across the picture: ``(1, 2, 4)`` for ``x`` (mostly from
    the front, as the 2-D pictures), ``(2, 1, 4)`` for ``y``, ``(4, 2, 1)`` for ``z``."""
    lo, hi = mesh.bounding_box
    L = np.asarray(hi, dtype=float) - np.asarray(lo, dtype=float)
    for axis, direction in ((0, (1.0, 2.0, 4.0)), (1, (2.0, 1.0, 4.0)), (2, (4.0, 2.0, 1.0))):
        if L[axis] >= _LONG * max(np.delete(L, axis)):
            return direction
    return DEFAULT_VIEW


def _shown(direction) -> str:
    """``(1, −1, 1)``: the direction as the title gives it."""
    return "(" + ", ".join(f"{c:g}".replace("-", "−") for c in direction) + ")"


def _face_normals(mesh, faces: np.ndarray) -> np.ndarray:
    """Unit outward normals of the quadrilateral ``faces (f, 4)`` (Newell's formula)."""
    p = mesh.nodes[faces]
    n = np.cross(p, np.roll(p, -1, axis=1)).sum(axis=1)
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def visible_faces(mesh, direction) -> np.ndarray:
    """Indices (into ``mesh.boundary_facets``) of the boundary faces turned toward a viewer
    in ``direction``: their outward normal has a positive component along it."""
    d = np.asarray(direction, dtype=float)
    return np.flatnonzero(_face_normals(mesh, mesh.boundary_facets) @ (d / np.linalg.norm(d)) > 0.0)


def _light(direction) -> np.ndarray:
    """A light from above the viewer's left shoulder: the view direction turned toward
    ``+y`` (up) and to the viewer's left, unit length."""
    view = camera(direction)
    light = view[2] + 0.8 * view[1] - 0.6 * view[0]
    return light / np.linalg.norm(light)


def _shade(colours: np.ndarray, normals: np.ndarray, direction) -> np.ndarray:
    """RGBA ``colours`` darkened by the light of :func:`_light` on faces of ``normals``."""
    lit = _LIGHT_MIX[0] + _LIGHT_MIX[1] * np.clip(normals @ _light(direction), 0.0, 1.0)
    out = np.array(colours, dtype=float)
    out[:, :3] *= lit[:, None]
    return out


def corner_patches(polygons: list[np.ndarray], values: list[np.ndarray]) -> tuple[list[np.ndarray], np.ndarray]:
    """A nodal field drawn flat but node by node: each polygon (``k`` vertices) split into
    its ``k`` corner patches (a vertex, the midpoints of its two sides, the polygon's
    mean point), each patch the value at its vertex. A crack through a layer of nodes
    (β+ = 0 there) so shows as a band in the colour of β+ = 0 instead of the 0.5 of the
    cells' means."""
    patches, out = [], []
    for poly, vals in zip(polygons, values):
        poly = np.asarray(poly, dtype=float)
        c = poly.mean(axis=0)
        mids = 0.5 * (poly + np.roll(poly, -1, axis=0))
        before = np.roll(mids, 1, axis=0)
        patches.extend(np.stack([poly, mids, np.broadcast_to(c, poly.shape), before], axis=1))
        out.extend(np.asarray(vals, dtype=float))
    return patches, np.asarray(out)


# ------------------------------------------------------------------ the conditions


class Outline(tuple):
    """``(kind, polygon (k, 3))``: an obstacle, clamp or percussion polygon to outline."""


_OUTLINE_STYLE = {
    "obstacle": dict(color="0.15", linewidth=2.0, label="obstacle face (outlined, also where the body hides it)"),
    "clamp": dict(color="black", linewidth=2.0, linestyle="--", label="clamped face (outlined)"),
    "load": dict(color="crimson", linewidth=2.0, label="struck face (percussion, outlined)"),
}


def outlines_of(scenario) -> list[Outline]:
    """The polygons of a 3-D scenario's obstacles, clamps and percussions (items without
    a polygon are left out)."""
    out = []
    for kind, items in (("obstacle", scenario.obstacles), ("clamp", scenario.clamped), ("load", scenario.percussions)):
        for item in items:
            if getattr(item, "polygon", None) is not None:
                out.append(Outline((kind, np.asarray(item.polygon, dtype=float))))
    return out


# -------------------------------------------------------------------- the surface


def camera(direction) -> np.ndarray:
    """The orthographic camera looking from ``direction``: rows ``right``, ``up``,
    ``toward`` (unit, right-handed): a point ``x`` shows at ``(x · right, x · up)`` and is
    the nearer the larger ``x · toward``; ``up`` is the world ``+y`` (the height) seen from
    there (``−z`` when looking along ``y``)."""
    d = np.asarray(direction, dtype=float)
    d = d / np.linalg.norm(d)
    world_up = np.array([0.0, 1.0, 0.0]) if abs(d[1]) < 0.999 else np.array([0.0, 0.0, -1.0])
    right = np.cross(world_up, d)
    right /= np.linalg.norm(right)
    return np.stack([right, np.cross(d, right), d])


def _round_length(top: float) -> float:
    """1, 2 or 5 × 10^k, at most ``top``."""
    k = np.floor(np.log10(top))
    for m in (5.0, 2.0, 1.0):
        if m * 10**k <= top * (1 + 1e-12):
            return float(m * 10**k)
    return float(10**k)


def _surface_axes(mesh, title: str, view: np.ndarray, legend_rows: int = 0, bar: bool = False):
    """A figure and its 2-D axes holding the projection by ``view`` (:func:`camera`) of
    the body: equal aspect, no frame; its size follows the projected body (12 in wide for
    a long one)."""
    p = mesh.nodes @ view[:2].T
    lo, hi = p.min(axis=0), p.max(axis=0)
    w, h = hi - lo
    aspect = w / h
    if aspect > _WIDE:
        size = (12.0, float(np.clip(10.0 / aspect, 0.6, 4.4)) + 1.6 + 0.2 * legend_rows)
    else:
        size = (1.8 + 6.5 * min(aspect, 1.0) + (1.0 if bar else 0.0), 1.4 + 6.5 * min(1.0 / aspect, 1.0)
                + 0.2 * legend_rows)
    fig = Figure(figsize=size, dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    pad = 0.04 * max(w, h)
    reach = 0.07 * max(w, h)  # the triad's arrows
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - 2.0 * pad - 2.2 * reach, hi[1] + pad)
    ax.set_aspect("equal")
    ax.set_axis_off()
    ax.set_title(_fit_title(title, size[0]))
    # the axes' directions (a triad) and a scale bar, below the body on the left
    origin = np.array([lo[0] + reach, lo[1] - pad - 1.1 * reach])
    for name, e in zip(_NAMES, np.eye(3)):
        tip = view[:2] @ e
        if np.linalg.norm(tip) < 0.15:  # seen end on
            continue
        end = origin + reach * tip
        ax.annotate("", xy=end, xytext=origin, arrowprops=dict(arrowstyle="-|>", color="0.2", linewidth=1.0))
        ax.annotate(name, end, textcoords="offset points", xytext=(2 if tip[0] >= 0 else -8, 2), fontsize=8,
                    color="0.2")
    length = _round_length(0.2 * max(w, h))
    start = np.array([lo[0] + 3.0 * reach, origin[1]])
    ax.plot([start[0], start[0] + length], [start[1], start[1]], color="black", linewidth=2.0,
            solid_capstyle="butt")
    ax.annotate(f"{length:g} mm", (start[0] + 0.5 * length, start[1]), textcoords="offset points", xytext=(0, 3),
                ha="center", fontsize=8)
    return fig, ax


def _draw_outlines(ax, view: np.ndarray, outlines) -> list:
    handles, seen = [], set()
    for kind, polygon in outlines:
        closed = np.vstack([polygon, polygon[:1]]) @ view[:2].T
        style = _OUTLINE_STYLE[kind]
        ax.plot(closed[:, 0], closed[:, 1], zorder=10, **{k: v for k, v in style.items() if k != "label"})
        if kind not in seen:
            seen.add(kind)
            handles.append(Line2D([], [], **style))
    return handles


def surface_patches(mesh, direction, colours, mappable=None) -> tuple[list[np.ndarray] | np.ndarray, np.ndarray]:
    """What :func:`plot_surface` draws of the outer surface of ``mesh`` seen from
    ``direction``: ``(polygons, rgba)``, the polygons in the picture's plane
    (:func:`camera`'s ``right``, ``up``), far ones first (the painter's order), and their
    shaded colours. ``colours``: an RGBA colour per row of ``mesh.boundary_facets``, or,
    with ``mappable``, a nodal field ``(n_nodes,)`` drawn by :func:`corner_patches`."""
    view = camera(direction)
    faces = mesh.boundary_facets
    shown = visible_faces(mesh, direction)
    corners = mesh.nodes[faces[shown]]  # (k, 4, 3)
    order = np.argsort(corners.mean(axis=1) @ view[2], kind="stable")  # far first: the painter's order
    shown, corners = shown[order], corners[order]
    normals = _face_normals(mesh, faces[shown])
    flat = corners @ view[:2].T  # (k, 4, 2)
    if mappable is not None:
        polygons, vals = corner_patches(list(flat), list(np.asarray(colours)[faces[shown]]))
        return polygons, _shade(mappable.to_rgba(vals), np.repeat(normals, 4, axis=0), direction)
    return flat, _shade(np.asarray(colours)[shown], normals, direction)


def plot_surface(path: str | Path, mesh, face_colours, title: str, direction=None,
                 mappable=None, label: str = "", outlines=(), legend: list | None = None) -> Path:
    """The outer surface of ``mesh`` seen from ``direction`` (default
    :func:`view_direction`) in an orthographic projection (:func:`camera`): the faces
    turned toward the viewer (:func:`visible_faces`), far ones first, shaded.
    ``face_colours``: an RGBA colour per row of ``mesh.boundary_facets`` (``(f, 4)``), or,
    with ``mappable`` (a ``ScalarMappable``: colour map and scale), a nodal field
    ``(n_nodes,)`` drawn by corner patches (:func:`corner_patches`) with a colour bar
    labelled ``label``; ``outlines``: :func:`outlines_of`; ``legend``: handles to list
    below the plot. The title ends with ``seen from (dx, dy, dz)``; a triad shows the
    axes' directions and a bar the scale."""
    if mesh.dim != 3:
        raise ValueError("plot_surface draws a 3-D mesh")
    direction = view_direction(mesh) if direction is None else tuple(float(c) for c in direction)
    view = camera(direction)
    faces = mesh.boundary_facets
    nodal = mappable is not None and np.ndim(face_colours) == 1
    if nodal:
        values = _check(face_colours, mesh.n_nodes, "nodal")
    else:
        colours = to_rgba_array(face_colours)
        if colours.shape != (len(faces), 4):
            raise ValueError(f"face_colours must have one colour per boundary face ({len(faces)}), got {colours.shape}")
    polygons, shaded = surface_patches(mesh, direction, values if nodal else colours, mappable if nodal else None)
    handles = list(legend or [])
    rows = -(-len(handles) // 2) if len(handles) > 2 else len(handles)
    fig, ax = _surface_axes(mesh, f"{title} — seen from {_shown(direction)}", view, rows, mappable is not None)
    ax.add_collection(PolyCollection(polygons, facecolors=shaded, edgecolors=shaded, linewidths=0.3))
    if not nodal:  # the mesh, faintly
        edges = shaded.copy()
        edges[:, :3] *= 0.85
        ax.add_collection(PolyCollection(polygons, facecolors="none", edgecolors=edges, linewidths=0.2))
    handles += _draw_outlines(ax, view, outlines)
    if mappable is not None:
        wide = fig.get_size_inches()[0] >= 12.0
        fig.colorbar(mappable, ax=ax, location="bottom" if wide else "right", label=label,
                     shrink=0.6, aspect=40 if wide else 20, fraction=0.05, pad=0.02)
    if handles:
        fig.legend(handles=handles, loc="outside lower center", ncol=2 if len(handles) > 2 else 1, fontsize=8,
                   frameon=False)
    return _save(fig, path)


def plot_surface_damage(path: str | Path, mesh, beta: np.ndarray, title: str, direction=None, outlines=()) -> Path:
    """β+ on the outer surface (corner patches: :func:`corner_patches`), ``RdYlBu`` over
    ``[0, 1]`` (red = broken, blue = sound), as :func:`plot_surface`."""
    beta = _check(beta, mesh.n_nodes, "nodal")
    mappable = ScalarMappable(Normalize(0.0, 1.0), colormaps["RdYlBu"])
    return plot_surface(path, mesh, beta, title, direction, mappable, DAMAGE_LABEL, outlines)


def piece_labels_3d(pieces: list[dict], v_scale: float, size: float) -> list[str]:
    """The legend line of each listed piece: ``id: v = (vx, vy, vz) m/s, ω = (ωx, ωy, ωz)
    rad/s, motion[, rotates]``, components below ``_NOISE × v_scale`` (angular: below
    ``_NOISE × v_scale / size``) shown as 0; a piece that deforms: ``id: deforms, U+·n
    from a to b m/s`` (or ``|U+|`` over ``speed_range``)."""
    labels = []
    for f in pieces:
        v = ", ".join(f"{_clean(c, v_scale) / 1000.0:.3g}" for c in f["velocity"])
        w = ", ".join(f"{_clean(float(c), v_scale / size):.3g}" for c in np.atleast_1d(f["angular_velocity"]))
        motion = f.get("motion")
        what = "" if motion is None else f", {motion}" + (", rotates" if f.get("rotates") else "")
        label = f"{f['id']}: v = ({v}) m/s, ω = ({w}) rad/s{what}"
        spread = f.get("normal_velocity_range") or f.get("speed_range")
        if motion == "deforms" and spread:
            kind = "U+·n" if f.get("normal_velocity_range") else "|U+|"
            label = f"{f['id']}: deforms, {kind} from {spread[0] / 1000.0:.3g} to {spread[1] / 1000.0:.3g} m/s"
        labels.append(label)
    return labels


def plot_surface_pieces(path: str | Path, mesh, fragment_id: np.ndarray, fragments: list[dict], title: str,
                        direction=None, outlines=()) -> Path:
    """The outer surface coloured by piece (the piece of each face's cell; broken cells
    light grey, mesh-scale debris dark grey: :func:`~.plots.split_pieces`), with a legend
    below: each listed piece's velocity (m/s), angular velocity ω (rad/s, a 3-vector) and
    motion, the debris, the broken cells. ``fragments``: the summary's fragment dicts."""
    fragment_id = np.asarray(fragment_id)
    if fragment_id.shape != (mesh.n_cells,):
        raise ValueError(f"fragment_id must have shape ({mesh.n_cells},), got {fragment_id.shape}")
    listed, small, rest = split_pieces(fragments, fragment_id, mesh.cell_measures)
    listed_ids = {int(f["id"]) for f in listed}
    owner = fragment_id[mesh.boundary_facet_index // 6]
    colours = np.array([_BROKEN if i < 0 else (_piece_colour(int(i)) if int(i) in listed_ids else _DEBRIS)
                        for i in owner]).reshape(-1, 4)
    listed = sorted(listed, key=lambda f: int(f["id"]))
    lo, hi = mesh.bounding_box
    v_scale = max((float(np.linalg.norm(f["velocity"])) for f in listed), default=0.0)
    size = float(np.min(np.asarray(hi) - np.asarray(lo)))
    handles = [Patch(facecolor=_piece_colour(int(f["id"])), label=text)
               for f, text in zip(listed, piece_labels_3d(listed, v_scale, size))]
    if small:
        handles.append(Patch(facecolor=_DEBRIS, label=f"{len(small)} piece(s) under {DEBRIS_CELLS} cells or "
                             f"{100 * DEBRIS_AREA:g} % of the volume: mesh-scale debris, no velocity shown"))
    if len(rest) > len(small):
        handles.append(Patch(facecolor=_DEBRIS, label=f"{len(rest) - len(small)} more piece(s), smaller than the "
                             f"{_LEGEND_PIECES} listed: no velocity shown"))
    if np.any(fragment_id < 0):
        handles.append(Patch(facecolor=_BROKEN, label="broken (mean β+ ≤ 0.5)"))
    return plot_surface(path, mesh, colours, title, direction, outlines=outlines, legend=handles)


# ------------------------------------------------------------------- the sections


def section(mesh, axis: int, level: float) -> tuple[list[np.ndarray], np.ndarray, list[np.ndarray]]:
    """The cut of ``mesh`` by the plane ``x_axis = level``: ``(polygons, cells, weights)``.

    A cell is cut when ``min < level ≤ max`` over its nodes (so that a plane through a
    layer of nodes cuts the one layer of cells below it, along their top faces). Each cut
    cell's polygon is made of the points where its twelve edges cross the plane and of
    its nodes on it, in the in-plane coordinates ``_SECTION_AXES[axis]`` (``x = y``-``z``
    plane: ``(z, y)``; ``y``: ``(x, z)``; ``z``: ``(x, y)``), ordered round their mean;
    ``weights[i] (k_i, n_nodes_of_cell)`` gives its vertices' values from the cell's
    nodal values (linear along each edge). Cells whose cut is not a polygon (it touches an
    edge or a corner) are left out."""
    p = mesh.nodes[mesh.cells]  # (m, 8, 3)
    s = p[..., axis] - level
    cut = np.flatnonzero((s.min(axis=1) < 0.0) & (s.max(axis=1) >= 0.0))
    s, p = s[cut], p[cut]
    a, b = _HEX_EDGES[:, 0], _HEX_EDGES[:, 1]
    sa, sb = s[:, a], s[:, b]  # (c, 12)
    crossing = sa * sb < 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(crossing, sa / (sa - sb), 0.0)
    # candidate vertices: the 12 edge crossings and the 8 nodes, as weights on the 8 nodes
    W = np.zeros((cut.size, 20, 8))
    rows = np.arange(12)
    W[:, rows, a] = 1.0 - t
    W[:, rows, b] += t
    W[:, 12 + np.arange(8), np.arange(8)] = 1.0
    valid = np.concatenate([crossing, s == 0.0], axis=1)  # (c, 20)
    h, v = _SECTION_AXES[axis]
    xy = np.einsum("cka,cai->cki", W, p[..., [h, v]])  # (c, 20, 2)
    count = valid.sum(axis=1)
    centre = np.einsum("ck,cki->ci", valid, xy) / np.maximum(count, 1)[:, None]
    angle = np.arctan2(xy[..., 1] - centre[:, None, 1], xy[..., 0] - centre[:, None, 0])
    order = np.argsort(np.where(valid, angle, np.inf), axis=1)
    polygons, cells, weights = [], [], []
    for c in np.flatnonzero(count >= 3):
        k = order[c, : count[c]]
        polygons.append(xy[c, k])
        cells.append(cut[c])
        weights.append(W[c, k])
    return polygons, np.asarray(cells, dtype=np.int64), weights


def _section_patches(mesh, values: np.ndarray, polygons, cells: np.ndarray, weights) -> tuple[list, np.ndarray]:
    """What a section draws: for a nodal field, the corner patches of its polygons
    (:func:`corner_patches`, the field at each vertex interpolated along the cut edge);
    for a cell field, the polygons with their cell's value."""
    if values.shape[0] == mesh.n_nodes:
        return corner_patches(polygons, [w @ values[mesh.cells[c]] for c, w in zip(cells, weights)])
    return polygons, values[cells]


def _layout(aspects: list[float]) -> list[list[int]]:
    """Rows of panels: a panel wider than :data:`~.plots._WIDE` times its height gets a row
    of its own, the others share one row (after the wide ones)."""
    wide = [i for i, a in enumerate(aspects) if a > _WIDE]
    compact = [i for i, a in enumerate(aspects) if a <= _WIDE]
    return [[i] for i in wide] + ([compact] if compact else [])


# the page of plot_sections, in inches: figure width, margins, row heights, gaps
_PAGE = dict(width=12.0, left=0.8, right=0.4, top=0.55, title=0.35, below=0.5, gap=0.7, bar=1.1, row_max=2.6)


def _panel_boxes(aspects: list[float]) -> tuple[list[tuple[float, float, float, float]], float]:
    """The axes boxes ``(left, bottom, width, height)`` in inches of the panels of
    :func:`plot_sections` (:func:`_layout`), and the figure's height: a wide panel fills
    the usable width (at most ``row_max`` tall), a row of compact ones is ``row_max`` tall
    or less so that it fits the width."""
    P = _PAGE
    usable = P["width"] - P["left"] - P["right"]
    rows = _layout(aspects)
    sizes = []  # per row: the panels' (width, height)
    for row in rows:
        gaps = P["gap"] * (len(row) - 1)
        height = min(P["row_max"], (usable - gaps) / sum(aspects[i] for i in row))
        sizes.append([(aspects[i] * height, height) for i in row])
    total = P["top"] + sum(P["title"] + h[0][1] + P["below"] for h in sizes) + P["bar"]
    boxes = [None] * len(aspects)
    y = total - P["top"]
    for row, size in zip(rows, sizes):
        height = size[0][1]
        y -= P["title"] + height
        x = P["left"]
        for i, (w, h) in zip(row, size):
            boxes[i] = (x, y, w, h)
            x += w + P["gap"]
        y -= P["below"]
    return boxes, total


def plot_sections(path: str | Path, mesh, values: np.ndarray, title: str, label: str, cmap: str = "viridis",
                  vmin: float | None = None, vmax: float | None = None, marks=None) -> Path:
    """A nodal (``(n_nodes,)``) or cell (``(n_cells,)``) field on the three mid-planes of
    the bounding box (:func:`section`): ``z`` (the ``x–y`` plane), ``y`` (``x–z``) and
    ``x`` (``z–y``), one panel each with equal aspect, a nodal field by corner patches
    (:func:`corner_patches`), a cell field flat per cell; one colour bar below; panels
    much wider than tall get a row each (:func:`_layout`). ``marks``: points ``(k, 3)``
    ringed on every panel whose plane is within half an element of them (the hottest
    cells)."""
    if mesh.dim != 3:
        raise ValueError("plot_sections draws a 3-D mesh")
    values = np.asarray(values, dtype=float)
    if values.shape not in ((mesh.n_nodes,), (mesh.n_cells,)) or not np.all(np.isfinite(values)):
        raise ValueError(f"values must be a finite nodal ({mesh.n_nodes},) or cell ({mesh.n_cells},) field, "
                         f"got shape {values.shape}")
    lo, hi = (np.asarray(v, dtype=float) for v in mesh.bounding_box)
    mid = 0.5 * (lo + hi)
    L = hi - lo
    panels = []
    for axis in (2, 1, 0):
        polygons, cells, weights = section(mesh, axis, float(mid[axis]))
        h, v = _SECTION_AXES[axis]
        panels.append((axis, h, v, *_section_patches(mesh, values, polygons, cells, weights)))
    aspects = [L[h] / L[v] for _, h, v, _, _ in panels]
    boxes, height = _panel_boxes(aspects)
    W = _PAGE["width"]
    fig = Figure(figsize=(W, height), dpi=DPI)
    FigureCanvasAgg(fig)
    fig.suptitle(_fit_title(title, W), y=1.0 - 0.12 / height, va="top")
    norm = Normalize(float(values.min()) if vmin is None else vmin, float(values.max()) if vmax is None else vmax)
    if norm.vmax <= norm.vmin:
        norm = Normalize(norm.vmin, norm.vmin + max(abs(norm.vmin), 1.0) * 1e-6)
    for (axis, h, v, polygons, colours), (x0, y0, w, hh) in zip(panels, boxes):
        ax = fig.add_axes((x0 / W, y0 / height, w / W, hh / height))
        ax.add_collection(PolyCollection(polygons, array=colours, cmap=cmap, norm=norm, edgecolors="face",
                                         linewidths=0.3))
        ax.set_xlim(lo[h], hi[h])
        ax.set_ylim(lo[v], hi[v])
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel(f"{_NAMES[h]} (mm)", fontsize=8, labelpad=1)
        ax.set_ylabel(f"{_NAMES[v]} (mm)", fontsize=8, labelpad=1)
        ax.tick_params(labelsize=7, pad=1)
        ax.set_title(f"section {_NAMES[axis]} = {mid[axis]:.4g} mm (mid-plane)", fontsize=9, pad=3)
        if marks is not None:
            m = np.atleast_2d(np.asarray(marks, dtype=float))
            # within half an element, inclusive: a cell with the mid-plane as a face is on it
            # (the slack absorbs the rounding of ``h``, which is not always exact)
            near = np.abs(m[:, axis] - mid[axis]) <= 0.5 * mesh.h * (1.0 + 1e-9)
            ax.plot(m[near, h], m[near, v], linestyle="none", marker="o", markersize=9, markerfacecolor="none",
                    markeredgecolor="cyan", markeredgewidth=1.5, zorder=6)
    bar = fig.add_axes((0.2, 0.55 / height, 0.6, 0.14 / height))
    fig.colorbar(ScalarMappable(norm, colormaps[cmap]), cax=bar, orientation="horizontal", label=label)
    return _save(fig, path)
