"""Regime of a collision (not fractured / fractured / fragmented) and what each piece does.

**Regime** (paper section 4: "not fractured, fractured and fragmented"; docs/outputs.md). A cell
is *damaged* when the mean of β+ over its nodes is at most ``threshold`` (0.5, the
complement of :func:`~percussion.pieces.find_fragments`' sound cells). The
damaged cells are grouped into *zones*: connected components through shared edges (2-D)
or faces (3-D). For each zone of a 2-D body, with its area ``A``, its extent ``L`` (its
diameter: the largest width of its nodes over 32 directions) and the mean size ``h`` of
its cells (``sqrt`` of the mean cell area), its **width in elements** is ``A / (L h)``:
about ``b`` for a band ``b`` elements wide and much longer than wide, ``s / sqrt 2`` for a
compact ``s × s`` blob. In 3-D a fracture is a sheet: with the zone's volume ``V``, its
widths ``L1 ≥ L2 ≥ L3`` along its principal axes and ``h`` the cube root of the mean cell
volume, the width in elements is its thickness ``V / (L1 L2 h)``: about ``b`` for a sheet
``b`` elements thick, ``s`` for a compact ``s × s × s`` blob. A zone is a
**band** (a fracture) when its width is at most ``band_width`` (default 4 elements: the
fractures this solver finds are 1 to 3 elements wide; compact blobs up to about 5 × 5
elements count as bands too), and **diffuse** (fragmentation, powder) otherwise. Then

* ``"fragmented"`` when the diffuse zones together cover more than ``diffuse_fraction``
  (default 2 %) of the body's area (volume in 3-D), fractures or not;
* ``"fractured"`` when not fragmented and the damage cuts through the body: the sound
  cells form two or more pieces (or none), or some zone runs *through* — in 2-D it meets
  the boundary along two or more separate stretches (a band across a bar touches its top
  and its bottom; a ring cut once stays one piece but is fractured); in 3-D it meets the
  boundary in two or more separate patches (faces joined through shared edges), or in a
  patch that is not a disc (Euler characteristic ``V − E + F ≤ 0``: the band of faces that
  a crack through the cross-section of a bar or a thick ring leaves round its surface);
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
obstacle (distance from the piece's centroid to the obstacle's segment, or its polygon in
3-D); ``v`` is split into its **normal part** ``v_n = v · n`` (``> 0`` away from the
obstacle) and its **tangential part** ``v_t = v − v_n n`` (``tangential_velocity``: in 2-D
its component along ``t = (−n_y, n_x)``, in 3-D the vector). For a touching piece the mean
``U+ · n`` over its contact nodes is given too, ``contact_normal_velocity``: ``≥ 0`` by
non-interpenetration. A part is *still* when its magnitude is at most ``STOP`` = 1 % of
the reference speed (``max |U-|``, or the speed the percussion alone would give the body).
Then ``motion``:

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
speed in the piece; ``|ω|`` the length of the angular velocity vector in 3-D).
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from ..mesh import QuadMesh, contact_nodes
from ..mesh.boundary import polygon_normal
from ..pieces import Fragment, cell_mean

__all__ = ["classify", "damaged_zones", "fragment_motions", "obstacle_distance", "polygon_distance", "REGIMES", "MOTIONS"]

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


def _sphere_directions(n: int = 256) -> np.ndarray:
    """``n`` directions spread evenly over the half sphere ``z ≥ 0`` (a Fibonacci lattice):
    the angle from any direction to the nearest is under 5°, so the largest width over them
    is a set's diameter to within 0.5 %."""
    k = np.arange(n) + 0.5
    z = k / n
    r = np.sqrt(1.0 - z**2)
    phi = np.pi * (1.0 + np.sqrt(5.0)) * k
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


_DIRECTIONS_3D = _sphere_directions()


def _extent(points: np.ndarray) -> float:
    """Diameter of a point set, to within 0.5 % (largest width over 32 directions in 2-D,
    256 in 3-D)."""
    proj = points @ (_DIRECTIONS if points.shape[1] == 2 else _DIRECTIONS_3D).T
    return float((proj.max(axis=0) - proj.min(axis=0)).max())


def _principal_widths(points: np.ndarray) -> np.ndarray:
    """Widths of a 3-D point set along its principal axes (the eigenvectors of the
    covariance of the points), largest first: ``(L1, L2, L3)``."""
    d = points - points.mean(axis=0)
    _, axes = np.linalg.eigh(d.T @ d)
    proj = d @ axes
    return np.sort(proj.max(axis=0) - proj.min(axis=0))[::-1]


def _stretches(facets: np.ndarray) -> int:
    """Number of connected chains (through shared nodes) of the boundary ``facets (k, 2)``."""
    if facets.size == 0:
        return 0
    nodes, local = np.unique(facets, return_inverse=True)
    local = local.reshape(-1, 2)
    graph = coo_matrix((np.ones(len(local)), (local[:, 0], local[:, 1])), shape=(nodes.size, nodes.size))
    return int(connected_components(graph, directed=False)[0])


def _patches(faces: np.ndarray) -> tuple[int, bool]:
    """``(n, encircles)`` of the boundary ``faces (k, 4)`` of a 3-D zone: the number of
    patches they make (connected through shared edges), and whether a patch is not a
    disc — its Euler characteristic ``V − E + F`` is at most 0 (a ring of faces round the
    body's surface, as a crack through a bar's or a ring's cross-section leaves)."""
    if faces.size == 0:
        return 0, False
    edges = np.sort(np.stack([faces, np.roll(faces, -1, axis=1)], axis=2).reshape(-1, 2), axis=1)
    _, edge, counts = np.unique(edges, axis=0, return_inverse=True, return_counts=True)
    edge = edge.ravel()
    face = np.repeat(np.arange(len(faces)), 4)
    k = len(faces)
    # faces joined through the edges they share: face -> edge -> face
    graph = coo_matrix((np.ones(edge.size), (face, k + edge)), shape=(k + counts.size, k + counts.size))
    n, label = connected_components(graph, directed=False)
    patch = label[:k]
    ids, patch = np.unique(patch, return_inverse=True)
    F = np.bincount(patch, minlength=ids.size)
    E = np.bincount(patch[np.unique(edge, return_index=True)[1] // 4], minlength=ids.size)
    vertex_patch = np.unique(np.column_stack([patch.repeat(4), faces.ravel()]), axis=0)[:, 0]
    V = np.bincount(vertex_patch, minlength=ids.size)
    return int(ids.size), bool(np.any(V - E + F <= 0))


def damaged_zones(mesh: QuadMesh, beta_plus: np.ndarray, threshold: float = THRESHOLD) -> tuple[np.ndarray, int]:
    """``(zone (m,), n_zones)``: each cell's damaged-zone number (−1 for sound cells), zones
    numbered by decreasing measure (area, volume in 3-D; ties: smallest cell index first)."""
    return mesh.components(cell_mean(mesh, beta_plus) <= threshold)


def _boundary_facets_and_cells(mesh) -> tuple[np.ndarray, np.ndarray]:
    """The boundary facets (edges ``(k, 2)`` in 2-D, faces ``(k, 4)`` in 3-D) and the cell
    each belongs to."""
    if mesh.dim == 3:
        return mesh.boundary_facets, mesh.boundary_facet_index // 6
    e = mesh.edges.reshape(-1, 2)
    _, inverse, counts = np.unique(np.sort(e, axis=1), axis=0, return_inverse=True, return_counts=True)
    on_boundary = counts[inverse.ravel()] == 1
    return e[on_boundary], np.flatnonzero(on_boundary) // 4


_RULE_2D = (
    "cells with mean beta+ <= threshold are damaged; connected damaged zones (shared edges) of width "
    "area / (extent * element size) <= band_width elements are bands (fractures), wider ones diffuse; "
    "fragmented if the diffuse area exceeds diffuse_fraction of the body, else fractured if the sound "
    "cells form 2 or more pieces or a zone meets the boundary along 2 or more separate stretches, "
    "else not fractured"
)
_RULE_3D = (
    "cells with mean beta+ <= threshold are damaged; connected damaged zones (shared faces) of thickness "
    "volume / (L1 * L2 * element size) <= band_width elements (L1 >= L2 its two largest widths along its "
    "principal axes) are bands (fractures), thicker ones diffuse; fragmented if the diffuse volume exceeds "
    "diffuse_fraction of the body, else fractured if the sound cells form 2 or more pieces or a zone meets "
    "the boundary in 2 or more separate patches or in a patch that encircles the body (not a disc), "
    "else not fractured"
)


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
    In 3-D the measures are volumes: ``damaged_volume_fraction``, ``band_volume_fraction``,
    ``diffuse_volume_fraction``, and each zone has ``volume``, ``volume_fraction``,
    ``extents`` (its principal widths), ``boundary_stretches`` (the number of patches it
    meets the boundary in) and ``encircles`` in place of the 2-D ``area`` keys.
    """
    beta_plus = np.asarray(beta_plus, dtype=float)
    if beta_plus.shape != (mesh.n_nodes,):
        raise ValueError(f"beta_plus must have shape ({mesh.n_nodes},), got {beta_plus.shape}")
    three = mesh.dim == 3
    measure = "volume" if three else "area"
    areas = mesh.cell_measures
    total = float(areas.sum())
    zone, n_zones = damaged_zones(mesh, beta_plus, threshold)
    opening_scale = None
    if div_U_plus is not None:
        div_U_plus = np.asarray(div_U_plus, dtype=float)
        if div_U_plus.shape != (mesh.n_cells,):
            raise ValueError(f"div_U_plus must have shape ({mesh.n_cells},), got {div_U_plus.shape}")
        if velocity_scale:
            opening_scale = OPENING * velocity_scale / mesh.h

    # boundary facets and the cell each belongs to
    facets, facet_cell = _boundary_facets_and_cells(mesh)
    facet_zone = zone[facet_cell]

    zones = []
    band_area = diffuse_area = 0.0
    order = np.argsort(zone, kind="stable")
    bounds = np.searchsorted(zone[order], np.arange(n_zones + 1))
    for z in range(n_zones):
        cells = order[bounds[z] : bounds[z + 1]]
        a = areas[cells]
        area = float(a.sum())
        points = mesh.nodes[np.unique(mesh.cells[cells])]
        extent = _extent(points)
        if three:
            h = float(np.cbrt(a.mean()))
            widths = _principal_widths(points)
            width = area / (widths[0] * widths[1] * h)
            contacts, encircles = _patches(facets[facet_zone == z])
        else:
            h = float(np.sqrt(a.mean()))
            width = area / (extent * h)
            contacts, encircles = _stretches(facets[facet_zone == z]), False
        kind = "band" if width <= band_width else "diffuse"
        if kind == "band":
            band_area += area
        else:
            diffuse_area += area
        info = {
            "id": z,
            "kind": kind,
            "n_cells": int(cells.size),
            measure: area,
            f"{measure}_fraction": area / total,
            "extent": extent,
            "width_elements": width,
            "boundary_stretches": contacts,
            "through": contacts >= 2 or encircles,
            "centroid": [float(c) for c in (a[:, None] * mesh.cell_centroids[cells]).sum(axis=0) / area],
        }
        if three:
            info["extents"] = [float(w) for w in widths]
            info["encircles"] = encircles
        if div_U_plus is not None:
            mean_div = float(a @ div_U_plus[cells] / area)
            info["mean_div_U_plus"] = mean_div
            if opening_scale is not None:
                info["mode"] = "opening" if mean_div > opening_scale else "closed"
        zones.append(info)

    sound = zone < 0
    n_pieces = int(mesh.components(sound)[1])
    if diffuse_area > diffuse_fraction * total:
        regime = "fragmented"
    elif n_pieces != 1 or any(z["through"] for z in zones):
        regime = "fractured"
    else:
        regime = "not fractured"
    return {
        "regime": regime,
        "rule": _RULE_3D if three else _RULE_2D,
        "thresholds": {
            "damage": threshold,
            "band_width_elements": band_width,
            "diffuse_fraction": diffuse_fraction,
            "opening_div_times_h_over_velocity": OPENING,
        },
        "n_pieces": n_pieces,
        "partial_cracks": bool(n_pieces == 1 and n_zones > 0),
        f"damaged_{measure}_fraction": float(areas[~sound].sum() / total),
        f"band_{measure}_fraction": band_area / total,
        f"diffuse_{measure}_fraction": diffuse_area / total,
        "n_bands": sum(z["kind"] == "band" for z in zones),
        "n_diffuse": sum(z["kind"] == "diffuse" for z in zones),
        "zones": zones,
    }


def _segment_distance(point: np.ndarray, segment) -> float:
    a, b = np.asarray(segment, dtype=float)
    ab = b - a
    s = float(np.clip((point - a) @ ab / (ab @ ab), 0.0, 1.0))
    return float(np.linalg.norm(point - (a + s * ab)))


def polygon_distance(point: np.ndarray, polygon) -> float:
    """Distance from a point to the planar convex ``polygon`` (3-D): to its plane when the
    point's projection falls inside it, else to the nearest of its edges."""
    p = np.asarray(polygon, dtype=float)
    point = np.asarray(point, dtype=float)
    n = polygon_normal(p)
    edges = np.roll(p, -1, axis=0) - p
    inward = np.cross(n, edges)  # into the polygon from each edge (its vertices run round n)
    if np.all(np.einsum("vi,vi->v", point - p, inward) >= 0.0):
        return float(abs((point - p[0]) @ n))
    return min(_segment_distance(point, (a, a + e)) for a, e in zip(p, edges))


def obstacle_distance(point: np.ndarray, obstacle) -> float:
    """Distance from a point to the obstacle's face: its segment (2-D) or polygon (3-D)."""
    if getattr(obstacle, "polygon", None) is not None:
        return polygon_distance(point, obstacle.polygon)
    return _segment_distance(point, obstacle.segment)


def _tangent(n: np.ndarray) -> np.ndarray:
    """The 2-D tangent ``t = (−n_y, n_x)`` of the normal ``n``."""
    return np.array([-n[1], n[0]])


def fragment_motions(result, fragments: list[Fragment]) -> list[dict]:
    """For each fragment of ``result`` (a :class:`~percussion.result.Result`), what it does
    after the collision, by the rule of the module docstring: ``touches_obstacles``
    (indices), ``clamped``, ``reference_obstacle`` (index or None), ``normal_velocity``
    (mm/s, > 0 away from the obstacle; None without obstacles or when it deforms),
    ``tangential_velocity`` (mm/s along ``(−n_y, n_x)`` in 2-D; in 3-D the vector
    ``v_t = v − v_n n``; None likewise),
    ``normal_velocity_range`` / ``speed_range`` (``[min, max]`` over its nodes, mm/s; None
    unless it deforms), ``contact_normal_velocity`` (None unless it touches), ``speed``
    (``|v|``, mm/s), ``motion``, ``rotates``, ``rotation_speed`` (``|ω| r_max``, mm/s) and
    ``reference_speed`` (mm/s).

    Uses ``result.mesh``, ``result.U_plus`` (nodal, read as ``(n, mesh.dim)``),
    ``result.scenario.obstacles``, ``result.problem.clamped_dofs`` (``dim·node + comp``)
    and ``result.problem.velocity_scale()``."""
    mesh = result.mesh
    dim = mesh.dim
    U_plus = np.asarray(result.U_plus, dtype=float).reshape(-1, dim)
    obstacles = result.scenario.obstacles
    touching = [contact_nodes(mesh, o) for o in obstacles]
    clamped_nodes = np.unique(np.asarray(result.problem.clamped_dofs) // dim)
    speed = float(result.problem.velocity_scale())
    still = STOP * speed
    out = []
    for f in fragments:
        nodes = np.unique(mesh.cells[f.cells])
        counts = [int(np.isin(t, nodes).sum()) for t in touching]
        touches = [i for i, c in enumerate(counts) if c > 0]
        d = mesh.nodes[nodes] - f.centroid
        r_max = float(np.hypot(d[:, 0], d[:, 1]).max()) if dim == 2 else float(np.linalg.norm(d, axis=1).max())
        rotation_speed = (abs(f.angular_velocity) if dim == 2 else float(np.linalg.norm(f.angular_velocity))) * r_max
        at_rest = float(np.linalg.norm(U_plus[nodes], axis=1).max()) <= still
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
                info["contact_normal_velocity"] = float((U_plus[at] @ n).mean())
            else:  # the nearest obstacle
                ref = min(range(len(obstacles)), key=lambda i: (obstacle_distance(f.centroid, obstacles[i]), i))
                n = np.asarray(obstacles[ref].normal, dtype=float)
            info["reference_obstacle"] = ref
            if deforms:
                un = U_plus[nodes] @ n
                info.update(motion="deforms", normal_velocity_range=[float(un.min()), float(un.max())])
            else:
                vn = float(f.velocity @ n)
                if dim == 2:
                    vt = float(f.velocity @ _tangent(n))
                    tangential, moving = vt, abs(vt) > still
                else:
                    vt_vector = f.velocity - vn * n / float(n @ n)
                    tangential, moving = [float(c) for c in vt_vector], float(np.linalg.norm(vt_vector)) > still
                if abs(vn) <= still:
                    if touches:
                        motion = "slides" if moving else "stops on the obstacle"
                    else:
                        motion = "moves" if moving else "stops"
                elif vn > 0:
                    motion = "rebounds" if touches else "moves away"
                else:
                    motion = "moves toward" if touches else "falls"
                info.update(normal_velocity=vn, tangential_velocity=tangential, motion=motion)
        elif deforms:
            speeds = np.linalg.norm(U_plus[nodes], axis=1)
            info.update(motion="deforms", speed_range=[float(speeds.min()), float(speeds.max())])
        else:
            info["motion"] = "stops" if info["speed"] <= still else "moves"
        out.append(info)
    return out
