"""Regime of a collision (not fractured / fractured / fragmented) and what each piece does.

**Regime** (paper section 4: "not fractured, fractured and fragmented"; docs/outputs.md). A cell
is *damaged* when the mean of β+ over its four nodes is at most ``threshold`` (0.5, the
complement of :func:`~percussion.pieces.find_fragments`' sound cells). The
damaged cells are grouped into *zones*: connected components through shared edges. For
each zone, with its area ``A``, its extent ``L`` (its diameter: the largest width of its
nodes over 32 directions) and the mean size ``h`` of its cells (``sqrt`` of the mean cell
area), its **width in elements** is ``A / (L h)``: about ``b`` for a band ``b`` elements
wide and much longer than wide, ``s / sqrt 2`` for a compact ``s × s`` blob. A zone is a
**band** (a fracture) when its width is at most ``band_width`` (default 4 elements: the
fractures this solver finds are 1 to 3 elements wide; compact blobs up to about 5 × 5
elements count as bands too), and **diffuse** (fragmentation, powder) otherwise. Then

* ``"fragmented"`` when the diffuse zones together cover more than ``diffuse_fraction``
  (default 2 %) of the body's area, fractures or not;
* ``"fractured"`` when not fragmented and the damage cuts through the body: the sound
  cells form two or more pieces (or none), or some zone runs *through* — it meets the
  boundary along two or more separate stretches (a band across a bar touches its top and
  its bottom; a ring cut once stays one piece but is fractured);
* ``"not fractured"`` otherwise; ``partial_cracks`` tells whether damaged zones are
  there all the same (cracks that stop part-way, a damaged corner).

The dictionary returned by :func:`classify` states the rule and its ``thresholds`` and
lists every zone (area, extent, width in elements, kind, number of boundary stretches,
whether it runs through, centroid; with ``div U+`` also its area-weighted mean
divergence and whether it is an **opening** fracture, mean ``div U+`` above 1 % of
``velocity_scale / h``, or a closed one: the paper's opening and compression modes).

**Fragment motion** (:func:`fragment_motions`): for each fragment, which obstacles its
cells touch (contact nodes) and whether the piece touches a clamp; ``v`` the translation of
its rigid fit (the velocity of its centroid), ``n`` the normal, pointing toward the body,
of the obstacle it touches at the most nodes or, when it touches none, of the nearest
obstacle; ``v`` is split into its **normal part** ``v_n = v · n`` (``> 0`` away from the
obstacle) and its **tangential part** ``v_t = v − v_n n`` (``tangential_velocity``: its
component along ``t = (−n_y, n_x)``). For a touching piece the mean ``U+ · n`` over its
contact nodes is given too, ``contact_normal_velocity``: ``≥ 0`` by non-interpenetration.
A part is *still* when its magnitude is at most ``STOP`` = 1 % of the reference speed
(``max |U-|``, or the speed the percussion alone would give the body). Then ``motion``:

* ``"deforms"`` when the rigid fit does not describe the piece: its ``fit_residual`` is
  above ``DEFORMS`` = 0.2 (20 % of ``U+`` in the L² norm over the piece is not a rigid
  motion: a bar that bends) and some node of it is not still (a piece at rest whose
  nodes all move slower than the still speed is not deforming in any sense that matters,
  however large the residual relative to its tiny ``U+``: the blocks held by clamps).
  One velocity would mislead: ``normal_velocity_range`` gives
  ``(min, max)`` of ``U+ · n`` over the piece's nodes (``speed_range``, of ``|U+|``, without
  obstacles) and ``normal_velocity`` is None;
* touching an obstacle: ``"stops on the obstacle"`` (both parts still), ``"slides"``
  (normal part still, tangential part moving: along the obstacle), ``"rebounds"`` (``v_n > 0``,
  away from it, whatever the tangential part), ``"moves toward"`` (``v_n < 0``);
* not touching: ``"stops"`` (both parts still), ``"moves"`` (normal part still, moving
  parallel to the obstacle), ``"moves away"`` (``v_n > 0``), ``"falls"`` (``v_n < 0``);
* with no obstacle (a clamped slab): ``"stops"`` when ``|v|`` is still and ``"moves"``
  otherwise.

``rotates`` is true when ``|ω| × r_max > 1 %`` of the reference speed, ``r_max`` the
largest distance from the centroid to the fragment's nodes (the fastest rotational
speed in the piece).
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from ..mesh import QuadMesh, contact_nodes
from ..pieces import Fragment, cell_mean, find_fragments

__all__ = ["classify", "damaged_zones", "fragment_motions", "REGIMES", "MOTIONS"]

REGIMES = ("not fractured", "fractured", "fragmented")
THRESHOLD = 0.5  # a cell is damaged when its mean β+ is at most this
BAND_WIDTH = 4.0  # elements: zones at most this wide are bands (fractures)
DIFFUSE_FRACTION = 0.02  # of the body's area: more diffuse damage than this is fragmentation
OPENING = 0.01  # mean div U+ above this × velocity_scale / h: an opening fracture
STOP = 0.01  # |v_n| at most this × the reference speed: the piece stops
ROTATION = 0.01  # |ω| r_max above this × the reference speed: the piece rotates
DEFORMS = 0.2  # rigid-fit residual above this: the piece deforms (no rigid label)
MOTIONS = (
    "deforms", "stops on the obstacle", "slides", "rebounds", "moves toward", "stops", "moves", "moves away", "falls",
)

_DIRECTIONS = np.stack(
    [np.cos(np.pi * np.arange(32) / 32), np.sin(np.pi * np.arange(32) / 32)], axis=1
)  # half circle: the width of a set over 32 directions


def _extent(points: np.ndarray) -> float:
    """Diameter of a point set, to within 0.5 % (largest width over 32 directions)."""
    proj = points @ _DIRECTIONS.T
    return float((proj.max(axis=0) - proj.min(axis=0)).max())


def _stretches(facets: np.ndarray) -> int:
    """Number of connected chains (through shared nodes) of the boundary ``facets (k, 2)``."""
    if facets.size == 0:
        return 0
    nodes, local = np.unique(facets, return_inverse=True)
    local = local.reshape(-1, 2)
    graph = coo_matrix((np.ones(len(local)), (local[:, 0], local[:, 1])), shape=(nodes.size, nodes.size))
    return int(connected_components(graph, directed=False)[0])


def damaged_zones(mesh: QuadMesh, beta_plus: np.ndarray, threshold: float = THRESHOLD) -> tuple[np.ndarray, int]:
    """``(zone (m,), n_zones)``: each cell's damaged-zone number (−1 for sound cells), zones
    numbered by decreasing area (ties: smallest cell index first)."""
    return mesh.components(cell_mean(mesh, beta_plus) <= threshold)


def classify(
    mesh: QuadMesh,
    beta_plus: np.ndarray,
    div_U_plus: np.ndarray | None = None,
    velocity_scale: float | None = None,
    threshold: float = THRESHOLD,
    band_width: float = BAND_WIDTH,
    diffuse_fraction: float = DIFFUSE_FRACTION,
) -> dict:
    """The regime of ``β+`` on ``mesh`` by the rule of the module docstring.

    ``div_U_plus`` (cell means, optional) and ``velocity_scale`` (mm/s) add each zone's
    mean divergence and opening/closed mode. Returns plain JSON types: ``regime``,
    ``rule``, ``thresholds``, ``n_pieces``, ``partial_cracks``, ``damaged_area_fraction``,
    ``band_area_fraction``, ``diffuse_area_fraction``, ``n_bands``, ``n_diffuse``, ``zones``.
    """
    beta_plus = np.asarray(beta_plus, dtype=float)
    if beta_plus.shape != (mesh.n_nodes,):
        raise ValueError(f"beta_plus must have shape ({mesh.n_nodes},), got {beta_plus.shape}")
    areas = mesh.cell_areas
    total = float(areas.sum())
    zone, n_zones = damaged_zones(mesh, beta_plus, threshold)
    opening_scale = None
    if div_U_plus is not None:
        div_U_plus = np.asarray(div_U_plus, dtype=float)
        if div_U_plus.shape != (mesh.n_cells,):
            raise ValueError(f"div_U_plus must have shape ({mesh.n_cells},), got {div_U_plus.shape}")
        if velocity_scale:
            opening_scale = OPENING * velocity_scale / mesh.h

    # boundary facets and the cell each belongs to (same order as mesh.boundary_facets)
    e = mesh.edges.reshape(-1, 2)
    _, inverse, counts = np.unique(np.sort(e, axis=1), axis=0, return_inverse=True, return_counts=True)
    on_boundary = counts[inverse.ravel()] == 1
    facets, facet_cell = e[on_boundary], np.flatnonzero(on_boundary) // 4
    facet_zone = zone[facet_cell]

    zones = []
    band_area = diffuse_area = 0.0
    order = np.argsort(zone, kind="stable")
    bounds = np.searchsorted(zone[order], np.arange(n_zones + 1))
    for z in range(n_zones):
        cells = order[bounds[z] : bounds[z + 1]]
        a = areas[cells]
        area = float(a.sum())
        h = float(np.sqrt(a.mean()))
        extent = _extent(mesh.nodes[np.unique(mesh.cells[cells])])
        width = area / (extent * h)
        kind = "band" if width <= band_width else "diffuse"
        contacts = _stretches(facets[facet_zone == z])
        if kind == "band":
            band_area += area
        else:
            diffuse_area += area
        info = {
            "id": z,
            "kind": kind,
            "n_cells": int(cells.size),
            "area": area,
            "area_fraction": area / total,
            "extent": extent,
            "width_elements": width,
            "boundary_stretches": contacts,
            "through": contacts >= 2,
            "centroid": [float(c) for c in (a[:, None] * mesh.cell_centroids[cells]).sum(axis=0) / area],
        }
        if div_U_plus is not None:
            mean_div = float(a @ div_U_plus[cells] / area)
            info["mean_div_U_plus"] = mean_div
            if opening_scale is not None:
                info["mode"] = "opening" if mean_div > opening_scale else "closed"
        zones.append(info)

    sound = zone < 0
    n_pieces = len(find_fragments(mesh, beta_plus, np.zeros((mesh.n_nodes, 2)), threshold)[0])
    if diffuse_area > diffuse_fraction * total:
        regime = "fragmented"
    elif n_pieces != 1 or any(z["through"] for z in zones):
        regime = "fractured"
    else:
        regime = "not fractured"
    return {
        "regime": regime,
        "rule": (
            "cells with mean beta+ <= threshold are damaged; connected damaged zones (shared edges) of width "
            "area / (extent * element size) <= band_width elements are bands (fractures), wider ones diffuse; "
            "fragmented if the diffuse area exceeds diffuse_fraction of the body, else fractured if the sound "
            "cells form 2 or more pieces or a zone meets the boundary along 2 or more separate stretches, "
            "else not fractured"
        ),
        "thresholds": {
            "damage": threshold,
            "band_width_elements": band_width,
            "diffuse_fraction": diffuse_fraction,
            "opening_div_times_h_over_velocity": OPENING,
        },
        "n_pieces": n_pieces,
        "partial_cracks": bool(n_pieces == 1 and n_zones > 0),
        "damaged_area_fraction": float(areas[~sound].sum() / total),
        "band_area_fraction": band_area / total,
        "diffuse_area_fraction": diffuse_area / total,
        "n_bands": sum(z["kind"] == "band" for z in zones),
        "n_diffuse": sum(z["kind"] == "diffuse" for z in zones),
        "zones": zones,
    }


def _segment_distance(point: np.ndarray, segment) -> float:
    a, b = np.asarray(segment, dtype=float)
    ab = b - a
    s = float(np.clip((point - a) @ ab / (ab @ ab), 0.0, 1.0))
    return float(np.linalg.norm(point - (a + s * ab)))


def fragment_motions(result, fragments: list[Fragment]) -> list[dict]:
    """For each fragment of ``result`` (a :class:`~percussion.result.Result`), what it does
    after the collision, by the rule of the module docstring: ``touches_obstacles``
    (indices), ``clamped``, ``reference_obstacle`` (index or None), ``normal_velocity``
    (mm/s, > 0 away from the obstacle; None without obstacles or when it deforms),
    ``tangential_velocity`` (mm/s along ``(−n_y, n_x)``; None likewise),
    ``normal_velocity_range`` / ``speed_range`` (``[min, max]`` over its nodes, mm/s; None
    unless it deforms), ``contact_normal_velocity`` (None unless it touches), ``speed``
    (``|v|``, mm/s), ``motion``, ``rotates``, ``rotation_speed`` (``|ω| r_max``, mm/s) and
    ``reference_speed`` (mm/s).

    Uses ``result.mesh``, ``result.U_plus``, ``result.scenario.obstacles``,
    ``result.problem.clamped_dofs`` and ``result.problem.velocity_scale()``."""
    mesh = result.mesh
    obstacles = result.scenario.obstacles
    touching = [contact_nodes(mesh, o) for o in obstacles]
    clamped_nodes = np.unique(result.problem.clamped_dofs // 2)
    speed = float(result.problem.velocity_scale())
    still = STOP * speed
    out = []
    for f in fragments:
        nodes = np.unique(mesh.cells[f.cells])
        counts = [int(np.isin(t, nodes).sum()) for t in touching]
        touches = [i for i, c in enumerate(counts) if c > 0]
        d = mesh.nodes[nodes] - f.centroid
        r_max = float(np.hypot(d[:, 0], d[:, 1]).max())
        rotation_speed = abs(f.angular_velocity) * r_max
        at_rest = float(np.linalg.norm(result.U_plus[nodes], axis=1).max()) <= still
        deforms = bool(f.residual > DEFORMS) and not at_rest
        info = {
            "touches_obstacles": touches,
            "clamped": bool(np.isin(clamped_nodes, nodes).any()),
            "reference_obstacle": None,
            "normal_velocity": None,
            "tangential_velocity": None,
            "normal_velocity_range": None,
            "speed_range": None,
            "contact_normal_velocity": None,
            "speed": float(np.linalg.norm(f.velocity)),
            "motion": None,
            "rotates": bool(rotation_speed > ROTATION * speed),
            "rotation_speed": float(rotation_speed),
            "reference_speed": speed,
        }
        if obstacles:
            if touches:  # the obstacle it touches most, then the lowest index
                ref = max(touches, key=lambda i: (counts[i], -i))
                at = touching[ref][np.isin(touching[ref], nodes)]
                n = np.asarray(obstacles[ref].normal, dtype=float)
                info["contact_normal_velocity"] = float((result.U_plus[at] @ n).mean())
            else:  # the nearest obstacle
                ref = min(range(len(obstacles)), key=lambda i: (_segment_distance(f.centroid, obstacles[i].segment), i))
                n = np.asarray(obstacles[ref].normal, dtype=float)
            info["reference_obstacle"] = ref
            if deforms:
                un = result.U_plus[nodes] @ n
                info.update(motion="deforms", normal_velocity_range=[float(un.min()), float(un.max())])
            else:
                vn = float(f.velocity @ n)
                vt = float(f.velocity @ np.array([-n[1], n[0]]))
                if abs(vn) <= still:
                    moving = abs(vt) > still
                    if touches:
                        motion = "slides" if moving else "stops on the obstacle"
                    else:
                        motion = "moves" if moving else "stops"
                elif vn > 0:
                    motion = "rebounds" if touches else "moves away"
                else:
                    motion = "moves toward" if touches else "falls"
                info.update(normal_velocity=vn, tangential_velocity=vt, motion=motion)
        elif deforms:
            speeds = np.linalg.norm(result.U_plus[nodes], axis=1)
            info.update(motion="deforms", speed_range=[float(speeds.min()), float(speeds.max())])
        else:
            info["motion"] = "stops" if info["speed"] <= still else "moves"
        out.append(info)
    return out
